"""Kernels: chain walking, clipping, circumcentres, densification."""
import numpy as np
import pytest

from terrain_skeleton.core import ContourLayer
from terrain_skeleton.core.chains import order_chains
from terrain_skeleton.core.geometry import circumcentres, clip_segments
from terrain_skeleton.core.skeleton.sampling import densify


def test_order_chains_walks_paths_and_cycles():
    rng = np.random.default_rng(0)
    # a path 0-1-2-3-4, a cycle 5..9, a path 10-11, an isolated vertex 12, all shuffled
    edges = [(0, 1), (1, 2), (2, 3), (3, 4), (5, 6), (6, 7), (7, 8), (8, 9), (9, 5), (10, 11)]
    perm = rng.permutation(13)
    e = np.array([(perm[a], perm[b]) for a, b in edges])
    e = e[rng.permutation(len(e))]
    flip = rng.random(len(e)) < 0.5
    e[flip] = e[flip][:, ::-1]
    order, offsets, closed = order_chains(e[:, 0], e[:, 1], 13)
    chains = [order[offsets[k]:offsets[k + 1]].tolist() for k in range(len(closed))]
    assert len(chains) == 3 and closed.sum() == 1
    edge_set = {frozenset(x) for x in e.tolist()}
    for chain, cyc in zip(chains, closed):
        steps = list(zip(chain, chain[1:])) + ([(chain[-1], chain[0])] if cyc else [])
        assert all(frozenset(s) in edge_set for s in steps)
    assert sorted(len(c) for c in chains) == [2, 5, 5]
    assert perm[12] not in order


def test_order_chains_long_path_is_one_chain():
    n = 100_000
    p = np.random.default_rng(1).permutation(n)
    order, offsets, closed = order_chains(p[:-1], p[1:], n)
    assert len(closed) == 1 and not closed[0]
    assert order.tolist() in (p.tolist(), p[::-1].tolist())


def test_order_chains_rejects_branching():
    with pytest.raises(ValueError):
        order_chains(np.array([0, 0, 0]), np.array([1, 2, 3]), 4)


def test_clip_segments():
    a = np.array([[-1.0, 0.5], [0.2, 0.2], [2.0, 2.0], [-1.0, -1.0]])
    b = np.array([[2.0, 0.5], [0.8, 0.8], [3.0, 3.0], [2.0, 2.0]])
    keep, a2, b2 = clip_segments(a, b, np.array([0.0, 0.0]), np.array([1.0, 1.0]))
    assert keep.tolist() == [True, True, False, True]
    assert np.allclose(a2[0], [0, 0.5]) and np.allclose(b2[0], [1, 0.5])
    assert np.allclose(a2[1], [0.2, 0.2]) and np.allclose(b2[1], [0.8, 0.8])
    assert np.allclose(a2[3], [0, 0]) and np.allclose(b2[3], [1, 1])


def test_circumcentres_equidistant():
    rng = np.random.default_rng(2)
    pts = rng.uniform(-1e3, 1e3, (300, 2))
    tri = rng.integers(0, 300, (200, 3))
    tri = tri[(tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])]
    c, r = circumcentres(pts, tri)
    for k in range(3):
        assert np.allclose(np.hypot(*(pts[tri[:, k]] - c).T), r, rtol=1e-6)


def _layer(xy, closed=True):
    return ContourLayer(0.0, 0, np.asarray(xy, float), np.array([0, len(xy)]), np.array([closed]),
                        np.array([0]), np.array([0]))


def test_densify_makes_every_segment_gabriel():
    # a sparse zigzag: its long segments are encroached by the opposite vertices
    xy = np.array([[0, 0], [10, 0], [1, 1], [10, 2], [0, 2.2], [-3, 1]], float)
    s = densify(_layer(xy), 1e-9, 1e-6)
    a, b = s.xy[s.seg[:, 0]], s.xy[s.seg[:, 1]]
    mid, half = (a + b) / 2, np.hypot(*(b - a).T) / 2
    d = np.hypot(*(s.xy[None, :, :] - mid[:, None, :]).transpose(2, 0, 1))
    d[np.arange(len(a)), s.seg[:, 0]] = np.inf
    d[np.arange(len(a)), s.seg[:, 1]] = np.inf
    assert (d.min(axis=1) > half).all()
    assert s.stats["non_gabriel"] == 0 and s.stats["added_samples"] > 0
    # the densified ring is the same curve: every new sample lies on an input segment
    assert len(s.seg) == len(s.xy)


def _parts(*parts):
    xy = np.vstack([np.asarray(p, float) for p, _ in parts])
    offsets = np.concatenate([[0], np.cumsum([len(p) for p, _ in parts])])
    k = len(parts)
    return ContourLayer(0.0, 0, xy, offsets, np.array([c for _, c in parts]), np.arange(k), np.zeros(k, int))


#: the CLI's tolerances on a 1 km extent: merge 1e-9, never split below 1e-7 of the diagonal
_TOL, _MIN = 1.4e-6, 1.4e-4


@pytest.mark.parametrize("case", ["shared stretch", "backtrack", "twin ends"])
def test_densify_nearly_coincident_lines_stay_small(case):
    # Lines 2e-5 apart over a long stretch: further apart than the merge tolerance, nearer than
    # any piece can be split. Seen in gdal_contour output of a coastal plain (two rings sharing
    # a 127 m cell diagonal; an open line going back along itself), where midpoint splitting
    # made 575 samples into 237,101 and the first triangulation never finished.
    e = 2e-5
    if case == "shared stretch":          # two rings sharing a side, coordinates e apart, reversed
        a = ([[0, 0], [400, 400], [0, 800], [-300, 400]], True)
        b = ([[400 + e, 400 - e], [e, -e], [400, -300], [700, 400]], True)
        lay = _parts(a, b)
    elif case == "backtrack":             # one open line going out and back along itself
        lay = _parts(([[0, 500], [0, 400], [300, 100], [500, 150], [300 + e, 100 + 2 * e],
                       [e, 400 - e], [-200, 300]], False))
    else:                                 # two lines from one vertex, their far ends e apart
        lay = _parts(([[0, 0], [0, 600], [300, 900]], False), ([[e, 0], [0, 600], [-300, 900]], False))
    n = len(lay.xy)
    s = densify(lay, _TOL, _MIN)
    assert s.stats["rounds"] < 40
    assert s.stats["samples"] <= n + 80
    if case == "shared stretch":
        # the shared side is one segment of one part (the other part's twin of it is dropped)
        a, b = s.xy[s.seg[:, 0]], s.xy[s.seg[:, 1]]

        def at(p, c):
            return np.hypot(*(p - c).T) < 1e-3

        o, c = np.array([0.0, 0.0]), np.array([400.0, 400.0])
        shared = (at(a, o) & at(b, c)) | (at(a, c) & at(b, o))
        assert shared.sum() == 1 and s.stats["merged_samples"] == 2


def test_densify_touching_lines_terminates():
    # a vertex of one line lying on a segment of another (a saddle): inserted, not split forever
    a = np.array([[0, 0], [10, 0]], float)
    b = np.array([[5, 0], [5, 5], [8, 9]], float)
    lay = ContourLayer(0.0, 0, np.vstack([a, b]), np.array([0, 2, 5]), np.array([False, False]),
                       np.array([0, 1]), np.array([0, 0]))
    s = densify(lay, 1e-9, 1e-6)
    assert s.stats["touch_insertions"] >= 1 and s.stats["rounds"] < 20
    assert len(s.xy) < 20


def _delaunay_side_radii(xy, sa, sb):
    """Reference: the smaller circumradius of the triangles beside each segment in scipy's
    Delaunay triangulation (inf: not one of its edges), with the circumradius from the side
    lengths (abc / 4·area), not from the code under test."""
    from scipy.spatial import Delaunay
    tri = Delaunay(xy)
    out = np.full(len(sa), np.inf)
    where = {}
    for i, j, k in tri.simplices:
        a, b, c = xy[i], xy[j], xy[k]
        la, lb, lc = np.linalg.norm(b - c), np.linalg.norm(a - c), np.linalg.norm(a - b)
        area = abs((b - a)[0] * (c - a)[1] - (b - a)[1] * (c - a)[0]) / 2
        r = la * lb * lc / (4 * area) if area > 0 else np.inf
        for e in ((i, j), (j, k), (k, i)):
            key = frozenset(e)
            where[key] = min(where.get(key, np.inf), r)
    for s, (p, q) in enumerate(zip(sa, sb)):
        out[s] = where.get(frozenset((p, q)), np.inf)
    return out


@pytest.mark.parametrize("seed", range(6))
def test_segment_radii_without_triangulating_agree_with_delaunay(seed):
    """SPEC §14's r(pq) found around each segment equals the triangulation's, for Delaunay
    edges and for segments that are not edges, wherever it is below the reach asked for."""
    from scipy.spatial import Delaunay

    from terrain_skeleton.core.skeleton.medial import segment_radii
    rng = np.random.default_rng(seed)
    xy = rng.random((300, 2)) * 100.0
    if seed % 2:                                  # far from the origin, on a grid with ties
        xy = np.round(xy / 5.0) * 5.0 + 1e6
        xy = np.unique(xy, axis=0)
    tri = Delaunay(xy)
    edges = np.unique(np.sort(np.concatenate([tri.simplices[:, [0, 1]], tri.simplices[:, [1, 2]],
                                              tri.simplices[:, [2, 0]]]), axis=1), axis=0)
    # every Delaunay edge (both directions) and random pairs of samples (mostly not edges)
    pairs = rng.integers(0, len(xy), (400, 2))
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    seg = np.concatenate([edges, edges[:, ::-1], pairs])
    ref = _delaunay_side_radii(xy, seg[:, 0], seg[:, 1])
    length = np.hypot(*(xy[seg[:, 1]] - xy[seg[:, 0]]).T)
    for factor in (2.5, 20.0):
        reach = factor * length
        got = segment_radii(xy, seg[:, 0], seg[:, 1], reach)
        # Delaunay edges: the same radius below the reach, inf above it; other pairs: inf
        # (co-circular samples on the grid: an edge there is one of several Delaunay choices)
        expect = np.where(ref < reach, ref, np.inf)
        finite = np.isfinite(expect)
        assert np.array_equal(np.isfinite(got[:len(edges) * 2]), finite[:len(edges) * 2]) or seed % 2
        both = finite & np.isfinite(got)
        np.testing.assert_allclose(got[both], expect[both], rtol=1e-6)
        if seed % 2 == 0:                         # general position: the same answer everywhere
            assert np.array_equal(np.isfinite(got), finite)


def test_segment_radii_of_a_square_and_a_hull_edge():
    """Hand-checked: the unit square's side has one triangle beside it (radius √2 / 2) and
    nothing on its outer side; its diagonal is not a Gabriel edge but co-circular with the
    other corners, so a Delaunay edge or not: either way its circle (radius √2 / 2)."""
    from terrain_skeleton.core.skeleton.medial import segment_radii
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.5, 3.0]])
    r = segment_radii(xy, np.array([0, 1, 3]), np.array([1, 0, 2]), 100.0)
    np.testing.assert_allclose(r[:2], np.sqrt(2) / 2)
    # the top side: the square's circle below and the triangle with (0.5, 3) above
    # (its circle: centre (0.5, y) with 0.25 + (y - 1)^2 = (3 - y)^2 -> y = 1.9375)
    np.testing.assert_allclose(r[2], min(np.sqrt(2) / 2, 3 - 1.9375))
    # nothing within reach: inf
    assert np.isinf(segment_radii(xy, np.array([0]), np.array([1]), 0.6)).all()


@pytest.mark.parametrize("seed", range(18))
def test_crosses_segments_near_grid_answers_as_the_whole_grid(seed, monkeypatch):
    """crosses_segments grids only the segments near a query: its answers are those of the
    grid of every segment (same cells and pieces), on random and lattice segments, whatever
    the chunk of its filter and the strips of queries each with a grid of its own."""
    from terrain_skeleton.core import geometry
    rng = np.random.default_rng(seed)
    monkeypatch.setattr(geometry, "NEAR_CHUNK", int(rng.integers(1, 700)))
    if seed >= 6:           # (the queries in strips of a few)
        monkeypatch.setattr(geometry, "QUERY_PART", int(rng.integers(1, 40)))
    n, s = int(rng.integers(1, 300)), int(rng.integers(1, 2000))
    sa = rng.uniform(0, 1000, (s, 2))
    sb = sa + rng.normal(0, 20, (s, 2))
    if seed % 2:            # (on a lattice: queries through segments' end points)
        sa, sb = np.round(sa / 50) * 50, np.round(sb / 50) * 50
    a = rng.uniform(0, 600, (n, 2))
    b = a + rng.normal(0, 40, (n, 2))
    if seed % 3 == 0:
        a, b = sa[rng.integers(0, s, n)], sb[rng.integers(0, s, n)]
    every = np.concatenate([a, b, sa, sb])
    h = max(float(np.median(np.hypot(*(b - a).T))), float(np.median(np.hypot(*(sb - sa).T))))
    whole = geometry.SegmentGrid(sa, sb, h, bounds=(every.min(axis=0), every.max(axis=0))).crosses(a, b)
    assert np.array_equal(geometry.crosses_segments(a, b, sa, sb), whole)
    assert whole.any() and not whole.all() or seed % 3 == 0


def _meets_exactly(p1, p2, p3, p4) -> bool:
    """The rule of :func:`segments_meet` on integer points in exact arithmetic: p1-p2 crosses
    p3-p4 properly, passes through an end of it, or runs along it (collinear, overlapping)."""
    def orient(a, b, c):
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    o1, o2, o3, o4 = orient(p1, p2, p3), orient(p1, p2, p4), orient(p3, p4, p1), orient(p3, p4, p2)
    if o1 * o2 < 0 and o3 * o4 < 0:
        return True
    dd = (p2[0] - p1[0]) ** 2 + (p2[1] - p1[1]) ** 2
    t3 = (p3[0] - p1[0]) * (p2[0] - p1[0]) + (p3[1] - p1[1]) * (p2[1] - p1[1])
    t4 = (p4[0] - p1[0]) * (p2[0] - p1[0]) + (p4[1] - p1[1]) * (p2[1] - p1[1])
    if (o1 == 0 and 0 < t3 < dd) or (o2 == 0 and 0 < t4 < dd):
        return True
    return o1 == 0 and o2 == 0 and max(t3, t4) > 0 and min(t3, t4) < dd


def test_segment_grid_on_a_lattice_meets_through_vertices_and_along_segments():
    """On integer points (queries through contour vertices, along contour segments, crossing
    at their ends: the cases of grid-derived contours) :class:`SegmentGrid` answers as the rule
    in exact arithmetic, pair by pair; for short and long segments and queries (pieces over
    one cell or many) and cells of several sizes."""
    from terrain_skeleton.core.geometry import SegmentGrid, segments_meet
    rng = np.random.default_rng(5)
    for trial in range(12):
        s, k = int(rng.integers(5, 60)), int(rng.integers(5, 80))
        reach = (2, 6, 15)[trial % 3]
        sa = rng.integers(0, 20, (s, 2))
        sb = sa + rng.integers(-reach, reach + 1, (s, 2))
        a = rng.integers(0, 20, (k, 2))
        b = a + rng.integers(-reach, reach + 1, (k, 2))
        truth = np.array([any(_meets_exactly(tuple(a[i]), tuple(b[i]), tuple(sa[j]), tuple(sb[j]))
                              for j in range(s)) for i in range(k)])
        pair = np.array([_meets_exactly(tuple(a[i]), tuple(b[i]), tuple(sa[i % s]), tuple(sb[i % s]))
                         for i in range(k)])
        assert np.array_equal(segments_meet(a.astype(float), b.astype(float), sa[np.arange(k) % s].astype(float),
                                            sb[np.arange(k) % s].astype(float)), pair)
        lo = np.minimum(np.minimum(sa, sb).min(0), np.minimum(a, b).min(0)).astype(float)
        hi = np.maximum(np.maximum(sa, sb).max(0), np.maximum(a, b).max(0)).astype(float)
        for h in (0.7, 1.0, 3.0, 8.0):
            grid = SegmentGrid(sa.astype(float), sb.astype(float), h, bounds=(lo, hi))
            assert np.array_equal(grid.crosses(a.astype(float), b.astype(float)), truth), (trial, h)
