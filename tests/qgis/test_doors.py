"""The two doors on awkward files: QGIS and the command line take the same contours, make the
same CRS decision and write the same result (real QGIS), or refuse with the same reason.

The files are the shipped Baranja Hill contours rewritten the awkward ways users' files come:
elevation as text, a GeoJSON without ``crs`` holding metres, a GeoPackage whose SRS is
"undefined", longitude/latitude, a CRS in US feet.
"""
import json
import os
import sqlite3

import numpy as np
import pytest

from paths import DEMO

qgis_core = pytest.importorskip("qgis.core", reason="needs PyQGIS (QGIS's Python)")
pytestmark = pytest.mark.qgis

from terrain_skeleton.core.cli.skeleton import main as cli_main  # noqa: E402
from terrain_skeleton.core.crs import is_undefined  # noqa: E402

from qgis_helpers import run_alg, table  # noqa: E402

#: a CRS in US survey feet (NAD83 / Florida East); the demo's shapes are placed in it by
#: scaling metres to feet, not by reprojection (which would be far off its zone)
FEET = "EPSG:2236"


def demo_lines(max_levels=4):
    """(coords (n, 2), elevation) of the demo's lowest levels, in UTM 34N metres."""
    import pyogrio
    df = pyogrio.raw.read(DEMO, columns=["elev"])
    import shapely
    geoms = shapely.from_wkb(df[2])
    elev = np.asarray(df[3][0], dtype=float)
    keep = np.isin(elev, np.unique(elev)[:max_levels])
    return [(shapely.get_coordinates(g), z) for g, z, k in zip(geoms, elev, keep) if k]


def write_gpkg(path, lines, crs, field_type="float", srs_id=None):
    import fiona
    schema = {"geometry": "LineString", "properties": {"elev": field_type}}
    with fiona.open(path, "w", driver="GPKG", schema=schema, crs=crs, layer="contours") as dst:
        for xy, z in lines:
            dst.write({"geometry": {"type": "LineString", "coordinates": [tuple(p) for p in xy]},
                       "properties": {"elev": str(z) if field_type == "str" else z}})
    if srs_id is not None:                      # as another program would leave it
        con = sqlite3.connect(path)
        con.execute("UPDATE gpkg_geometry_columns SET srs_id = ?", (srs_id,))
        con.execute("UPDATE gpkg_contents SET srs_id = ?", (srs_id,))
        con.commit()
        con.close()
    return str(path)


def write_geojson_without_crs(path, lines):
    doc = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"elev": z},
         "geometry": {"type": "LineString", "coordinates": xy.tolist()}} for xy, z in lines]}
    path.write_text(json.dumps(doc))
    return str(path)


def transformed(lines, dst):
    from pyproj import Transformer
    tr = Transformer.from_crs("EPSG:32634", dst, always_xy=True)
    return [(np.column_stack(tr.transform(xy[:, 0], xy[:, 1])), z) for xy, z in lines]


def awkward(kind, folder):
    lines = demo_lines()
    if kind == "text field":
        return write_gpkg(folder / "text.gpkg", lines, "EPSG:32634", field_type="str")
    if kind == "geojson metres":
        return write_geojson_without_crs(folder / "metres.geojson", lines)
    if kind == "undefined srs":
        return write_gpkg(folder / "undefined.gpkg", lines, "EPSG:32634", srs_id=0)
    if kind == "geographic":
        return write_gpkg(folder / "lonlat.gpkg", transformed(lines, "EPSG:4326"), "EPSG:4326")
    if kind == "feet":
        ft = 1200.0 / 3937.0
        placed = [(np.column_stack([(xy[:, 0] - 6.4e5) / ft + 656166.667, (xy[:, 1] - 5.07e6) / ft + 2.5e6]), z)
                  for xy, z in lines]
        return write_gpkg(folder / "feet.gpkg", placed, FEET)
    raise ValueError(kind)


def qgis_log(feedback):
    return feedback.infos + feedback.warnings


class Log(qgis_core.QgsProcessingFeedback):
    def __init__(self):
        super().__init__()
        self.infos, self.warnings, self.errors = [], [], []

    def pushInfo(self, info):  # noqa: N802
        self.infos.append(info)

    def pushWarning(self, warning):  # noqa: N802
        self.warnings.append(warning)

    def reportError(self, error, fatalError=False):  # noqa: N802,N803
        self.errors.append(error)


@pytest.mark.parametrize("kind, expect_crs, expect_in_log", [
    ("text field", "EPSG:32634", None),
    ("geojson metres", None, "not degrees"),
    ("undefined srs", None, "no CRS"),
    ("geographic", "EPSG:32634", "UTM zone 34N"),
    ("feet", "EPSG:2236", "0.304801"),
])
def test_qgis_equals_command_line_on_awkward_files(qgis_app, tmp_path, capsys, kind, expect_crs, expect_in_log):
    src = awkward(kind, tmp_path)
    cli_out = tmp_path / "cli.gpkg"
    capsys.readouterr()
    code = cli_main([src, "-o", str(cli_out), "--elevation-field", "elev", "--spheres"])
    err = capsys.readouterr().err
    assert code == 0, err
    outs = {k: str(tmp_path / f"q_{k}.gpkg") for k in ("SKELETON", "PRUNED", "ARCS", "CRUST", "SPHERES",
                                                      "VALLEYS", "RIDGES")}
    log = Log()
    result, _ = run_alg("terrainskeleton:skeleton3d", {"INPUT": src, "ELEVATION_FIELD": "elev", **outs}, log)
    assert set(result) == set(outs)
    for key, layer in (("SKELETON", "skeleton"), ("PRUNED", "pruned"), ("ARCS", "arcs"),
                       ("CRUST", "crust"), ("SPHERES", "spheres"), ("VALLEYS", "valleys"),
                       ("RIDGES", "ridges")):
        q, q_crs = table(outs[key])
        c, c_crs = table(str(cli_out), layer)
        # "no CRS" is GeoPackage's undefined cartesian SRS from QGIS, none from pyogrio; never
        # the undefined geographic SRS, which QGIS would read back as degrees
        assert "geographic srs" not in str(q_crs).lower() and "geographic srs" not in str(c_crs).lower()
        q_crs, c_crs = (None if is_undefined(x) else x for x in (q_crs, c_crs))
        assert q.shape == c.shape and len(q) > 0, key
        assert np.allclose(q, c, rtol=1e-12, atol=1e-6, equal_nan=True), key
        assert (q_crs is None) == (c_crs is None), (key, q_crs, c_crs)
    from pyproj import CRS
    if expect_crs is None:
        assert c_crs is None
    elif expect_crs.startswith("EPSG"):
        assert CRS.from_user_input(c_crs).equals(CRS.from_user_input(expect_crs))
        assert CRS.from_user_input(q_crs).equals(CRS.from_user_input(expect_crs))
    # the same facts in both logs: the CLI's lines are the QGIS log's lines
    cli_lines = [line.split(": ", 1)[1] for line in err.splitlines()]
    text = " | ".join(qgis_log(log)).lower()
    for line in cli_lines:
        if line.startswith(("read ", "densification", "joined", "warning: skipped", "SVO")) or "kept and" in line:
            fact = line.replace("warning: ", "")
            fact = fact.split(" from ")[0] if fact.startswith("read ") else fact
            assert fact.lower() in text, (fact, text)
    if expect_in_log:
        assert expect_in_log.lower() in err.lower() and expect_in_log.lower() in text
    # warnings word for word (only the first letter raised: "CRS" and "WGS 84" keep their case)
    for line in cli_lines:
        if line.startswith("warning: "):
            w = line[len("warning: "):]
            assert w[:1].upper() + w[1:] in log.warnings, (w, log.warnings)


@pytest.mark.parametrize("kind, needle", [
    ("degrees without crs", "look like degrees"),
    ("two z in one feature", "one Z per feature"),
    ("text not a number", "not a number"),
    ("truncated dbf", "read errors"),
    ("elevation bands", "elevation bands"),
    ("no features", "no usable contour lines (0 features read)"),
])
def test_both_doors_refuse_the_same(qgis_app, tmp_path, capsys, kind, needle):
    lines = demo_lines(2)
    field = "elev"
    if kind == "degrees without crs":
        src = write_gpkg(tmp_path / "deg.gpkg", transformed(lines, "EPSG:4326"), "EPSG:4326", srs_id=0)
    elif kind == "two z in one feature":
        import fiona
        (a, za), (b, zb) = lines[0], [line for line in lines if line[1] != lines[0][1]][0]
        src = str(tmp_path / "multiz.gpkg")
        with fiona.open(src, "w", driver="GPKG", crs="EPSG:32634",
                        schema={"geometry": "3D MultiLineString", "properties": {}}) as dst:
            dst.write({"geometry": {"type": "MultiLineString", "coordinates": [
                [(x, y, za) for x, y in a], [(x, y, zb) for x, y in b]]}, "properties": {}})
        field = None
    elif kind == "truncated dbf":
        import fiona
        src = str(tmp_path / "cut.shp")
        with fiona.open(src, "w", driver="ESRI Shapefile", crs="EPSG:32634",
                        schema={"geometry": "LineString", "properties": {"elev": "float"}}) as dst:
            for xy, z in lines:
                dst.write({"geometry": {"type": "LineString", "coordinates": [tuple(p) for p in xy]},
                           "properties": {"elev": z}})
        dbf = tmp_path / "cut.dbf"
        os.truncate(dbf, os.path.getsize(dbf) - 30)       # the last record and part of the one before
    elif kind == "no features":
        import fiona
        src = str(tmp_path / "empty.gpkg")
        with fiona.open(src, "w", driver="GPKG", crs="EPSG:32634",
                        schema={"geometry": "LineString", "properties": {"elev": "float"}}):
            pass
    elif kind == "elevation bands":
        # gdal_contour -p: each band between two levels is a polygon whose outline runs along
        # both contours (here nested squares 0-10, 10-20, 20-30 m with the inner one as hole)
        import fiona
        src = str(tmp_path / "bands.gpkg")
        sq = [[(320000 - r, 5073000 - r), (320000 + r, 5073000 - r), (320000 + r, 5073000 + r),
               (320000 - r, 5073000 + r), (320000 - r, 5073000 - r)] for r in (900.0, 600.0, 300.0)]
        with fiona.open(src, "w", driver="GPKG", crs="EPSG:32634",
                        schema={"geometry": "Polygon", "properties": {"elev": "float"}}) as dst:
            for k, z in enumerate((0.0, 10.0, 20.0)):
                rings = [sq[k]] + ([sq[k + 1][::-1]] if k + 1 < len(sq) else [])
                dst.write({"geometry": {"type": "Polygon", "coordinates": rings}, "properties": {"elev": z}})
    else:
        lines[1] = (lines[1][0], "about 100")
        src = write_gpkg(tmp_path / "text.gpkg", lines, "EPSG:32634", field_type="str")
    capsys.readouterr()
    code = cli_main([src, "-o", str(tmp_path / "o.gpkg")] + (["--elevation-field", field] if field else []))
    err = capsys.readouterr().err
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1, err
    with pytest.raises(qgis_core.QgsProcessingException) as exc:
        run_alg("terrainskeleton:skeleton3d", {"INPUT": src, "ELEVATION_FIELD": field or "",
                                               "SKELETON": "TEMPORARY_OUTPUT", "PRUNED": "TEMPORARY_OUTPUT",
                                               "ARCS": "TEMPORARY_OUTPUT"}, Log())
    assert needle in str(exc.value), str(exc.value)
    assert not (tmp_path / "o.gpkg").exists()


def test_mixed_type_geojson_field(qgis_app, tmp_path, capsys):
    """A GeoJSON elevation property with numbers in some features and text in others (GDAL
    types it JSON): the command line parses each value; QGIS 3.22 gives NULL for all of them,
    so the QGIS door refuses the field in one line instead of skipping every feature as NULL."""
    lines = demo_lines(4)
    doc = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"elev": (str(z) if k == 1 else z)},
         "geometry": {"type": "LineString", "coordinates": [list(map(float, p)) for p in xy]}}
        for k, (xy, z) in enumerate(lines)]}
    src = tmp_path / "mixed.geojson"
    src.write_text(json.dumps(doc))
    out = tmp_path / "o.gpkg"
    capsys.readouterr()
    assert cli_main([str(src), "-o", str(out), "--elevation-field", "elev", "--quiet"]) == 0
    with pytest.raises(qgis_core.QgsProcessingException) as exc:
        run_alg("terrainskeleton:skeleton3d", {"INPUT": str(src), "ELEVATION_FIELD": "elev",
                                               "SKELETON": "TEMPORARY_OUTPUT", "PRUNED": "TEMPORARY_OUTPUT",
                                               "ARCS": "TEMPORARY_OUTPUT"}, Log())
    assert "types it JSON" in str(exc.value) and "mixed" in str(exc.value)


def _demo_points(path):
    """The vertices of the demo's lowest levels as a point layer with their elevations."""
    import fiona
    with fiona.open(path, "w", driver="GPKG", crs="EPSG:32634", layer="points",
                    schema={"geometry": "Point", "properties": {"elev": "float"}}) as dst:
        for xy, z in demo_lines(3):
            for x, y in xy[::3]:
                dst.write({"geometry": {"type": "Point", "coordinates": (float(x), float(y))},
                           "properties": {"elev": z}})
    return str(path)


def test_a_point_layer_through_both_doors(qgis_app, qgis_process_env, tmp_path, capsys):
    """A point layer is read in points mode by the skeleton on both doors (the same skeleton), and
    refused by the DEM on both with one line: once by qgis_process, before the run."""
    import subprocess

    from terrain_skeleton.core.cli.dem import main as dem_main

    from qgis_helpers import QGIS_PROCESS
    src = _demo_points(tmp_path / "pts.gpkg")
    cli_out = tmp_path / "cli.gpkg"
    assert cli_main([src, "-o", str(cli_out), "--elevation-field", "elev", "--no-structure-lines"]) == 0
    assert "is a point layer: read in points mode" in capsys.readouterr().err
    out = tmp_path / "q.gpkg"
    run_alg("terrainskeleton:skeleton3d", {"INPUT": src, "ELEVATION_FIELD": "elev", "SKELETON": str(out)})
    np.testing.assert_array_equal(table(str(cli_out), "skeleton")[0], table(str(out))[0])
    assert dem_main([src, "-o", str(tmp_path / "d.tif"), "--elevation-field", "elev"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "holds only points" in err and "pts.gpkg" in err
    p = subprocess.run([QGIS_PROCESS, "run", "terrainskeleton:contourdem", "--", f"INPUT={src}",
                        "ELEVATION_FIELD=elev", f"OUTPUT={tmp_path / 'q.tif'}"],
                       env=qgis_process_env, capture_output=True, text=True, timeout=300)
    text = p.stdout + p.stderr
    assert p.returncode != 0 and text.count("holds only points") == 1, text
    assert not (tmp_path / "q.tif").exists() and not (tmp_path / "d.tif").exists()
