"""A valley cut by a ridge flows on across the gap (SPEC §18,
:mod:`~terrain_skeleton.core.structure.flowon`): hand-built valleys, a ridge and contour
segments, the step and the joins worked out by hand; the truth of no crossing is shapely's."""
import numpy as np
import pytest
import shapely

from terrain_skeleton.core.structure import StructureLines
from terrain_skeleton.core.structure.flowon import flow_on, gap_ends, ridges_flow_on, root_ends
from terrain_skeleton.core.structure.separate import separate


def lines_of(features):
    """StructureLines of 3D polylines, each its own feature, ending nowhere."""
    coords = np.concatenate([np.asarray(f, dtype=float) for f in features]) if features else np.zeros((0, 3))
    sizes = [len(f) for f in features]
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    n = len(features)
    return StructureLines(coords, offsets, np.full(n, -1, dtype=np.int64), np.ones(n, dtype=np.int64),
                          np.ones(n), np.zeros(len(coords), dtype=bool))


def features(lines):
    return [lines.coords[lines.offsets[k]:lines.offsets[k + 1]].tolist() for k in range(len(lines))]


# V0 runs down x = 0 and is crossed by the ridge along y = 0 (the ridge carries more area);
# V1 runs down x = 3, V2 a short valley west of V0 whose inside vertex (-1, 2.5) is nearer
V0 = [[0, 4, 100.0], [0, 2, 99.0], [0, -2, 98.0], [0, -4, 97.0]]
V1 = [[3, 3, 99.2], [3, 1, 98.5], [3, -1, 98.0], [3, -3, 97.5]]
V2 = [(-2, 3.5, 99.5), (-1, 2.5, 98.8), (-1, 1.5, 98.7)]
RIDGE = [(-2, 0, 101.0), (1, 0, 102.0)]


def cut(valleys):
    ridges = lines_of([RIDGE])
    ridges = StructureLines(ridges.coords, ridges.offsets, ridges.to_line, ridges.order, np.array([10.0]),
                            ridges.on_contour)
    outlets = valleys.coords[valleys.offsets[1:] - 1, :2]
    v, r = separate(valleys, ridges)
    return v, r, outlets


def no_crossings(v, r):
    geoms = [shapely.linestrings(np.asarray(f)[:, :2]) for f in features(v) + features(r)]
    for i in range(len(geoms)):
        for j in range(i + 1, len(geoms)):
            assert not geoms[i].crosses(geoms[j])
            inter = geoms[i].intersection(geoms[j])
            ends = shapely.multipoints([geoms[i].coords[0], geoms[i].coords[-1], geoms[j].coords[0],
                                        geoms[j].coords[-1]])
            assert inter.is_empty or inter.difference(ends).is_empty, (i, j, inter)


def test_the_part_above_the_gap_joins_the_nearest_lower_valley_it_reaches():
    v, r, outlets = cut(lines_of([V0, V1]))
    # the cut: V0's part above the gap ends at (0, 2), nowhere; its part below is an outlet's
    above = [k for k, f in enumerate(features(v)) if f[-1][:2] == [0, 2]]
    assert gap_ends(v, outlets).tolist() == above
    out = flow_on(v, r, outlets, np.zeros((0, 2)), np.zeros((0, 2)), reach=10.0)
    f = features(out)
    k = next(i for i, g in enumerate(f) if g[0][:2] == [0, 4])
    # one step on to V1's vertex (3, 1), at its height; V1 split there, V0's part into its lower piece
    assert f[k] == [[0, 4, 100.0], [0, 2, 99.0], [3, 1, 98.5]]
    lower = next(i for i, g in enumerate(f) if g[0][:2] == [3, 1])
    upper = next(i for i, g in enumerate(f) if g[0][:2] == [3, 3])
    assert f[lower] == [V1[1], V1[2], V1[3]] and f[upper] == [V1[0], V1[1]]
    assert out.to_line[k] == lower and out.to_line[upper] == lower and out.to_line[lower] == -1
    assert len(out) == len(v) + 1                      # (V1 in two)
    no_crossings(out, r)
    for g in f:                                        # Z falls along every valley
        assert np.all(np.diff(np.asarray(g)[:, 2]) <= 0)


def test_a_contour_between_keeps_the_step_from_the_nearer_valley():
    v, r, outlets = cut(lines_of([V0, V1, V2]))
    no_contour = features(flow_on(v, r, outlets, np.zeros((0, 2)), np.zeros((0, 2)), reach=10.0))
    assert [[0, 4, 100.0], [0, 2, 99.0], [-1, 2.5, 98.8]] in no_contour
    # a contour segment at x = -0.5 lies between V0's end and V2: the step goes to V1
    wall = flow_on(v, r, outlets, np.array([[-0.5, 1.0]]), np.array([[-0.5, 4.0]]), reach=10.0)
    assert [[0, 4, 100.0], [0, 2, 99.0], [3, 1, 98.5]] in features(wall)
    no_crossings(wall, r)


def test_no_step_through_a_ridge_nor_beyond_the_reach_nor_up():
    # nothing below in reach: V1 raised above V0's end, or only beyond the reach
    high = [(x, y, z + 2.0) for x, y, z in V1]
    v, r, outlets = cut(lines_of([V0, high]))
    assert features(flow_on(v, r, outlets, np.zeros((0, 2)), np.zeros((0, 2)), reach=10.0)) == features(v)
    v, r, outlets = cut(lines_of([V0, V1]))
    assert features(flow_on(v, r, outlets, np.zeros((0, 2)), np.zeros((0, 2)), reach=3.0)) == features(v)
    # a ridge from (1, 2.5) to (1, -3) walls V1 off (it crosses no valley)
    ridges = lines_of([RIDGE, [(1.5, 2.5, 101.0), (1.5, -3.5, 102.0)]])
    out = flow_on(v, ridges, outlets, np.zeros((0, 2)), np.zeros((0, 2)), reach=10.0)
    assert features(out) == features(v)


def test_a_part_ending_on_the_ridge_flows_on_from_its_vertex_before():
    # the ridge crosses V0 at its vertex (0, 0); V0's shorter step there, the one after, is
    # left out: its part above ends on the ridge, where a step on would cross it
    v0 = [[0, 4, 100.0], [0, 2.5, 99.0], [0, 0, 98.9], [0, -1, 98.0], [0, -4, 97.0]]
    valleys = lines_of([v0, V1])
    ridges = lines_of([[(-2, 0, 101.0), (0, 0, 101.5), (1, 0, 102.0)]])
    ridges = StructureLines(ridges.coords, ridges.offsets, ridges.to_line, ridges.order, np.array([10.0]),
                            ridges.on_contour)
    outlets = valleys.coords[valleys.offsets[1:] - 1, :2]
    v, r = separate(valleys, ridges)
    assert [[0, 4, 100.0], [0, 2.5, 99.0], [0, 0, 98.9]] in features(v)
    out = flow_on(v, r, outlets, np.zeros((0, 2)), np.zeros((0, 2)), reach=10.0)
    # its last step, to the ridge, is replaced by the step on from (0, 2.5) to V1's (3, 1)
    assert [[0, 4, 100.0], [0, 2.5, 99.0], [3, 1, 98.5]] in features(out)
    no_crossings(out, r)


def test_the_part_flows_into_a_valley_that_begins_nearest():
    # V3 begins at (1, 2.5), below V0's end: V0's part flows into V3 there, nothing split
    v3 = [[1, 2.5, 98.9], [2, 2.2, 98.8], [2.5, 1, 98.55]]
    v, r, outlets = cut(lines_of([V0, V1, v3]))
    out = flow_on(v, r, outlets, np.zeros((0, 2)), np.zeros((0, 2)), reach=10.0)
    f = features(out)
    k = next(i for i, g in enumerate(f) if g[0][:2] == [0, 4])
    assert f[k] == [[0, 4, 100.0], [0, 2, 99.0], [1, 2.5, 98.9]]
    assert out.to_line[k] == f.index(v3) and len(out) == len(v)
    no_crossings(out, r)


# the same on the terrain turned upside down: ridges written up, heights 200 - z; R0 is cut by
# a valley along y = 0 that carries more area, its part below the gap ends at (0, 2)
R0 = [[0, 4, 100.0], [0, 2, 101.0], [0, -2, 102.0], [0, -4, 103.0]]
R1 = [[3, 3, 100.8], [3, 1, 101.5], [3, -1, 102.0], [3, -3, 102.5]]
VALLEY = [(-2, 0, 99.0), (1, 0, 98.0)]


def ridge_cut(ridges):
    valleys = lines_of([VALLEY])
    valleys = StructureLines(valleys.coords, valleys.offsets, valleys.to_line, valleys.order, np.array([10.0]),
                             valleys.on_contour)
    ends = root_ends(ridges)
    v, r = separate(valleys, ridges)
    return v, r, ends


def test_the_ridge_part_below_the_gap_climbs_to_the_nearest_higher_ridge_it_reaches():
    v, r, ends = ridge_cut(lines_of([R0, R1]))
    assert [[0, 4, 100.0], [0, 2, 101.0]] in features(r)
    out = ridges_flow_on(r, v, ends, np.zeros((0, 2)), np.zeros((0, 2)), reach=10.0)
    f = features(out)
    k = next(i for i, g in enumerate(f) if g[0][:2] == [0, 4])
    # one step on to R1's (3, 1), higher than (0, 2): R1 split there, R0's part into its piece above
    assert f[k] == [[0, 4, 100.0], [0, 2, 101.0], [3, 1, 101.5]]
    above = next(i for i, g in enumerate(f) if g[0][:2] == [3, 1])
    below = next(i for i, g in enumerate(f) if g[0][:2] == [3, 3])
    assert f[above] == [R1[1], R1[2], R1[3]] and f[below] == [R1[0], R1[1]]
    assert out.to_line[k] == above and out.to_line[below] == above and out.to_line[above] == -1
    assert len(out) == len(r) + 1
    no_crossings(v, out)
    for g in f:                                        # Z rises along every ridge
        assert np.all(np.diff(np.asarray(g)[:, 2]) >= 0)
    # nothing higher in reach: R1 lowered below the end, or only beyond the reach
    low = [(x, y, z - 2.0) for x, y, z in R1]
    v, r, ends = ridge_cut(lines_of([R0, low]))
    assert features(ridges_flow_on(r, v, ends, np.zeros((0, 2)), np.zeros((0, 2)), reach=10.0)) == features(r)
    v, r, ends = ridge_cut(lines_of([R0, R1]))
    assert features(ridges_flow_on(r, v, ends, np.zeros((0, 2)), np.zeros((0, 2)), reach=3.0)) == features(r)


def test_a_spill_flowing_down_is_left_as_it_is():
    # R2 rises to R0's top (0, -4) and flows into R0 there: R0 is then a summit's spill, its
    # flow running down from (0, -4) to (0, 4), where it leaves; cut, its part holding (0, 4)
    # still ends there and the part above the gap (its end at its first vertex) is not flowed on
    r2 = [[-1, -5, 102.5], [0, -4, 103.0]]
    ridges = lines_of([R0, R1, r2])
    ridges = StructureLines(ridges.coords, ridges.offsets, np.array([-1, -1, 0]), ridges.order, ridges.area,
                            ridges.on_contour)
    assert root_ends(ridges)[:2].tolist() == [[0, 4], [3, -3]]
    v, r, ends = ridge_cut(ridges)
    assert features(ridges_flow_on(r, v, ends, np.zeros((0, 2)), np.zeros((0, 2)), reach=10.0)) == features(r)


def _touching_one_search(points, roots, sa, sb, step_first, offsets):
    """The points on a segment by one search with the longest half length (the former test)."""
    from scipy.spatial import cKDTree

    from terrain_skeleton.core.geometry import ON_LINE
    out = np.zeros(len(points), dtype=bool)
    mid, half = 0.5 * (sa + sb), 0.5 * np.hypot(*(sb - sa).T)
    pairs = cKDTree(points[:, :2]).sparse_distance_matrix(cKDTree(mid), float(half.max()) * (1 + 1e-9) + 1e-9,
                                                          output_type="ndarray")
    i, j = pairs["i"], pairs["j"]
    own = (step_first[j] >= offsets[roots[i]]) & (step_first[j] < offsets[roots[i] + 1])
    i, j = i[~own], j[~own]
    d = sb[j] - sa[j]
    dd = (d * d).sum(axis=1)
    p = points[i, :2] - sa[j]
    t = np.clip((p * d).sum(axis=1) / np.maximum(dd, 1e-300), 0.0, 1.0)
    gap = p - t[:, None] * d
    out[i[(gap * gap).sum(axis=1) <= (ON_LINE ** 2) * np.maximum(dd, 1e-300)]] = True
    return out


@pytest.mark.parametrize("seed", range(40))
def test_touching_by_length_classes_and_chunks_answers_as_one_search(seed):
    """The points found on a segment per class of lengths, a few points at a time, are those
    of one search with the longest segment's half length: on random segments of lengths
    over four factors of 2 and more, with points on them (inside, at their ends, a little off
    within and beyond the tolerance), on a lattice (points on grid lines through vertices),
    with steps of the points' own parts left out."""
    from terrain_skeleton.core.geometry import ON_LINE
    from terrain_skeleton.core.structure.flowon import _touching
    rng = np.random.default_rng(seed)
    if seed % 2:
        s = 300
        sa = rng.uniform(0, 100, (s, 2))
        length = 10.0 ** rng.uniform(-2, 1.5, s)
        ang = rng.uniform(0, 2 * np.pi, s)
        sb = sa + length[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
    else:                                           # a lattice: segments along grid lines
        g = np.arange(0, 20, dtype=float)
        x, y = np.meshgrid(g, g)
        a = np.column_stack([x.ravel(), y.ravel()])
        k = rng.integers(1, 6, len(a))
        horizontal = rng.random(len(a)) < 0.5
        sb = a + np.where(horizontal[:, None], np.column_stack([k, 0 * k]), np.column_stack([0 * k, k]))
        sa, sb = a.astype(float), sb.astype(float)
        s = len(sa)
    s = len(sa)
    j = rng.integers(0, s, 400)
    t = rng.choice([0.0, 1.0, 0.5, rng.uniform()], 400)
    d = sb[j] - sa[j]
    normal = np.column_stack([-d[:, 1], d[:, 0]])
    off = rng.choice([0.0, 0.5 * ON_LINE, 2 * ON_LINE, 1e-3], 400)[:, None]
    pts = sa[j] + t[:, None] * d + off * normal
    pts = np.concatenate([pts, rng.uniform(-5, 105, (200, 2)), sa[:50], sb[:50]])
    points = np.column_stack([pts, rng.uniform(0, 1, len(pts))])
    n_parts = 30
    offsets = np.sort(rng.choice(np.arange(1, 5 * s), n_parts - 1, replace=False))
    offsets = np.concatenate([[0], offsets, [5 * s]]).astype(np.int64)
    roots = rng.integers(0, n_parts, len(points))
    step_first = np.where(rng.random(s) < 0.3, -1, rng.integers(0, 5 * s, s)).astype(np.int64)
    want = _touching_one_search(points, roots, sa, sb, step_first, offsets)
    assert want.any() and not want.all()
    for chunk in (1, 7, 1 << 14):
        got = _touching(points, roots, sa, sb, step_first, offsets, chunk=chunk)
        np.testing.assert_array_equal(got, want)
