"""Structure lines on a plain (SPEC §18, core/structure/plains.py): no line where the contours
show nothing, the valley that crosses the plain kept, one network."""
import numpy as np
import pytest
import terrains
from test_structure import monotone, structure_of, tree_pieces

from terrain_skeleton.core.structure import network_lines
from terrain_skeleton.core.structure.plains import across_flats, off_flats, supported


def _plain(p):
    """The points of ``hills_on_a_plain``'s plane: more than 100 m from the cones' feet (300 m
    round their summits), from the trench's edges (60 m either side of x = -150) and from the
    scarp's top (y = -350)."""
    p = np.asarray(p, dtype=float).reshape(-1, 2)
    return ((np.hypot(p[:, 0] + 450.0, p[:, 1] - 350.0) > 400.0)
            & (np.hypot(p[:, 0] - 450.0, p[:, 1] - 350.0) > 400.0)
            & (np.abs(p[:, 0] + 150.0) > 160.0) & (p[:, 1] > -250.0))


def _length_on(feats, inside):
    if not feats:
        return 0.0
    mids = np.concatenate([0.5 * (f[1:, :2] + f[:-1, :2]) for f in feats])
    lens = np.concatenate([np.hypot(*(f[1:, :2] - f[:-1, :2]).T) for f in feats])
    return float(lens[inside(mids)].sum())


@pytest.fixture(scope="module")
def plain():
    return structure_of(terrains.hills_on_a_plain, half=900.0, min_area=10000.0)


@pytest.mark.gdal
def test_no_line_on_the_plain_the_valley_across_it_kept(plain):
    valleys, vcols = plain[0]["valleys"]
    ridges, rcols = plain[0]["ridges"]
    # the plane shows no valley and no spur: nothing is drawn there (before: a valley down the
    # middle of the plain between the cones, ridges from each cone's foot across the plain)
    assert _length_on(valleys, _plain) == 0.0
    assert _length_on(ridges, _plain) == 0.0
    # the trench is a valley on the ground: its thalweg x = -150 is drawn from near the
    # trench's head down to the scarp, and on to the data's border below it
    axis = np.column_stack([np.full(121, -150.0), np.linspace(250.0, -850.0, 121)])
    pts = np.concatenate([np.column_stack([np.linspace(a[0], b[0], 9), np.linspace(a[1], b[1], 9)])
                          for f in valleys for a, b in zip(f[:-1, :2], f[1:, :2])])
    from scipy.spatial import cKDTree
    near, _ = cKDTree(pts).query(axis)
    assert np.mean(near < 15.0) > 0.9
    # one network from the trench's head to its outlet: the features near the axis are one tree
    on_axis = [k for k, f in enumerate(valleys) if (np.abs(f[:, 0] + 150.0) < 15.0).all()]
    by_to, by_ends = tree_pieces(valleys, vcols)
    assert by_to == by_ends
    assert monotone(valleys, falling=True) and monotone(ridges, falling=False)
    to = np.where(vcols["to_line"][1], -1, vcols["to_line"][0])
    ends_at = {k for k in on_axis if to[k] < 0}
    assert len(ends_at) == 1 and valleys[ends_at.pop()][-1][1] < -800.0      # (its outlet)
    by_to_r, by_ends_r = tree_pieces(ridges, rcols, ridges=True)
    assert by_to_r == by_ends_r


def test_supported_within_the_reach_of_a_contour_vertex():
    contour = np.array([[0.0, 0.0], [10.0, 0.0]])
    xy = np.array([[0.0, 29.0], [10.0, -30.0], [5.0, 31.0], [40.5, 0.0]])
    assert supported(xy, contour, spacing=10.0, spacings=3.0).tolist() == [True, True, False, False]
    # no contour vertex, or no spacing (one level): nothing is taken for a flat
    assert supported(xy, np.zeros((0, 2)), 10.0).all() and supported(xy, contour, 0.0).all()


def _chain():
    # a chain 0 -> 1 -> 2 -> 3 -> 4 (outlet) along x, a tributary 5 -> 2; contour vertices at
    # x = 0 and x = 40 only; spacing 1 and a reach of 3: nodes 1, 2 and 5 lie on a flat
    xy = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0], [30.0, 0.0], [40.0, 0.0], [20.0, 10.0]])
    target = np.array([1, 2, 3, 4, -1, 2])
    contour = np.array([True, False, False, False, True, False])
    head = np.array([1.0, 1.0, 3.0, 3.0, 3.0, 1.0])
    return target, head, xy, contour


def test_off_flats_trims_heads_on_a_flat_and_keeps_the_way_down():
    target, head, xy, contour = _chain()
    # node 0 (on a contour) begins the line: everything below it stays, the flat included;
    # the tributary 5 lies on the flat with nothing supported above it: it goes
    h = off_flats(target, head, 1.0, xy, contour, spacing=1.0, spacings=3.0)
    assert h.tolist() == [1.0, 1.0, 3.0, 3.0, 3.0, 0.0]
    # with node 0 out of the network, 1, 2 and 3 lie on the flat with nothing supported above
    # them: they go; the outlet 4 (a contour vertex) stays
    head0 = head.copy()
    head0[0] = 0.5
    h = off_flats(target, head0, 1.0, xy, contour, spacing=1.0, spacings=3.0)
    assert (h >= 1.0).tolist() == [False, False, False, False, True, False]


def test_across_flats_cuts_long_runs_over_a_flat_only():
    # a line along x from a contour vertex at 0 to one at 100, nodes every 10
    xy = np.column_stack([np.arange(0.0, 101.0, 10.0), np.zeros(11)])
    target = np.append(np.arange(1, 11), -1)
    contour = np.zeros(11, dtype=bool)
    contour[[0, 10]] = True
    lines = network_lines(target, np.full(11, 2.0), 1.0)
    # ... at a reach of 1 spacing of 10: nodes 2..8 are on the flat, a run of 60 from 20 to 80
    out = across_flats(lines, target, xy, contour, spacing=10.0, spacings=1.0, crossing=6.0)
    assert out.tolist() == [1, 2, -1, -1, -1, -1, -1, -1, 9, 10, -1]
    cut = network_lines(out, np.full(11, 2.0), 1.0)
    assert len(cut) == 2 and (cut.to_line == -1).all()
    # a run shorter than the crossing length stays: at a reach of 3 spacings the flat is 40 to
    # 60, a run of 20
    assert across_flats(lines, target, xy, contour, 10.0, 1.0, 6.5) is target
    assert across_flats(lines, target, xy, contour, 10.0, 3.0, 2.5) is target
    assert across_flats(lines, target, xy, contour, 10.0, 3.0, 2.0).tolist()[3:7] == [4, -1, -1, 7]


def test_across_flats_keeps_the_first_step_below_a_confluence():
    # two lines from contour vertices a, b meet at c; c, d, e lie on a flat (reach 1), f is a
    # contour vertex: the run c-d-e is cut but for its first step, so that the lines meeting
    # at c still flow into a line, which ends at d; e begins the line down to f
    xy = np.array([[0.0, 2.0], [0.0, -2.0], [5.0, 0.0], [10.0, 0.0], [15.0, 0.0], [20.0, 0.0]])
    target = np.array([2, 2, 3, 4, 5, -1])
    contour = np.array([True, True, False, False, False, True])
    head = np.full(6, 2.0)
    lines = network_lines(target, head, 1.0)
    out = across_flats(lines, target, xy, contour, spacing=1.0, spacings=1.0, crossing=5.0)
    assert out.tolist() == [2, 2, 3, -1, 5, -1]
    cut = network_lines(out, head, 1.0)
    starts = [int(cut.nodes[cut.offsets[k]]) for k in range(len(cut))]
    below_c = starts.index(2)
    assert sorted(starts) == [0, 1, 2, 4]
    assert [int(cut.to_line[starts.index(k)]) for k in (0, 1)] == [below_c, below_c]
