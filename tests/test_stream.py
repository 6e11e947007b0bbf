"""The command line's source reads a file by elevation ranges (core/io/stream.py): the same levels
as the whole read, to the bit, with memory that follows the largest level."""
import os
import tracemalloc

import numpy as np
import pytest

from terrain_skeleton.core import Params, io
from terrain_skeleton.core.io import stream
from terrain_skeleton.core.model import InputError
from terrain_skeleton.core.skeleton.run import run_skeleton
from terrain_skeleton.core.source import ContoursSource

from collect import Collect, assert_same_files, same_tables, signature
from paths import shared_file

HERE = os.path.dirname(__file__)
DEMO = os.path.join(HERE, "..", "data", "baranja_contours_10m.gpkg")


@pytest.fixture
def small_loads(monkeypatch):
    """Batches and loads of a few thousand vertices, so that every file takes many of each."""
    monkeypatch.setattr(stream, "BATCH_VERTICES", 3000)
    monkeypatch.setattr(stream, "LOAD_VERTICES", 2000)


def _assert_same_source(a, b):
    assert np.array_equal(a.elevations, b.elevations)
    assert np.array_equal(a.origin, b.origin)
    assert all(np.array_equal(x, y) for x, y in zip(a.extent, b.extent))
    assert np.array_equal(a.hull, b.hull)
    assert a.report == b.report
    assert a.report.lines() == b.report.lines()
    assert a.crs_wkt == b.crs_wkt and a.metres_per_unit == b.metres_per_unit
    assert list(a.sizes) == list(b.sizes)
    assert len(a) == len(b)
    for i in range(len(a)):
        la, lb = a.level(i), b.level(i)
        assert (la.elevation, la.index) == (lb.elevation, lb.index)
        for f in ("xy", "offsets", "closed", "contour_id", "part_index"):
            assert np.array_equal(getattr(la, f), getattr(lb, f)), (i, f)


def _both(path, **kw):
    a = stream.open_source(path, **kw)
    b = ContoursSource(io.read_contours(path, **kw))
    return a, b


def _write(path, features, crs="EPSG:32633", schema_geom="LineString", field=True, driver="GPKG"):
    import fiona
    schema = {"geometry": schema_geom, "properties": {"elev": "float"} if field else {}}
    with fiona.open(path, "w", driver=driver, crs=crs, schema=schema) as dst:
        for geom, z in features:
            dst.write({"geometry": geom, "properties": {"elev": z} if field else {}})
    return path


def _circle(r, n=60, cx=0.0, cy=0.0, z=None):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pts = np.column_stack([cx + r * np.cos(t), cy + r * np.sin(t)])
    pts = np.vstack([pts, pts[:1]])
    if z is not None:
        pts = np.column_stack([pts, np.full(len(pts), z)])
    return [tuple(p) for p in pts]


def test_demo_streams_and_equals_the_whole_read(small_loads):
    a, b = _both(DEMO, elevation_field="elev")
    assert isinstance(a, stream.StreamSource)
    assert len(a._loads) > 3                         # really read in several ranges
    _assert_same_source(a, b)


@pytest.mark.parametrize("name", [("contours", "baranja_utm34_5m.shp"),
                                  pytest.param(("contours", "jacksboro_utm17_20m.gpkg"), marks=pytest.mark.slow),
                                  ("contours", "olinda_5m_3d.gpkg")])
def test_shared_sets_stream_and_equal_the_whole_read(small_loads, name):
    path = shared_file(*name)
    a, b = _both(path)
    assert isinstance(a, stream.StreamSource)
    _assert_same_source(a, b)


def test_tiny_parts_are_decided_as_by_the_whole_read(tmp_path, small_loads):
    """Parts whose step lengths do not decide it (a ring within the merge tolerance, a line with
    one long and many tiny steps, a 3-vertex ring) are re-read and judged on coordinates."""
    feats = [({"type": "LineString", "coordinates": _circle(1000.0 + 10 * k, cx=5000, cy=5000)}, 100.0 + k)
             for k in range(30)]
    tiny = 1e-9
    feats += [
        ({"type": "LineString",
          "coordinates": [(20.0, 20.0), (20.0 + tiny, 20.0), (20.0, 20.0 + tiny), (20.0, 20.0)]}, 150.0),
        ({"type": "LineString", "coordinates": [(30.0, 30.0), (30.0 + tiny, 30.0), (35.0, 30.0)]}, 151.0),
        ({"type": "LineString", "coordinates": [(40.0, 40.0), (40.0 + tiny, 40.0), (40.0 + 2 * tiny, 40.0)]}, 152.0),
        ({"type": "LineString", "coordinates": [(50.0, 50.0), (60.0, 50.0), (50.0, 50.0 + tiny), (50.0, 50.0)]}, 153.0),
        ({"type": "MultiLineString", "coordinates": [[(70.0, 70.0), (70.0 + tiny, 70.0)],
                                                     [(80.0, 80.0), (90.0, 90.0)]]}, 154.0),
    ]
    path = _write(str(tmp_path / "tiny.gpkg"), feats, schema_geom="Unknown")
    # a layer of unknown geometry type is read whole; the same parts as a MultiLineString layer stream
    assert isinstance(stream.open_source(path), ContoursSource)
    feats = [({"type": "MultiLineString", "coordinates": [g["coordinates"]] if g["type"] == "LineString"
               else g["coordinates"]}, z) for g, z in feats]
    path = _write(str(tmp_path / "tiny_multi.gpkg"), feats, schema_geom="MultiLineString")
    a, b = _both(path)
    assert isinstance(a, stream.StreamSource)
    skipped = dict(b.report.skipped)
    assert skipped.get("lines shorter than the merge tolerance", 0) >= 2
    assert skipped.get("rings shorter than the merge tolerance", 0) >= 1
    _assert_same_source(a, b)


def test_polygon_contours_and_the_band_refusal(tmp_path, small_loads):
    rings = [({"type": "Polygon", "coordinates": [_circle(100.0 + 20 * k, n=40)]}, 10.0 * k) for k in range(12)]
    a, b = _both(_write(str(tmp_path / "poly.gpkg"), rings, schema_geom="Polygon"))
    assert isinstance(a, stream.StreamSource)
    _assert_same_source(a, b)
    # elevation bands: each annulus's outline carries two levels, shared with its neighbours
    bands = [({"type": "Polygon", "coordinates": [_circle(100.0 + 20 * (k + 1), n=40),
                                                  _circle(100.0 + 20 * k, n=40)[::-1]]}, 10.0 * k)
             for k in range(12)]
    path = _write(str(tmp_path / "bands.gpkg"), bands, schema_geom="Polygon")
    with pytest.raises(InputError, match="elevation bands") as whole:
        io.read_contours(path)
    with pytest.raises(InputError, match="elevation bands") as streamed:
        stream.open_source(path)
    assert str(whole.value) == str(streamed.value)


def test_z_geometry_without_a_field_and_a_given_crs(tmp_path, small_loads):
    feats = [({"type": "LineString", "coordinates": _circle(100.0 + 15 * k, z=5.0 * k)}, None) for k in range(20)]
    path = _write(str(tmp_path / "z.gpkg"), feats, schema_geom="3D LineString", field=False, crs=None)
    a, b = _both(path)
    assert isinstance(a, stream.StreamSource)
    _assert_same_source(a, b)
    a, b = _both(path, crs="EPSG:2056")
    assert a.crs_wkt and a.crs_wkt == b.crs_wkt
    _assert_same_source(a, b)


def test_shapefile_streams(tmp_path, small_loads):
    feats = [({"type": "LineString", "coordinates": _circle(100.0 + 15 * k)}, 5.0 * k) for k in range(20)]
    path = _write(str(tmp_path / "c.shp"), feats, driver="ESRI Shapefile")
    a, b = _both(path)
    assert isinstance(a, stream.StreamSource)
    _assert_same_source(a, b)


def test_what_cannot_be_reread_by_id_is_read_whole(tmp_path):
    feats = [({"type": "LineString", "coordinates": _circle(100.0 + 15 * k)}, 5.0 * k) for k in range(5)]
    geojson = _write(str(tmp_path / "c.geojson"), feats, driver="GeoJSON", crs="EPSG:4326")
    assert isinstance(stream.open_source(geojson), ContoursSource)
    assert isinstance(stream.open_source(DEMO, elevation_field="elev", stream=False), ContoursSource)


def test_file_changed_between_the_passes_is_refused(tmp_path, small_loads):
    feats = [({"type": "LineString", "coordinates": _circle(100.0 + 15 * k, n=200)}, 5.0 * k) for k in range(40)]
    path = _write(str(tmp_path / "c.gpkg"), feats)
    src = stream.open_source(path)
    assert isinstance(src, stream.StreamSource)
    # another program rewrites the file meanwhile: every ring loses 19 vertices
    _write(path, [(dict(g, coordinates=g["coordinates"][:-20] + g["coordinates"][:1]), z) for g, z in feats])
    with pytest.raises(InputError, match="changed while it was read"):
        for i in range(len(src)):
            src.level(i)


def test_run_from_the_streaming_source_equals_the_in_memory_run(small_loads):
    a, b = _both(DEMO, elevation_field="elev")
    wa, wb = Collect(), Collect()
    ra = run_skeleton(a, Params(), wa, spheres=True)
    rb = run_skeleton(b, Params(), wb, spheres=True)
    same_tables(signature(wa.tables), signature(wb.tables))
    assert ra.lines() == rb.lines()


def test_cli_file_is_the_whole_read_file(tmp_path, monkeypatch):
    from terrain_skeleton.core.cli import skeleton as cli
    monkeypatch.setattr(stream, "LOAD_VERTICES", 2000)
    a, b = str(tmp_path / "a.gpkg"), str(tmp_path / "b.gpkg")
    assert cli.main([DEMO, "-o", a, "--quiet", "--spheres"]) == 0
    real = stream.open_source
    monkeypatch.setattr(stream, "open_source", lambda *x, **k: real(*x, **dict(k, stream=False)))
    assert cli.main([DEMO, "-o", b, "--quiet", "--spheres"]) == 0
    assert_same_files(a, b)


def test_memory_follows_the_largest_level(tmp_path, monkeypatch):
    """120 levels of 4000 vertices: reading them one after the other through the streaming
    source holds a few levels at a time (numpy's allocations, traced), the whole read all."""
    feats = [({"type": "LineString", "coordinates": _circle(1000.0 + 10 * k, n=4000)}, float(k)) for k in range(120)]
    path = _write(str(tmp_path / "many.gpkg"), feats)
    monkeypatch.setattr(stream, "BATCH_VERTICES", 20_000)
    monkeypatch.setattr(stream, "LOAD_VERTICES", 8_000)

    def peak(make):
        tracemalloc.start()
        src = make()
        for i in range(len(src)):
            src.level(i)
        top = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        return top

    whole = peak(lambda: ContoursSource(io.read_contours(path)))
    streamed = peak(lambda: stream.open_source(path))
    level_bytes = 4000 * 16
    assert whole > 120 * level_bytes                 # the whole read holds every level
    assert streamed < 0.25 * whole, (streamed, whole)


def _rings_at(lon, lat, n_levels=12, scale=1e-4):
    return [({"type": "LineString", "coordinates": [(lon + x * scale, lat + y * scale)
                                                    for x, y in _circle(100.0 + 15 * k)]}, 5.0 * k)
            for k in range(n_levels)]


@pytest.mark.parametrize("lon, lat", [(10.3, 45.2), (179.99, -16.5), (-179.999, 64.1), (300.01, 3.0)])
def test_geographic_input_streams_reprojected(tmp_path, small_loads, lon, lat):
    """Degrees are reprojected to the UTM zone of their centre, also across the antimeridian
    and for longitudes given past 180; the same zone, coordinates and report as the whole read."""
    path = _write(str(tmp_path / "g.gpkg"), _rings_at(lon, lat), crs="EPSG:4326")
    a, b = _both(path)
    assert isinstance(a, stream.StreamSource)
    assert a.reprojected_to == b.reprojected_to and a.reprojected_to.startswith("EPSG:32")
    _assert_same_source(a, b)


def test_geographic_crs_holding_metres(tmp_path, small_loads):
    feats = [({"type": "LineString", "coordinates": _circle(100.0 + 15 * k, cx=5e5, cy=4e6)}, 5.0 * k)
             for k in range(8)]
    a, b = _both(_write(str(tmp_path / "m.gpkg"), feats, crs="EPSG:4326"))
    assert isinstance(a, stream.StreamSource) and a.crs_wkt is None
    assert any("not degrees" in line for line in a.report.lines())
    _assert_same_source(a, b)


def test_degrees_summary_keeps_the_largest_gap():
    """The CRS plan's centre and width of the longitudes from the summary equal those of all
    longitudes, for sets narrower than 359.9 degrees, anywhere on the circle."""
    from terrain_skeleton.core.crs import longitude_span
    rng = np.random.default_rng(7)
    for trial in range(200):
        width = rng.choice([0.01, 0.5, 6.0, 40.0, 200.0, 359.0])
        start = rng.uniform(-540, 540)
        lon = start + rng.uniform(0, width, rng.integers(2, 3000))
        if trial % 3 == 0:                           # clusters with gaps between them
            lon = np.concatenate([lon, lon[:10] + rng.uniform(0, 300)])
        xy = np.column_stack([lon, rng.uniform(-60, 60, len(lon))])
        d = stream.DegreeSummary()
        for part in np.array_split(np.arange(len(xy)), 3):
            if len(part):
                d.add((xy[part], np.array([len(part)]), np.array([False]), np.zeros(1), np.array([trial]),
                       np.zeros(1, np.int64), np.zeros(1, bool)))
        summary = d.summary()
        assert np.array_equal(summary.min(axis=0), xy.min(axis=0))
        assert np.array_equal(summary.max(axis=0), xy.max(axis=0))
        assert longitude_span(summary[:, 0]) == longitude_span(lon), (trial, width, start)


# --- what a new user's trial found ------------------------------------------------------------

def _write_wkt(path, items, geometry_type="LineString", crs="EPSG:32633", driver="GPKG", **options):
    """Features from WKT (shapely) through pyogrio, so that empty members and collections
    can be written; ``items`` are (wkt, elev)."""
    import warnings

    import pyogrio.raw
    import shapely
    geoms = np.array([shapely.to_wkb(shapely.from_wkt(w)) for w, *_ in items], dtype=object)
    elev = np.array([float(z) for _, z, *_ in items])
    with warnings.catch_warnings():          # (a collection in a line layer: GDAL warns)
        warnings.simplefilter("ignore")
        pyogrio.raw.write(path, geoms, [elev], ["elev"], driver=driver, geometry_type=geometry_type,
                          crs=crs, layer="c", **options)
    return path


def _ring_wkt(r, n=40, cx=500000.0, cy=4500000.0):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    p = np.column_stack([cx + r * np.cos(t), cy + r * np.sin(t)])
    return ", ".join(f"{float(x)!r} {float(y)!r}" for x, y in np.vstack([p, p[:1]]))


def _rings_wkt(n=6):
    return [(f"LINESTRING ({_ring_wkt(1000.0 - 120 * i)})", 100.0 + 10 * i) for i in range(n)]


def test_empty_members_number_parts_as_the_rules_pass(tmp_path, small_loads):
    multi = f"MULTILINESTRING (({_ring_wkt(50, cx=500300)}), EMPTY, ({_ring_wkt(40, cx=499700)}))"
    items = _rings_wkt() + [(multi, 140.0)]
    items = [(w if w.startswith("MULTI") else "MULTI" + w.replace("LINESTRING (", "LINESTRING ((") + ")", z)
             for w, z in items]
    a, b = _both(_write_wkt(str(tmp_path / "e.gpkg"), items, "MultiLineString"))
    assert isinstance(a, stream.StreamSource)
    assert dict(b.report.skipped).get("empty parts") == 1
    _assert_same_source(a, b)


def test_a_geometry_collection_is_read_whole(tmp_path, small_loads):
    items = _rings_wkt() + [(f"GEOMETRYCOLLECTION (LINESTRING ({_ring_wkt(30, cx=500200)}))", 140.0)]
    a, b = _both(_write_wkt(str(tmp_path / "gc.gpkg"), items))
    assert isinstance(a, ContoursSource)
    _assert_same_source(a, b)


def test_flatgeobuf_is_read_whole(tmp_path):
    """Without its spatial index a FlatGeobuf is read from its start for every id."""
    path = _write_wkt(str(tmp_path / "c.fgb"), _rings_wkt(), driver="FlatGeobuf")
    assert isinstance(stream.open_source(path), ContoursSource)


def _view(path, select):
    """A GeoPackage view registered as a feature table, as GIS tools make them."""
    import sqlite3
    con = sqlite3.connect(path)
    con.execute(f"CREATE VIEW v AS {select}")
    con.execute("INSERT INTO gpkg_contents (table_name, identifier, data_type, srs_id) "
                "SELECT 'v', 'v', 'features', srs_id FROM gpkg_contents WHERE table_name = 'c'")
    con.execute("INSERT INTO gpkg_geometry_columns (table_name, column_name, geometry_type_name, srs_id, z, m) "
                "SELECT 'v', column_name, geometry_type_name, srs_id, z, m FROM gpkg_geometry_columns "
                "WHERE table_name = 'c'")
    con.commit()
    con.close()
    return path


@pytest.mark.parametrize("select", ["SELECT fid, geom, elev FROM c WHERE elev > 100",
                                    "SELECT 100 - fid AS fid, geom, elev FROM c"])
def test_views_give_the_whole_reads_levels(tmp_path, small_loads, select):
    """Readers of two GDAL versions number a view's features differently: the source checks
    that the ids it reads again are the features it saw, else it reads the file whole."""
    import fiona
    path = str(tmp_path / "views.gpkg")
    feats = [({"type": "LineString", "coordinates": _circle(1000.0 - 120 * k)}, 100.0 + 10 * k) for k in range(6)]
    schema = {"geometry": "LineString", "properties": {"elev": "float"}}
    with fiona.open(path, "w", driver="GPKG", crs="EPSG:32633", schema=schema, layer="c") as dst:
        for geom, z in feats:
            dst.write({"geometry": geom, "properties": {"elev": z}})
    _view(path, select)
    a, b = _both(path, layer="v")
    _assert_same_source(a, b)


def test_large_feature_ids_are_read_whole(tmp_path, small_loads):
    # (no R-tree: its triggers need SpatiaLite functions that Python's sqlite3 lacks)
    path = _write_wkt(str(tmp_path / "big_ids.gpkg"), _rings_wkt(), layer_options={"SPATIAL_INDEX": "NO"})
    import sqlite3
    con = sqlite3.connect(path)
    con.execute("UPDATE c SET fid = fid + 4294967296")
    con.commit()
    con.close()
    a, b = _both(path)
    assert isinstance(a, ContoursSource)
    _assert_same_source(a, b)


@pytest.mark.parametrize("edit", ["elevation", "move", "dbf", "inner"])
def test_a_file_edited_during_the_run_is_refused(tmp_path, small_loads, edit):
    """An elevation changed, a ring moved with the same vertex count, a .dbf removed, one
    vertex moved inside its ring's box after the first pass: one line, never a mixed result."""
    feats = [({"type": "LineString", "coordinates": _circle(1000.0 - 20 * k, n=300)}, 100.0 + 5 * k) for k in range(30)]
    path = _write(str(tmp_path / "live.shp"), feats, driver="ESRI Shapefile")
    src = stream.open_source(path)
    assert isinstance(src, stream.StreamSource) and len(src._loads) > 2
    src.level(0)
    if edit == "dbf":
        os.remove(str(tmp_path / "live.dbf"))
    else:
        import fiona
        with fiona.open(path) as inp:
            rows = [(f.geometry, f.properties["elev"]) for f in inp]
        shift = 5.0 if edit == "move" else 0.0
        rows = [({"type": "LineString", "coordinates": [(x + shift, y) for x, y in g.coordinates]},
                 z + (1.0 if edit == "elevation" else 0.0)) for g, z in rows]
        if edit == "inner":                    # the last ring's 10th vertex, 1 cm inward
            c = list(rows[-1][0]["coordinates"])
            c[10] = (c[10][0] * 0.99999, c[10][1] * 0.99999)
            rows[-1] = ({"type": "LineString", "coordinates": c}, rows[-1][1])
        _write(path, rows, driver="ESRI Shapefile")
    with pytest.raises(InputError, match="changed while it was read"):
        for i in range(len(src)):
            src.level(i)


def test_nearly_collinear_hull_vertices_agree(tmp_path, small_loads):
    """Open lines ending on an all but straight edge (a sag of 1e-6 m over 3 km): qhull keeps
    or drops such vertices depending on the other points; both sources drop them alike."""
    x0, y0 = 500000.0, 4500000.0
    feats = []
    for i in range(60):
        x, sag = x0 + 50.0 * i, 1e-9 * ((i - 30) ** 2 - 900)
        feats.append(({"type": "LineString", "coordinates": [(x, y0 + sag), (x + 10, y0 + 500), (x, y0 + 1000)]},
                      100.0 + 10 * (i % 5)))
    a, b = _both(_write(str(tmp_path / "sag.gpkg"), feats))
    assert isinstance(a, stream.StreamSource)
    _assert_same_source(a, b)


@pytest.mark.parametrize("slash", ["", "/"])
def test_file_geodatabase_with_or_without_a_trailing_slash(tmp_path, small_loads, slash):
    """A File Geodatabase is a folder: named with a trailing slash (as a shell completes it)
    it is the same input."""
    path = _write_wkt(str(tmp_path / "c.gdb"), _rings_wkt(), driver="OpenFileGDB")
    a, b = _both(path + slash)
    assert isinstance(a, stream.StreamSource)
    _assert_same_source(a, b)


def test_a_file_touched_but_not_changed_is_read(tmp_path, small_loads):
    """SQLite writes its journal back into a GeoPackage (another program closing it) and
    changes the file's time, not its data: the run goes on."""
    feats = [({"type": "LineString", "coordinates": _circle(1000.0 - 20 * k, n=300)}, 100.0 + 5 * k) for k in range(30)]
    path = _write(str(tmp_path / "t.gpkg"), feats)
    src = stream.open_source(path)
    assert isinstance(src, stream.StreamSource) and len(src._loads) > 2
    src.level(0)
    os.utime(path, (1e9, 1e9))
    (tmp_path / "t.gpkg-journal").write_bytes(b"")
    b = stream.open_source(path, stream=False)
    for i in range(len(src)):
        assert np.array_equal(src.level(i).xy, b.level(i).xy)


def test_a_geopackage_view_is_read_whole(tmp_path):
    import fiona
    path = str(tmp_path / "v.gpkg")
    schema = {"geometry": "LineString", "properties": {"elev": "float"}}
    with fiona.open(path, "w", driver="GPKG", crs="EPSG:32633", schema=schema, layer="c") as dst:
        for k in range(4):
            dst.write({"geometry": {"type": "LineString", "coordinates": _circle(1000.0 - 120 * k)},
                       "properties": {"elev": 100.0 + 10 * k}})
    _view(path, "SELECT 10 - fid AS fid, geom, elev FROM c")
    assert isinstance(stream.open_source(path, layer="v"), ContoursSource)
    assert isinstance(stream.open_source(path, layer="c"), stream.StreamSource)


def test_geopackage_appends_do_not_wait_for_the_disk_and_the_option_is_restored(tmp_path, monkeypatch):
    """The writer's appends run with OGR_SQLITE_SYNCHRONOUS=OFF (a sync per transaction was
    half of the write), the option is as it was after each, and the file is whole."""
    import pyogrio

    from terrain_skeleton.core.io.output import GeoPackageWriter
    from terrain_skeleton.core.io.tables import Column, Table
    seen = []
    real = pyogrio.write_arrow

    def spy(*args, **kwargs):
        seen.append(pyogrio.get_gdal_config_option("OGR_SQLITE_SYNCHRONOUS"))
        return real(*args, **kwargs)
    monkeypatch.setattr(pyogrio, "write_arrow", spy)
    pyogrio.set_gdal_config_options({"OGR_SQLITE_SYNCHRONOUS": "NORMAL"})
    try:
        path = tmp_path / "out.gpkg"
        k = 30
        coords = np.column_stack([np.arange(k, dtype=float), np.zeros(k), np.ones(k)])
        with GeoPackageWriter(str(path), None, ("spheres",), batch=10) as w:
            for part in range(3):
                w.write(Table("spheres", coords + part, np.arange(k + 1),
                              (Column("radius", np.full(k, 1.0)), Column("layer", np.full(k, part)))))
            assert pyogrio.get_gdal_config_option("OGR_SQLITE_SYNCHRONOUS") == "NORMAL"
        assert seen and set(seen) == {False}            # (pyogrio reads OFF as False)
        assert pyogrio.get_gdal_config_option("OGR_SQLITE_SYNCHRONOUS") == "NORMAL"
        assert pyogrio.read_info(str(path), layer="spheres")["features"] == 3 * k
    finally:
        pyogrio.set_gdal_config_options({"OGR_SQLITE_SYNCHRONOUS": None})
