"""The DEM's rays and skeleton points of several levels in one walk (SPEC §16): hand-checked
distances on a plane, and two hills whose crests lie on different levels."""
import math

import numpy as np
import pytest
from test_dem import DELTA, INNER, SPACING, stadium

from terrain_skeleton.core import build_layers
from terrain_skeleton.core.dem.points import (
    face_sides,
    level_points,
    level_vertices,
    skeleton_points,
)
from terrain_skeleton.core.dem.rays import RAY_END, ray_crossings
from terrain_skeleton.core.dem.tin import contour_vertices, make_tin

from shapes import ring_parts


def plane_tin():
    """A TIN of the plane z = x over [0, 40] x [0, 40] (vertices every 10 m, jittered in y
    so that no ray below runs along an edge)."""
    g = np.mgrid[0:41:10.0, 0:41:10.0].reshape(2, -1).T
    rng = np.random.default_rng(3)
    inner = (g[:, 1] > 0) & (g[:, 1] < 40)
    g[inner, 1] += rng.uniform(-2.0, 2.0, int(inner.sum()))
    return make_tin(g, g[:, 0].copy())


def test_rays_of_different_levels_in_one_walk_reach_their_own_next_level():
    tin = plane_tin()
    c60, s60 = math.cos(math.pi / 3), math.sin(math.pi / 3)
    # start, direction, level, below, above; each ray's crossing worked by hand on z = x
    rays = [
        ((10.0, 13.0), (1.0, 0.0), 10.0, 0.0, 20.0),       # up to 20: 10 m
        ((20.0, 17.0), (-1.0, 0.0), 20.0, 10.0, 30.0),     # down to 10: 10 m
        ((20.0, 5.0), (c60, s60), 20.0, 10.0, 30.0),        # up to 30 at 60 degrees: 10 / cos 60 = 20 m
        ((25.0, 33.0), (-0.8, -0.6), 25.0, 5.0, 35.0),     # down to 5, 0.8 m in x a metre: 25 m
        ((30.0, 21.0), (1.0, 0.0), 30.0, 20.0, 50.0),      # leaves the TIN halfway to 50: none
        ((20.0, 23.0), (0.0, 1.0), 20.0, 10.0, 30.0),      # along the level: none
        ((15.0, 27.0), (-1.0, 0.0), 15.0, -math.inf, 25.0),  # no level below, leaves at x = 0: none
        ((35.0, 9.0), (1.0, 0.0), 35.0, 30.0, 40.0),        # the hull is the level above: 5 m
    ]
    start = np.array([r[0] for r in rays])
    direction = np.array([r[1] for r in rays])
    z, below, above = (np.array([r[k] for r in rays]) for k in (2, 3, 4))
    scale = np.full(len(rays), 10.0)
    reach, up = ray_crossings(tin, start, direction, scale, z, below, above)
    want = np.array([10.0, 10.0, 20.0, 25.0, np.inf, np.inf, np.inf, 5.0])
    np.testing.assert_allclose(reach, want, rtol=1e-6)
    assert list(up[np.isfinite(want)]) == [True, False, True, False, True]
    # the same rays from a triangle of a vertex of the TIN (where a contour vertex's walk starts)
    near = tin.star[np.zeros(len(rays), dtype=np.int64)]
    reach2, up2 = ray_crossings(tin, start, direction, scale, z, below, above, near)
    assert np.array_equal(reach2, reach) and np.array_equal(up2, up)
    # one ray's level for all gives another answer: the levels are each ray's own
    wrong, _ = ray_crossings(tin, start, direction, scale, 20.0, 10.0, 30.0)
    assert not np.allclose(wrong[:4], want[:4])
    # a short ray ends at RAY_END times its scale
    short, _ = ray_crossings(tin, start[:1], direction[:1], np.array([10.0 / RAY_END / 2]), 10.0, 0.0, 20.0)
    assert short[0] == np.inf


def two_hills():
    """Two cones, 2 km apart: the west one's top ring at 500 m, the east one's at 480 m
    (rings every SPACING, DELTA apart, the top ring INNER from the summit): their crests lie
    on two levels, at 505 m and 485 m."""
    parts = []
    for x0, top in ((-1000.0, 500.0), (1000.0, 480.0)):
        for j in range(4):
            ring = stadium(INNER + j * SPACING, 0.0, 5.0) + [x0, 0.0]
            parts.append((ring, True, top - DELTA * j, len(parts)))
    return parts


def test_skeleton_points_of_several_levels_at_once_give_each_crest_its_height():
    xy, offsets, closed, z, cid, pidx = ring_parts(two_hills())
    layers, origin = build_layers(xy, offsets, closed, z, cid, pidx)
    base = make_tin(*contour_vertices(layers, 1e-9))
    levels = np.array([lay.elevation for lay in layers])
    faces = face_sides(base)
    step = 5.0
    found = [(i, level_vertices(base, i, step)) for i in range(len(levels))]
    together, n_cand, n_vert = skeleton_points(base, found, levels, faces)
    summit = {480.0: np.array([1000.0, 0.0]) - origin, 500.0: np.array([-1000.0, 0.0]) - origin}
    for top, centre in summit.items():
        i = int(np.flatnonzero(levels == top)[0])
        mine = together.level == i
        assert mine.sum() > 0
        near = np.hypot(*(together.xy[mine] - centre).T) < 5.0
        # the slope continued inward: r/d = INNER / SPACING below the cap, so the true summit
        assert near.any(), top
        np.testing.assert_allclose(together.z[mine][near], top + DELTA * INNER / SPACING, atol=0.05 * DELTA)
        assert (together.side[mine] == 1).all()
    # each level's points the same as when its level is worked alone, in the same order
    alone = [level_points(base, i, levels, faces, step=step) for i in range(len(levels))]
    assert [int(v) for v in n_vert] == [a[2] for a in alone] and n_cand == sum(a[1] for a in alone)
    stacked = np.concatenate([a[0].xy for a in alone if len(a[0])])
    assert len(stacked) == len(together)
    np.testing.assert_array_equal(together.xy, stacked)
    np.testing.assert_array_equal(together.z, np.concatenate([a[0].z for a in alone if len(a[0])]))


def test_the_surface_is_the_same_level_by_level_and_in_one_group(monkeypatch):
    from terrain_skeleton.core import Params
    from terrain_skeleton.core.dem import surface as surface_module
    xy, offsets, closed, z, cid, pidx = ring_parts(two_hills())
    layers, origin = build_layers(xy, offsets, closed, z, cid, pidx)
    g = np.mgrid[-1400:1400:20.0, -400:400:20.0].reshape(2, -1).T
    heights = []
    for group in (1, 1 << 18):          # one level a group, then all levels in one
        monkeypatch.setattr(surface_module, "GROUP_VERTICES", group)
        surf = surface_module.build_surface(layers, Params(), origin)
        # the summits at their true heights (505 m west, 485 m east)
        np.testing.assert_allclose(surf.heights(np.array([[-1000.0, 0.0], [1000.0, 0.0]])), [505.0, 485.0],
                                   atol=0.05 * DELTA)
        heights.append(surf.heights(g))
    assert np.isfinite(heights[0]).sum() > 1000
    np.testing.assert_array_equal(heights[0], heights[1])


def test_the_levels_of_one_group_tick_one_by_one_as_its_work_passes_them(monkeypatch):
    """The two hills' six levels make one group (their Voronoi vertices are few), yet the
    progress ticks once for each level, in order, each right after that level's own work (its
    sight sides) and before the next level's, the first (0) once the contours' TIN is made: not
    every level at the group's end, in one instant (the time left a line printed amid such a
    burst gave was six times too long)."""
    from terrain_skeleton.core.dem import points as points_module
    from terrain_skeleton.core.dem import surface as surface_module
    events = []
    real_sight, real_tin, real_points = (points_module.sight_sides, surface_module.make_tin,
                                         surface_module.skeleton_points)

    def sight(v, tin, z, *a, **k):
        events.append(("sight", z))
        return real_sight(v, tin, z, *a, **k)

    def tin(*a, **k):
        events.append(("tin", None))
        return real_tin(*a, **k)

    def group(*a, **k):
        events.append(("group", None))
        return real_points(*a, **k)

    monkeypatch.setattr(points_module, "sight_sides", sight)
    monkeypatch.setattr(surface_module, "make_tin", tin)
    monkeypatch.setattr(surface_module, "skeleton_points", group)
    xy, offsets, closed, z, cid, pidx = ring_parts(two_hills())
    layers, origin = build_layers(xy, offsets, closed, z, cid, pidx)
    levels = [lay.elevation for lay in layers]
    surface_module.build_surface(layers, None, origin, progress=lambda f, m: events.append(("tick", f)))
    assert len(levels) == 6 and [e[0] for e in events].count("group") == 1
    ticks = [i for i, e in enumerate(events) if e[0] == "tick"]
    assert events[0] == ("tin", None) and events[ticks[0]] == ("tick", 0.0)
    assert [events[i][1] for i in ticks[1:]] == pytest.approx([(j + 1) / 6 for j in range(6)])
    # each level's sight sides between the tick before it and its own
    # (a level whose candidates all lie in two-corner triangles none of the rules could keep
    # has no sight work: bridge_may_lift; two of the six have some)
    sighted = [(i, levels.index(e[1])) for i, e in enumerate(events) if e[0] == "sight"]
    assert len(sighted) >= 2 and sighted[0][1] < 5
    for i, j in sighted:
        assert ticks[j] < i < ticks[j + 1], (i, j, ticks)


@pytest.mark.parametrize("shape", ["square", "long strip"])
def test_walks_from_the_start_table_find_scipys_triangles(shape):
    """Points located from the start table's triangles (a cell's nearest vertex) land in the
    triangle qhull finds, inside the hull and beyond it, on a square and on a strip 1000 times
    longer than wide (whose cells the strip's length bounds)."""
    rng = np.random.default_rng(6)
    stretch = np.array([1.0, 1.0]) if shape == "square" else np.array([1000.0, 1.0])
    xy = rng.uniform(0, 100, (3000, 2)) * stretch
    tin = make_tin(xy, rng.uniform(0, 10, 3000))
    q = rng.uniform(-10, 110, (20000, 2)) * stretch
    start = tin.starts(q)
    assert start.shape == (len(q),) and (start >= 0).all() and (start < len(tin.delaunay.simplices)).all()
    # a cell's triangle has a corner near the point: within a few cells (the strip: its width)
    corner = tin.xy[tin.delaunay.simplices[start]]
    gap = np.hypot(*(corner - q[:, None, :]).transpose(2, 0, 1)).min(axis=1)
    inside = tin.delaunay.find_simplex(q) >= 0
    assert np.median(gap[inside]) < 5.0 * np.sqrt(100.0 * 100.0 * stretch.prod() / 3000)
    s, h = tin.locate(q, start)
    np.testing.assert_array_equal(s, tin.delaunay.find_simplex(q))
    from scipy.interpolate import LinearNDInterpolator
    np.testing.assert_allclose(h, LinearNDInterpolator(tin.delaunay, tin.z)(q), atol=1e-9, equal_nan=True)


@pytest.mark.parametrize("chunk", [1, 7, 1 << 16])
def test_crossing_counts_in_chunks_against_brute_force(chunk, monkeypatch):
    """The crossings counted a chunk of query pieces at a time (one piece, a few, all at once)
    against every query tested with every segment, long walls (cut into pieces) among them."""
    from terrain_skeleton.core.dem import rays
    monkeypatch.setattr(rays, "CROSSING_PIECES", chunk)
    rng = np.random.default_rng(8)
    sa = rng.uniform(0, 100, (300, 2))
    sb = sa + rng.uniform(-8, 8, (300, 2))
    sb[:5] = sa[:5] + rng.uniform(-300, 300, (5, 2))
    a = rng.uniform(0, 100, (400, 2))
    b = a + rng.uniform(-60, 60, (400, 2))

    def cross(u, v):
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    p1, p2, p3, p4 = a[:, None], b[:, None], sa[None], sb[None]
    hit = ((cross(p2 - p1, p3 - p1) * cross(p2 - p1, p4 - p1) < 0)
           & (cross(p4 - p3, p1 - p3) * cross(p4 - p3, p2 - p3) < 0))
    assert hit.sum(axis=1).max() >= 3 and hit[:, :5].sum() >= 20
    assert np.array_equal(rays.crossing_counts(a, b, sa, sb), hit.sum(axis=1))


def test_a_level_of_many_long_walls_does_not_pair_every_query_with_every_segment(monkeypatch):
    """A tenth of the segments are walls 10 km long (open lines prolonged to the hull): they
    are cut into pieces, so a short query meets only the pieces near it, and the counts stay
    exact."""
    from scipy.spatial import cKDTree

    from terrain_skeleton.core.dem import rays
    pairs = []

    class Counting(cKDTree):
        def sparse_distance_matrix(self, other, r, **kw):
            out = super().sparse_distance_matrix(other, r, **kw)
            pairs.append(len(out))
            return out

    monkeypatch.setattr(rays, "cKDTree", Counting)
    rng = np.random.default_rng(9)
    sa = rng.uniform(0, 1000, (400, 2))
    sb = sa + rng.uniform(-8, 8, (400, 2))
    angle = rng.uniform(0, 2 * np.pi, 40)
    sb[:40] = sa[:40] + 10_000.0 * np.column_stack([np.cos(angle), np.sin(angle)])
    a = rng.uniform(0, 1000, (300, 2))
    b = a + rng.uniform(-20, 20, (300, 2))
    counts = rays.crossing_counts(a, b, sa, sb)

    def cross(u, v):
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    p1, p2, p3, p4 = a[:, None], b[:, None], sa[None], sb[None]
    hit = ((cross(p2 - p1, p3 - p1) * cross(p2 - p1, p4 - p1) < 0)
           & (cross(p4 - p3, p1 - p3) * cross(p4 - p3, p2 - p3) < 0))
    assert hit[:, :40].sum() >= 10
    assert np.array_equal(counts, hit.sum(axis=1))
    assert sum(pairs) < 0.05 * len(a) * len(sa)        # all against all: 120,000 pairs
