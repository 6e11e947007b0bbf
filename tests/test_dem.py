"""Contours to a DEM (SPEC §16): analytic cones and ridges, edge cases, the terrain-dem command."""
import json
import os

import numpy as np
import pytest

from terrain_skeleton.core import Params, build_layers
from terrain_skeleton.core.cli.dem import main
from terrain_skeleton.core.dem.grid import flat_cells, rasterize
from terrain_skeleton.core.dem.points import (
    CAP,
    SIDE_CHECKED,
    SIDE_LANDFORM,
    SIDE_SIGHT,
    SIDE_SLOPE,
    face_sides,
    level_points,
)
from terrain_skeleton.core.dem.rays import crossing_counts, open_end_walls
from terrain_skeleton.core.dem.surface import BAND_VERTICES, WHOLE_VERTICES, band_count, build_surface
from terrain_skeleton.core.dem.tin import contour_vertices, make_tin
from terrain_skeleton.core.hull import in_convex_polygon
from terrain_skeleton.core.model import NODATA, Grid, InputError

from shapes import ring_parts

rasterio = pytest.importorskip("rasterio")

#: the analytic hills and pits: height changes by DELTA every SPACING, the innermost contour
#: lies INNER from the crest (a point for a cone, a segment for a ridge)
DELTA, SPACING, INNER, RINGS = 10.0, 100.0, 50.0, 4


def crest_distance(xy, half_length):
    """Distance of points to the crest segment [(-L, 0), (L, 0)] (a point when L = 0)."""
    xy = np.atleast_2d(xy)
    return np.hypot(np.maximum(np.abs(xy[:, 0]) - half_length, 0.0), xy[:, 1])


def true_height(xy, half_length, sign, base=500.0):
    """A hill (sign +1) or pit (-1) whose slope is DELTA/SPACING, crest at base + sign·DELTA·INNER/SPACING."""
    return base + sign * DELTA * (INNER - crest_distance(xy, half_length)) / SPACING


def stadium(radius, half_length, step):
    """The level set at distance ``radius`` from the crest segment, sampled about every ``step``
    (counter-clockwise, not repeating its first vertex)."""
    n_arc = max(8, int(np.ceil(np.pi * radius / step)))
    t = np.linspace(-np.pi / 2, np.pi / 2, n_arc + 1)
    right = np.column_stack([half_length + radius * np.cos(t), radius * np.sin(t)])
    left = -right
    if half_length > 0:
        n_side = max(1, int(np.ceil(2 * half_length / step)))
        xs = np.linspace(half_length, -half_length, n_side + 1)[1:-1]
        top = np.column_stack([xs, np.full(len(xs), radius)])
        return np.concatenate([right, top, left, -top])
    return np.concatenate([right[:-1], left[:-1]])


def analytic_contours(half_length, sign, step=5.0, base=500.0):
    parts = []
    for j in range(RINGS):
        rho = INNER + j * SPACING
        parts.append((stadium(rho, half_length, step), True, base - sign * DELTA * j, j))
    return parts


def surface_of(parts, cap=CAP, skeleton=True):
    xy, offsets, closed, z, cid, pidx = ring_parts(parts)
    layers, origin = build_layers(xy, offsets, closed, z, cid, pidx)
    return build_surface(layers, Params(), origin, cap=cap, skeleton=skeleton)


@pytest.mark.parametrize("half_length", [0.0, 300.0], ids=["cone", "ridge"])
@pytest.mark.parametrize("sign", [1, -1], ids=["hill", "pit"])
def test_flat_triangles_get_the_analytic_height(half_length, sign):
    parts = analytic_contours(half_length, sign)
    ours, plain = surface_of(parts), surface_of(parts, skeleton=False)
    # cells of a fine grid that fall in flat triangles of the plain TIN
    g = np.mgrid[-half_length - 400:half_length + 400:4.0, -400:400:4.0].reshape(2, -1).T
    s, _ = plain.tin.locate(g - plain.origin)
    in_flat = np.zeros(len(g), dtype=bool)
    in_flat[s >= 0] = plain.tin.flat[s[s >= 0]]
    assert in_flat.sum() > 300
    pts = g[in_flat]
    truth = true_height(pts, half_length, sign)
    err_plain = np.abs(plain.heights(pts) - truth)
    err_ours = np.abs(ours.heights(pts) - truth)
    # the plain TIN is flat up to the crest: half an interval wrong there
    assert err_plain.max() > 0.45 * DELTA
    # ours: the crest at its true height; what remains is the sampling of the rings (5 m chords
    # on a 50 m radius) and skeleton vertices a little off the crest
    assert err_ours.max() < 0.08 * DELTA, err_ours.max()
    assert np.sqrt((err_ours ** 2).mean()) < 0.1 * np.sqrt((err_plain ** 2).mean())
    # the crest itself: the slope continued inward, ridge up and valley down
    crest = np.column_stack([np.linspace(-half_length, half_length, 7), np.zeros(7)])
    np.testing.assert_allclose(ours.heights(crest), true_height(crest, half_length, sign), atol=0.05 * DELTA)
    assert ours.report.points > 0 and ours.report.flat_triangles_after < ours.report.flat_triangles_before
    assert set(np.unique(ours.points.side)) == {sign}


@pytest.mark.parametrize("half_length", [0.0, 300.0])
def test_exact_at_contour_vertices(half_length):
    parts = analytic_contours(half_length, 1)
    ours = surface_of(parts)
    for xy, _, z, _ in parts:
        np.testing.assert_allclose(ours.heights(xy), z, rtol=0, atol=1e-9)


def test_cap_limits_the_rise():
    """A wide top ring (r/d = 2.5 > c): the crest rises c·Δ only, never to the next level."""
    parts = [(stadium(250.0, 0.0, 5.0), True, 100.0, 0), (stadium(350.0, 0.0, 5.0), True, 90.0, 1)]
    for cap in (0.6, 0.3):
        ours = surface_of(parts, cap=cap)
        assert ours.heights(np.zeros((1, 2)))[0] == pytest.approx(100.0 + cap * 10.0, abs=1e-6)
    assert surface_of(parts, cap=0.0).report.points == 0


def test_single_level_is_flat_inside_its_hull():
    parts = [(stadium(100.0, 200.0, 10.0), True, 42.0, 0), (stadium(30.0, 0.0, 5.0) + [0.0, 0.0], True, 42.0, 1)]
    ours = surface_of(parts)
    assert ours.report.points == 0
    h = ours.heights(np.array([[0.0, 0.0], [150.0, 50.0], [-250.0, 0.0]]))
    np.testing.assert_array_equal(h, 42.0)
    assert np.isnan(ours.heights(np.array([[0.0, 500.0]]))).all()


def test_contours_only_at_the_border_give_the_plane():
    """Two open lines along opposite edges: a ramp, no flat triangle, the plane exactly."""
    y = np.linspace(0, 1000, 41)
    parts = [(np.column_stack([np.zeros_like(y), y]), False, 10.0, 0),
             (np.column_stack([np.full_like(y, 800.0), y]), False, 30.0, 1)]
    ours = surface_of(parts)
    assert ours.report.flat_triangles_before == 0
    g = np.random.default_rng(1).uniform([0, 0], [800, 1000], (500, 2))
    np.testing.assert_allclose(ours.heights(g), 10.0 + 20.0 * g[:, 0] / 800.0, atol=1e-9)


def test_grid_strips_and_nodata_outside_the_hull():
    parts = analytic_contours(0.0, 1)
    ours = surface_of(parts)
    grid = Grid.covering(-500, -500, 500, 500, 10.0)
    whole = np.concatenate([b for _, b in rasterize(ours, grid)])
    strips = np.concatenate([b for _, b in rasterize(ours, grid, rows=7)])
    np.testing.assert_array_equal(whole, strips)
    assert whole.dtype == np.float32 and whole.shape == (grid.height, grid.width)
    centres = grid.centres(0, grid.height)
    outside = crest_distance(centres, 0.0) > INNER + (RINGS - 1) * SPACING + 1e-6
    assert (whole.ravel()[outside] == NODATA).all()
    inside = crest_distance(centres, 0.0) < INNER + (RINGS - 1) * SPACING - 5.0
    assert (whole.ravel()[inside] != NODATA).all()


def test_in_convex_polygon_against_brute_force():
    rng = np.random.default_rng(3)
    from scipy.spatial import ConvexHull
    pts = rng.normal(size=(200, 2)) * [3.0, 1.0]
    hull = pts[ConvexHull(pts).vertices]
    q = rng.uniform(-8, 8, (5000, 2))
    a, b = hull, np.roll(hull, -1, axis=0)
    cross = (b[None, :, 0] - a[None, :, 0]) * (q[:, None, 1] - a[None, :, 1]) - \
            (b[None, :, 1] - a[None, :, 1]) * (q[:, None, 0] - a[None, :, 0])
    np.testing.assert_array_equal(in_convex_polygon(q, hull), (cross >= 0).all(axis=1))


def test_locate_matches_scipy():
    rng = np.random.default_rng(4)
    xy = rng.uniform(0, 100, (2000, 2))
    tin = make_tin(xy, rng.uniform(0, 10, 2000))
    q = rng.uniform(-10, 110, (20000, 2))
    s, h = tin.locate(q)
    ref = tin.delaunay.find_simplex(q)
    np.testing.assert_array_equal(s >= 0, ref >= 0)
    from scipy.interpolate import LinearNDInterpolator
    np.testing.assert_allclose(h, LinearNDInterpolator(tin.delaunay, tin.z)(q), atol=1e-9, equal_nan=True)



def test_walk_from_a_nearby_triangle_matches_scipy():
    """The ray's steps: a walk from a triangle near each point, no hull test; points beyond
    the hull come out as outside (-1, NaN)."""
    rng = np.random.default_rng(5)
    xy = rng.uniform(0, 100, (2000, 2))
    tin = make_tin(xy, rng.uniform(0, 10, 2000))
    q = rng.uniform(-10, 110, (20000, 2))
    start = tin.delaunay.find_simplex(np.clip(q + rng.normal(0, 3, q.shape), 10, 90))
    assert (start >= 0).all()
    s, h = tin.walk_from(q, start)
    ref = tin.delaunay.find_simplex(q)
    np.testing.assert_array_equal(s >= 0, ref >= 0)
    from scipy.interpolate import LinearNDInterpolator
    np.testing.assert_allclose(h, LinearNDInterpolator(tin.delaunay, tin.z)(q), atol=1e-9, equal_nan=True)


# --------------------------------------------------------------------------------------------
# the command line

def write_contours(path, parts, crs="EPSG:32633", field="elev"):
    feats = [{"type": "Feature", "properties": {field: z},
              "geometry": {"type": "LineString", "coordinates": (np.vstack([xy, xy[:1]]) if closed else xy).tolist()}}
             for xy, closed, z, _ in parts]
    doc = {"type": "FeatureCollection", "features": feats}
    if crs:
        doc["crs"] = {"type": "name", "properties": {"name": crs}}
    path.write_text(json.dumps(doc))
    return str(path)


def cli(args, capsys):
    code = main(args)
    return code, capsys.readouterr().err


def cell_centres(t, rows, cols):
    return np.column_stack([t.c + (cols + 0.5) * t.a, t.f + (rows + 0.5) * t.e])


def shifted(parts, dx=500_000.0, dy=5_000_000.0):
    return [(xy + [dx, dy], c, z, k) for xy, c, z, k in parts]


def test_cli_writes_a_float32_geotiff_in_the_contours_crs(tmp_path, capsys):
    src = write_contours(tmp_path / "hill.geojson", shifted(analytic_contours(300.0, 1)))
    out = tmp_path / "dem.tif"
    code, err = cli([src, "--elevation-field", "elev", "--resolution", "10", "-o", str(out)], capsys)
    assert code == 0, err
    assert "skeleton points heighted" in err
    with rasterio.open(out) as r:
        assert r.dtypes[0] == "float32" and r.nodata == NODATA
        assert r.crs.to_epsg() == 32633
        assert r.profile["compress"].lower() == "deflate"
        assert r.res == (10.0, 10.0)
        a = r.read(1)
        rows, cols = np.nonzero(a != NODATA)
        xy = cell_centres(r.transform, rows, cols) - [500_000.0, 5_000_000.0]
    np.testing.assert_allclose(a[rows, cols], true_height(xy, 300.0, 1), atol=0.1 * DELTA)
    assert (a == NODATA).any()
    assert sorted(os.listdir(tmp_path)) == ["dem.tif", "hill.geojson"]
    assert oct(os.stat(out).st_mode & 0o077) != "0o0"


def test_cli_like_copies_the_grid(tmp_path, capsys):
    src = write_contours(tmp_path / "hill.geojson", shifted(analytic_contours(0.0, -1)))
    like = tmp_path / "like.tif"
    transform = rasterio.transform.from_origin(499_600.0, 5_000_410.0, 7.5, 12.5)
    with rasterio.open(like, "w", driver="GTiff", width=90, height=60, count=1, dtype="uint8",
                       crs="EPSG:32633", transform=transform) as dst:
        dst.write(np.zeros((1, 60, 90), dtype=np.uint8))
    out = tmp_path / "dem.tif"
    code, err = cli([src, "--elevation-field", "elev", "--like", str(like), "-o", str(out)], capsys)
    assert code == 0, err
    with rasterio.open(out) as r:
        assert r.transform == transform and (r.width, r.height) == (90, 60) and r.crs.to_epsg() == 32633
        a = r.read(1)
    rows, cols = np.nonzero(a != NODATA)
    xy = cell_centres(transform, rows, cols) - [500_000.0, 5_000_000.0]
    np.testing.assert_allclose(a[rows, cols], true_height(xy, 0.0, -1), atol=0.1 * DELTA)


def test_cli_extent_and_no_crs(tmp_path, capsys):
    src = write_contours(tmp_path / "hill.geojson", analytic_contours(0.0, 1), crs=None)
    out = tmp_path / "dem.tif"
    code, err = cli([src, "--elevation-field", "elev", "--resolution", "5", "--extent", "0", "0", "100", "50",
                     "-o", str(out)], capsys)
    assert code == 0, err
    with rasterio.open(out) as r:
        assert r.bounds == (0.0, 0.0, 100.0, 50.0) and r.shape == (10, 20)
        assert r.crs is None
        a = r.read(1)
    xs, ys = np.meshgrid(np.arange(20) * 5 + 2.5, 50 - (np.arange(10) * 5 + 2.5))
    np.testing.assert_allclose(a, true_height(np.column_stack([xs.ravel(), ys.ravel()]), 0.0, 1).reshape(10, 20),
                               atol=0.1 * DELTA)


def test_cli_geographic_input_goes_to_utm(tmp_path, capsys):
    parts = [(xy / 111_000.0 + [15.0, 45.0], c, z, k) for xy, c, z, k in analytic_contours(0.0, 1)]
    src = write_contours(tmp_path / "geo.geojson", parts, crs="EPSG:4326")
    out = tmp_path / "dem.tif"
    code, err = cli([src, "--elevation-field", "elev", "--resolution", "20", "-o", str(out)], capsys)
    assert code == 0, err
    assert "EPSG:32633" in err
    with rasterio.open(out) as r:
        assert r.crs.to_epsg() == 32633
    # a grid in the contours' own (geographic) CRS: worked in the UTM zone, written as asked
    # (tests/test_dem_grid.py checks its heights)
    like = tmp_path / "like.tif"
    with rasterio.open(like, "w", driver="GTiff", width=10, height=10, count=1, dtype="uint8", crs="EPSG:4326",
                       transform=rasterio.transform.from_origin(14.99, 45.01, 0.002, 0.002)) as dst:
        dst.write(np.zeros((1, 10, 10), dtype=np.uint8))
    code, err = cli([src, "--elevation-field", "elev", "--like", str(like), "-o", str(tmp_path / "b.tif")], capsys)
    assert code == 0 and "worked in EPSG:32633" in err, err
    with rasterio.open(tmp_path / "b.tif") as r:
        assert r.crs.to_epsg() == 4326 and (r.read(1) != NODATA).any()
    code, err = cli([src, "--elevation-field", "elev", "--resolution", "20", "--extent", "14.9", "44.9", "15.1", "45.1",
                     "-o", str(tmp_path / "c.tif")], capsys)
    assert code == 2 and "in EPSG:32633" in err and "lies outside the contours" in err
    assert not (tmp_path / "c.tif").exists()


def test_cli_cap_zero_is_the_plain_tin(tmp_path, capsys):
    """--cap 0 adds no point: the DEM is the TIN of the contour vertices (flat inside the top
    ring, the level's height)."""
    src = write_contours(tmp_path / "hill.geojson", shifted(analytic_contours(300.0, 1)))
    out = tmp_path / "dem.tif"
    code, err = cli([src, "--elevation-field", "elev", "--resolution", "10", "--cap", "0", "-o", str(out)], capsys)
    assert code == 0, err
    assert "0 skeleton points heighted" in err
    with rasterio.open(out) as r:
        a, t = r.read(1), r.transform
    rows, cols = np.nonzero(a != NODATA)
    xy = cell_centres(t, rows, cols) - [500_000.0, 5_000_000.0]
    top = crest_distance(xy, 300.0) < INNER - 10
    assert top.sum() > 50 and np.all(a[rows, cols][top] == 500.0)


@pytest.mark.parametrize("extra,needle", [
    (["--elevation-field", "height"], "no field 'height'"),
    (["--elevation-field", "elev", "--resolution", "-3"], "positive"),
    (["--elevation-field", "elev", "--resolution", "5", "--like", "x.tif"], "not allowed with"),
    (["--elevation-field", "elev", "--like", "/nonexistent/x.tif"], "no such file"),
    (["--elevation-field", "elev", "--like", "{src}"], "cannot read as a raster"),
    (["--elevation-field", "elev", "--extent", "10", "0", "0", "10"], "is empty"),
    (["--elevation-field", "elev", "--cap", "nan"], "--cap"),
    (["--elevation-field", "elev", "--extent", "5000", "5000", "6000", "6000"], "lies outside the contours"),
    (["--elevation-field", "elev", "--resolution", "0.0001"], "choose a larger --resolution"),
])
def test_bad_input_is_one_line_exit_2_and_nothing_written(extra, needle, tmp_path, capsys):
    src = write_contours(tmp_path / "hill.geojson", analytic_contours(0.0, 1))
    out = tmp_path / "dem.tif"
    out.write_bytes(b"earlier")
    code, err = cli([src, "-o", str(out)] + [a.replace("{src}", src) for a in extra], capsys)
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("terrain-dem: error:") and needle in lines[0], err
    assert out.read_bytes() == b"earlier"
    assert sorted(os.listdir(tmp_path)) == ["dem.tif", "hill.geojson"]


def test_bad_output_and_missing_input(tmp_path, capsys):
    src = write_contours(tmp_path / "hill.geojson", analytic_contours(0.0, 1))
    for args, needle in (([src, "-o", str(tmp_path / "dem.png")], "must be a GeoTIFF"),
                         ([str(tmp_path / "none.gpkg"), "-o", str(tmp_path / "d.tif")], "no such file"),
                         ([src, "-o", str(tmp_path / "no" / "d.tif")], "does not exist")):
        code, err = cli(args + ["--elevation-field", "elev"], capsys)
        assert code == 2 and len(err.strip().splitlines()) == 1 and needle in err, err
    assert sorted(os.listdir(tmp_path)) == ["hill.geojson"]


def test_like_with_another_crs_is_refused(tmp_path, capsys):
    src = write_contours(tmp_path / "hill.geojson", shifted(analytic_contours(0.0, 1)))
    like = tmp_path / "like.tif"
    with rasterio.open(like, "w", driver="GTiff", width=4, height=4, count=1, dtype="uint8", crs="EPSG:32634",
                       transform=rasterio.transform.from_origin(0, 0, 1, 1)) as dst:
        dst.write(np.zeros((1, 4, 4), dtype=np.uint8))
    code, err = cli([src, "--elevation-field", "elev", "--like", str(like), "-o", str(tmp_path / "d.tif")], capsys)
    assert code == 2 and "differs from the contours' CRS" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "d.tif").exists()


def test_side_from_the_landform_when_the_faces_have_one():
    """A ridge whose faces say "below" turns its crest down; "checked" leaves it flat, and so
    does the default (the sight sees a ridge: the two disagree)."""
    parts = analytic_contours(300.0, 1)
    xy, offsets, closed, z, cid, pidx = ring_parts(parts)
    layers, origin = build_layers(xy, offsets, closed, z, cid, pidx)
    base = make_tin(*contour_vertices(layers, 1e-9))
    levels = np.array([lay.elevation for lay in layers])
    top = len(layers) - 1
    faces = face_sides(base)
    inner = base.level == top
    assert inner.sum() > 10 and (faces[inner] == 1).all()          # the top ring's inside is above
    wrong = np.where(inner, -1, faces).astype(np.int8)
    slope, _, _ = level_points(base, top, levels, faces, side_from=SIDE_SLOPE)
    forced, _, _ = level_points(base, top, levels, wrong, side_from=SIDE_LANDFORM)
    checked, _, _ = level_points(base, top, levels, wrong, side_from=SIDE_CHECKED)
    sight, _, _ = level_points(base, top, levels, faces, side_from=SIDE_SIGHT)
    doubted, _, _ = level_points(base, top, levels, wrong, side_from=SIDE_SIGHT)
    assert len(slope) > 10 and (slope.side == 1).all() and (slope.z > levels[top]).all()
    on_faces = forced.side == -1
    assert on_faces.sum() > 10 and (forced.z[on_faces] < levels[top]).all()
    assert len(checked) == len(slope) - on_faces.sum()
    # the sight sees the ridge; where the (wrong) landform contradicts it, no height
    assert len(sight) == len(slope) and (sight.side == 1).all() and (sight.sight == 1).all()
    assert len(doubted) == len(checked)


def test_faces_take_the_side_of_their_neighbours_third_corners():
    """Hand-checked: the two flat triangles of a square of four level-10 vertices, with a
    level-20 vertex north and one south of it: both neighbours across the square's chords
    reach level 20, so the square's face lies above its level."""
    xy = np.array([[0, 0], [10, 0], [10, 10], [0, 10], [5, 30], [5, -20]], dtype=float)
    z = np.array([10, 10, 10, 10, 20, 20], dtype=float)
    lev = np.array([0, 0, 0, 0, 1, 1])
    tin = make_tin(xy, z, lev, np.zeros((0, 2), dtype=np.int64))
    faces = face_sides(tin)
    flat = tin.level >= 0
    assert flat.sum() == 2 and (faces[flat] == 1).all() and (faces[~flat] == 0).all()
    # the same with the square's south edge a contour segment of level 10: across it lies the
    # other side, so the vote from the south corner flips and the two votes cancel
    tin = make_tin(xy, z, lev, np.array([[0, 1]]))
    assert (face_sides(tin)[tin.level >= 0] == 0).all()


def test_a_failure_while_writing_leaves_the_earlier_file(tmp_path, capsys, monkeypatch):
    src = write_contours(tmp_path / "hill.geojson", analytic_contours(0.0, 1))
    out = tmp_path / "dem.tif"
    out.write_bytes(b"earlier")

    def broken(surface, grid, rows=None, cancelled=None, to_work=None):
        yield 0, np.zeros((1, grid.width), dtype=np.float32)
        raise OSError(28, "No space left on device")

    from terrain_skeleton.core.dem import run as dem_run
    monkeypatch.setattr(dem_run, "rasterize", broken)
    code, err = cli([src, "--elevation-field", "elev", "--resolution", "5", "--quiet", "-o", str(out)], capsys)
    assert code == 2 and "No space left on device" in err and len(err.strip().splitlines()) == 1, err
    assert out.read_bytes() == b"earlier"
    assert sorted(os.listdir(tmp_path)) == ["dem.tif", "hill.geojson"]


def test_cancel_stops_between_levels_and_strips():
    parts = analytic_contours(0.0, 1)
    xy, offsets, closed, z, cid, pidx = ring_parts(parts)
    layers, origin = build_layers(xy, offsets, closed, z, cid, pidx)
    from terrain_skeleton.core.model import Cancelled
    with pytest.raises(Cancelled):
        build_surface(layers, Params(), origin, cancelled=lambda: True)
    surf = build_surface(layers, Params(), origin)
    with pytest.raises(Cancelled):
        list(rasterize(surf, Grid.covering(-400, -400, 400, 400, 10.0), cancelled=lambda: True))


def test_cli_crs_names_the_crs_of_a_file_without_one(tmp_path, capsys):
    src = write_contours(tmp_path / "hill.geojson", analytic_contours(0.0, 1), crs=None)
    out = tmp_path / "dem.tif"
    code, err = cli([src, "--elevation-field", "elev", "--resolution", "5", "--crs", "EPSG:32633",
                     "-o", str(out)], capsys)
    assert code == 0, err
    with rasterio.open(out) as r:
        assert r.crs is not None and r.crs.to_epsg() == 32633


def test_locate_stays_between_corners_in_hull_slivers():
    """Vertices a hair inside a straight hull edge (reprojected contours along a DEM's border)
    make sliver triangles there; a walk stuck in one extrapolated to 1e12 m (terrain-dem on
    gdal_contour output warped to EPSG:4326). Heights stay within the triangle's corners."""
    rng = np.random.default_rng(0)
    x = np.linspace(0, 1000, 200)
    bottom = np.column_stack([x, rng.uniform(0, 1e-9, len(x))])
    top = np.column_stack([x, np.full(len(x), 500.0)])
    inner = rng.uniform([0, 10], [1000, 490], (300, 2))
    xy = np.vstack([bottom, top, inner])
    z = np.concatenate([np.full(len(x), 10.0), np.full(len(x), 20.0), rng.uniform(10, 20, 300)])
    tin = make_tin(xy, z)
    q = np.column_stack([rng.uniform(0, 1000, 20000), rng.uniform(0, 1e-9, 20000)])
    with np.errstate(all="raise"):
        _, h = tin.locate(q)
    h = h[np.isfinite(h)]
    assert len(h) > 19000
    assert h.min() >= 10.0 - 1e-9 and h.max() <= 20.0 + 1e-9


def _l_shaped_ridges():
    """z = A cos(2πy/λ) + s·x contoured by contourpy on an L-shaped area (the quadrant
    x > 600, y > 0 has no data): many lines end inside the convex hull of all vertices."""
    contourpy = pytest.importorskip("contourpy")
    lam, amp, slope = 400.0, 50.0, 0.05

    def f(x, y):
        return amp * np.cos(2 * np.pi * y / lam) + slope * x

    x, y = np.linspace(0, 1200, 121), np.linspace(-400, 400, 81)
    gx, gy = np.meshgrid(x, y)
    gz = np.ma.masked_array(f(gx, gy), mask=(gx > 600) & (gy > 0))
    gen = contourpy.contour_generator(x, y, gz)
    parts = []
    for z in np.arange(-45.0, 105.0, 10.0):
        for line in gen.lines(z):
            closed = np.allclose(line[0], line[-1])
            parts.append((line[:-1] if closed else line, closed, z))
    return parts, f


def test_sight_side_agrees_with_the_analytic_terrain():
    """The side from the vertices in sight matches the sign of f − z at the heighted points,
    also where lines end inside the hull (an L-shaped data area)."""
    parts, f = _l_shaped_ridges()
    xy, offsets, closed, z, cid, pidx = ring_parts([(p, c, e, i) for i, (p, c, e) in enumerate(parts)])
    layers, origin = build_layers(xy, offsets, closed, z, cid, pidx)
    surf = build_surface(layers, Params(), origin, side=SIDE_SIGHT)
    pts = surf.points
    w = pts.xy + origin
    levels = np.array([lay.elevation for lay in layers])
    off = f(w[:, 0], w[:, 1]) - levels[pts.level]
    clear = np.abs(off) >= 2.5
    assert clear.sum() > 100
    assert (pts.side[clear] == np.sign(off[clear])).mean() >= 0.99
    # and the DEM beats the plain TIN against f on the cells of the data area
    plain = build_surface(layers, Params(), origin, skeleton=False)
    g = np.random.default_rng(3).uniform([0, -400], [1200, 400], (20000, 2))
    g = g[~((g[:, 0] > 600) & (g[:, 1] > 0))]
    a, b = surf.heights(g), plain.heights(g)
    ok = np.isfinite(a) & np.isfinite(b)
    truth = f(g[ok, 0], g[ok, 1])
    err_a, err_b = np.abs(a[ok] - truth), np.abs(b[ok] - truth)
    assert np.sqrt((err_a ** 2).mean()) < 0.8 * np.sqrt((err_b ** 2).mean())


def test_crossing_counts_against_brute_force():
    rng = np.random.default_rng(5)
    sa = rng.uniform(0, 100, (300, 2))
    sb = sa + rng.uniform(-8, 8, (300, 2))
    a = rng.uniform(0, 100, (400, 2))
    b = a + rng.uniform(-30, 30, (400, 2))

    def cross(u, v):
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    p1, p2, p3, p4 = a[:, None], b[:, None], sa[None], sb[None]
    hit = ((cross(p2 - p1, p3 - p1) * cross(p2 - p1, p4 - p1) < 0)
           & (cross(p4 - p3, p1 - p3) * cross(p4 - p3, p2 - p3) < 0))
    expected = hit.sum(axis=1)
    assert expected.max() >= 2
    assert np.array_equal(crossing_counts(a, b, sa, sb), expected)
    # with a few long segments (walls prolonged to the hull), which the count cuts into pieces
    sb2 = sb.copy()
    sb2[:5] = sa[:5] + rng.uniform(-300, 300, (5, 2))
    hit = ((cross(p2 - p1, p3 - p1) * cross(p2 - p1, sb2[None] - p1) < 0)
           & (cross(sb2[None] - p3, p1 - p3) * cross(sb2[None] - p3, p2 - p3) < 0))
    assert hit[:, :5].sum() >= 20
    assert np.array_equal(crossing_counts(a, b, sa, sb2), hit.sum(axis=1))
    # through a vertex of a polyline: once where it crosses, not where it touches
    zig = np.array([[0, -1], [0, 0], [1, 1], [2, 0], [3, 1]], dtype=float)
    q_a, q_b = np.array([[-1, 0], [-1, 1]], dtype=float), np.array([[1, 0], [2.5, 1]], dtype=float)
    counts = crossing_counts(q_a, q_b, zig[:-1], zig[1:])
    assert counts[0] == 1                      # y = 0 crosses at the vertex (0, 0)
    assert counts[1] % 2 == 0                  # y = 1 touches the apex (1, 1): no side change


def test_open_lines_are_prolonged_to_the_hull():
    """A line from (0, 0) to (4, 0) inside the square [-10, 10]²: walls to (±10, 0)."""
    xy = np.array([[0, 0], [2, 0], [4, 0], [-10, -10], [10, -10], [10, 10], [-10, 10]], dtype=float)
    seg = np.array([[0, 1], [1, 2]])
    hull = xy[3:]
    sa, sb = open_end_walls(xy, seg, hull)
    walls = np.column_stack([sa[2:], sb[2:]])
    ends = sorted(map(tuple, np.round(walls[:, 2:], 1)))
    assert ends[0][0] <= -10 and ends[1][0] >= 10 and all(abs(e[1]) < 1e-9 for e in ends)


def test_domain_rows_and_points_agree_with_a_hand_checked_polygon():
    """A 100 m square with a 40 m square hole (even-odd): cells in the ring are in, the hole and
    the outside are out, by the scan-line test and the point test alike."""
    from terrain_skeleton.core.domain import Domain, domain_rows, in_domain
    outer = [(0, 0), (100, 0), (100, 100), (0, 100)]
    hole = [(30, 30), (70, 30), (70, 70), (30, 70)]
    d = Domain.from_rings([outer, hole])
    x = np.arange(-5.0, 110.0, 10.0)
    y = np.arange(105.0, -10.0, -10.0)
    rows = domain_rows(d, x, y)
    gx, gy = np.meshgrid(x, y)
    truth = ((gx > 0) & (gx < 100) & (gy > 0) & (gy < 100)) & ~((gx > 30) & (gx < 70) & (gy > 30) & (gy < 70))
    assert truth.sum() > 50 and (~truth).sum() > 50
    assert np.array_equal(rows, truth)
    assert np.array_equal(in_domain(np.column_stack([gx.ravel(), gy.ravel()]), d), truth.ravel())


def test_cli_domain_makes_cells_outside_nodata(tmp_path, capsys):
    """--domain: the west half of a ridge; cells east of it are nodata, cells west away from
    the border keep the analytic height."""
    src = write_contours(tmp_path / "hill.geojson", shifted(analytic_contours(300.0, 1)))
    x0, y0 = 500_000.0, 5_000_000.0
    dom = tmp_path / "west.geojson"
    ring = [[x0 - 1000, y0 - 1000], [x0, y0 - 1000], [x0, y0 + 1000], [x0 - 1000, y0 + 1000], [x0 - 1000, y0 - 1000]]
    dom.write_text(json.dumps({"type": "FeatureCollection",
                               "crs": {"type": "name", "properties": {"name": "EPSG:32633"}},
                               "features": [{"type": "Feature", "properties": {},
                                             "geometry": {"type": "Polygon", "coordinates": [ring]}}]}))
    out = tmp_path / "dem.tif"
    code, err = cli([src, "--elevation-field", "elev", "--resolution", "10", "--domain", str(dom), "-o", str(out)],
                    capsys)
    assert code == 0, err
    with rasterio.open(out) as r:
        a = r.read(1)
        rows, cols = np.indices(a.shape)
        xy = cell_centres(r.transform, rows.ravel(), cols.ravel()) - [x0, y0]
    a = a.ravel()
    east = xy[:, 0] > 0
    assert (a[east] == NODATA).all()
    assert (a[~east] != NODATA).sum() > 1000
    # away from the border (where the crest's empty discs, radius INNER, stay inside)
    west = (xy[:, 0] < -2 * INNER) & (a != NODATA)
    np.testing.assert_allclose(a[west], true_height(xy[west], 300.0, 1), atol=0.1 * DELTA)
    code, err = cli([src, "--elevation-field", "elev", "--domain", str(tmp_path / "none.geojson"),
                     "-o", str(tmp_path / "d2.tif")], capsys)
    assert code == 2 and "none.geojson" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "d2.tif").exists()


def _v_valley_layers():
    """Levels 40.5 .. 110.5 of z = 0.2|x| + 0.1y (contourpy on a 10 m grid): V-shaped lines
    opening south, planar facets meeting in a straight valley along x = 0."""
    contourpy = pytest.importorskip("contourpy")
    x, y = np.linspace(-500, 500, 101), np.linspace(0, 1000, 101)
    gx, gy = np.meshgrid(x, y)
    gen = contourpy.contour_generator(x, y, 0.2 * np.abs(gx) + 0.1 * gy)
    parts = [(line, False, z, k) for k, (z, line) in enumerate(
        (z, line) for z in np.arange(40.5, 120.0, 10.0) for line in gen.lines(z))]
    xy, offsets, closed, z, cid, pidx = ring_parts(parts)
    return build_layers(xy, offsets, closed, z, cid, pidx)


def test_no_heights_beyond_the_lowest_level_outside_its_rings():
    """z = 0.2|x| + 0.1y: every contour is a V opening south, its inside a valley that runs out
    of the data. Valley points of the upper levels go down toward the level below; those of
    the lowest level would go below every contour, between its line and the data edge, where
    the data say nothing: they get no height (the DEM stays at that level there)."""
    layers, origin = _v_valley_layers()
    surf = build_surface(layers, Params(threshold=0.0), origin)
    pts = surf.points
    assert ((pts.level > 0) & (pts.side < 0)).sum() > 20
    assert not ((pts.level == 0) & (pts.side < 0)).any()
    g = np.random.default_rng(2).uniform([-500, 0], [500, 1000], (5000, 2))
    h = surf.heights(g)
    assert np.nanmin(h) >= 40.5 - 1e-9


def test_a_crest_that_runs_out_of_the_data_keeps_its_height():
    """z = 5 − 0.1|y| + 0.05·max(0, x − 1000): west of x = 1000 a level crest at 5 between the
    two lines of level 0.5 (|y| = 45), running out of the data at x = 0. Near that edge the
    skeleton's empty discs reach beyond the data (unbounded branches, SPEC §15), yet the crest
    stays between the levels: its height there is the analytic 5, not the flat TIN's 0.5."""
    contourpy = pytest.importorskip("contourpy")
    x, y = np.linspace(0, 2000, 201), np.linspace(-600, 600, 121)
    gx, gy = np.meshgrid(x, y)

    def f(x, y):
        return 5 - 0.1 * np.abs(y) + 0.05 * np.maximum(0, x - 1000)

    gen = contourpy.contour_generator(x, y, f(gx, gy))
    parts = [(line, False, z, k) for k, (z, line) in enumerate(
        (z, line) for z in np.arange(-49.5, 55.0, 10.0) for line in gen.lines(z))]
    xy, offsets, closed, z, cid, pidx = ring_parts(parts)
    layers, origin = build_layers(xy, offsets, closed, z, cid, pidx)
    surf = build_surface(layers, Params(threshold=0.0), origin)
    crest = np.column_stack([[30.0, 40.0, 60.0, 500.0], np.zeros(4)])
    np.testing.assert_allclose(surf.heights(crest), 5.0, atol=0.3)
    plain = build_surface(layers, Params(threshold=0.0), origin, skeleton=False)
    assert np.all(plain.heights(crest) == 0.5)


def test_two_corner_triangles_leave_a_planar_valley_near_exact():
    """z = 0.2|x| + 0.1y: planar facets meeting in a straight valley. The TIN edges across the
    valley (two corners on a level, the third on the level below) give candidate points, but
    once the flat triangles have theirs no candidate lifts the surface by a tenth of an
    interval, and none is added. The points lie on the facets to a millimetre (the rays'
    bisection), except at each V's apex, where the empty circle of a Voronoi vertex holds the
    apex and vertices of both arms, whose rays run along the valley and across the facets
    (the mean of their slopes: 0.19 m on a 10 m interval); the bottom is within Δ/20 there
    (0.49 m just below an apex: the points on the radii that lie on a facet add nothing elsewhere
    and are left out, so the TIN's edges from the apex's vertex reach further)."""
    layers, origin = _v_valley_layers()
    surf = build_surface(layers, Params(threshold=0.0), origin)
    plain = build_surface(layers, Params(threshold=0.0), origin, skeleton=False)
    bottom = np.column_stack([np.zeros(200), np.linspace(420, 980, 200)])
    truth = 0.1 * bottom[:, 1]
    assert np.abs(plain.heights(bottom) - truth).max() > 3.0         # the plain TIN's terraces
    np.testing.assert_allclose(surf.heights(bottom), truth, atol=0.5)
    xy = surf.points.xy + origin
    off = np.abs(surf.points.z - (0.2 * np.abs(xy[:, 0]) + 0.1 * xy[:, 1]))
    assert off.max() < 0.25 and np.median(off) < 1e-3
    # every point on a radius would lie on a facet, on the straight line from its contour to its
    # skeleton vertex: none is added (RADIAL_BEND)
    assert len(surf.points) > 20 and surf.points.radial.sum() == 0
    # candidates there were (the TIN edges across the valley), and all were left out
    base = make_tin(*contour_vertices(layers, 1e-9))
    v = np.column_stack([np.zeros(50), np.linspace(420, 980, 50)]) - origin
    s, _ = base.locate(v)
    corners = base.vertex_level[base.delaunay.simplices[s]]
    assert np.any([(corners == corners[:, [k]]).sum(axis=1) == 2 for k in range(3)])
    assert not surf.points.bridge.any()


def test_an_asymmetric_ridge_takes_both_sides_slopes():
    """A crest between a gentle side and a steep one: the top ring (z = 500, 50 m from a 600 m
    crest segment) lies 250 m inside the 490 ring on one side and 100 m on the other, so the
    slope continued inward gives r/d = 50/250 from one side and 50/100 from the other. Every
    crest point takes the mean of both, 500 + 10·(0.2 + 0.5)/2 = 503.5 m, whichever of its
    samples is nearest (one side alone would give 502 or 505)."""
    top = stadium(50.0, 300.0, 5.0)
    low = stadium(225.0, 300.0, 5.0) + [0.0, 75.0]
    ours = surface_of([(top, True, 500.0, 0), (low, True, 490.0, 1)])
    xy = ours.points.xy + ours.origin
    crest = (np.abs(xy[:, 0]) < 200.0) & (np.abs(xy[:, 1]) < 1.0)
    assert crest.sum() >= 20
    assert set(np.unique(ours.points.side[crest])) == {1}
    np.testing.assert_allclose(ours.points.z[crest], 503.5, atol=0.15)


def test_a_wide_ridge_top_is_a_plateau_at_the_cap():
    """A mesa ridge: z = min(106, 100 + 0.1·(250 − distance to a 600 m crest segment)), contoured
    at 100 (250 m from the crest) and 90 (350 m). The slope outside (10 m per 100 m) continued
    inward reaches the cap 0.6·Δ = 6 m at 190 m from the crest; SPEC §16's rule gives the crest
    106, and the points on the radii of its empty circles (a third of the way from the contour,
    167 m from the crest) give 106 too, so the whole top within 167 m of the crest is flat at
    106 (with the crest points alone the TIN would slope from the contour to the crest: 2.9 m
    low at 120 m)."""
    parts = [(stadium(250.0, 300.0, 5.0), True, 100.0, 0), (stadium(350.0, 300.0, 5.0), True, 90.0, 1)]
    ours = surface_of(parts)
    y = np.linspace(-240.0, 240.0, 97)
    for x0 in (-150.0, 0.0, 150.0):
        xy = np.column_stack([np.full(len(y), x0), y])
        truth = np.minimum(106.0, 100.0 + 0.1 * (250.0 - np.abs(y)))
        err = np.abs(ours.heights(xy) - truth)
        top = np.abs(y) <= 160.0
        assert err[top].max() < 0.05 * DELTA, err[top].max()
        # between the radial points and the contour the TIN is linear across the bend at 190 m
        assert err.max() < 0.2 * DELTA, err.max()
    assert ours.points.radial.any() and (~ours.points.radial).any()
    # the plateau is made of capped points at one height: no terrace of the contours is left,
    # and the report does not count the plateau as one
    assert ours.report.flat_triangles_after < ours.report.flat_triangles_before
    assert ours.tin.flat.sum() > ours.report.flat_triangles_after


def test_cli_reports_progress_by_levels_unless_quiet(tmp_path, capsys):
    src = write_contours(tmp_path / "hill.geojson", shifted(analytic_contours(300.0, 1)))
    code, err = cli([src, "--elevation-field", "elev", "--resolution", "10", "-o", str(tmp_path / "a.tif")], capsys)
    assert code == 0, err
    assert "levels 4/4, 1,970 vertices" in err      # the last line: every level, its vertices
    code, err = cli([src, "--elevation-field", "elev", "--resolution", "10", "--quiet", "-o", str(tmp_path / "b.tif")],
                    capsys)
    assert code == 0 and err == ""


def test_a_level_whose_vertices_all_belong_to_other_levels_is_named():
    """Four lines on a square's sides (10, 20, 30, 20) sharing their corners: the 30 line's two
    vertices are also the 20 lines' and keep the lower height, so level 30 is not in the TIN;
    the report says so instead of dropping it silently."""
    sq = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]])
    parts = [(sq[[0, 1]], False, 10.0, 0), (sq[[1, 2]], False, 20.0, 1), (sq[[2, 3]], False, 30.0, 2),
             (sq[[3, 0]], False, 20.0, 3)]
    xy, offsets, closed, z, cid, pidx = ring_parts(parts)
    layers, origin = build_layers(xy, offsets, closed, z, cid, pidx)
    surf = build_surface(layers, None, origin)
    lost = [z for z, why in surf.report.skipped_levels if "touching contours" in why]
    assert lost == [30.0]
    assert any(line.startswith("warning: level 30:") for line in surf.report.lines())
    assert np.nanmax(surf.heights(np.array([[50.0, 50.0], [99.0, 99.0]]))) <= 20.0


def test_band_count_works_whole_up_to_its_limit_then_in_bands():
    # hand-counted: 10 vertices in bands of 4 are 3 bands; worked whole up to 20, then bands of 4
    assert band_count(10, 4, None) == 3 and band_count(4, 4, None) == 1
    assert band_count(10, 4, 20) == 1 and band_count(20, 4, 20) == 1 and band_count(21, 4, 20) == 6
    assert band_count(10, None, 20) == 1
    # the defaults: an input as large as Big Tujunga's (620,029 contour vertices) is worked whole
    assert BAND_VERTICES < 620_029 <= WHOLE_VERTICES and band_count(620_029) == 1
    assert band_count(WHOLE_VERTICES + 1) == -(-(WHOLE_VERTICES + 1) // BAND_VERTICES) > 1


def test_bands_give_the_whole_surface_of_a_large_input():
    """An input worked in bands (memory: a band at a time) gives the surface of the whole
    input: three analytic hills in a row, cut into 4 bands across them, agree with the
    unbanded run at 99 % of random points to a millimetre and everywhere to Δ/10, and each hill
    is still exact inside its flat triangles."""
    parts = []
    for k, dy in enumerate((0.0, 900.0, 1800.0)):
        for xy, closed, z, cid in analytic_contours(300.0 if k != 1 else 0.0, 1):
            parts.append((xy + [0.0, dy], closed, z, cid + 10 * k))
    xy, offsets, closed, z, cid, pidx = ring_parts(parts)
    layers, origin = build_layers(xy, offsets, closed, z, cid, pidx)
    whole = build_surface(layers, None, origin)
    n = sum(len(lay.xy) for lay in layers)
    banded = build_surface(layers, None, origin, band_vertices=n // 4 + 1, whole_vertices=None)
    assert whole.bands is None and banded.bands is not None and len(banded.bands) == 4
    assert "worked in 4 bands" in banded.report.lines()[1]
    g = np.random.default_rng(3).uniform([-450, -450], [450, 2250], (20000, 2))
    a, b = whole.heights(g), banded.heights(g)
    assert np.array_equal(np.isnan(a), np.isnan(b))
    ok = ~np.isnan(a)
    d = np.abs(a[ok] - b[ok])
    assert (d < 1e-3).mean() > 0.99 and d.max() < 0.1 * DELTA
    for k, dy in enumerate((0.0, 900.0, 1800.0)):
        top = crest_distance(g - [0.0, dy], 300.0 if k != 1 else 0.0) < INNER - 5
        np.testing.assert_allclose(b[top], true_height(g[top] - [0.0, dy], 300.0 if k != 1 else 0.0, 1), atol=0.05)
    # the grid band by band: the same cells as the heights
    grid = Grid.covering(-450 + origin[0], -450 + origin[1], 450 + origin[0], 2250 + origin[1], 20.0)
    blocks = np.concatenate([blk for _, blk in rasterize(banded, grid, rows=7)])
    h = banded.heights(grid.centres(0, grid.height)).reshape(grid.height, grid.width)
    np.testing.assert_array_equal(blocks, np.where(np.isnan(h), NODATA, h).astype(np.float32))
    inside, flat = flat_cells(banded, grid)
    assert inside == int((~np.isnan(h)).sum()) and inside == flat_cells(whole, grid)[0] and flat >= 0


def test_default_cell_is_a_quarter_of_the_contours_spacing():
    """Rings 40 m apart, densely sampled: the spacing is 40 m (the nearest vertex of another
    level lies across the gap), the cell 10 m; a grid too fine or too coarse for the extent is
    held to 4000 or 250 cells along its longer side."""
    from terrain_skeleton.core.dem.grid import contour_spacing, default_resolution
    t = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
    xy = np.concatenate([np.column_stack([r * np.cos(t), r * np.sin(t)]) for r in (100, 140, 180, 220)])
    z = np.repeat([10.0, 20.0, 30.0, 40.0], len(t))
    spacing = contour_spacing(xy, z)
    assert spacing == pytest.approx(40.0, rel=0.01)
    assert default_resolution(0, 0, 5000, 3000, spacing=spacing) == 10.0
    assert default_resolution(0, 0, 400000, 1000, spacing=spacing) == 100.0     # 4000 cells at most
    assert default_resolution(-220, -220, 220, 220, spacing=spacing) == 2.0     # 250 cells at least
    assert contour_spacing(xy[:2000], z[:2000]) is None                          # one level: no spacing
    assert default_resolution(0, 0, 1000, 500) == 1.0                            # no spacing: 1000 cells


def test_breaklines_keep_their_heights():
    """Structure lines given as breaklines (SPEC §18's valley lines, the hook of SPEC §16): a
    flat valley bottom between two contours of level 10 follows a valley line falling from 8 to
    6 m; every contour vertex keeps its level, every height stays within the band."""
    x = np.linspace(-500.0, 500.0, 101)
    parts = [(np.column_stack([x, np.full_like(x, y)]), False, z, k)
             for k, (y, z) in enumerate([(-150.0, 20.0), (-50.0, 10.0), (50.0, 10.0), (150.0, 20.0)])]
    xy, offsets, closed, z, cid, pidx = ring_parts(parts)
    layers, origin = build_layers(xy, offsets, closed, z, cid, pidx)
    line = np.column_stack([np.linspace(-450.0, 450.0, 4), np.zeros(4)]) - origin
    heights = np.array([8.0, 7.5, 6.5, 6.0])
    surf = build_surface(layers, None, origin, breaklines=[(line, heights)])
    assert surf.report.structure_points >= 4 and "structure lines" in " ".join(surf.report.lines())
    at = np.column_stack([np.linspace(-450.0, 450.0, 19), np.zeros(19)])
    np.testing.assert_allclose(surf.heights(at), np.interp(at[:, 0], line[:, 0] + origin[0], heights), atol=1e-9)
    np.testing.assert_allclose(surf.heights(xy), z[np.repeat(np.arange(len(parts)), np.diff(offsets))], atol=1e-9)
    inner = np.column_stack([np.linspace(-400, 400, 41), np.full(41, 25.0)])
    h = surf.heights(inner)
    assert np.all((h >= 6.0 - 1e-9) & (h <= 10.0 + 1e-9))
    with pytest.raises(InputError, match="structure line 0"):
        build_surface(layers, None, origin, breaklines=[(line, heights[:3])])


def test_points_inserted_into_a_tin_give_the_delaunay_triangulation_of_all():
    """insert_points remakes only the triangles whose circumcircle holds a new point: on random
    points (one Delaunay triangulation) the triangles are qhull's of all the points; on a grid
    (every quad co-circular, points added on its lines and inside) a valid triangulation with the
    heights of qhull's wherever the two agree on the triangle."""
    from scipy.interpolate import LinearNDInterpolator
    from scipy.spatial import Delaunay

    from terrain_skeleton.core.dem.tin import Triangulation, insert_points
    from terrain_skeleton.core.geometry import cross2

    rng = np.random.default_rng(7)
    xy, z = rng.random((3000, 2)) * 100, rng.random(3000)
    new, nz = rng.random((2000, 2)) * 80 + 10, rng.random(2000)
    tin = insert_points(make_tin(xy, z), new, nz)
    assert isinstance(tin.delaunay, Triangulation)            # grown, not made anew
    want = Delaunay(np.concatenate([xy, new])).simplices
    assert {tuple(sorted(t)) for t in tin.delaunay.simplices.tolist()} == {tuple(sorted(t)) for t in want.tolist()}
    # each neighbour holds the edge opposite its corner, and has the triangle as its neighbour there
    s, nb = tin.delaunay.simplices, tin.delaunay.neighbors
    t, j = np.nonzero(nb >= 0)
    o = nb[t, j]
    a, b = s[t, (j + 1) % 3], s[t, (j + 2) % 3]
    holds = (s[o] == a[:, None]).any(axis=1) & (s[o] == b[:, None]).any(axis=1)
    assert (holds & (nb[o] == t[:, None]).any(axis=1)).all()
    assert (nb < 0).sum() == (Delaunay(np.concatenate([xy, new])).neighbors < 0).sum()
    q = rng.random((5000, 2)) * 100
    np.testing.assert_allclose(tin.locate(q)[1], LinearNDInterpolator(np.concatenate([xy, new]),
                                                                       np.concatenate([z, nz]))(q), atol=1e-9)
    # a grid: 60 x 60 vertices, points inside and on its lines
    g = np.stack(np.meshgrid(np.arange(60.0), np.arange(60.0)), -1).reshape(-1, 2)
    base = make_tin(g, 0.5 * g[:, 0], np.zeros(len(g), dtype=np.int64))
    new = np.concatenate([rng.random((300, 2)) * 50 + 5, np.column_stack([np.arange(5, 50) + 0.5, np.full(45, 20.0)])])
    grown = insert_points(base, new, 0.5 * new[:, 0])
    s = grown.delaunay.simplices
    area = 0.5 * np.abs(cross2(grown.xy[s[:, 1]] - grown.xy[s[:, 0]], grown.xy[s[:, 2]] - grown.xy[s[:, 0]]))
    assert abs(area.sum() - 59.0 ** 2) < 1e-6 and (area > 1e-9).all()
    assert len(s) == 2 * len(grown.xy) - 2 - (grown.delaunay.neighbors < 0).sum()   # Euler: of all the points
    assert (grown.vertex_level[len(g):] == -1).all()
    q = rng.random((5000, 2)) * 59
    np.testing.assert_allclose(grown.locate(q)[1], 0.5 * q[:, 0], atol=1e-9)   # a plane stays the plane
