"""The command line's source reads a file by elevation ranges (core/stream.py): the same levels
as the whole read, to the bit, with memory that follows the largest level."""
import os
import tracemalloc

import numpy as np
import pytest

from terrain_skeleton.core import Params, io, stream
from terrain_skeleton.core.engine import ContoursSource, run_skeleton
from terrain_skeleton.core.model import InputError

from conftest import shared_file
from test_engine import Collect, _assert_same_files, _same, _signature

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
                                  ("contours", "jacksboro_utm17_20m.gpkg"),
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
        ({"type": "LineString", "coordinates": [(20.0, 20.0), (20.0 + tiny, 20.0), (20.0, 20.0 + tiny), (20.0, 20.0)]}, 150.0),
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
    _same(_signature(wa.tables), _signature(wb.tables))
    assert ra.lines() == rb.lines()


def test_cli_file_is_the_whole_read_file(tmp_path, monkeypatch):
    from terrain_skeleton.core import cli
    monkeypatch.setattr(stream, "LOAD_VERTICES", 2000)
    a, b = str(tmp_path / "a.gpkg"), str(tmp_path / "b.gpkg")
    assert cli.main([DEMO, "-o", a, "--quiet", "--spheres"]) == 0
    real = stream.open_source
    monkeypatch.setattr(stream, "open_source", lambda *x, **k: real(*x, **dict(k, stream=False)))
    assert cli.main([DEMO, "-o", b, "--quiet", "--spheres"]) == 0
    _assert_same_files(a, b)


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
        d = stream._Degrees()
        for part in np.array_split(np.arange(len(xy)), 3):
            if len(part):
                d.add((xy[part], np.array([len(part)]), np.array([False]), np.zeros(1), np.array([trial]),
                       np.zeros(1, np.int64), np.zeros(1, bool)))
        summary = d.summary()
        assert np.array_equal(summary.min(axis=0), xy.min(axis=0))
        assert np.array_equal(summary.max(axis=0), xy.max(axis=0))
        assert longitude_span(summary[:, 0]) == longitude_span(lon), (trial, width, start)
