"""Independent references written here, not taken from the code under test: the sphere through
four points by its 4×4 linear system, residuals by walking along the ring, arcs by a
brute-force nearest search."""
import json

import numpy as np
import pytest
import shapely

from terrain_skeleton.core import ContourLayer, InputError
from terrain_skeleton.core.cli.skeleton import main
from terrain_skeleton.core.skeleton.crust import triangulation
from terrain_skeleton.core.skeleton.residual import potential_residual
from terrain_skeleton.core.skeleton.sampling import densify

from shapes import ellipse, skeleton


def sphere_through(points):
    """Centre and radius of the sphere through four 3D points: x² + y² + z² + Dx + Ey + Fz + G = 0."""
    a = np.column_stack([points, np.ones(4)])
    cd, ce, cf, cg = np.linalg.solve(a, -(points ** 2).sum(axis=1))
    centre = -0.5 * np.array([cd, ce, cf])
    return centre, np.sqrt(centre @ centre - cg)


def levels_of_ellipses(z_values, seed=0):
    rng = np.random.default_rng(seed)
    parts = []
    for k, z in enumerate(z_values):
        a = 300.0 - 60 * k
        xy = ellipse(140, a, 0.55 * a, angle=0.3 * k, centre=(5.0 * k, -3.0 * k), rng=rng, noise=0.01)
        parts.append((xy, True, z, k))
    return parts


def test_spheres_equal_the_four_point_sphere():
    res = skeleton(levels_of_ellipses([100.0, 120.0, 145.0]))
    sp = res.spheres
    assert len(sp.radius) > 20
    for centre, radius, li in zip(sp.centre, sp.radius, sp.layer):
        lay, up = res.layers[li], res.layers[li + 1]
        c = centre[:2]
        # the triangle's samples: the three nearest to its circumcentre (its circle is empty)
        d_own = np.hypot(*(lay.samples - c).T)
        abc = lay.samples[np.argsort(d_own)[:3]]
        d = up.samples[np.argmin(np.hypot(*(up.samples - c).T))]
        pts = np.vstack([np.column_stack([abc, np.full(3, lay.elevation)]), [*d, up.elevation]])
        ref_c, ref_r = sphere_through(pts)
        assert np.allclose(centre, ref_c, rtol=0, atol=1e-6 * ref_r), (centre, ref_c)
        assert radius == pytest.approx(ref_r, rel=1e-7)


def test_spheres_at_elevations_near_1e200_are_finite():
    z = [1e200, 1.5e200, 2.2e200]
    # steps of 5e199 make every sphere "degenerate" (SPEC §15); keep them to check the numbers
    res = skeleton(levels_of_ellipses(z), sphere_factor=1e300)
    sp = res.spheres
    assert len(sp.radius) > 20
    assert np.isfinite(sp.centre).all() and np.isfinite(sp.radius).all()
    for centre, radius, li in zip(sp.centre, sp.radius, sp.layer):
        lay, up = res.layers[li], res.layers[li + 1]
        c = centre[:2]
        a = lay.samples[np.argmin(np.hypot(*(lay.samples - c).T))]
        d = up.samples[np.argmin(np.hypot(*(up.samples - c).T))]
        # distance from the centre to a sample of each level, without squaring 1e200
        for p, zp in ((a, lay.elevation), (d, up.elevation)):
            dist = np.hypot(np.hypot(*(p - c)), centre[2] - zp)
            assert dist == pytest.approx(radius, rel=1e-9)
        assert lay.elevation < centre[2] < up.elevation + radius


def test_elevations_whose_differences_overflow_are_refused(tmp_path, capsys):
    feats = [{"type": "Feature", "id": k, "properties": {"h": h},
              "geometry": {"type": "LineString", "coordinates": (np.vstack([xy, xy[:1]]) + 5e5).tolist()}}
             for k, (xy, _, h, _) in enumerate(levels_of_ellipses([-1.7e308, 1.7e308]))]
    src = tmp_path / "big.geojson"
    src.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    code = main([str(src), "-o", str(tmp_path / "o.gpkg"), "--elevation-field", "h"])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("terrain-skeleton: error:")]
    assert code == 2 and len(lines) == 1 and "overflow" in lines[0] and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["big.geojson"]


# --- residuals ------------------------------------------------------------------------------

def walk_position(ring, closed, pts):
    """Distance along the polyline ``ring`` (closing segment included when closed) from its
    first vertex to each point of ``pts``, which lie on it: the segment each lies on, found by
    brute force, plus the way along it."""
    v = np.vstack([ring, ring[:1]]) if closed else ring
    a, b = v[:-1], v[1:]
    seg = np.hypot(*(b - a).T)
    start = np.concatenate([[0.0], np.cumsum(seg)[:-1]])
    out = np.empty(len(pts))
    for k, p in enumerate(pts):
        t = np.clip(((p - a) * (b - a)).sum(axis=1) / seg ** 2, 0, 1)
        foot = a + t[:, None] * (b - a)
        j = np.argmin(np.hypot(*(p - foot).T))
        out[k] = start[j] + t[j] * seg[j]
    return out, seg.sum()


@pytest.mark.parametrize("clockwise", [False, True])
def test_residuals_equal_the_walk_along_the_ring(clockwise):
    rng = np.random.default_rng(3)
    ring1 = ellipse(40, 120.0, 60.0, rng=rng, noise=0.02)
    ring2 = ellipse(25, 30.0, 20.0, centre=(300.0, 0.0), rng=rng, noise=0.02)
    line = np.column_stack([np.linspace(-150, 400, 30), 150 + 10 * np.sin(np.linspace(0, 9, 30))])
    if clockwise:
        ring1, ring2 = ring1[::-1], ring2[::-1]
    parts = [(ring1, True), (ring2, True), (line, False)]
    xy = np.vstack([p for p, _ in parts])
    offsets = np.concatenate([[0], np.cumsum([len(p) for p, _ in parts])])
    layer = ContourLayer(0.0, 0, xy, offsets, np.array([c for _, c in parts]),
                         np.arange(3), np.zeros(3, dtype=np.int64))
    s = densify(layer, 1e-9, 1e-6)
    tri = triangulation(s.xy)
    # the part of each sample and its position along it, found geometrically
    part = np.full(len(s.xy), -1)
    pos = np.zeros(len(s.xy))
    length = np.zeros(3)
    for k, (ring, closed) in enumerate(parts):
        line = shapely.LineString(np.vstack([ring, ring[:1]]) if closed else ring)
        on = shapely.distance(shapely.points(s.xy), line) < 1e-9
        part[on] = k
        pos[on], length[k] = walk_position(ring, closed, s.xy[on])
    assert (part >= 0).all()
    p, q = tri.p, tri.q
    dw = np.abs(pos[p] - pos[q])
    closed = np.array([c for _, c in parts])
    ref = np.where(part[p] != part[q], np.inf,
                   np.where(closed[part[p]], np.minimum(dw, length[part[p]] - dw), dw))
    got = potential_residual(s, p, q)
    assert np.isinf(ref).sum() > 0 and np.isfinite(ref).sum() > 100
    assert np.array_equal(np.isinf(got), np.isinf(ref))
    fin = np.isfinite(ref)
    assert np.allclose(got[fin], ref[fin], rtol=1e-9, atol=1e-9)


# --- arcs -----------------------------------------------------------------------------------

def test_arcs_join_the_nearest_kept_vertex_below():
    parts = levels_of_ellipses([10.0, 20.0, 30.0], seed=5)
    res = skeleton(parts, threshold=15.0)
    contours = {z: shapely.LinearRing(xy) for xy, _, z, _ in parts}
    a = res.arcs
    assert len(a.upper) > 20
    checked = 0
    for up, lo, zu, zl in zip(a.upper, a.lower, a.z_upper, a.z_lower):
        below = [lay for lay in res.layers if lay.elevation == zl][0]
        assert [lay.elevation for lay in res.layers].index(zl) + 1 == [lay.elevation for lay in res.layers].index(zu)
        d = np.hypot(*(below.kept_vertices - up).T)
        nearest = below.kept_vertices[np.argmin(d)]
        seg = shapely.LineString([up + res.origin, nearest + res.origin])
        if seg.intersects(contours[zu]) or seg.intersects(contours[zl]):
            continue          # SPEC §15 may take another vertex there
        assert np.hypot(*(lo - up)) == pytest.approx(d.min(), abs=1e-9)
        checked += 1
    assert checked >= len(a.upper) // 2


def test_contours_finer_than_their_coordinates_resolve_are_refused():
    # rings 2e-3 across at 1e12, where coordinates keep steps of 1.2e-4: the skeleton would
    # collapse into zero-length output lines
    from terrain_skeleton.core import build_layers

    from shapes import ring_parts
    parts = [(1e12 + 1e-3 * xy / 300.0, True, z, k) for xy, _, z, k in levels_of_ellipses([0.0, 10.0])]
    with pytest.raises(InputError, match="finer than the coordinates resolve"):
        build_layers(*ring_parts(parts))
    # rings 2 units across at 1e6 are fine: an extent above 1e-6 of the coordinates' size
    build_layers(*ring_parts([(1e6 + 1.5 * xy / 300.0, True, z, k)
                              for xy, _, z, k in levels_of_ellipses([0.0, 10.0])]))


def test_close_levels_stay_apart_rounding_does_not():
    # 1 cm apart at 1000 m (1e-5 relative) are two levels; 400.51 and its float32 rounding
    # (2.4e-8 relative) are one
    from terrain_skeleton.core.levels import group_levels
    f32 = float(np.float32(400.51))
    levels, of = group_levels(np.array([1000.0, 1000.01, 1000.0, 400.51, f32]))
    assert levels.tolist() == [min(400.51, f32), 1000.0, 1000.01] and of.tolist() == [1, 2, 1, 0, 0]
    levels, _ = group_levels(np.array([0.0, 0.001, -0.001]))
    assert len(levels) == 3
