"""Potential residual (SPEC §6), classes (§7) and pruning (§8) on hand-checked cases."""
import math

import numpy as np
import pytest

from terrain_skeleton.core import BACKGROUND, EXTERNAL, INTERNAL, ContourLayer, Params
from terrain_skeleton.core.geometry import edge_keys
from terrain_skeleton.core.skeleton.crust import triangulation
from terrain_skeleton.core.skeleton.residual import classify, potential_residual
from terrain_skeleton.core.skeleton.sampling import densify
from terrain_skeleton.core.skeleton.skeleton import skeleton_graph

from shapes import skeleton


def zigzag_rectangle():
    """10 x 1 rectangle, bottom samples every 0.5 from x=0, top samples every 0.5 from x=0.25,
    counter-clockwise from (0, 0). Boundary potential by hand: W = x on the bottom,
    W = 21 - x on the top, perimeter 22."""
    bottom = np.column_stack([np.arange(0, 10.01, 0.5), np.zeros(21)])
    top = np.column_stack([np.concatenate([[10.0], np.arange(9.75, 0, -0.5), [0.0]]), np.ones(22)])
    return np.vstack([bottom, top])


def layer_of(xy, closed):
    return ContourLayer(0.0, 0, xy, np.array([0, len(xy)]), np.array([closed]),
                        np.array([7]), np.array([0]))


def cross_chords(xy, closed):
    s = densify(layer_of(xy, closed), 1e-9, 1e-8)
    assert s.stats["added_samples"] == 0           # already Gabriel: the hand values hold
    tri = triangulation(s.xy)
    n = len(s.xy)
    crust = np.isin(edge_keys(tri.p, tri.q, n), edge_keys(s.seg[:, 0], s.seg[:, 1], n))
    _, _, _, u, v, p, q, *_ = skeleton_graph(s, tri, crust, (s.xy.min(0) - 100, s.xy.max(0) + 100), 1e-9)
    y = s.xy[:, 1]
    across = (y[p] != y[q]) & (s.xy[p, 0] > 0) & (s.xy[p, 0] < 10) & (s.xy[q, 0] > 0) & (s.xy[q, 0] < 10)
    return s, p[across], q[across]


@pytest.mark.parametrize("reverse", [False, True])
def test_residual_on_closed_rectangle_matches_hand_values(reverse):
    xy = zigzag_rectangle()
    if reverse:                                    # clockwise ring: same residuals
        xy = np.vstack([xy[:1], xy[1:][::-1]])
    s, p, q = cross_chords(xy, True)
    assert len(p) >= 38
    r = potential_residual(s, p, q)
    xsum = s.xy[p, 0] + s.xy[q, 0]
    assert np.allclose(r, np.minimum(21 - xsum, 1 + xsum))
    assert (classify(s, p, q) == INTERNAL).all()


def test_residual_on_open_line_matches_hand_values():
    xy = zigzag_rectangle()[:-1]                   # drop (0, 1): an open U, W as before
    s, p, q = cross_chords(xy, False)
    r = potential_residual(s, p, q)
    xsum = s.xy[p, 0] + s.xy[q, 0]
    assert np.allclose(r, 21 - xsum)
    assert (classify(s, p, q) == EXTERNAL).all()


def test_kept_interval_follows_threshold():
    # R = min(1 + 2x, 21 - 2x) along the centre line: threshold 5 keeps about 2 <= x <= 8
    res = skeleton([(zigzag_rectangle(), True, 0.0)], threshold=5.0)
    kept = res.layers[0].kept
    x = (kept.coords + res.origin)[:, 0]
    assert set(kept.cls) == {INTERNAL}
    assert abs(x.min() - 2.0) < 0.5 and abs(x.max() - 8.0) < 0.5
    assert kept.residual_min.min() >= 5.0
    assert (res.layers[0].pruned.residual_max < 5.0).all()


def test_external_side_of_a_concave_ring():
    # a C-shaped ring: the skeleton in the notch is external, with finite residual
    t = np.linspace(0.3, 2 * np.pi - 0.3, 80)
    outer = np.column_stack([100 * np.cos(t), 100 * np.sin(t)])
    inner = np.column_stack([60 * np.cos(t[::-1]), 60 * np.sin(t[::-1])])
    res = skeleton([(np.vstack([outer, inner]), True, 0.0, 3)], threshold=1.0)
    kept = res.layers[0].kept
    ext = kept.cls == EXTERNAL
    assert ext.any() and (kept.cls == INTERNAL).any()
    assert (kept.contour_id == 3).all()
    # external branches lie outside the ring (in the notch or around), internal inside 60..100
    from shapely.geometry import LineString, Polygon
    ring = Polygon(np.vstack([outer, inner]) - res.origin + res.origin)
    for k in range(len(kept)):
        line = LineString(kept.coords[kept.offsets[k]:kept.offsets[k + 1]] + res.origin)
        if kept.cls[k] == INTERNAL:
            assert ring.buffer(1e-6).contains(line)
        else:
            assert not ring.buffer(-1e-6).intersects(line)


def test_two_rings_background_between_them():
    t = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    a = np.column_stack([-30 + 20 * np.cos(t), 20 * np.sin(t)])
    b = np.column_stack([30 + 20 * np.cos(t + 0.05), 20 * np.sin(t + 0.05)])
    res = skeleton([(a, True, 0.0, 1), (b, True, 0.0, 2)], threshold=0.0)
    kept = res.layers[0].kept
    bg = kept.cls == BACKGROUND
    assert bg.any()
    # the background between two equal discs is the bisector x = 0 near the middle
    mid = np.concatenate([kept.coords[kept.offsets[k]:kept.offsets[k + 1]] for k in np.flatnonzero(bg)]) + res.origin
    near = np.abs(mid[:, 1]) < 15
    assert np.abs(mid[near, 0]).max() < 1.0
    assert np.isinf(kept.residual_min[bg]).all() and (kept.contour_id[bg] == -1).all()


def test_svo_formula():
    p = Params(source_scale=10_000, target_scale=50_000, svo_mm=0.6)
    assert p.svo == pytest.approx(24.0)
    assert p.residual_threshold == pytest.approx(24.0 * math.pi / 2)
    assert Params(threshold=3.0).residual_threshold == 3.0
    assert Params(source_scale=25_000, target_scale=100_000, svo_mm=0.5).svo == pytest.approx(37.5)


def test_higher_target_scale_never_keeps_more():
    rng = np.random.default_rng(11)
    t = np.sort(rng.uniform(0, 2 * np.pi, 500))
    r = 300 * (1 + 0.15 * np.sin(5 * t) + 0.03 * np.sin(23 * t) + 0.002 * rng.standard_normal(500))
    xy = np.column_stack([r * np.cos(t), r * np.sin(t)])
    kept_len, kept_edges, total = [], [], []
    for st in (10_000, 20_000, 50_000, 100_000, 200_000, 1_000_000):
        # without §14's medial sampling, whose shortest split follows the scale too
        lay = skeleton([(xy, True, 0.0)], target_scale=st, medial_sampling=False).layers[0]
        kept_len.append(lay.kept.length.sum())
        kept_edges.append(lay.report.kept_edges)
        total.append(lay.kept.length.sum() + lay.pruned.length.sum())
    assert all(a >= b for a, b in zip(kept_len, kept_len[1:]))
    assert all(a >= b for a, b in zip(kept_edges, kept_edges[1:]))
    assert kept_len[0] > kept_len[-1] > 0
    assert np.allclose(total, total[0])            # pruning moves length, never adds any
