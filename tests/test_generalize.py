"""Li–Openshaw generalization (SPEC §12) and its topology safety (SPEC §17).

Truths: points worked out by hand for small lines, the chord geometry of a circle, and shapely
(not the code under test) for validity, deviation and intersections between contours.
"""
import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from terrain_skeleton.core import io
from terrain_skeleton.core.generalize.level import generalize_layer, generalize_levels
from terrain_skeleton.core.generalize.params import GeneralizeParams
from terrain_skeleton.core.levels import build_layers, extent_of
from terrain_skeleton.core.model import ContourLayer, InputError

from paths import large, shared_file


def layer(parts, closed, z=0.0, index=0):
    parts = [np.asarray(p, dtype=float) for p in parts]
    xy = np.concatenate(parts)
    off = np.concatenate([[0], np.cumsum([len(p) for p in parts])]).astype(np.int64)
    m = len(parts)
    return ContourLayer(float(z), index, xy, off, np.asarray(closed, dtype=bool),
                        np.arange(m, dtype=np.int64), np.zeros(m, dtype=np.int64))


def parts_of(res):
    return [res.xy[res.offsets[k]:res.offsets[k + 1]] for k in range(len(res.closed))]


def lines_of(res, origin=(0.0, 0.0)):
    out = []
    for p, closed in zip(parts_of(res), res.closed):
        p = p + np.asarray(origin)
        out.append(shapely.linestrings(np.vstack([p, p[:1]]) if closed else p))
    return out


def layer_lines(lay):
    out = []
    for k in range(lay.n_parts):
        p = lay.xy[lay.offsets[k]:lay.offsets[k + 1]]
        out.append(shapely.linestrings(np.vstack([p, p[:1]]) if lay.closed[k] else p))
    return out


def crossing_pairs(lines, level):
    """Pairs (i, j), i < j, of lines of one level or of adjacent levels that intersect."""
    lines = np.asarray(lines, dtype=object)
    level = np.asarray(level)
    if len(lines) < 2:
        return set()
    tree = shapely.STRtree(lines)
    a, b = tree.query(lines, predicate="intersects")
    keep = (a < b) & (np.abs(level[a] - level[b]) <= 1)
    return set(zip(a[keep].tolist(), b[keep].tolist()))


# ---------------------------------------------------------------------------------------------
# hand-checked lines


@pytest.mark.parametrize("topology", [True, False])
def test_vector_straight_line_by_hand(topology):
    # x = 0..10, r = 3: A = 0, C = 3 -> 1.5; A = 3, C = 6 -> 4.5; A = 6, C = 9 -> 7.5; the rest
    # (9..10) lies inside the circle: the end point 10
    lay = layer([np.column_stack([np.arange(11.0), np.zeros(11)])], [False])
    res = generalize_layer(lay, GeneralizeParams(svo=3.0, topology=topology), 1e-9)
    np.testing.assert_allclose(res.xy, [[0, 0], [1.5, 0], [4.5, 0], [7.5, 0], [10, 0]], atol=1e-12)


def test_vector_bend_by_hand():
    # r = 2 from (0,0): the curve leaves the circle at (2,0) -> midpoint (1,0); from (2,0) it
    # leaves on the segment (3,1)-(3,2) where 1 + y^2 = 4, y = sqrt(3) -> midpoint
    # (2.5, sqrt(3)/2); from (3, sqrt(3)) the rest (up to (3,3), distance 1.27) stays inside
    pts = [(0, 0), (1, 0), (2, 0), (3, 0), (3, 1), (3, 2), (3, 3)]
    res = generalize_layer(layer([pts], [False]), GeneralizeParams(svo=2.0, topology=False), 1e-9)
    np.testing.assert_allclose(res.xy, [[0, 0], [1, 0], [2.5, math.sqrt(3) / 2], [3, 3]], atol=1e-12)


def test_raster_by_hand():
    # cells of 2 anchored at (0, 0): the curve is in cell (0,0) from (0.5,1) to (2,1),
    # in cell (1,0) from (2,1) to (3.5,2), in cell (1,1) from (3.5,2) to (3.5,3.5)
    pts = [(0.5, 1), (1.5, 1), (2.5, 1), (3.5, 1), (3.5, 2.5), (3.5, 3), (3.5, 3.5)]
    res = generalize_layer(layer([pts], [False]), GeneralizeParams(method="raster", svo=2.0, topology=False), 1e-9)
    np.testing.assert_allclose(res.xy, [[0.5, 1], [1.25, 1], [2.75, 1.5], [3.5, 2.75], [3.5, 3.5]], atol=1e-12)


def test_raster_straight_line_by_hand():
    # x = 0.5..5.5 in steps of 0.5, cells of 2: runs 0.5-2, 2-4, 4-5.5 -> 1.25, 3, 4.75
    x = np.arange(0.5, 5.51, 0.5)
    lay = layer([np.column_stack([x, np.full(len(x), 0.5)])], [False])
    res = generalize_layer(lay, GeneralizeParams(method="raster", svo=2.0), 1e-9)
    np.testing.assert_allclose(res.xy[:, 0], [0.5, 1.25, 3.0, 4.75, 5.5], atol=1e-12)
    np.testing.assert_allclose(res.xy[:, 1], 0.5)


def test_sparse_line_gains_no_vertices():
    # segments much longer than the SVO: every stretch inside one segment is straight, no bend
    pts = [(0, 0), (100, 0), (100, 100), (0, 100)]
    for method in ("vector", "raster"):
        res = generalize_layer(layer([pts], [False]), GeneralizeParams(method=method, svo=3.0), 1e-9)
        assert len(res.xy) <= len(pts)
        assert (res.xy[0] == [0, 0]).all() and (res.xy[-1] == [0, 100]).all()


# ---------------------------------------------------------------------------------------------
# a vertex exactly on a break point (a grid line, or where a circle meets the curve)


def _max_deviation(res, pts):
    """Largest distance of the generalized line (densified by shapely) from the original."""
    gen = shapely.segmentize(shapely.linestrings(res.xy), 0.01)
    return float(shapely.distance(shapely.points(shapely.get_coordinates(gen)), shapely.linestrings(pts)).max())


@pytest.mark.parametrize("topology", [True, False])
def test_raster_corner_on_a_grid_line_is_kept(topology):
    # cells of 1: the corner (3, 2.5) lies on the grid line x = 3, where the curve passes from
    # cell (2, 2) to cell (3, 2); every stretch is straight. The corner belongs to the stretch
    # that starts there, (3, 2.5) .. (3.625, 2) where the right leg meets y = 2: its midpoint
    # (3.3125, 2.25). Without it the line would be the chord y = 0.5, 2 away from the corner.
    pts = [(0.5, 0.5), (3.0, 2.5), (5.5, 0.5)]
    res = generalize_layer(layer([pts], [False]), GeneralizeParams(method="raster", svo=1.0, topology=topology), 1e-9)
    np.testing.assert_allclose(res.xy, [[0.5, 0.5], [3.3125, 2.25], [5.5, 0.5]], atol=1e-12)
    assert _max_deviation(res, pts) <= 1.0


@pytest.mark.parametrize("topology", [True, False])
def test_vector_corner_on_a_circle_is_kept(topology):
    # r = 1 from (0,0): C = (1,0), then the circles along the straight segment reach the corner
    # (3,0) exactly; from there C = (3,1), then the end (3,3) exactly. The corner belongs to the
    # stretch (3,0) .. (3,1): midpoint (3, 0.5); the last stretch is stood for by the end point.
    pts = [(0, 0), (3, 0), (3, 3)]
    res = generalize_layer(layer([pts], [False]), GeneralizeParams(svo=1.0, topology=topology), 1e-9)
    np.testing.assert_allclose(res.xy, [[0, 0], [3, 0.5], [3, 3]], atol=1e-12)
    assert _max_deviation(res, pts) <= 1.0


def test_refined_stretch_keeps_a_corner_on_a_finer_grid_line():
    # cells of 2: the corner (5, 5.5) lies inside cell (2, 2) and gives its stretch a point;
    # the level above (a smaller V under the corner, its ends below y = 0.5) makes the segments
    # from that point leave their region, so the stretch is refined with cells of 1, where the
    # corner lies on the grid line x = 5. It stays: the sub-stretch from the corner to where the
    # right leg meets y = 5, (5.45, 5), gives (5.225, 5.25). (Dropping it joined the end points
    # by the chord y = 0.5, which crosses the level above.)
    upper = [(0.5, 0.5), (5.0, 5.5), (9.5, 0.5)]
    inner = [(4.0, 0.2), (5.0, 4.5), (6.0, 0.2)]
    layers = [layer([upper], [False], z=0.0, index=0), layer([inner], [False], z=1.0, index=1)]
    res = list(generalize_levels(layers, GeneralizeParams(method="raster", svo=2.0), 1e-9))
    np.testing.assert_allclose(res[0].xy, [[0.5, 0.5], [5.225, 5.25], [9.5, 0.5]], atol=1e-12)
    assert res[0].report.refined_stretches == 1
    assert crossing_pairs([line for r in res for line in lines_of(r)], [0, 1]) == set()
    assert _max_deviation(res[0], upper) <= 2.0


# ---------------------------------------------------------------------------------------------
# rings


def circle(radius, n=400, centre=(0.0, 0.0)):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)])


def test_ring_chords_of_a_circle():
    # chords of length r = 5 on a circle of radius 10: midpoints at 10 cos(asin(1/4)) = 9.682,
    # 2 pi / (2 asin(1/4)) = 12.4 chords: 12 full ones and a last partial one
    # (250 vertices: one piece of the walk, see CHUNK; the polygon is within 8e-4 of the circle)
    res = generalize_layer(layer([circle(10.0, 250)], [True]), GeneralizeParams(svo=5.0), 1e-9)
    assert res.closed.tolist() == [True]
    radius = np.hypot(*res.xy.T)
    assert len(res.xy) == 13
    assert np.sum(np.abs(radius - 10 * math.cos(math.asin(0.25))) < 2e-3) >= 12
    assert shapely.polygons(res.xy).is_valid


@pytest.mark.parametrize("method", ["vector", "raster"])
def test_rings_closed_and_valid(method):
    rng = np.random.default_rng(3)
    rings = []
    for k in range(6):
        t = np.linspace(0, 2 * np.pi, 300, endpoint=False)
        rad = 20 + 3 * k + 0.8 * np.sin(5 * t + k) + 0.3 * rng.standard_normal(300)
        rings.append(np.column_stack([rad * np.cos(t), rad * np.sin(t)]))
    res = generalize_layer(layer(rings, [True] * 6), GeneralizeParams(method=method, svo=4.0), 1e-9)
    assert res.closed.all() and len(res.closed) == 6
    for p in parts_of(res):
        assert len(p) >= 3
        assert shapely.polygons(p).is_valid
    assert not crossing_pairs(lines_of(res), np.zeros(6))


@pytest.mark.parametrize("method", ["vector", "raster"])
def test_small_ring_minimal_or_vanishes(method):
    big = circle(50.0, 300)
    small = circle(1.0, 40, centre=(5.0, 5.0))      # inside one raster cell
    lay = layer([big, small], [True, True])
    res = generalize_layer(lay, GeneralizeParams(method=method, svo=10.0), 1e-9)
    assert res.report.minimal_rings == 1 and res.report.vanished_rings == 0
    tiny = parts_of(res)[1]
    assert len(tiny) == 3
    # its three points are points of the ring itself
    ring = shapely.linearrings(small)
    assert shapely.distance(shapely.points(tiny), ring).max() < 1e-9
    assert shapely.polygons(tiny).is_valid
    gone = generalize_layer(lay, GeneralizeParams(method=method, svo=10.0, drop_small_rings=True), 1e-9)
    assert gone.report.vanished_rings == 1 and len(gone.closed) == 1
    assert gone.source_part.tolist() == [0]


# ---------------------------------------------------------------------------------------------
# topology safety


def bay_and_tongue(gap=0.15, corner=1.5):
    """Contour A with a square bay (sharp corners), contour B below it with a tongue filling
    the bay `gap` away (rounded corners of radius `corner`); densely sampled. Plain vector
    Li–Openshaw cuts A's sharp corners into B's rounded ones."""
    a = shapely.segmentize(shapely.linestrings([(-10, 0), (-3, 0), (-3, 6), (3, 6), (3, 0), (10, 0)]), 0.05)
    tongue = shapely.box(-3 + gap, -5, 3 - gap, 6 - gap).buffer(-corner).buffer(corner)
    outline = shapely.union(shapely.box(-10, -8, 10, -gap), tongue).exterior
    b = shapely.line_merge(shapely.intersection(outline, shapely.box(-10.0001, -gap - 1e-9, 10.0001, 10)))
    b = shapely.get_coordinates(shapely.segmentize(b, 0.05))
    return [shapely.get_coordinates(a), b if b[0, 0] < b[-1, 0] else b[::-1]]


@pytest.mark.parametrize("svo", [3.0, 4.0])
def test_topology_prevents_crossings_that_plain_li_openshaw_makes(svo):
    lay = layer(bay_and_tongue(), [False, False])
    assert not crossing_pairs(layer_lines(lay), np.zeros(2))
    plain = generalize_layer(lay, GeneralizeParams(svo=svo, topology=False), 1e-9)
    assert crossing_pairs(lines_of(plain), np.zeros(2)), "the case must be hard for plain Li–Openshaw"
    for method in ("vector", "raster"):
        safe = generalize_layer(lay, GeneralizeParams(method=method, svo=svo), 1e-9)
        assert not crossing_pairs(lines_of(safe), np.zeros(2))
        assert safe.report.vertices_out < safe.report.vertices_in / 2
        # end points kept
        for p, q in zip(parts_of(safe), lay_parts(lay)):
            assert (p[0] == q[0]).all() and (p[-1] == q[-1]).all()
    assert generalize_layer(lay, GeneralizeParams(svo=svo), 1e-9).report.refined_stretches > 0


def lay_parts(lay):
    return [lay.xy[lay.offsets[k]:lay.offsets[k + 1]] for k in range(lay.n_parts)]


def test_adjacent_levels_do_not_cross():
    # the same two contours as two levels: each is bounded by the other
    layers = [layer([p], [False], z=float(k), index=k) for k, p in enumerate(bay_and_tongue())]
    res = list(generalize_levels(layers, GeneralizeParams(svo=3.0), 1e-9))
    lines = [ln for r in res for ln in lines_of(r)]
    assert not crossing_pairs(lines, [r.index for r in res for _ in r.closed])
    assert sum(r.report.refined_stretches for r in res) > 0
    plain = list(generalize_levels(layers, GeneralizeParams(svo=3.0, topology=False), 1e-9))
    assert crossing_pairs([ln for r in plain for ln in lines_of(r)], [r.index for r in plain for _ in r.closed])


@settings(max_examples=25, deadline=None)
@given(st.integers(2, 5), st.floats(0.15, 1.0), st.floats(2.0, 8.0), st.integers(0, 10_000),
       st.sampled_from(["vector", "raster"]))
def test_nested_closely_spaced_rings_never_cross(n_rings, spacing, svo, seed, method):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, 240, endpoint=False)
    rings = []
    base = 10.0 + 2.0 * np.sin(3 * t + rng.uniform(0, 6))
    for k in range(n_rings):
        wob = 0.35 * spacing * np.sin(rng.integers(5, 15) * t + rng.uniform(0, 6))
        rad = base + k * spacing + wob
        rings.append(np.column_stack([rad * np.cos(t), rad * np.sin(t)]))
    lay = layer(rings, [True] * n_rings)
    assert not crossing_pairs(layer_lines(lay), np.zeros(n_rings))
    res = generalize_layer(lay, GeneralizeParams(method=method, svo=svo), 1e-9)
    assert not crossing_pairs(lines_of(res), np.zeros(len(res.closed)))
    for p in parts_of(res):
        assert shapely.polygons(p).is_valid


@settings(max_examples=20, deadline=None)
@given(st.integers(2, 5), st.floats(0.2, 1.5), st.floats(1.0, 6.0), st.integers(0, 10_000))
def test_closely_spaced_levels_never_cross(n_levels, spacing, svo, seed):
    rng = np.random.default_rng(seed)
    x = np.linspace(0, 60, 400)
    layers = []
    for k in range(n_levels):
        y = k * spacing + 0.4 * spacing * np.sin(x * rng.uniform(0.5, 3) + rng.uniform(0, 6))
        layers.append(layer([np.column_stack([x, y])], [False], z=float(k), index=k))
    res = list(generalize_levels(layers, GeneralizeParams(svo=svo), 1e-9))
    lines = [ln for r in res for ln in lines_of(r)]
    assert not crossing_pairs(lines, [r.index for r in res for _ in r.closed])


# ---------------------------------------------------------------------------------------------
# real contours


REAL = [
    (("contours", "baranja_utm34_5m.shp"), "elev", None, 50_000),
    (("contours", "baranja_utm34_5m.shp"), "elev", None, 250_000),
    (("contours", "olinda_5m_3d.gpkg"), None, None, 250_000),
    (("contours", "jacksboro_utm17_20m.gpkg"), "ELEV", slice(24, 30), 250_000),
    (("realworld", "westphila", "contours.shp"), "elevation", None, 50_000),
    (("realworld", "nepal", "contour.shp"), "ELEV", slice(2, 5), 250_000),
]


def real_levels(parts, field, window):
    c = io.read_contours(shared_file(*parts), elevation_field=field, log=lambda s: None)
    layers, origin = build_layers(c.xy, c.offsets, c.closed, c.elevation, c.contour_id, c.part_index)
    if window is not None:
        layers = [ContourLayer(lay.elevation, k, lay.xy, lay.offsets, lay.closed, lay.contour_id,
                               lay.part_index) for k, lay in enumerate(layers[window])]
    return layers, extent_of(layers)[1]


@pytest.mark.parametrize("parts,field,window,target",
                         [pytest.param(*p, id=f"{p[0][-1]}-{p[3]}", marks=[pytest.mark.slow] if large(p[0]) else [])
                          for p in REAL])
def test_real_sets_no_new_crossings_and_deviation_below_svo(parts, field, window, target):
    layers, tol = real_levels(parts, field, window)
    params = GeneralizeParams(target_scale=target)
    res = list(generalize_levels(layers, params, tol))
    orig = [layer_lines(lay) for lay in layers]
    src_lines = [orig[r.index][k] for r in res for k in r.source_part]
    level = [r.index for r in res for _ in r.closed]
    gen = [ln for r in res for ln in lines_of(r)]
    # no pair crosses that did not already touch in the input
    before = crossing_pairs(src_lines, level)
    after = crossing_pairs(gen, level)
    assert after <= before
    # every point of a generalized contour within the SVO of its original (sampled every SVO/4:
    # a point between two samples is at most SVO/8 farther than the nearer one)
    step = params.radius / 4
    dense = shapely.segmentize(np.asarray(gen, dtype=object), step)
    for g, o in zip(dense, src_lines):
        d = shapely.distance(shapely.points(shapely.get_coordinates(g)), o)
        assert d.max() + step / 2 <= params.radius
    vin = sum(r.report.vertices_in for r in res)
    vout = sum(r.report.vertices_out for r in res)
    assert vout <= vin
    assert all(r.report.vertices_out == sum(len(p) for p in parts_of(r)) for r in res)
    assert all(len(p) >= (3 if closed else 2) for r in res for p, closed in zip(parts_of(r), r.closed))


@pytest.mark.slow
def test_real_raster_rings_keep_three_points_and_do_not_cross():
    # levels where refinement used to take all the points of small rings away
    layers, tol = real_levels(("contours", "jacksboro_utm17_20m.gpkg"), "ELEV", slice(34, 37))
    res = list(generalize_levels(layers, GeneralizeParams(method="raster", target_scale=100_000), tol))
    for r in res:
        for p, closed in zip(parts_of(r), r.closed):
            assert len(p) >= (3 if closed else 2)
            if closed:
                assert shapely.polygons(p).is_valid
    orig = [layer_lines(lay) for lay in layers]
    level = [r.index for r in res for _ in r.closed]
    before = crossing_pairs([orig[r.index][k] for r in res for k in r.source_part], level)
    assert crossing_pairs([ln for r in res for ln in lines_of(r)], level) <= before


def test_params_refused():
    with pytest.raises(InputError):
        GeneralizeParams(method="bends")
    with pytest.raises(InputError):
        GeneralizeParams(target_scale=5000)
    with pytest.raises(InputError):
        GeneralizeParams(svo=-1.0)
    assert GeneralizeParams(svo=7.0).radius == 7.0
    assert GeneralizeParams(metres_per_unit=0.3048).radius == pytest.approx(24 / 0.3048)


def test_parameters_take_numpy_numbers_but_not_bools():
    """Like the skeleton's Params: numpy numbers are numbers, True is not a scale."""
    from terrain_skeleton.core.generalize.params import GeneralizeParams
    assert GeneralizeParams(target_scale=np.int64(100_000)).target_scale == 100_000
    with pytest.raises(InputError):
        GeneralizeParams(svo_mm=True)
