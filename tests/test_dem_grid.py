"""The DEM's grid from ``--like``: a CRS written another way is the same CRS, a grid in degrees
is worked in metres and written as asked (SPEC §16, README "DEM from contours")."""
import json

import numpy as np
import pytest

from terrain_skeleton.core.cli.dem import main
from terrain_skeleton.core.io import raster
from terrain_skeleton.core.model import NODATA

rasterio = pytest.importorskip("rasterio")
pyproj = pytest.importorskip("pyproj")

#: a cone: height 600 at (X0, Y0), falling 1 m every 10 m; contour rings every 100 m from 50 m to 350 m
X0, Y0 = 500_000.0, 5_000_000.0
LAEA = "+proj=laea +lat_0=52 +lon_0=10 +x_0=4321000 +y_0=3210000 +ellps=GRS80 +units=m +no_defs"


def cone(xy, x0=X0, y0=Y0):
    return 600.0 - np.hypot(xy[:, 0] - x0, xy[:, 1] - y0) / 10.0


def write_cone(path, crs, x0=X0, y0=Y0, to_crs=None):
    """Contour rings of :func:`cone` around (x0, y0), written with ``crs`` (coordinates carried
    by ``to_crs`` when given: the same rings in another CRS)."""
    feats = []
    for r in range(50, 401, 100):
        t = np.linspace(0, 2 * np.pi, 200)
        xy = np.column_stack([x0 + r * np.cos(t), y0 + r * np.sin(t)])
        xy[-1] = xy[0]
        if to_crs is not None:
            xy = to_crs(xy)
        feats.append({"type": "Feature", "properties": {"elev": 600.0 - r / 10.0},
                      "geometry": {"type": "LineString", "coordinates": xy.tolist()}})
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats,
                                "crs": {"type": "name", "properties": {"name": crs}}}))
    return str(path)


def write_like(path, crs, transform, width, height):
    with rasterio.open(path, "w", driver="GTiff", width=width, height=height, count=1, dtype="uint8", crs=crs,
                       transform=transform) as dst:
        dst.write(np.zeros((1, height, width), dtype=np.uint8))
    return str(path)


def run(args, capsys):
    code = main(args)
    return code, capsys.readouterr().err


def centres(t, shape):
    rows, cols = np.indices(shape)
    return np.column_stack([(t.c + (cols + 0.5) * t.a).ravel(), (t.f + (rows + 0.5) * t.e).ravel()])


def test_same_crs_by_what_it_does():
    at = np.array([[4321000.0, 3210000.0], [4400000.0, 3300000.0]])
    epsg = pyproj.CRS.from_epsg(3035)
    renamed = epsg.to_wkt().replace("ETRS89-extended / LAEA Europe", "LAEA of a county survey", 1)
    assert raster.same_crs("EPSG:3035", LAEA, at=at)
    assert raster.same_crs(epsg.to_wkt(), renamed, at=at)
    assert raster.same_crs(LAEA, epsg.to_wkt("WKT1_GDAL"), at=at)
    # another false easting is another CRS, however alike the rest
    assert not raster.same_crs("EPSG:3035", LAEA.replace("+x_0=4321000", "+x_0=4321001"), at=at)
    assert not raster.same_crs("EPSG:32633", "EPSG:32634", at=np.array([[X0, Y0]]))
    assert not raster.same_crs("EPSG:4326", "EPSG:32633", at=np.array([[15.0, 45.0]]))
    assert raster.same_crs(None, None) and not raster.same_crs("EPSG:4326", None)


def test_like_in_a_proj_string_of_the_contours_crs(tmp_path, capsys):
    """Contours in EPSG:3035, the grid raster's CRS the same LAEA as a PROJ string: accepted,
    the DEM on that grid."""
    src = write_cone(tmp_path / "cone.geojson", "EPSG:3035", 4321000.0, 3210000.0)
    t = rasterio.transform.from_origin(4321000.0 - 300, 3210000.0 + 300, 10.0, 10.0)
    like = write_like(tmp_path / "like.tif", pyproj.CRS.from_proj4(LAEA).to_wkt(), t, 60, 60)
    with rasterio.open(like) as r:
        assert r.crs.to_epsg() is None                     # written without its EPSG code
    out = tmp_path / "dem.tif"
    code, err = run([src, "--elevation-field", "elev", "--like", like, "-o", str(out)], capsys)
    assert code == 0, err
    with rasterio.open(out) as r:
        assert r.transform == t and r.shape == (60, 60)
        a = r.read(1)
    xy = centres(t, a.shape)
    h = a.ravel()
    ok = h != NODATA
    assert ok.mean() > 0.6
    np.testing.assert_allclose(h[ok], cone(xy, 4321000.0, 3210000.0)[ok], atol=3.0)


def test_like_in_another_projected_crs_names_both(tmp_path, capsys):
    src = write_cone(tmp_path / "cone.geojson", "EPSG:32633")
    like = write_like(tmp_path / "like.tif", "EPSG:32634", rasterio.transform.from_origin(0, 0, 1, 1), 4, 4)
    code, err = run([src, "--elevation-field", "elev", "--like", like, "-o", str(tmp_path / "d.tif")], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "UTM zone 34N (EPSG:32634)" in err and "UTM zone 33N (EPSG:32633)" in err and "differs" in err
    assert not (tmp_path / "d.tif").exists()


def test_like_in_degrees_for_contours_in_metres(tmp_path, capsys):
    """An SRTM-like grid in EPSG:4326 over contours in UTM 33N: each cell gets the cone's height
    where its centre lies, the DEM written in the grid's CRS."""
    src = write_cone(tmp_path / "cone.geojson", "EPSG:32633")
    to_geo = raster.transformer("EPSG:32633", "EPSG:4326")
    lon, lat = to_geo(np.array([[X0, Y0]]))[0]
    res = 1.0 / 3600.0                                       # one arc-second
    t = rasterio.transform.from_origin(lon - 20 * res, lat + 15 * res, res, res)
    like = write_like(tmp_path / "srtm.tif", "EPSG:4326", t, 40, 30)
    out = tmp_path / "dem.tif"
    code, err = run([src, "--elevation-field", "elev", "--like", like, "-o", str(out)], capsys)
    assert code == 0, err
    assert "in degrees" in err
    with rasterio.open(out) as r:
        assert r.crs.to_epsg() == 4326 and r.transform == t and r.shape == (30, 40)
        a = r.read(1).ravel()
    utm = raster.transformer("EPSG:4326", "EPSG:32633")(centres(t, (30, 40)))
    ok = a != NODATA
    inside = np.hypot(utm[:, 0] - X0, utm[:, 1] - Y0) < 340
    assert np.all(ok[inside]) and not ok[np.hypot(utm[:, 0] - X0, utm[:, 1] - Y0) > 360].any()
    np.testing.assert_allclose(a[inside], cone(utm[inside]), atol=3.0)
    # the same cells as the DEM worked on a metre grid and read at those centres
    metres = tmp_path / "metres.tif"
    code, err = run([src, "--elevation-field", "elev", "--resolution", "1", "-o", str(metres)], capsys)
    assert code == 0, err
    with rasterio.open(metres) as r:
        m, mt = r.read(1), r.transform
    col = np.floor((utm[inside, 0] - mt.c) / mt.a).astype(int)
    row = np.floor((utm[inside, 1] - mt.f) / mt.e).astype(int)
    np.testing.assert_allclose(a[inside], m[row, col], atol=0.2)


def test_like_in_degrees_for_geographic_contours(tmp_path, capsys):
    """Contours in degrees go to their UTM zone; a grid in degrees is written as asked."""
    to_geo = raster.transformer("EPSG:32633", "EPSG:4326")
    src = write_cone(tmp_path / "cone.geojson", "EPSG:4326", to_crs=to_geo)
    lon, lat = to_geo(np.array([[X0, Y0]]))[0]
    res = 1.0 / 3600.0
    t = rasterio.transform.from_origin(lon - 20 * res, lat + 15 * res, res, res)
    like = write_like(tmp_path / "srtm.tif", "EPSG:4326", t, 40, 30)
    out = tmp_path / "dem.tif"
    code, err = run([src, "--elevation-field", "elev", "--like", like, "-o", str(out)], capsys)
    assert code == 0, err
    assert "EPSG:32633" in err
    with rasterio.open(out) as r:
        assert r.crs.to_epsg() == 4326 and r.transform == t
        a = r.read(1).ravel()
    utm = raster.transformer("EPSG:4326", "EPSG:32633")(centres(t, (30, 40)))
    inside = np.hypot(utm[:, 0] - X0, utm[:, 1] - Y0) < 340
    np.testing.assert_allclose(a[inside], cone(utm[inside]), atol=3.0)


def test_like_in_degrees_beside_the_contours_is_refused(tmp_path, capsys):
    src = write_cone(tmp_path / "cone.geojson", "EPSG:32633")
    like = write_like(tmp_path / "srtm.tif", "EPSG:4326", rasterio.transform.from_origin(40.0, 10.0, 0.001, 0.001),
                      10, 10)
    code, err = run([src, "--elevation-field", "elev", "--like", like, "-o", str(tmp_path / "d.tif")], capsys)
    assert code == 2 and "lies outside the contours" in err and len(err.strip().splitlines()) == 1, err


def test_like_read_with_another_proj_database(tmp_path):
    """GDAL reading the grid raster with another PROJ's database (PROJ_DATA pointing at it, as
    where QGIS and pip's GDAL live side by side) names the CRS its way: still the same CRS."""
    import os
    import subprocess
    import sys

    other = next((d for d in ("/usr/share/proj", "/usr/local/share/proj")
                  if os.path.exists(os.path.join(d, "proj.db"))), None)
    if other is None:
        pytest.skip("no second PROJ database on this machine")
    src = write_cone(tmp_path / "cone.geojson", "EPSG:3035", 4321000.0, 3210000.0)
    t = rasterio.transform.from_origin(4321000.0 - 300, 3210000.0 + 300, 10.0, 10.0)
    like = write_like(tmp_path / "like.tif", "EPSG:3035", t, 60, 60)
    out = tmp_path / "dem.tif"
    env = dict(os.environ, PROJ_DATA=other, PROJ_LIB=other)
    proc = subprocess.run([sys.executable, "-m", "terrain_skeleton.core.cli.dem", src, "--elevation-field", "elev",
                           "--like", like, "-o", str(out), "--quiet"], env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    with rasterio.open(out) as r:
        assert r.transform == t


def test_grid_in_degrees_over_bands(tmp_path):
    """A large input is worked in bands; a grid in degrees crosses them row by row: the same
    heights as the surface worked whole, at each cell's centre."""
    from terrain_skeleton.core import build_layers
    from terrain_skeleton.core.dem.grid import rasterize
    from terrain_skeleton.core.dem.surface import build_surface
    from terrain_skeleton.core.model import Grid

    from shapes import ring_parts

    parts = []
    for k, r in enumerate(range(50, 401, 50)):
        t = np.linspace(0, 2 * np.pi, 300, endpoint=False)
        parts.append((np.column_stack([X0 + r * np.cos(t), Y0 + r * np.sin(t)]), True, 600.0 - r / 10.0, k))
    xy, offsets, closed, z, cid, pidx = ring_parts(parts)
    layers, origin = build_layers(xy, offsets, closed, z, cid, pidx)
    whole = build_surface(layers, None, origin)
    banded = build_surface(layers, None, origin, band_vertices=600, whole_vertices=None)
    assert banded.bands is not None and len(banded.bands) >= 3
    to_geo = raster.transformer("EPSG:32633", "EPSG:4326")
    lon, lat = to_geo(np.array([[X0, Y0]]))[0]
    res = 1.0 / 3600.0
    grid = Grid(lon - 20 * res, lat + 15 * res, res, res, 40, 30)
    to_utm = raster.transformer("EPSG:4326", "EPSG:32633")
    a = np.concatenate([b for _, b in rasterize(banded, grid, rows=4, to_work=to_utm)])
    b = np.concatenate([b for _, b in rasterize(whole, grid, rows=30, to_work=to_utm)])
    same = (a == b)
    assert (a != NODATA).mean() > 0.5 and same.mean() > 0.99
    ok = (a != NODATA) & (b != NODATA)
    np.testing.assert_allclose(a[ok], b[ok], atol=1.0)
