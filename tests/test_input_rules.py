"""Input rules shared by both doors (core/contours.py): what is taken, skipped or refused."""
import os

import numpy as np
import pyogrio.raw
import pytest

from terrain_skeleton.core.contours import guess_elevation_field

from collect import assert_same_files


@pytest.mark.parametrize("fields, expected", [
    (["fid", "ELEV"], "ELEV"),                      # gdal_contour's field
    (["id", "Elevation"], "Elevation"),
    (["Hoehe", "area"], "Hoehe"),
    (["fid", "z"], "z"),
    (["level", "elev"], "elev"),                     # elev is preferred over level
    (["CONTOUR"], "CONTOUR"),
    (["fid", "id", "area"], None),                   # nothing named like an elevation
    (["fid"], None),                                 # fid is never a candidate
    (["elev", "ELEV"], None),                        # ambiguous: refuse to guess
    ([], None),
    (["elevation_m"], None),                         # only whole names
])
def test_guess_elevation_field(fields, expected):
    assert guess_elevation_field(fields) == expected


def _write(path, rows, schema_props, geometry="LineString", crs="EPSG:32633", driver="GPKG"):
    """Write features (geometry dict, properties) with fiona."""
    import fiona
    schema = {"geometry": geometry, "properties": schema_props}
    with fiona.open(path, "w", driver=driver, schema=schema, crs=crs) as dst:
        for geom, props in rows:
            dst.write({"geometry": geom, "properties": props})
    return str(path)


def _ring(cx, cy, r, n=24):
    import numpy as np
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pts = np.column_stack([cx + r * np.cos(t), cy + r * 0.6 * np.sin(t)])
    return [tuple(p) for p in np.vstack([pts, pts[:1]])]


def test_cli_chooses_the_elevation_field_by_its_name(tmp_path, capsys):
    from terrain_skeleton.core.cli.skeleton import main
    rows = [({"type": "LineString", "coordinates": _ring(500000, 5000000, r)}, {"fid_": i, "ELEV": z})
            for i, (r, z) in enumerate([(300, 100.0), (200, 110.0), (100, 120.0)])]
    src = _write(tmp_path / "c.gpkg", rows, {"fid_": "int", "ELEV": "float"})
    code = main([src, "-o", str(tmp_path / "o.gpkg")])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "elevation field 'ELEV' (chosen by its name)" in err
    assert "on 3 levels" in err
    # no field named like an elevation: refused as before, naming the numeric fields
    rows = [(g, {"height_m": p["ELEV"]}) for g, p in rows]
    src = _write(tmp_path / "d.gpkg", rows, {"height_m": "float"})
    code = main([src, "-o", str(tmp_path / "p.gpkg")])
    err = capsys.readouterr().err
    assert code == 2 and "height_m" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("driver, name", [("GPKG", "t.gpkg"), ("ESRI Shapefile", "t.shp"),
                                          ("GeoJSON", "t.geojson")])
def test_a_text_field_holding_numbers_is_named_and_reads_when_given(tmp_path, capsys, driver, name):
    """The only elevations are text ("120"): the refusal names that text field and how to give
    it (not only "no numeric field"); given, it reads as the same numbers as a real field."""
    from terrain_skeleton.core.cli.skeleton import main
    shapes = [({"type": "LineString", "coordinates": _ring(500000, 5000000, r)}, z)
              for r, z in [(300, 100.0), (200, 110.0), (100, 120.5)]]
    rows = [(g, {"name": f"ring {i}", "elev": f"{z:g}"}) for i, (g, z) in enumerate(shapes)]
    src = _write(tmp_path / name, rows, {"name": "str", "elev": "str"}, driver=driver)
    code = main([src, "-o", str(tmp_path / "o.gpkg")])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert err.strip().endswith("has no Z values and no elevation field was chosen (it has no numeric field; "
                                "text fields holding numbers: elev; name one: --elevation-field elev)"), err
    code = main([src, "-o", str(tmp_path / "o.gpkg"), "--elevation-field", "hoehe"])
    err = capsys.readouterr().err
    assert code == 2 and err.strip().endswith("no field 'hoehe' (it has no numeric field; text fields holding "
                                              "numbers: elev; name one: --elevation-field elev)"), err
    code = main([src, "-o", str(tmp_path / "o.gpkg"), "--elevation-field", "elev", "--no-structure-lines"])
    err = capsys.readouterr().err
    assert code == 0 and "on 3 levels" in err, err
    real = _write(tmp_path / ("real" + os.path.splitext(name)[1]),
                  [(g, {"name": "", "elev": z}) for g, z in shapes], {"name": "str", "elev": "float"}, driver=driver)
    assert main([real, "-o", str(tmp_path / "r.gpkg"), "--elevation-field", "elev", "--no-structure-lines"]) == 0
    capsys.readouterr()
    assert_same_files(str(tmp_path / "o.gpkg"), str(tmp_path / "r.gpkg"))
    _, _, _, (elevation,) = pyogrio.raw.read(str(tmp_path / "o.gpkg"), layer="crust", columns=["elevation"],
                                             read_geometry=False)
    assert sorted(elevation) == [100.0, 110.0, 120.5]


# --------------------------------------------------------------------------------------------
# the CRS plan (core/crs.py), with truths worked out by hand

from terrain_skeleton.core.crs import CrsInfo, is_undefined, longitude_span, plan_crs, utm_epsg, wkt_linear_unit  # noqa: E402
from terrain_skeleton.core.model import InputError  # noqa: E402

WGS84 = CrsInfo("GEOGCS[\"WGS 84\"]", "WGS 84", geographic=True, metres_per_unit=float("nan"), unit="degree")


@pytest.mark.parametrize("lon, centre, width", [
    ([10.0, 12.0], 11.0, 2.0),
    ([179.0, -179.0], 180.0, 2.0),                      # across the antimeridian: 2 degrees wide
    ([179.5, 179.9, -179.9, -179.2], -179.85, 1.3),
    ([-10.0, 10.0], 0.0, 20.0),
])
def test_longitude_span_wraps(lon, centre, width):
    c, w = longitude_span(lon)
    assert w == pytest.approx(width)
    assert (c - centre + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=1e-9)


def test_antimeridian_goes_to_zone_60_or_1_not_30():
    lon = np.array([179.6, 179.9, -179.95, -179.7])
    xy = np.column_stack([lon, np.full(4, -17.0)])     # Fiji, southern hemisphere
    plan = plan_crs(WGS84, xy, "fiji")
    assert plan.reproject and plan.target_epsg in (32760, 32701)
    assert plan.warning is None                         # 0.75 degrees wide, no "spans 360"
    assert utm_epsg(180.0, 10.0) == 32601 and utm_epsg(179.99, 10.0) == 32660
    assert utm_epsg(-180.0, -1.0) == 32701 and utm_epsg(540.0, 1.0) == 32601


def test_crs_less_degrees_are_refused_with_a_hint():
    xy = np.array([[16.60, 45.75], [16.70, 45.80]])
    with pytest.raises(InputError, match="look like degrees.*--crs"):
        plan_crs(None, xy, "baranja.xyz")
    plan = plan_crs(None, xy * 1e4, "local.xyz")         # beyond degrees: metres, no CRS
    assert plan.output == "none" and plan.metres_per_unit == 1.0


def test_geographic_crs_holding_metres_keeps_the_coordinates():
    plan = plan_crs(WGS84, np.array([[640000.0, 5070000.0], [641000.0, 5071000.0]]), "m.geojson")
    assert plan.output == "none" and "not degrees" in plan.warning


def test_feet_crs_converts_the_svo():
    feet = CrsInfo("PROJCS[...]", "NAD83 / Florida East (ftUS)", False, 1200 / 3937, "US survey foot")
    plan = plan_crs(feet, np.array([[0.0, 0.0], [1.0, 1.0]]), "f")
    assert plan.output == "source" and plan.metres_per_unit == pytest.approx(0.3048006096)
    assert "US survey foot" in plan.message


def test_undefined_geopackage_srs_is_no_crs():
    assert is_undefined(None) and is_undefined("")
    assert is_undefined('GEOGCS["Undefined geographic SRS",DATUM["unknown",SPHEROID["unknown",6378137,0]]]')
    assert is_undefined('LOCAL_CS["Undefined SRS",LOCAL_DATUM["unknown",32767]]')
    assert not is_undefined('GEOGCS["WGS 84",DATUM["WGS_1984"]]')


def test_wkt_linear_unit():
    wkt = ('PROJCS["NAD83 / Florida East (ftUS)",GEOGCS["NAD83",UNIT["degree",0.0174532925199433]],'
           'UNIT["US survey foot",0.304800609601219],AXIS["Easting",EAST]]')
    assert wkt_linear_unit(wkt) == ("US survey foot", 0.304800609601219)
    assert wkt_linear_unit('GEOGCS["WGS 84",UNIT["degree",0.0174532925199433]]') is None


# --------------------------------------------------------------------------------------------
# the CRS plan through the command line

def _xyz(path, rows, sep=" "):
    path.write_text("\n".join(sep.join(r) for r in rows) + "\n")
    return str(path)


def _cone_points(cx, cy, scale):
    """Points on three circles of a cone (x y z), radius in units of ``scale``."""
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    rows = []
    for r, z in ((3.0, 100.0), (2.0, 110.0), (1.0, 120.0)):
        for a in t:
            rows.append((f"{cx + scale * r * np.cos(a):.10f}", f"{cy + scale * r * np.sin(a):.10f}", f"{z:g}"))
    return rows


def test_cli_refuses_crs_less_degrees_and_takes_crs(tmp_path, capsys):
    from terrain_skeleton.core.cli.skeleton import main
    src = _xyz(tmp_path / "deg.xyz", _cone_points(16.65, 45.77, 0.003))
    assert main([src, "-o", str(tmp_path / "o.gpkg")]) == 2
    err = capsys.readouterr().err
    assert "look like degrees" in err and "--crs" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o.gpkg").exists()
    assert main([src, "-o", str(tmp_path / "o.gpkg"), "--crs", "EPSG:4326"]) == 0
    err = capsys.readouterr().err
    assert "reprojected to WGS 84 / UTM zone 33N (EPSG:32633)" in err      # 15 to 21 degrees east
    import pyogrio
    from pyproj import CRS
    assert CRS.from_user_input(pyogrio.read_info(str(tmp_path / "o.gpkg"), layer="crust")["crs"]).to_epsg() == 32633
    assert main([src, "-o", str(tmp_path / "p.gpkg"), "--crs", "nonsense"]) == 2
    assert "--crs 'nonsense'" in capsys.readouterr().err


def test_cli_antimeridian_points_go_to_zone_60_or_1(tmp_path, capsys):
    from terrain_skeleton.core.cli.skeleton import main
    rows = [((float(x) + 180.0) % 360.0 - 180.0, y, z) for x, y, z in
            (r for r in _cone_points(180.0, -17.0, 0.003))]
    src = _xyz(tmp_path / "fiji.xyz", [(f"{x:.10f}", y, z) for x, y, z in rows])
    from pyproj import CRS
    (tmp_path / "fiji.prj").write_text(CRS.from_epsg(4326).to_wkt("WKT1_ESRI"))
    assert main([src, "-o", str(tmp_path / "o.gpkg")]) == 0
    err = capsys.readouterr().err
    assert ("EPSG:32760" in err or "EPSG:32701" in err) and "spans" not in err, err


# --------------------------------------------------------------------------------------------
# x y z text files

def test_xyz_decimal_commas_are_refused_with_the_line_number(tmp_path, capsys):
    from terrain_skeleton.core.cli.skeleton import main
    rows = [r for r in _cone_points(502000.0, 5000000.0, 30.0)]
    text = ["# x y z"] + [" ".join(r) for r in rows]
    text[5] = "502000,00 5000000,00 100,0"
    src = tmp_path / "pts.xyz"
    src.write_text("\n".join(text) + "\n")
    assert main([str(src), "-o", str(tmp_path / "o.gpkg")]) == 2
    err = capsys.readouterr().err
    assert "line 6" in err and "decimal commas" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o.gpkg").exists()


@pytest.mark.parametrize("sep", [",", ", ", ";", "\t", "  "])
def test_xyz_separators_read_the_same_points(tmp_path, sep):
    from terrain_skeleton.core.io.vector import read_xyz
    rows = _cone_points(502000.0, 5000000.0, 30.0)
    c = read_xyz(_xyz(tmp_path / "p.xyz", rows, sep))
    expected = np.array(rows, dtype=float)
    assert np.array_equal(c.xy, expected[:, :2]) and np.array_equal(c.elevation, expected[:, 2])


# --------------------------------------------------------------------------------------------
# files: read errors, names, degenerate lines, one Z per feature

def _rings_rows(n=8, cx=500000.0, cy=5000000.0, size=400.0):
    """n nested ellipses, 10 m apart in elevation, the outer one ``size`` m wide."""
    return [({"type": "LineString", "coordinates": _ring(cx, cy, size * (1 - 0.1 * k))}, {"elev": 100.0 + 10 * k})
            for k in range(n)]


def test_truncated_dbf_is_an_error_not_a_silent_loss(tmp_path, capsys):
    import os

    from terrain_skeleton.core.cli.skeleton import main
    src = _write(tmp_path / "c.shp", _rings_rows(8), {"elev": "float"}, driver="ESRI Shapefile")
    dbf = tmp_path / "c.dbf"
    os.truncate(dbf, os.path.getsize(dbf) - 2 * 12 - 3)     # the last two records and a bit
    assert main([src, "-o", str(tmp_path / "o.gpkg")]) == 2
    err = capsys.readouterr().err
    assert "read errors" in err and "of 8 features read" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o.gpkg").exists()


def test_input_name_with_non_utf8_bytes(tmp_path, capsys):
    import os

    from terrain_skeleton.core.cli.skeleton import main
    folder = os.fsencode(str(tmp_path))
    _write(tmp_path / "plain.shp", _rings_rows(4), {"elev": "float"}, driver="ESRI Shapefile")
    for ext in (b".shp", b".shx", b".dbf", b".prj", b".cpg"):
        if os.path.exists(folder + b"/plain" + ext):
            os.rename(folder + b"/plain" + ext, folder + b"/h\xf6he" + ext)   # latin-1 name
    name = os.fsdecode(folder + b"/h\xf6he.shp")
    out = str(tmp_path / "o.gpkg")
    assert main([name, "-o", out]) == 0, capsys.readouterr().err
    err = capsys.readouterr().err
    assert "read 4 contour parts" in err
    import pyogrio
    assert pyogrio.read_info(out, layer="crust")["features"] == 4


def test_lines_shorter_than_the_merge_tolerance_are_skipped_and_counted(tmp_path, capsys):
    from terrain_skeleton.core.cli.skeleton import main
    rows = _rings_rows(3, size=4000.0)          # a data diagonal of 9 km: tolerance 9e-6 m
    x0, y0 = 500000.0, 5000000.0
    # a 2-vertex line 1e-8 m long and a closed ring 1.7e-5 m long (gdal_contour makes those)
    tiny = [(x0 + 10 + 1e-8 * k, y0) for k in range(2)]
    t = np.linspace(0, 2 * np.pi, 6)
    ring = [(x0 + 50 + 2.7e-6 * np.cos(a), y0 + 2.7e-6 * np.sin(a)) for a in t]
    rows += [({"type": "LineString", "coordinates": tiny}, {"elev": 110.0}),
             ({"type": "LineString", "coordinates": ring}, {"elev": 110.0})]
    src = _write(tmp_path / "c.gpkg", rows, {"elev": "float"})
    out = str(tmp_path / "o.gpkg")
    assert main([src, "-o", out, "--elevation-field", "elev"]) == 0, capsys.readouterr().err
    err = capsys.readouterr().err
    assert "skipped 1 lines shorter than the merge tolerance" in err
    assert "skipped 1 rings shorter than the merge tolerance" in err
    import pyogrio
    import shapely
    _, _, wkb, _ = pyogrio.raw.read(out, layer="crust")
    assert len(wkb) == 3 and (shapely.get_num_points(shapely.from_wkb(wkb)) >= 3).all()


def test_one_z_per_feature(tmp_path, capsys):
    from terrain_skeleton.core.cli.skeleton import main
    a, b = _ring(500000, 5000000, 300), _ring(500000, 5000000, 200)
    src = _write(tmp_path / "m.gpkg", [({"type": "MultiLineString", "coordinates": [
        [(x, y, 10.0) for x, y in a], [(x, y, 20.0) for x, y in b]]}, {})], {}, geometry="3D MultiLineString")
    assert main([src, "-o", str(tmp_path / "o.gpkg")]) == 2
    err = capsys.readouterr().err
    assert "parts lie at different Z" in err and "one Z per feature" in err


def test_coordinates_beyond_any_map_are_refused(tmp_path, capsys):
    from terrain_skeleton.core.cli.skeleton import main
    rows = [({"type": "LineString", "coordinates": [(x * 1e300, y * 1e300) for x, y in _ring(1, 1, r)]},
             {"elev": z}) for r, z in ((0.5, 1.0), (0.3, 2.0))]
    src = _write(tmp_path / "huge.gpkg", rows, {"elev": "float"})
    assert main([src, "-o", str(tmp_path / "o.gpkg")]) == 2
    err = capsys.readouterr().err
    assert "beyond any map" in err and len(err.strip().splitlines()) == 1 and "internal" not in err


def test_level_source_from_a_file_gives_the_levels_in_local_coordinates():
    import os

    import pyogrio.raw
    import shapely

    from terrain_skeleton.core.io.stream import open_source

    from paths import ROOT
    demo = os.path.join(ROOT, "data", "baranja_contours_10m.gpkg")
    src = open_source(demo, elevation_field="elev")
    _, _, wkb, (elev,) = pyogrio.raw.read(demo, columns=["elev"])
    levels = np.unique(elev)
    assert np.array_equal(src.elevations, levels) and len(src) == len(levels)
    assert src.report.levels == len(levels) and src.report.field == "elev"
    # world = local + origin: every vertex of the file is a vertex of its level
    world = shapely.get_coordinates(shapely.from_wkb(wkb))
    # (a ring's repeated closing vertex is not kept)
    got = np.concatenate([src.level(i).xy for i in range(len(src))]) + src.origin
    got, world_u = np.unique(np.round(got, 6), axis=0), np.unique(np.round(world, 6), axis=0)
    assert got.shape == world_u.shape and np.allclose(got, world_u, atol=1e-6)
    lo, hi = src.extent
    assert np.allclose(lo + src.origin, world.min(axis=0)) and np.allclose(hi + src.origin, world.max(axis=0))
    for i in (0, len(src) - 1):
        assert src.level(i).elevation == levels[i]


def test_geojson_property_of_mixed_types_does_not_stop_the_read(tmp_path, capsys):
    """A property holding numbers in some features and text in others (GDAL types it JSON)
    is not the elevation: the file reads as the same file without it."""
    import json

    from terrain_skeleton.core.io.vector import read_contours

    def doc(names):
        feats = [{"type": "Feature", "geometry": {"type": "LineString", "coordinates": _ring(5e5, 5e6, r)},
                  "properties": {"elev": z, **({"name": n} if names else {})}}
                 for (r, z), n in zip(((300, 10), (200, 20), (100, 30)), (1, "abc", "x y"))]
        return json.dumps({"type": "FeatureCollection", "features": feats,
                           "crs": {"type": "name", "properties": {"name": "EPSG:32633"}}})
    (tmp_path / "mixed.geojson").write_text(doc(True))
    (tmp_path / "clean.geojson").write_text(doc(False))
    a = read_contours(str(tmp_path / "mixed.geojson"), elevation_field="elev")
    b = read_contours(str(tmp_path / "clean.geojson"), elevation_field="elev")
    assert np.array_equal(a.xy, b.xy) and np.array_equal(a.elevation, b.elevation)
    assert np.array_equal(a.contour_id, b.contour_id) and np.array_equal(a.closed, b.closed)


def test_shapefile_whose_cpg_lies_is_one_line(tmp_path, capsys):
    """A .cpg saying UTF-8 over field names written in Latin-1 (a German 'Höhe'): one line
    naming the file and the .cpg, exit 2, not an internal error."""
    import fiona

    from terrain_skeleton.core.cli.skeleton import main
    path = tmp_path / "hoehe.shp"
    t = np.linspace(0, 2 * np.pi, 30, endpoint=False)
    schema = {"geometry": "LineString", "properties": {"Höhe": "float"}}
    with fiona.open(path, "w", driver="ESRI Shapefile", crs="EPSG:32633", schema=schema, encoding="latin1") as dst:
        for k in range(3):
            xy = np.column_stack([(100 + 10 * k) * np.cos(t), (100 + 10 * k) * np.sin(t)])
            dst.write({"geometry": {"type": "LineString", "coordinates": np.vstack([xy, xy[:1]]).tolist()},
                       "properties": {"Höhe": 10.0 * k}})
    (tmp_path / "hoehe.cpg").write_text("UTF-8")
    assert main([str(path), "-o", str(tmp_path / "o.gpkg")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "hoehe.shp" in err[0] and ".cpg" in err[0], err
    assert not (tmp_path / "o.gpkg").exists()


# --------------------------------------------------------------------------------------------
# elevations stored as text in a numeric field (core/io/fieldtext.py)

def _dbf_set(path, record, field, text):
    """Write ``text`` into ``field`` of ``record`` of a .dbf, as another program could."""
    import struct
    data = bytearray(open(path, "rb").read())
    _, header, size = struct.unpack("<IHH", data[4:12])
    at, start = 32, 1
    while data[at] != 0x0D:
        name, width = data[at:at + 11].split(b"\0")[0].decode(), data[at + 16]
        if name == field:
            cell = header + record * size + start
            data[cell:cell + width] = text.encode().rjust(width)
            open(path, "wb").write(bytes(data))
            return
        start += width
        at += 32
    raise KeyError(field)


def _cli(tool):
    from terrain_skeleton.core.cli import dem, generalize, skeleton
    return {"skeleton": (skeleton.main, []), "dem": (dem.main, ["--resolution", "20"]),
            "generalize": (generalize.main, ["--target-scale", "100000"])}[tool]


@pytest.mark.parametrize("tool", ["skeleton", "dem", "generalize"])
def test_text_in_a_dbf_numeric_field_is_refused_naming_the_feature(tmp_path, capsys, tool):
    """'150.00abc' in a .dbf numeric field: GDAL reads 150 (and only warns)."""
    src = _write(tmp_path / "c.shp", _rings_rows(6), {"elev": "float"}, driver="ESRI Shapefile")
    _dbf_set(tmp_path / "c.dbf", 3, "elev", "150.00abc")
    main, extra = _cli(tool)
    out = str(tmp_path / ("o.tif" if tool == "dem" else "o.gpkg"))
    assert main([src, "--elevation-field", "elev", "-o", out] + extra) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].endswith(f"{src}: field 'elev' of feature 3 is '150.00abc', not a number")
    # a decimal comma is no number either; a number padded with blanks is one
    _dbf_set(tmp_path / "c.dbf", 3, "elev", "130,5")
    assert main([src, "--elevation-field", "elev", "-o", out] + extra) == 2
    assert "feature 3 is '130,5', not a number" in capsys.readouterr().err
    _dbf_set(tmp_path / "c.dbf", 3, "elev", "130.0")
    assert main([src, "--elevation-field", "elev", "-o", out] + extra) == 0, capsys.readouterr().err


@pytest.mark.parametrize("tool", ["skeleton", "dem", "generalize"])
def test_text_in_a_geopackage_real_column_is_refused_naming_the_feature(tmp_path, capsys, tool):
    """SQLite keeps 'about 150' in a REAL column; GDAL reads it as 0.0 without a word."""
    import sqlite3

    import fiona
    path = tmp_path / "c.gpkg"
    schema = {"geometry": "LineString", "properties": {"elev": "float"}}
    with fiona.open(path, "w", driver="GPKG", schema=schema, crs="EPSG:32633", SPATIAL_INDEX="NO") as dst:
        for geom, props in _rings_rows(6):
            dst.write({"geometry": geom, "properties": props})
    con = sqlite3.connect(path)
    con.execute("UPDATE \"c\" SET elev = 'about 150' WHERE fid = 4")
    con.execute("UPDATE \"c\" SET elev = '130.0' WHERE fid = 2")       # text that is a number
    con.commit()
    assert con.execute("SELECT typeof(elev) FROM c WHERE fid = 4").fetchone() == ("text",)
    con.close()
    main, extra = _cli(tool)
    out = str(tmp_path / ("o.tif" if tool == "dem" else "o.gpkg"))
    assert main([str(path), "--elevation-field", "elev", "-o", out] + extra) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].endswith(f"{path}: field 'elev' of feature 4 is 'about 150', not a number")
    # the field chosen by its name is checked too
    assert main([str(path), "-o", out] + extra) == 2
    assert "feature 4 is 'about 150', not a number" in capsys.readouterr().err


def test_gdal_warnings_about_other_fields_are_not_ours():
    from terrain_skeleton.core.io.fieldtext import incomplete_number
    msg = "Value '150.00abc' of field c.elev parsed incompletely to real 150."
    assert incomplete_number(msg, "elev") == "150.00abc"
    assert incomplete_number(msg, "id") is None
    assert incomplete_number("Value '7x' of field my.layer.height parsed incompletely to integer 7.",
                             "height") == "7x"
    assert incomplete_number("Warning: something else", "elev") is None


def test_a_crs_given_as_a_proj_string_is_named_by_its_projection():
    """pyproj names such a CRS "unknown"; the log and the messages say what it is."""
    pytest.importorskip("pyproj")
    from terrain_skeleton.core.io.crs import crs_info
    laea = "+proj=laea +lat_0=52 +lon_0=10 +x_0=4321000 +y_0=3210000 +ellps=GRS80 +units=m +no_defs"
    info = crs_info(laea, "laea.tif")
    assert info.name.startswith("+proj=laea +lat_0=52 +lon_0=10"), info.name
    assert "+type=crs" not in info.name
    assert crs_info("EPSG:32634", "utm.gpkg").name == "WGS 84 / UTM zone 34N"


def test_points_mode_refuses_spot_heights_in_one_line(tmp_path, capsys):
    """Points each at its own height (spot heights) give no level a crust: refused with one line
    naming the file, nothing written; the cone's circles (40 samples a level) run."""
    from terrain_skeleton.core.cli.skeleton import main
    rng = np.random.default_rng(3)
    rows = [(f"{502000 + x:.3f}", f"{5000000 + y:.3f}", f"{z:.2f}")
            for x, y, z in zip(rng.uniform(0, 900, 40), rng.uniform(0, 900, 40), 10.0 + 0.37 * np.arange(40))]
    src = _xyz(tmp_path / "spots.xyz", rows)
    out = tmp_path / "o.gpkg"
    assert main([src, "-o", str(out), "--crs", "EPSG:32634"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "spots.xyz" in err and "none of the 40 elevations has three samples" in err
    assert not out.exists()
    cone = _xyz(tmp_path / "cone.xyz", _cone_points(502000.0, 5000000.0, 30.0))
    assert main([cone, "-o", str(out), "--crs", "EPSG:32634", "--quiet"]) == 0
