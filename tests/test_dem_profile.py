"""The cubic profile across a band between two levels (core/dem/profile.py), against truths it
does not compute: a slope whose formula is known (concave, then convex) contoured by contourpy,
Fritsch & Carlson's monotonicity of the Hermite cubic, and the levels at the contour vertices."""
import numpy as np
import pytest

from terrain_skeleton.core import build_layers
from terrain_skeleton.core.dem.profile import MOST_RATIO, band_profile, profile_heights
from terrain_skeleton.core.dem.surface import build_surface
from terrain_skeleton.core.model import InputError

from shapes import ring_parts

contourpy = pytest.importorskip("contourpy")


def _slope_layers(f, interval, size=1000.0, step=2.0):
    """Contours of z = f(x) (a slope across x, the same along y) every ``interval``, traced by
    contourpy on a 2 m grid, as layers."""
    x = np.arange(0.0, size + step / 2, step)
    gx, gy = np.meshgrid(x, x)
    gz = f(gx)
    gen = contourpy.contour_generator(gx, gy, gz, line_type=contourpy.LineType.Separate)
    parts = []
    for z in np.arange(np.ceil(gz.min() / interval) * interval + 0.5, gz.max(), interval):
        for line in gen.lines(z):
            if len(line) >= 3:
                parts.append((line, False, float(z), len(parts)))
    xy, offsets, closed, z, cid, pidx = ring_parts(parts)
    return build_layers(xy, offsets, closed, z, cid, pidx)


#: a concave foot (z = x²/2000, gentle to steep) and a convex shoulder (its mirror), over x in [0, 1000]
SLOPES = {"concave": lambda x: x ** 2 / 2000.0, "convex": lambda x: 500.0 - (1000.0 - x) ** 2 / 2000.0}


@pytest.mark.parametrize("shape", SLOPES)
@pytest.mark.parametrize("interval", [10.0, 25.0])
def test_the_cubic_profile_follows_a_bending_slope(shape, interval):
    """The TIN between two contours is a straight chord: above a concave slope by up to
    Δ·(ratio of spacings)/8, below a convex one. The cubic, its slope at each contour that of
    the parabola through the bands on both sides, has less than half the chord's RMSE (0.26 to
    0.43 of it measured) and less than 0.3 of its bias (0.11 to 0.28), and every height stays
    between the band's two levels."""
    f = SLOPES[shape]
    layers, origin = _slope_layers(f, interval)
    linear = build_surface(layers, None, origin, profile="linear")
    cubic = build_surface(layers, None, origin)
    c = np.arange(105.0, 895.0, 7.0)          # away from the data edge and the outermost bands
    gx, gy = np.meshgrid(c, c)
    q = np.column_stack([gx.ravel(), gy.ravel()])
    truth = f(q[:, 0])
    h_lin, h_cub = linear.heights(q), cubic.heights(q)
    ok = np.isfinite(h_lin) & np.isfinite(h_cub)
    assert np.array_equal(ok, np.isfinite(h_lin)) and ok.sum() > 8000       # the cells within the contours' hull
    e_lin = np.sqrt(np.mean((h_lin[ok] - truth[ok]) ** 2))
    e_cub = np.sqrt(np.mean((h_cub[ok] - truth[ok]) ** 2))
    assert e_lin > 0.01 * interval                      # the chord is off: something to correct
    assert e_cub < 0.5 * e_lin, (e_lin, e_cub)
    # the chord's bias has the sign of the curvature; the cubic's is far smaller
    bias = np.mean(h_lin[ok] - truth[ok])
    assert (bias > 0) == (shape == "concave")
    assert abs(np.mean(h_cub[ok] - truth[ok])) < 0.3 * abs(bias)
    # within the band of the two levels around each true height
    levels = np.array([lay.elevation for lay in layers])
    k = np.searchsorted(levels, truth[ok]).clip(1, len(levels) - 1)
    assert np.all(h_cub[ok] >= levels[k - 1] - 1e-9) and np.all(h_cub[ok] <= levels[k] + 1e-9)


def test_the_cubic_profile_is_exact_at_contour_vertices_and_continuous_across_edges():
    """At every contour vertex the surface is its level; across every TIN edge inside a band
    (from a vertex of one level to one of the next) the two triangles give the same height."""
    layers, origin = _slope_layers(SLOPES["concave"], 10.0)
    surf = build_surface(layers, None, origin)
    tin = surf.tin
    vertex = tin.vertex_level >= 0
    h = surf.tin_heights(tin, tin.xy[vertex])
    np.testing.assert_allclose(h, tin.z[vertex], atol=1e-9)
    prof = band_profile(tin)
    s, nb = tin.delaunay.simplices, tin.delaunay.neighbors
    t = np.flatnonzero(prof.band)
    j = np.tile(np.arange(3), len(t))
    t = np.repeat(t, 3)
    other = nb[t, j]
    inner = (other >= 0)
    inner[inner] = prof.band[other[inner]]
    a, b = s[t, (j + 1) % 3], s[t, (j + 2) % 3]
    across = inner & (tin.z[a] != tin.z[b])            # an edge from one level to the next
    assert across.sum() > 1000
    t, other, a, b = t[across], other[across], a[across], b[across]
    for w in (0.25, 0.5, 0.75):
        p = (1 - w) * tin.xy[a] + w * tin.xy[b]
        lin = (1 - w) * tin.z[a] + w * tin.z[b]
        one = profile_heights(tin, prof, p, t, lin)
        two = profile_heights(tin, prof, p, other, lin)
        np.testing.assert_allclose(one, two, atol=1e-9)


def _layers_2d(f, interval, size=1000.0, step=4.0):
    """Contours of z = f(x, y) every ``interval``, traced by contourpy on a ``step`` grid, as layers."""
    x = np.arange(0.0, size + step / 2, step)
    gx, gy = np.meshgrid(x, x)
    gz = f(gx, gy)
    gen = contourpy.contour_generator(gx, gy, gz, line_type=contourpy.LineType.Separate)
    parts = []
    for z in np.arange(np.ceil(gz.min() / interval) * interval + 0.5, gz.max(), interval):
        for line in gen.lines(z):
            if len(line) >= 3:
                parts.append((line, False, float(z), len(parts)))
    xy, offsets, closed, z, cid, pidx = ring_parts(parts)
    return build_layers(xy, offsets, closed, z, cid, pidx)


def test_the_surface_is_continuous_across_every_edge_between_two_levels():
    """Sine ridges and valleys (skeleton points in the TIN beside its band triangles): across
    every TIN edge from a contour vertex of one level to one of the next, whichever triangle
    holds the point, band triangle or not, the height is the same; the triangles beside a band
    triangle are no longer linear there."""
    layers, origin = _layers_2d(lambda x, y: 50.0 * np.sin(x / 150.0) + 0.05 * y, 10.0)
    surf = build_surface(layers, None, origin)
    tin = surf.tin
    assert len(surf.points) > 1000
    prof = band_profile(tin)
    s, nb = tin.delaunay.simplices, tin.delaunay.neighbors
    t, j = np.nonzero(nb >= 0)
    a, b = s[t, (j + 1) % 3], s[t, (j + 2) % 3]
    lv = tin.vertex_level
    across = (lv[a] >= 0) & (lv[b] >= 0) & (np.abs(lv[a] - lv[b]) == 1)
    t, other, a, b, j = t[across], nb[t, j][across], a[across], b[across], j[across]
    # the third corner of the triangle that is no band triangle: a sliver along the data edge
    # (more than one level beyond the band) stays linear
    lone = np.where(prof.band[t], other, t)
    third = np.array([np.setdiff1d(s[k], [u, v])[0] for k, u, v in zip(lone, a, b)], dtype=np.int64)
    c, lo, hi = lv[third], np.minimum(lv[a], lv[b]), np.maximum(lv[a], lv[b])
    sliver = (c >= 0) & ((c < lo - 1) | (c > hi + 1))
    mixed = (prof.band[t] != prof.band[other]) & ~sliver          # a band triangle beside another
    t, other, a, b, mixed = t[~sliver], other[~sliver], a[~sliver], b[~sliver], mixed[~sliver]
    assert mixed.sum() >= 8 and 2 * prof.beside.sum() == mixed.sum()      # each edge seen from both sides
    bent = 0
    for w in (0.25, 0.5, 0.75):
        p = (1 - w) * tin.xy[a] + w * tin.xy[b]
        lin = (1 - w) * tin.z[a] + w * tin.z[b]
        one = profile_heights(tin, prof, p, t, lin)
        two = profile_heights(tin, prof, p, other, lin)
        np.testing.assert_allclose(one, two, atol=1e-9)
        bent += int((np.abs(one - lin)[mixed] > 1e-6).sum())
    assert bent > 0


def test_a_triangle_beside_a_band_triangle_by_hand():
    """Band triangle p (0, 0) z 0, q (10, 0) z 10, c (5, -20) z 0 (levels 0, 1, 0) and beside it
    p, q and a skeleton point r (5, 20) z 3, with a0 = 2 at p and a1 = 0.5 at q: on pq's middle
    H(1/2) = 1/2 + (a0 - 1)/8 - (a1 - 1)/8 = 0.6875, so 6.875 m in both triangles; halfway from
    there to r, (6.875 + 3) / 2 = 4.9375 m (the TIN: 4 m); on the edges pr and qr and at r, the TIN's."""
    from terrain_skeleton.core.dem.profile import BandProfile
    from terrain_skeleton.core.dem.tin import make_tin

    xy = np.array([[0.0, 0.0], [10.0, 0.0], [5.0, -20.0], [5.0, 20.0]])
    tin = make_tin(xy, np.array([0.0, 10.0, 0.0, 3.0]), np.array([0, 1, 0, -1]))
    prof = band_profile(tin)
    assert prof.band.sum() == 1 and prof.beside.sum() == 1
    prof = BandProfile(prof.band, np.array([2.0, 1.0, 1.0, 1.0]), np.array([1.0, 0.5, 1.0, 1.0]), prof.beside)
    pts = np.array([[5.0, 0.0], [5.0, 0.0], [5.0, 10.0], [2.5, 10.0], [7.5, 10.0], [5.0, 20.0]])
    simplex, lin = tin.locate(pts)
    band, other = np.flatnonzero(prof.band)[0], np.flatnonzero(~prof.band)[0]
    simplex[:2] = band, other
    h = profile_heights(tin, prof, pts, simplex, lin)
    np.testing.assert_allclose(h, [6.875, 6.875, 4.9375, 1.5, 6.5, 3.0], atol=1e-12)


def test_the_hermite_cubic_is_monotone_for_every_slope_ratio_it_uses():
    """Fritsch & Carlson: with both end-slope ratios in [0, MOST_RATIO] = [0, 3] the Hermite
    cubic on [0, 1] from 0 to 1 never falls; measured on a grid of ratios (the profile of a
    one-triangle TIN with those ratios at its corners)."""
    from terrain_skeleton.core.dem.profile import BandProfile
    from terrain_skeleton.core.dem.tin import make_tin

    tin = make_tin(np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 0.5]]), np.array([0.0, 0.0, 1.0]),
                   np.array([0, 0, 1]))
    u = np.linspace(0.0, 1.0, 201)
    pts = np.column_stack([u, np.full_like(u, 0.5)])            # across the band, z0 to z1
    simplex = np.zeros(len(u), dtype=np.int64)
    worst = np.inf
    for a0 in np.linspace(0.0, MOST_RATIO, 13):
        for a1 in np.linspace(0.0, MOST_RATIO, 13):
            prof = BandProfile(np.array([True]), np.array([a0, a0, 1.0]), np.array([1.0, 1.0, a1]))
            h = profile_heights(tin, prof, pts, simplex, u.copy())
            assert h[0] == 0.0 and abs(h[-1] - 1.0) < 1e-12
            worst = min(worst, np.diff(h).min())
            # the slopes at both ends are the ratios given
            assert abs((h[1] - h[0]) / (u[1] - u[0]) - a0) < 0.05
            assert abs((h[-1] - h[-2]) / (u[1] - u[0]) - a1) < 0.05
    assert worst >= -1e-12


def test_an_unknown_profile_is_refused():
    layers, origin = _slope_layers(SLOPES["concave"], 25.0)
    with pytest.raises(InputError, match="profile"):
        build_surface(layers, None, origin, profile="spline")
