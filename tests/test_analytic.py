"""Analytic medial axes: circle, ellipse, rectangle, annulus (SPEC §3–§9 end to end)."""
import numpy as np
import pytest

from terrain_skeleton.core import BACKGROUND, EXTERNAL, INTERNAL

from shapes import circle, dist_to_segments, ellipse, points_on_segments, polyline_distance, rectangle, skeleton


@pytest.mark.parametrize("n,r,centre", [(64, 100.0, (0.0, 0.0)), (1000, 1000.0, (-50.0, 20.0))])
def test_circle_medial_axis_is_its_centre(n, r, centre):
    # co-circular samples as given (§14's midpoints would lie inside the circle)
    res = skeleton([(circle(n, r, centre, np.random.default_rng(n)), True, 100.0)], threshold=0.0,
                   medial_sampling=False)
    lay = res.layers[0]
    verts = lay.point_vertices + res.origin
    # all circumcentres of co-circular samples are the centre: the skeleton is one vertex
    assert len(verts) == 1 and len(lay.kept) == 0 and len(lay.pruned) == 0
    assert np.hypot(*(verts[0] - centre)) < 1e-7 * r


def test_small_circle_far_from_origin():
    # a 2.5 m ring at UTM-sized coordinates: the samples are rounded to 1e-9 m, which makes them
    # co-circular only up to that; the skeleton still collapses to within 1e-4 r of the centre
    centre, r = (4.0e5, 6.1e6), 2.5
    t = (np.arange(333) + np.random.default_rng(5).uniform(-0.3, 0.3, 333)) * 2 * np.pi / 333
    xy = np.column_stack([centre[0] + r * np.cos(t), centre[1] + r * np.sin(t)])
    res = skeleton([(xy, True, 1.0)], threshold=0.0)
    lay = res.layers[0]
    verts = np.concatenate([lay.kept_vertices, lay.point_vertices]) + res.origin
    assert 1 <= len(verts) <= 20
    assert np.hypot(*(verts - centre).T).max() < 1e-4 * r


def test_noisy_circle_skeleton_stays_near_centre():
    rng = np.random.default_rng(3)
    res = skeleton([(circle(400, 100.0, (500.0, 300.0), rng, noise=0.002), True, 10.0)])
    lay = res.layers[0]
    verts = lay.kept_vertices + res.origin
    assert len(lay.kept) >= 1 and set(lay.kept.cls) == {INTERNAL}
    assert np.hypot(*(verts - [500.0, 300.0]).T).max() < 0.15 * 100.0
    # the hairs towards the noise are pruned
    assert len(lay.pruned) > 10


@pytest.mark.parametrize("angle,noise,n", [(0.0, 0.0, 600), (0.7, 0.0005, 600), (2.1, 0.001, 900)])
def test_ellipse_medial_axis_is_the_focal_segment(angle, noise, n):
    a, b = 200.0, 100.0
    c = (a * a - b * b) / a                       # 150: ends of the medial axis
    centre = np.array([1000.0, 2000.0])
    rng = np.random.default_rng(int(angle * 10))
    xy = ellipse(n, a, b, angle, centre, rng, noise * b)
    res = skeleton([(xy, True, 5.0)])
    kept = res.layers[0].kept
    assert set(kept.cls) == {INTERNAL}
    rot = np.array([[np.cos(angle), np.sin(angle)], [-np.sin(angle), np.cos(angle)]])
    local = (kept.coords + res.origin - centre) @ rot.T
    # every kept vertex lies on the segment between (-c, 0) and (c, 0)
    assert dist_to_segments(local, [((-c, 0.0), (c, 0.0))]).max() < 0.002 * a
    # and the kept skeleton covers the segment but for its pruned ends
    probe = points_on_segments([((-0.9 * c, 0.0), (0.9 * c, 0.0))], 1.0)
    assert polyline_distance(probe, local, kept.offsets).max() < 0.002 * a
    # pruning removed the tips: nothing kept beyond the medial axis' ends
    assert np.abs(local[:, 0]).max() <= c


def test_rectangle_centre_line_and_corner_bisectors():
    w, h = 300.0, 100.0
    centre = np.array([50.0, 50.0])
    res = skeleton([(rectangle(w, h, 2.0, centre), True, 0.0)], threshold=10.0)
    kept = res.layers[0].kept
    local = kept.coords + res.origin - centre
    e = (w - h) / 2
    axis = [((-e, 0), (e, 0)), ((-w / 2, -h / 2), (-e, 0)), ((-w / 2, h / 2), (-e, 0)),
            ((w / 2, -h / 2), (e, 0)), ((w / 2, h / 2), (e, 0))]
    assert dist_to_segments(local, axis).max() < 1e-6 * w
    probe = points_on_segments(axis, 1.0)
    corners = np.array([[-w / 2, -h / 2], [-w / 2, h / 2], [w / 2, -h / 2], [w / 2, h / 2]])
    far = np.min(np.hypot(*(probe[:, None, :] - corners[None]).transpose(2, 0, 1)), axis=1) > 20.0
    assert polyline_distance(probe[far], local, kept.offsets).max() < 1e-6 * w
    # the five pieces meet at two nodes of degree 3
    assert len(kept) == 5


def test_annulus_background_on_middle_circle():
    rng = np.random.default_rng(7)
    outer = circle(300, 100.0, (0.0, 0.0), rng)
    inner = circle(150, 50.0, (0.0, 0.0), rng)[::-1]      # a pit ring of the same level, clockwise
    res = skeleton([(outer, True, 0.0, 11), (inner, True, 0.0, 12)])
    kept = res.layers[0].kept
    bg = np.flatnonzero(kept.cls == BACKGROUND)
    assert len(bg) == 1
    k = bg[0]
    ring = kept.coords[kept.offsets[k]:kept.offsets[k + 1]] + res.origin
    assert np.allclose(ring[0], ring[-1])                   # a closed branch
    radius = np.hypot(*ring.T)
    assert np.abs(radius - 75.0).max() < 0.02 * 75.0
    assert kept.contour_id[k] == -1 and np.isinf(kept.residual_min[k])
    # the medial axis of the pit's disc is its centre; the inner ring's external side and the
    # outer ring's internal side hold only short hairs, all pruned
    pruned = res.layers[0].pruned
    assert set(pruned.cls) <= {INTERNAL, EXTERNAL}
    assert np.isin(pruned.contour_id, [11, 12]).all()
