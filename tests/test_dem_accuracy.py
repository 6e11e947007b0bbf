"""The DEM's accuracy against truths it does not compute (SPEC §16): analytic surfaces contoured
at two spacings, and a real DEM with the contours traced from it.

Each analytic surface is contoured by contourpy (matplotlib's contour tracer) on a 2 m grid; the
DEM is compared with the formula at cell centres away from the data edge, and with the plain TIN
of the same contour vertices made by scipy (QGIS's TIN interpolation).
"""
import numpy as np
import pytest
from scipy.interpolate import LinearNDInterpolator

from terrain_skeleton.core import build_layers
from terrain_skeleton.core.dem.grid import rasterize
from terrain_skeleton.core.dem.surface import build_surface
from terrain_skeleton.core.model import NODATA, Grid

from shapes import ring_parts

contourpy = pytest.importorskip("contourpy")

#: the analytic surfaces over [0, 1000]²: name -> (z(x, y), the two contour intervals)
SURFACES = {
    "paraboloid": (lambda x, y: 300.0 - ((x - 500.0) ** 2 + (y - 480.0) ** 2) / 2000.0, (10.0, 25.0)),
    "tilted sine ridge": (lambda x, y: 100.0 + 0.05 * x + 20.0 * np.sin(2 * np.pi * (y - 50.0) / 400.0), (4.0, 10.0)),
}
#: the bounds the DEM keeps on both: RMSE within this share of the plain TIN's, and of the interval
TIN_SHARE, INTERVAL_SHARE = 0.75, 0.12


def contours_of(f, interval, size=1000.0, step=2.0):
    """Contour parts [(xy, closed, z, id)] of f every ``interval`` (levels off the grid's heights)."""
    x = np.arange(0.0, size + step / 2, step)
    gx, gy = np.meshgrid(x, x)
    gz = f(gx, gy)
    gen = contourpy.contour_generator(gx, gy, gz, line_type=contourpy.LineType.Separate)
    parts = []
    for z in np.arange(np.ceil(gz.min() / interval) * interval + 0.5, gz.max(), interval):
        for line in gen.lines(z):
            closed = len(line) > 3 and np.allclose(line[0], line[-1])
            xy = line[:-1] if closed else line
            if len(xy) >= 3:
                parts.append((xy, closed, float(z), len(parts)))
    return parts


def dem_of(parts):
    xy, offsets, closed, z, cid, pidx = ring_parts(parts)
    layers, origin = build_layers(xy, offsets, closed, z, cid, pidx)
    return build_surface(layers, None, origin), xy, z[np.repeat(np.arange(len(parts)), np.diff(offsets))]


def interior_cells(size=1000.0, cell=10.0, edge=60.0):
    c = np.arange(edge + cell / 2, size - edge, cell)
    gx, gy = np.meshgrid(c, c)
    return np.column_stack([gx.ravel(), gy.ravel()])


@pytest.fixture(scope="module", params=[(name, k) for name in SURFACES for k in (0, 1)],
                ids=lambda p: f"{p[0]}, interval {SURFACES[p[0]][1][p[1]]:g}")
def case(request):
    name, k = request.param
    f, intervals = SURFACES[name]
    interval = intervals[k]
    parts = contours_of(f, interval)
    surface, vxy, vz = dem_of(parts)
    cells = interior_cells()
    truth = f(cells[:, 0], cells[:, 1])
    ours = surface.heights(cells)
    tin = LinearNDInterpolator(vxy, vz)(cells)
    levels = np.unique(vz)
    return dict(f=f, interval=interval, surface=surface, vxy=vxy, vz=vz, cells=cells, truth=truth, ours=ours,
                tin=tin, levels=levels)


def test_error_below_the_stated_bounds(case):
    ok = np.isfinite(case["tin"]) & np.isfinite(case["ours"])
    assert ok.mean() > 0.99
    err = case["ours"][ok] - case["truth"][ok]
    rmse = np.sqrt(np.mean(err ** 2))
    rmse_tin = np.sqrt(np.mean((case["tin"][ok] - case["truth"][ok]) ** 2))
    assert rmse <= TIN_SHARE * rmse_tin, (rmse, rmse_tin)
    assert rmse <= INTERVAL_SHARE * case["interval"], rmse
    # the worst cell is no worse than the plain TIN's
    assert np.abs(err).max() <= np.abs(case["tin"][ok] - case["truth"][ok]).max() + 1e-9


def test_heights_stay_within_their_band(case):
    """Between two levels' contours the DEM stays between the two levels; in a flat triangle of
    the contours' TIN (a crest, a hilltop) within one interval of its level; nowhere beyond one
    interval past the highest or lowest level."""
    levels, tin, ours = case["levels"], case["tin"], case["ours"]
    ok = np.isfinite(tin) & np.isfinite(ours)
    h, t = ours[ok], tin[ok]
    near = np.clip(np.searchsorted(levels, t), 0, len(levels) - 1)
    near = np.where((near > 0) & (np.abs(levels[near - 1] - t) < np.abs(levels[near] - t)), near - 1, near)
    on_level = np.abs(t - levels[near]) <= 1e-6
    i = np.where(on_level, near, np.clip(np.searchsorted(levels, t, side="right") - 1, 0, len(levels) - 1))
    delta = case["interval"]
    lo = np.where(on_level, levels[i] - delta, levels[i])
    hi = np.where(on_level, levels[i] + delta, np.minimum(levels[i] + delta, levels[-1] + delta))
    tol = 1e-6
    assert np.all(h >= lo - tol) and np.all(h <= hi + tol), (np.min(h - lo), np.max(h - hi))


def test_exact_at_contour_vertices(case):
    """Every contour vertex keeps its level (points of the skeleton never move a contour)."""
    h = case["surface"].heights(case["vxy"] + 0.0)
    ok = np.isfinite(h)
    assert ok.mean() > 0.999
    np.testing.assert_allclose(h[ok], case["vz"][ok], rtol=0, atol=1e-6)


def test_real_dem_crop_against_the_plain_tin(shared):
    """The benchmark's construction on a crop of Jacksboro: the shared DEM warped to UTM at
    90 m (bilinear), contoured every 20 m off the whole metres, interpolated back onto that grid.
    Its figures hold there: RMSE and p99 of ours at most 0.6 of the plain TIN's (the benchmark:
    0.51), the worst cell no worse, on the cells both cover."""
    import rasterio
    from rasterio.warp import Resampling, calculate_default_transform, reproject

    with rasterio.open(shared("dem", "jacksboro_dem.tif")) as r:
        t, w, h = calculate_default_transform(r.crs, "EPSG:32617", r.width, r.height, *r.bounds, resolution=90.0)
        warped = np.full((h, w), np.nan)
        reproject(r.read(1).astype(float), warped, src_transform=r.transform, src_crs=r.crs, dst_transform=t,
                  dst_crs="EPSG:32617", resampling=Resampling.bilinear, src_nodata=r.nodata, dst_nodata=np.nan)
    rows, cols = slice(150, 270), slice(120, 260)
    truth = warped[rows, cols]
    assert np.isfinite(truth).all()
    x = t.c + (np.arange(cols.start, cols.stop) + 0.5) * t.a
    y = t.f + (np.arange(rows.start, rows.stop) + 0.5) * t.e
    gx, gy = np.meshgrid(x, y)
    gen = contourpy.contour_generator(gx, gy, truth, line_type=contourpy.LineType.Separate)
    parts = []
    for z in np.arange(np.ceil((truth.min() - 0.5) / 20.0) * 20.0 + 0.5, truth.max(), 20.0):
        for line in gen.lines(z):
            closed = len(line) > 3 and np.allclose(line[0], line[-1])
            xy = line[:-1] if closed else line
            if len(xy) >= 2:
                parts.append((xy, closed, float(z), len(parts)))
    surface, vxy, vz = dem_of(parts)
    grid = Grid(x[0] - t.a / 2, y[0] - t.e / 2, t.a, -t.e, len(x), len(y))
    ours = np.concatenate([b for _, b in rasterize(surface, grid)]).astype(float)
    ours[ours == NODATA] = np.nan
    tin = LinearNDInterpolator(vxy, vz)(np.column_stack([gx.ravel(), gy.ravel()])).reshape(truth.shape)
    levels = np.unique(vz)
    ok = np.isfinite(ours) & np.isfinite(tin) & (truth >= levels[0]) & (truth <= levels[-1] + 20.0)
    assert ok.mean() > 0.9
    e_ours, e_tin = ours[ok] - truth[ok], tin[ok] - truth[ok]
    rmse = lambda e: np.sqrt(np.mean(e ** 2))  # noqa: E731
    assert rmse(e_ours) <= 0.6 * rmse(e_tin), (rmse(e_ours), rmse(e_tin))
    assert np.percentile(np.abs(e_ours), 99) <= 0.6 * np.percentile(np.abs(e_tin), 99)
    assert np.abs(e_ours).max() <= np.abs(e_tin).max() + 1e-6


def test_the_two_corner_candidates_left_out_early_are_none_the_rules_would_keep(monkeypatch):
    """The tilted sine ridge every 4 m: its skeleton vertices in two-corner triangles where the
    TIN already rises (cap - BRIDGE_LIFT)·Δ toward the third corner are left out before their
    sides and rays are worked (:func:`~terrain_skeleton.core.dem.points.bridge_may_lift`). With
    every candidate worked through instead, the surface has the same points, in the same order,
    and the same report; the early test did leave some out, and others were kept."""
    from terrain_skeleton.core.dem import points as points_module
    f, (interval, _) = SURFACES["tilted sine ridge"]
    parts = contours_of(f, interval)
    tested = []
    real = points_module.bridge_may_lift

    def counting(th, z, third, cap):
        out = real(th, z, third, cap)
        tested.append((len(out), int(out.sum())))
        return out

    monkeypatch.setattr(points_module, "bridge_may_lift", counting)
    early = dem_of(parts)[0]
    monkeypatch.setattr(points_module, "bridge_may_lift", lambda th, z, third, cap: np.ones(len(th), dtype=bool))
    every = dem_of(parts)[0]
    assert sum(n - k for n, k in tested) > 100 and early.points.bridge.any()
    for name in ("xy", "z", "level", "side", "bridge", "radial"):
        np.testing.assert_array_equal(getattr(early.points, name), getattr(every.points, name))
    assert early.report == every.report


def test_the_centres_left_unwalked_lie_in_no_triangle_with_two_corners_on_their_level(monkeypatch):
    """Only the Voronoi vertices that may lie in a triangle with two corners on their level are
    walked to their triangles (:func:`~terrain_skeleton.core.dem.points.may_lie_on_level`): on
    the tilted sine ridge with every centre walked instead, the surface has the same points, in
    the same order, and the same report; and on random points every point that does lie in such
    a triangle is marked, while most of the others are not."""
    from terrain_skeleton.core.dem import points as points_module
    from terrain_skeleton.core.dem.tin import make_tin
    f, (interval, _) = SURFACES["tilted sine ridge"]
    parts = contours_of(f, interval)
    asked = []
    real = points_module.may_lie_on_level

    def counting(tin, pts, lev):
        out = real(tin, pts, lev)
        asked.append((len(out), int(out.sum())))
        return out

    monkeypatch.setattr(points_module, "may_lie_on_level", counting)
    filtered = dem_of(parts)[0]
    monkeypatch.setattr(points_module, "may_lie_on_level", lambda tin, pts, lev: np.ones(len(pts), dtype=bool))
    every = dem_of(parts)[0]
    assert sum(n - k for n, k in asked) > 1000
    for name in ("xy", "z", "level", "side", "bridge", "radial"):
        np.testing.assert_array_equal(getattr(filtered.points, name), getattr(every.points, name))
    assert filtered.report == every.report

    rng = np.random.default_rng(5)
    xy = rng.uniform(0, 1000, (3000, 2))
    level = rng.integers(0, 6, len(xy))
    tin = make_tin(xy, level.astype(float), level)
    pts = np.concatenate([rng.uniform(0, 1000, (20000, 2)), xy[:500]])     # and some on vertices
    lev = rng.integers(0, 6, len(pts))
    t, _ = tin.locate(pts)
    ok = t >= 0
    on = np.zeros(len(pts), dtype=bool)
    on[ok] = (tin.vertex_level[tin.delaunay.simplices[t[ok]]] == lev[ok, None]).sum(axis=1) >= 2
    marked = real(tin, pts, lev)
    assert marked[on].all() and on.any()
    assert marked[~on].mean() < 0.7
