"""Runs of the QGIS door, in real QGIS: identity with the command line, points mode, selections,
models and batches, progress, cancellation, CRSs and the data domain."""
import json
import os
import subprocess
import time

import numpy as np
import pytest

from paths import DEMO, shared_file

qgis_core = pytest.importorskip("qgis.core", reason="needs PyQGIS (QGIS's Python)")
pytestmark = pytest.mark.qgis

from qgis.core import (  # noqa: E402
    QgsFeature,
    QgsGeometry,
    QgsProcessingContext,
    QgsProcessingFeatureSourceDefinition,
    QgsProcessingFeedback,
    QgsProcessingModelAlgorithm,
    QgsProject,
    QgsVectorLayer,
)

from terrain_skeleton.core.cli.skeleton import main as cli_main  # noqa: E402

from qgis_helpers import Logging, Recording, features, memory_layer, run_alg, table  # noqa: E402

MODEL = os.path.join(os.path.dirname(os.path.abspath(__file__)), "skeleton_background.model3")


def olinda_point_layer():
    """The shared Olinda samples (.xyz) and the same points with Z in a QGIS memory layer."""
    xyz = shared_file("contours", "olinda_5m_points.xyz")
    lyr = QgsVectorLayer("PointZ?crs=EPSG:31985", "pts", "memory")
    feats = []
    for x, y, z in np.loadtxt(xyz):
        f = QgsFeature()
        f.setGeometry(QgsGeometry(qgis_core.QgsPoint(x, y, z)))
        feats.append(f)
    lyr.dataProvider().addFeatures(feats)
    return xyz, lyr


def test_point_layer_in_default_mode_runs_in_points_mode(qgis_app, tmp_path):
    """A point layer with MODE left at lines is read in points mode, said in the log, and gives
    the command line's points-mode skeleton."""
    xyz, lyr = olinda_point_layer()
    fb = Logging()
    result, context = run_alg("terrainskeleton:skeleton3d", {
        "INPUT": lyr, "SKELETON": "TEMPORARY_OUTPUT", "PRUNED": "TEMPORARY_OUTPUT", "ARCS": "TEMPORARY_OUTPUT"}, fb)
    assert any("points mode" in line for line in fb.info), fb.info
    kept = context.takeResultLayer(result["SKELETON"])
    cli_out = tmp_path / "cli.gpkg"
    assert cli_main([xyz, "-o", str(cli_out), "--quiet"]) == 0
    c_lyr, _ = features(str(cli_out), "skeleton")
    assert kept.featureCount() == c_lyr.featureCount() > 100


def test_optional_outputs_skipped_progress_reaches_100(qgis_app):
    fb = Logging()
    result, context = run_alg("terrainskeleton:skeleton3d", {"INPUT": DEMO, "ELEVATION_FIELD": "elev",
                                                             "SKELETON": "TEMPORARY_OUTPUT", "PRUNED": None,
                                                             "ARCS": None, "VALLEYS": None, "RIDGES": None}, fb)
    assert set(result) == {"SKELETON"}
    assert not any("structure lines" in line.lower() for line in fb.info), fb.info
    assert context.takeResultLayer(result["SKELETON"]).featureCount() > 100
    assert fb.progress[-1] == 100.0 and fb.progress == sorted(fb.progress)


def test_feedback_shows_levels_done_and_time_left(qgis_app):
    """As the command line: the progress text after each level names the levels done and the
    time left. QGIS writes the progress text to the log itself: the line is not pushed again."""
    fb = Logging()
    texts = []
    fb.setProgressText = texts.append
    run_alg("terrainskeleton:skeleton3d", {"INPUT": DEMO, "ELEVATION_FIELD": "elev", "SKELETON": "TEMPORARY_OUTPUT",
                                           "PRUNED": None, "ARCS": None}, fb)
    assert not [line for line in fb.info if line.startswith("Levels ")]
    total = int(texts[-1].split()[1].split("/")[1].rstrip(","))
    assert len(texts) == total > 2
    assert all(t.startswith(f"Levels {k}/{total}, ") for k, t in enumerate(texts, start=1))
    assert all(" s left" in t for t in texts[:-1]) and "left" not in texts[-1]


def test_progress_moves_inside_a_single_level(qgis_app):
    """One level of the demo: the bar moves between 5 % and 100 % while the level is computed
    (a contour of millions of vertices is one level of minutes)."""
    lyr = QgsVectorLayer(f"{DEMO}|layername=contours", "one level", "ogr")
    QgsProject.instance().addMapLayer(lyr)
    try:
        z = sorted({f["elev"] for f in lyr.getFeatures()})[len({f["elev"] for f in lyr.getFeatures()}) // 2]
        lyr.selectByIds([f.id() for f in lyr.getFeatures() if f["elev"] == z])
        feedback = Recording()
        seen = []
        feedback.progressChanged.connect(seen.append)
        run_alg("terrainskeleton:skeleton3d", {"INPUT": QgsProcessingFeatureSourceDefinition(lyr.id(), True),
                                               "SKELETON": "TEMPORARY_OUTPUT"}, feedback)
        inside = sorted({round(p, 3) for p in seen if 5.0 < p < 100.0})
        assert len(inside) >= 5, seen
    finally:
        QgsProject.instance().removeMapLayer(lyr.id())


def _rtree_tables(path):
    import sqlite3
    with sqlite3.connect(path) as db:
        return {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE name LIKE 'rtree_%_node'")}


def test_spatial_index_only_when_asked(qgis_app, tmp_path):
    """File outputs get no R-tree by default, as on the command line (it costs about as much as
    the features); SPATIAL_INDEX gives every GeoPackage one, with the same features."""
    rows = {}
    for index in (False, True):
        outs = {k: str(tmp_path / f"{k}_{index}.gpkg") for k in ("SKELETON", "ARCS")}
        run_alg("terrainskeleton:skeleton3d", {"INPUT": DEMO, "ELEVATION_FIELD": "elev", "PRUNED": None,
                                               "SPATIAL_INDEX": index, **outs})
        for key, path in outs.items():
            assert bool(_rtree_tables(path)) is index, (key, index)
            rows[key, index] = features(path)[1]
    for key in ("SKELETON", "ARCS"):
        assert len(rows[key, False]) > 100 and rows[key, False] == rows[key, True]


@pytest.mark.parametrize("name,parts,field", [
    ("demo", None, "elev"),
    ("jacksboro", ("contours", "jacksboro_utm17_20m.gpkg"), "ELEV"),
    ("olinda3d", ("contours", "olinda_5m_3d.gpkg"), None),
    ("westphila", ("realworld", "westphila", "contours.shp"), "elevation"),
])
def test_qgis_equals_command_line(qgis_app, tmp_path, name, parts, field):
    src = DEMO if parts is None else shared_file(*parts)
    if name == "jacksboro":
        src = _levels_between(src, str(tmp_path / "jacksboro_part.gpkg"), field, 700.0, 900.0)
    cli_out = tmp_path / "cli.gpkg"
    args = [src, "-o", str(cli_out), "--quiet", "--spheres"] + (["--elevation-field", field] if field else [])
    assert cli_main(args) == 0
    outs = {k: str(tmp_path / f"q_{k}.gpkg") for k in ("SKELETON", "PRUNED", "ARCS", "CRUST", "SPHERES", "NODES",
                                                      "VALLEYS", "RIDGES")}
    params = {"INPUT": src, "ELEVATION_FIELD": field or "", **outs}
    result, _ = run_alg("terrainskeleton:skeleton3d", params)
    assert set(result) == set(outs)
    for key, layer in (("SKELETON", "skeleton"), ("PRUNED", "pruned"), ("ARCS", "arcs"),
                       ("CRUST", "crust"), ("SPHERES", "spheres"), ("NODES", "nodes"),
                       ("VALLEYS", "valleys"), ("RIDGES", "ridges")):
        q, q_crs = table(outs[key])
        c, c_crs = table(str(cli_out), layer)
        assert q_crs == c_crs, key
        assert q.shape == c.shape and len(q) > 0, key
        assert np.allclose(q, c, rtol=1e-12, atol=1e-6, equal_nan=True), key


def _levels_between(src, dst, field, low, high):
    """The features of ``src`` whose ``field`` lies in [low, high], as a GeoPackage (the same
    real contours, 11 of Jacksboro's 54 levels and a sixth of its vertices: both doors
    on them in a sixth of the time)."""
    import fiona
    with fiona.open(src) as inp:
        with fiona.open(dst, "w", driver="GPKG", crs_wkt=inp.crs_wkt, schema=inp.schema) as out:
            out.writerecords(f for f in inp if low <= f.properties[field] <= high)
    return dst


def test_crust_from_points_matches_points_mode(qgis_app, tmp_path):
    src = shared_file("contours", "olinda_5m_3d.gpkg")
    out = str(tmp_path / "crust.gpkg")
    result, _ = run_alg("terrainskeleton:crustfrompoints", {"INPUT": src, "OUTPUT": out})
    q_lyr, q_rows = features(result["OUTPUT"])
    cli_out = tmp_path / "cli.gpkg"
    assert cli_main([src, "-o", str(cli_out), "--mode", "points", "--quiet"]) == 0
    c_lyr, c_rows = features(str(cli_out), "crust")
    assert q_lyr.featureCount() == c_lyr.featureCount() > 500
    assert sorted(r[1] for r in q_rows) == sorted(r[1] for r in c_rows)
    assert [f.name() for f in q_lyr.fields()][-2:] == ["elevation", "closed"]


def test_crust_from_point_z_layer_matches_xyz(qgis_app, tmp_path):
    """Points with Z in a QGIS memory layer give the crust the command line gets from the same
    points as an .xyz file."""
    xyz, lyr = olinda_point_layer()
    result, context = run_alg("terrainskeleton:crustfrompoints", {"INPUT": lyr, "OUTPUT": "TEMPORARY_OUTPUT"})
    crust = context.takeResultLayer(result["OUTPUT"])
    cli_out = tmp_path / "cli.gpkg"
    assert cli_main([xyz, "-o", str(cli_out), "--quiet"]) == 0
    c_lyr, c_rows = features(str(cli_out), "crust")
    q_counts = sorted(f.geometry().constGet().nCoordinates() for f in crust.getFeatures())
    assert crust.featureCount() == c_lyr.featureCount() > 500
    assert q_counts == sorted(r[1] for r in c_rows)


def test_selected_features_only(qgis_app, tmp_path):
    lyr = QgsVectorLayer(f"{DEMO}|layername=contours", "contours", "ogr")
    QgsProject.instance().addMapLayer(lyr)
    try:
        ids = [f.id() for f in lyr.getFeatures() if f["elev"] >= 200]
        lyr.selectByIds(ids)
        src = QgsProcessingFeatureSourceDefinition(lyr.id(), True)
        out = str(tmp_path / "sel.gpkg")
        result, _ = run_alg("terrainskeleton:skeleton3d", {"INPUT": src, "ELEVATION_FIELD": "elev", "SKELETON": out,
                                                           "PRUNED": "TEMPORARY_OUTPUT", "ARCS": "TEMPORARY_OUTPUT"})
        _, rows = features(out)
        levels = {r[0]["elevation"] for r in rows}
        assert levels and min(levels) >= 200
        assert {r[0]["contour_id"] for r in rows if r[0]["contour_id"] is not None} <= set(ids)
    finally:
        QgsProject.instance().removeMapLayer(lyr.id())


def test_model_boxes_are_laid_out(qgis_app):
    model = QgsProcessingModelAlgorithm()
    assert model.fromFile(MODEL)
    boxes = [c.position() for c in model.childAlgorithms().values()]
    boxes += [p.position() for p in model.parameterComponents().values()]
    for child in model.childAlgorithms().values():
        boxes += [o.position() for o in child.modelOutputs().values()]
    spots = {(round(b.x()), round(b.y())) for b in boxes}
    assert len(spots) == len(boxes) >= 5 and (0, 0) not in spots


def test_graphical_model_runs(qgis_app, tmp_path):
    model = QgsProcessingModelAlgorithm()
    assert model.fromFile(MODEL)
    context = QgsProcessingContext()
    feedback = QgsProcessingFeedback()
    out = str(tmp_path / "background.gpkg")
    result, ok = model.run({"contours": DEMO, "elevation": "elev", "extract:background": out}, context, feedback)
    assert ok
    lyr, rows = features(result["extract:background"])
    assert lyr.featureCount() > 0 and {r[0]["class"] for r in rows} == {"background"}


def test_batch_runs_with_rising_target_scale(qgis_app):
    kept = []
    for scale in (20000, 50000, 100000, 200000):
        result, context = run_alg("terrainskeleton:skeleton3d", {
            "INPUT": DEMO, "ELEVATION_FIELD": "elev", "TARGET_SCALE": scale,
            "SKELETON": "TEMPORARY_OUTPUT", "PRUNED": "TEMPORARY_OUTPUT", "ARCS": "TEMPORARY_OUTPUT"})
        lyr = context.takeResultLayer(result["SKELETON"])
        kept.append(sum(f["length"] for f in lyr.getFeatures() if f["class"] != "background"))
    assert all(a >= b for a, b in zip(kept, kept[1:])) and kept[0] > kept[-1]


def test_geographic_layer_is_reprojected(qgis_app):
    src = shared_file("realworld", "westphila", "contours.shp")
    result, context = run_alg("terrainskeleton:skeleton3d", {
        "INPUT": src, "ELEVATION_FIELD": "elevation", "SKELETON": "TEMPORARY_OUTPUT",
        "PRUNED": "TEMPORARY_OUTPUT", "ARCS": "TEMPORARY_OUTPUT"})
    lyr = context.takeResultLayer(result["SKELETON"])
    assert lyr.crs().authid() == "EPSG:32618"
    ext = lyr.extent()
    assert 4.0e5 < ext.xMinimum() < 6.0e5 and 4.0e6 < ext.yMinimum() < 5.0e6


def test_feet_layer_prunes_like_metres(qgis_app):
    ft = 1200.0 / 3937.0
    t = np.linspace(0, 2 * np.pi, 90, endpoint=False)

    def wkt(r, scale, phase=0.0):
        pts = [(scale * r * np.cos(a + phase) * (1 + 0.2 * np.sin(3 * (a + phase))), scale * r * np.sin(a + phase))
               for a in t]
        pts.append(pts[0])
        return "LINESTRING(" + ", ".join(f"{x} {y}" for x, y in pts) + ")"

    counts = []
    for crs, scale in (("EPSG:32618", 1.0), ("EPSG:2263", 1.0 / ft)):
        lyr = memory_layer(f"LineString?crs={crs}&field=h:double",
                           [(wkt(100, scale), [0.0]), (wkt(60, scale, 0.02), [10.0])])
        result, context = run_alg("terrainskeleton:skeleton3d", {
            "INPUT": lyr, "ELEVATION_FIELD": "h", "TARGET_SCALE": 20000, "SKELETON": "TEMPORARY_OUTPUT",
            "PRUNED": "TEMPORARY_OUTPUT", "ARCS": "TEMPORARY_OUTPUT"})
        counts.append((context.takeResultLayer(result["SKELETON"]).featureCount(),
                       context.takeResultLayer(result["PRUNED"]).featureCount()))
    assert counts[0] == counts[1] and counts[0][1] > 0


class CancelAfter(Recording):
    def __init__(self, seconds):
        super().__init__()
        self.t0 = time.perf_counter()
        self.seconds = seconds
        self.stopped_at = None

    def isCanceled(self):  # noqa: N802
        if time.perf_counter() - self.t0 > self.seconds:
            if self.stopped_at is None:
                self.stopped_at = time.perf_counter()
            return True
        return False


def test_cancel_stops_within_a_second(qgis_app):
    src = shared_file("contours", "jacksboro_utm17_20m.gpkg")
    fb = CancelAfter(1.5)
    t0 = time.perf_counter()
    result, _ = run_alg("terrainskeleton:skeleton3d", {"INPUT": src, "ELEVATION_FIELD": "ELEV",
                                                       "SKELETON": "TEMPORARY_OUTPUT", "PRUNED": "TEMPORARY_OUTPUT",
                                                       "ARCS": "TEMPORARY_OUTPUT"}, fb)
    end = time.perf_counter()
    assert fb.stopped_at is not None and end - fb.stopped_at < 1.0
    assert end - t0 < 4.0
    assert result == {}


def test_domain_layer_equals_command_line_domain(qgis_app, tmp_path):
    """DOMAIN (SPEC §15): a polygon layer in another CRS (EPSG:4326) bounds the kept skeleton
    like --domain does on the command line: same kept branches, all inside the polygon."""
    import pyogrio.raw
    import shapely
    from pyproj import Transformer
    lyr = QgsVectorLayer(DEMO, "demo", "ogr")
    ext = lyr.extent()
    xm = 0.5 * (ext.xMinimum() + ext.xMaximum())
    ring = [(ext.xMinimum() - 10, ext.yMinimum() - 10), (xm, ext.yMinimum() - 10),
            (xm, ext.yMaximum() + 10), (ext.xMinimum() - 10, ext.yMaximum() + 10)]
    # densified, so that the polygon stays (nearly) the same shape in degrees
    dense = np.concatenate([np.linspace(ring[i], ring[(i + 1) % 4], 50, endpoint=False) for i in range(4)])
    lon, lat = Transformer.from_crs("EPSG:32634", "EPSG:4326", always_xy=True).transform(*dense.T)
    wkt = "POLYGON((" + ", ".join(f"{x!r} {y!r}" for x, y in zip(lon, lat)) + f", {lon[0]!r} {lat[0]!r}))"
    dom = memory_layer("Polygon?crs=EPSG:4326", [(wkt, [])])
    dom_file = tmp_path / "dom.gpkg"
    pyogrio.raw.write(str(dom_file), np.array([shapely.to_wkb(shapely.from_wkt(wkt))], dtype=object), [], [],
                      driver="GPKG", geometry_type="Polygon", crs="EPSG:4326")
    cli_out = tmp_path / "cli.gpkg"
    assert cli_main([DEMO, "-o", str(cli_out), "--quiet", "--elevation-field", "elev", "--domain", str(dom_file)]) == 0
    out = str(tmp_path / "q.gpkg")
    run_alg("terrainskeleton:skeleton3d", {"INPUT": DEMO, "ELEVATION_FIELD": "elev", "DOMAIN": dom,
                                           "SKELETON": out, "PRUNED": "TEMPORARY_OUTPUT",
                                           "ARCS": "TEMPORARY_OUTPUT"})
    q, _ = table(out)
    c, _ = table(str(cli_out), "skeleton")
    assert q.shape == c.shape and len(q) > 50
    assert np.allclose(q, c, rtol=1e-12, atol=1e-6, equal_nan=True)
    _, _, wkb, _ = pyogrio.raw.read(out)
    xyz = shapely.get_coordinates(shapely.from_wkb(wkb))
    assert shapely.contains_xy(shapely.Polygon(ring).buffer(1.0), xyz[:, 0], xyz[:, 1]).all()


def test_geojson_domain_holding_metres_is_taken_in_the_contours_crs(qgis_app, tmp_path, capsys):
    """A GeoJSON domain without "crs" is WGS 84 by definition; holding the data's metres it is
    taken in the contours' CRS, with a warning, by both doors alike (it was reprojected as
    degrees into infinities), and the kept skeleton is that of the same polygon in EPSG:32634."""
    lyr = QgsVectorLayer(DEMO, "demo", "ogr")
    ext = lyr.extent()
    xm = 0.5 * (ext.xMinimum() + ext.xMaximum())
    ring = [[ext.xMinimum() - 10, ext.yMinimum() - 10], [xm, ext.yMinimum() - 10],
            [xm, ext.yMaximum() + 10], [ext.xMinimum() - 10, ext.yMaximum() + 10]]
    gj = tmp_path / "dom.geojson"
    gj.write_text(json.dumps({"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {},
                  "geometry": {"type": "Polygon", "coordinates": [ring + [ring[0]]]}}]}))
    ref = tmp_path / "ref.gpkg"
    subprocess.run(["ogr2ogr", "-f", "GPKG", "-a_srs", "EPSG:32634", str(ref), str(gj)], check=True,
                   capture_output=True)
    outs = {}
    for name, dom in (("ref", ref), ("geojson", gj)):
        outs[name] = tmp_path / f"{name}.gpkg"
        capsys.readouterr()
        assert cli_main([DEMO, "-o", str(outs[name]), "--elevation-field", "elev", "--domain", str(dom)]) == 0
        err = capsys.readouterr().err
        assert "RuntimeWarning" not in err
        assert ("not degrees" in err) == (name == "geojson"), err
    c, _ = table(str(outs["geojson"]), "skeleton")
    r, _ = table(str(outs["ref"]), "skeleton")
    assert c.shape == r.shape and len(c) > 50 and np.allclose(c, r, equal_nan=True)
    out = str(tmp_path / "q.gpkg")
    log = Logging()
    run_alg("terrainskeleton:skeleton3d", {"INPUT": DEMO, "ELEVATION_FIELD": "elev", "DOMAIN": str(gj),
                                           "SKELETON": out, "PRUNED": "TEMPORARY_OUTPUT",
                                           "ARCS": "TEMPORARY_OUTPUT"}, log)
    q, _ = table(out)
    assert q.shape == c.shape and np.allclose(q, c, rtol=1e-12, atol=1e-6, equal_nan=True)
    assert any("not degrees" in w for w in log.warnings)
