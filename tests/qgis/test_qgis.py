"""The QGIS door, in real QGIS: provider, both algorithms, identity with the command line,
a graphical model, batch runs, bad input, cancellation, and headless qgis_process."""
import json
import os
import re
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

from paths import DEMO, ROOT, shared_file

qgis_core = pytest.importorskip("qgis.core", reason="needs PyQGIS (QGIS's Python)")
pytestmark = pytest.mark.qgis

from qgis.core import (  # noqa: E402
    QgsApplication,
    QgsFeature,
    QgsGeometry,
    QgsProcessingContext,
    QgsProcessingException,
    QgsProcessingFeatureSourceDefinition,
    QgsProcessingFeedback,
    QgsProcessingModelAlgorithm,
    QgsProject,
    QgsVectorLayer,
)
from qgis.PyQt.QtCore import QVariant  # noqa: E402

from terrain_skeleton.core.cli.skeleton import main as cli_main  # noqa: E402

from qgis_helpers import (  # noqa: E402
    QGIS_PROCESS,
    Logging,
    Recording,
    features,
    headless_env,
    memory_layer,
    run_alg,
    table,
)

MODEL = os.path.join(os.path.dirname(os.path.abspath(__file__)), "skeleton_background.model3")
FIELDS = ["elevation", "class", "residual_min", "residual_max", "length", "contour_id", "layer"]


def test_provider_and_algorithms(qgis_app):
    reg = QgsApplication.processingRegistry()
    prov = reg.providerById("terrainskeleton")
    assert prov.name() == "Terrain skeleton" and prov.svgIconPath().endswith(".svg")
    assert sorted(a.id() for a in prov.algorithms()) == [
        "terrainskeleton:contourdem", "terrainskeleton:crustfrompoints", "terrainskeleton:liopenshaw",
        "terrainskeleton:skeleton3d"]
    alg = reg.algorithmById("terrainskeleton:skeleton3d")
    names = [p.name() for p in alg.parameterDefinitions()]
    assert names == ["INPUT", "ELEVATION_FIELD", "MODE", "OUTLIER_SIGMA", "SOURCE_SCALE", "TARGET_SCALE",
                     "SVO_DIAMETER", "THRESHOLD", "MIN_AREA", "DOMAIN", "MEDIAL_SAMPLING", "SPATIAL_INDEX", "VALLEYS",
                     "RIDGES", "SKELETON", "PRUNED", "ARCS", "CRUST", "SPHERES", "NODES"]
    assert {o.name() for o in alg.outputDefinitions()} >= {"SKELETON", "PRUNED", "ARCS", "CRUST", "SPHERES",
                                                           "VALLEYS", "RIDGES"}
    assert "smallest visible object" in alg.shortHelpString().lower()
    assert alg.canExecute()[0]
    # findable and native-looking: tags, short description, groups that are not the provider's name
    assert {"medial axis", "skeleton", "ridge", "valley", "voronoi", "contour", "terrain",
            "generalize"} <= set(alg.tags())
    assert alg.shortDescription()
    assert prov.versionInfo() == terrain_skeleton_version()
    for a in prov.algorithms():
        assert a.group() and a.group() != prov.name() and a.groupId() in ("skeleton", "generalization", "dem")
    assert alg.group() == "Skeleton"
    # the dialog's Help button opens a page shipped with the plugin
    from qgis.PyQt.QtCore import QUrl
    for a in prov.algorithms():
        url = QUrl(a.helpUrl())
        assert url.isLocalFile() and os.path.isfile(url.toLocalFile()), a.helpUrl()
        with open(url.toLocalFile(), encoding="utf-8") as page:
            assert "<h1>" in page.read()


def terrain_skeleton_version():
    import configparser
    meta = configparser.ConfigParser()
    meta.read(os.path.join(ROOT, "metadata.txt"), encoding="utf-8")
    return meta["general"]["version"]


def test_metadata_category_is_standard():
    import configparser
    meta = configparser.ConfigParser()
    meta.read(os.path.join(ROOT, "metadata.txt"), encoding="utf-8")
    # the categories of the QGIS plugin repository
    assert meta["general"]["category"] in ("Raster", "Vector", "Database", "Web", "Mesh")


def test_parameter_types_as_native_algorithms(qgis_app):
    from qgis.core import QgsProcessingParameterDefinition
    alg = QgsApplication.processingRegistry().algorithmById("terrainskeleton:skeleton3d")
    d = alg.parameterDefinition
    assert d("SOURCE_SCALE").type() == "scale" and d("TARGET_SCALE").type() == "scale"
    assert d("THRESHOLD").type() == "distance" and d("THRESHOLD").parentParameterName() == "INPUT"
    assert d("THRESHOLD").flags() & QgsProcessingParameterDefinition.FlagOptional
    assert not d("MODE").flags() & QgsProcessingParameterDefinition.FlagAdvanced
    # every output optional (valleys and ridges alone are a run), the skeleton made by default
    assert d("SKELETON").createByDefault()
    for key in ("SKELETON", "PRUNED", "ARCS", "CRUST", "SPHERES", "VALLEYS", "RIDGES"):
        assert d(key).flags() & QgsProcessingParameterDefinition.FlagOptional, key
    assert d("PRUNED").createByDefault() and d("ARCS").createByDefault()
    assert not d("CRUST").createByDefault() and not d("SPHERES").createByDefault()
    for key in ("SKELETON", "PRUNED", "ARCS", "CRUST", "SPHERES", "ELEVATION_FIELD", "THRESHOLD"):
        assert d(key).help(), key
    # each output's help names every field the layer has (SPEC §13-§18)
    from terrain_skeleton.core.io.tables import LAYER_FIELDS
    for key, layer in (("SKELETON", "skeleton"), ("ARCS", "arcs"), ("CRUST", "crust"), ("SPHERES", "spheres"),
                       ("NODES", "nodes"), ("VALLEYS", "valleys")):
        missing = [f for f in LAYER_FIELDS[layer] if f not in d(key).help()]
        assert not missing, (key, missing)
    # the same number of decimals wherever a decimal parameter is edited
    decimals = {d(k).metadata()["widget_wrapper"]["decimals"] for k in ("OUTLIER_SIGMA", "SVO_DIAMETER", "THRESHOLD")}
    assert decimals == {2}


NO_NUMERIC = ("LineString?crs=EPSG:32634&field=name:string&field=fid:integer",
              [("LINESTRING(0 0, 10 0, 10 10)", ["a", 1])])


@pytest.mark.parametrize("alg_id, extra, says", [
    ("skeleton3d", {"THRESHOLD": -5},
     '"Residual threshold (replaces the scale rule)" (THRESHOLD) must be a non-negative number of ground units, '
     "not -5.0"),
    ("skeleton3d", {"THRESHOLD": "abc"},
     '"Residual threshold (replaces the scale rule)" (THRESHOLD) must be a number, not \'abc\''),
    ("skeleton3d", {"SVO_DIAMETER": 0},
     '"Smallest visible diameter on the map (mm)" (SVO_DIAMETER) must be a positive number, not 0.0'),
    ("skeleton3d", {"OUTLIER_SIGMA": -1},
     '"Points mode: crust outlier factor n (mean + n·σ)" (OUTLIER_SIGMA) must be a positive number, not -1.0'),
    ("skeleton3d", {"TARGET_SCALE": 5000}, "the target scale 1:5000 is larger than the source scale 1:10000"),
    ("skeleton3d", {"MIN_AREA": 0},
     '"Structure lines: minimum contributing area (square layer units)" (MIN_AREA) must be a positive number, '
     "not 0.0"),
    ("liopenshaw", {"SVO": -1},
     '"Smallest visible object (replaces the scales)" (SVO) must be a positive distance in ground units, not -1.0'),
    ("liopenshaw", {"TARGET_SCALE": 10000}, "the smallest visible object is 0 at equal scales"),
    ("liopenshaw", {"SVO_DIAMETER": -0.6},
     '"Smallest visible diameter on the map (mm)" (SVO_DIAMETER) must be a positive number, not -0.6'),
    ("contourdem", {"RESOLUTION": -5}, '"Cell size (ground units)" (RESOLUTION) must be a positive number, not -5.0'),
    ("contourdem", {"RESOLUTION": 0}, '"Cell size (ground units)" (RESOLUTION) must be a positive number, not 0.0'),
    ("contourdem", {"CAP": -1},
     '"Cap c of r/d (a skeleton point rises at most c intervals)" (CAP) must be a non-negative number, not -1.0'),
    ("crustfrompoints", {"OUTLIER_SIGMA": 0},
     '"Outlier factor n (mean + n·σ)" (OUTLIER_SIGMA) must be a positive number, not 0.0'),
])
def test_every_parameter_is_checked_before_the_run_with_its_own_message(qgis_app, tmp_path, alg_id, extra, says):
    """processing.run refuses a value before the run with the core's rule (the command line's),
    the parameter named by the dialog's label and its key, not QGIS's "Incorrect parameter
    value for X"."""
    import processing
    params = {"INPUT": DEMO, "OUTPUT": str(tmp_path / "o.tif") if alg_id == "contourdem" else "TEMPORARY_OUTPUT",
              "SKELETON": "TEMPORARY_OUTPUT", **extra}
    params = {k: v for k, v in params.items()
              if QgsApplication.processingRegistry().algorithmById(f"terrainskeleton:{alg_id}").parameterDefinition(k)}
    with pytest.raises(QgsProcessingException) as err:
        processing.run(f"terrainskeleton:{alg_id}", params)
    assert says in str(err.value) and "Incorrect parameter value" not in str(err.value), str(err.value)
    # named in this door's words, not by the command line's flags or the core's names
    others = ("--", "svo-mm", "svo_mm", "outlier-", "outlier_", "min_area")
    assert not any(w in str(err.value) for w in others), str(err.value)
    assert not os.path.exists(tmp_path / "o.tif")


@pytest.mark.parametrize("alg_id", ["skeleton3d", "liopenshaw", "contourdem", "crustfrompoints"])
def test_a_layer_without_elevations_is_refused_before_the_run_by_every_algorithm(qgis_app, tmp_path, alg_id):
    lyr = memory_layer(*NO_NUMERIC)
    alg = QgsApplication.processingRegistry().createAlgorithmById(f"terrainskeleton:{alg_id}")
    context = QgsProcessingContext()
    ok, msg = alg.checkParameterValues({"INPUT": lyr, "OUTPUT": str(tmp_path / "o.tif"),
                                        "SKELETON": "TEMPORARY_OUTPUT"}, context)
    assert not ok and ("no Z values" in msg or "no Z" in msg) and "fid" not in msg, msg


def test_the_dialog_keeps_a_negative_number_for_the_check_to_refuse(qgis_app):
    """Typed into the dialog, -5 stays -5 (a minimum on the widget turned it into "Not set" or
    0.01 without a word), so that the check refuses it with its message."""
    from processing.gui.AlgorithmDialog import AlgorithmDialog
    from qgis.PyQt.QtCore import Qt
    from qgis.PyQt.QtTest import QTest
    from qgis.PyQt.QtWidgets import QAbstractSpinBox, QApplication
    for alg_id, key in (("skeleton3d", "THRESHOLD"), ("skeleton3d", "SVO_DIAMETER"), ("contourdem", "RESOLUTION"),
                        ("liopenshaw", "SVO")):
        dialog = AlgorithmDialog(QgsApplication.processingRegistry().createAlgorithmById(f"terrainskeleton:{alg_id}"))
        try:
            dialog.show()
            wrapper = dialog.mainWidget().wrappers[key]
            spin = (wrapper.wrappedWidget().findChildren(QAbstractSpinBox) or [wrapper.wrappedWidget()])[0]
            spin.lineEdit().selectAll()
            QTest.keyClicks(spin.lineEdit(), "-5")
            QTest.keyClick(spin.lineEdit(), Qt.Key_Tab)
            QApplication.processEvents()
            assert wrapper.parameterValue() == -5.0, (alg_id, key, wrapper.parameterValue())
        finally:
            dialog.close()
            dialog.deleteLater()


def test_check_parameter_values_before_any_output(qgis_app, tmp_path):
    """A missing field, a text field and a non-numeric threshold stop the run in
    checkParameterValues, before any output exists."""
    alg = QgsApplication.processingRegistry().createAlgorithmById("terrainskeleton:skeleton3d")
    context = QgsProcessingContext()
    outs = {k: str(tmp_path / f"{k}.gpkg") for k in ("SKELETON", "PRUNED", "ARCS")}
    for extra, needle in (({"ELEVATION_FIELD": "height"}, "no field 'height' (numeric fields: ID, elev)"),
                          ({"ELEVATION_FIELD": "elev", "THRESHOLD": "ten"}, "must be a number, not 'ten'"),
                          ({"ELEVATION_FIELD": "elev", "TARGET_SCALE": 5000}, "larger than the source scale")):
        ok, msg = alg.checkParameterValues({"INPUT": DEMO, **extra, **outs}, context)
        assert not ok and needle in msg, (extra, msg)
    lyr = memory_layer("LineString?crs=EPSG:32634&field=name:string&field=fid:integer",
                       [("LINESTRING(0 0, 10 0, 10 10)", ["a", 1])])
    ok, msg = alg.checkParameterValues({"INPUT": lyr, **outs}, context)
    assert not ok and "no Z values" in msg and "fid" not in msg
    assert not any(os.path.exists(p) for p in outs.values())
    ok, msg = alg.checkParameterValues({"INPUT": DEMO, "THRESHOLD": "12.5", **outs}, context)
    assert ok, msg


def test_elevation_field_chosen_by_name_and_said(qgis_app):
    """With no field and no Z the demo's numeric field named elev is used, the log says so, and
    the result equals the run with the field given."""
    counts = []
    for field in ("", "elev"):
        fb = Logging()
        result, context = run_alg("terrainskeleton:skeleton3d", {
            "INPUT": DEMO, "ELEVATION_FIELD": field, "SKELETON": "TEMPORARY_OUTPUT",
            "PRUNED": "TEMPORARY_OUTPUT", "ARCS": "TEMPORARY_OUTPUT"}, fb)
        counts.append(context.takeResultLayer(result["SKELETON"]).featureCount())
        chosen = [line for line in fb.info if "'elev'" in line and "chosen" in line]
        assert bool(chosen) == (field == ""), fb.info
    assert counts[0] == counts[1] > 100


def test_point_layer_in_default_mode_runs_in_points_mode(qgis_app, tmp_path):
    """A point layer with MODE left at lines is read in points mode, said in the log, and gives
    the command line's points-mode skeleton."""
    xyz = shared_file("contours", "olinda_5m_points.xyz")
    pts = np.loadtxt(xyz)
    lyr = QgsVectorLayer("PointZ?crs=EPSG:31985", "pts", "memory")
    feats = []
    for x, y, z in pts:
        f = QgsFeature()
        f.setGeometry(QgsGeometry(qgis_core.QgsPoint(x, y, z)))
        feats.append(f)
    lyr.dataProvider().addFeatures(feats)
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


def test_model_boxes_are_laid_out(qgis_app):
    model = QgsProcessingModelAlgorithm()
    assert model.fromFile(MODEL)
    boxes = [c.position() for c in model.childAlgorithms().values()]
    boxes += [p.position() for p in model.parameterComponents().values()]
    for child in model.childAlgorithms().values():
        boxes += [o.position() for o in child.modelOutputs().values()]
    spots = {(round(b.x()), round(b.y())) for b in boxes}
    assert len(spots) == len(boxes) >= 5 and (0, 0) not in spots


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


def test_loaded_outputs_get_names_and_styles(qgis_app):
    alg = QgsApplication.processingRegistry().createAlgorithmById("terrainskeleton:skeleton3d")
    context = QgsProcessingContext()
    context.setProject(QgsProject.instance())
    params = {"INPUT": DEMO, "ELEVATION_FIELD": "elev"}
    # ask QGIS to load the outputs, as the toolbox does
    for key in ("SKELETON", "PRUNED", "ARCS", "CRUST", "SPHERES", "NODES", "VALLEYS", "RIDGES"):
        params[key] = qgis_core.QgsProcessingOutputLayerDefinition("TEMPORARY_OUTPUT", QgsProject.instance())
    result, ok = alg.run(params, context, Recording())
    assert ok
    details = context.layersToLoadOnCompletion()
    names = sorted(d.name for d in details.values())
    stem = "baranja_contours_10m — "
    assert names == sorted([stem + n + " 1:50 000" for n in ("arcs between levels", "contours as labelled", "nodes",
                                                              "pruned branches", "skeleton", "spheres")]
                           + [stem + "ridges 1:50 000", stem + "valleys 1:50 000"])
    project = QgsProject.instance()
    ticked, line_colours = {}, {}
    for dest, d in details.items():
        lyr = context.getMapLayer(dest)
        # as QGIS loads a result: into the project, then the post-processor
        context.temporaryLayerStore().takeMapLayer(lyr)
        project.addMapLayer(lyr)
        d.postProcessor().postProcessLayer(lyr, context, Recording())
        ticked[d.name] = project.layerTreeRoot().findLayer(lyr.id()).itemVisibilityChecked()
        if d.name in (stem + "valleys 1:50 000", stem + "ridges 1:50 000"):
            # one colour each, wider with the Strahler order, main lines drawn on top
            renderer = lyr.renderer()
            assert renderer.type() == "singleSymbol" and renderer.orderByEnabled()
            width = renderer.symbol().symbolLayer(0).dataDefinedProperties().property(
                qgis_core.QgsSymbolLayer.PropertyStrokeWidth)
            by_order = {}
            for f in lyr.getFeatures():
                expr = qgis_core.QgsExpressionContextUtils.createFeatureBasedContext(f, lyr.fields())
                by_order.setdefault(f["order"], width.valueAsDouble(expr)[0])
            orders = sorted(by_order)
            assert len(orders) >= 2 and all(by_order[a] < by_order[b] for a, b in zip(orders, orders[1:]))
            line_colours[d.name] = renderer.symbol().color()
            continue
        assert lyr.renderer3D() is not None and lyr.renderer3D().type() == "vector"
        from qgis._3d import Qgs3DTypes
        assert lyr.renderer3D().symbol().altitudeClamping() == Qgs3DTypes.AltClampAbsolute   # the features' own Z
        decimal = [i for i, f in enumerate(lyr.fields()) if f.type() == QVariant.Double]
        assert decimal
        for i in decimal:
            setup = lyr.editorWidgetSetup(i)
            assert setup.type() == "Range" and setup.config()["Precision"] == 2
        # the attribute table shows them rounded
        feat = next(lyr.getFeatures())
        field = lyr.fields().at(decimal[0])
        formatter = QgsApplication.fieldFormatterRegistry().fieldFormatter(setup.type())
        shown = formatter.representValue(lyr, decimal[0], lyr.editorWidgetSetup(decimal[0]).config(), None,
                                         feat[field.name()])
        assert len(shown.replace(",", "").split(".")[-1]) == 2, shown
        if d.name.endswith("— skeleton 1:50 000"):
            # ridges and valleys in two colours (SPEC §15's landform)
            renderer = lyr.renderer()
            assert renderer.type() == "RuleRenderer"
            rules = renderer.rootRule().children()
            colours = {r.filterExpression().split("'")[1]: r.symbol().color().name() for r in rules}
            assert {"ridge", "valley"} <= set(colours) and colours["ridge"] != colours["valley"]
            assert {f["landform"] for f in lyr.getFeatures()} <= set(colours)
            # the class is the line style: wide solid internal, thinner dashed external
            props = rules[0].symbol().symbolLayer(0).dataDefinedProperties()
            width = props.property(qgis_core.QgsSymbolLayer.PropertyStrokeWidth)
            dash = props.property(qgis_core.QgsSymbolLayer.PropertyCustomDash)
            widths, dashes = {}, {}
            for f in lyr.getFeatures():
                expr = qgis_core.QgsExpressionContextUtils.createFeatureBasedContext(f, lyr.fields())
                widths.setdefault(f["class"], width.valueAsDouble(expr)[0])
                dashes.setdefault(f["class"], dash.valueAsString(expr)[0])
            assert widths["internal"] > widths["external"] > 0
            assert len(set(dashes.values())) == 3 and dashes["internal"].endswith(";0"), dashes   # solid
        elif d.name.endswith("— nodes 1:50 000"):
            renderer = lyr.renderer()
            assert renderer.type() == "RuleRenderer"
            rules = renderer.rootRule().children()
            shown = {r.filterExpression().split("'")[1]: r for r in rules}
            assert {"summit", "pit", "junction", "end"} <= set(shown)
            assert {f["kind"] for f in lyr.getFeatures()} <= set(shown)
            assert shown["summit"].symbol().color().name() != shown["pit"].symbol().color().name()
            assert shown["summit"].symbol().size() > shown["junction"].symbol().size()
        else:
            assert lyr.renderer().type() == "singleSymbol"
            if "pruned" in d.name:
                assert lyr.renderer().symbol().color().name() == "#b4b4b4"
    # the structure lines read first: the per-level skeleton and its nodes are there, unticked
    assert ticked[stem + "valleys 1:50 000"] and ticked[stem + "ridges 1:50 000"]
    assert not any(ticked[stem + n + " 1:50 000"] for n in ("skeleton", "nodes", "pruned branches"))
    valley_colour, ridge_colour = line_colours[stem + "valleys 1:50 000"], line_colours[stem + "ridges 1:50 000"]
    assert valley_colour.blue() > valley_colour.red() and ridge_colour.red() > ridge_colour.blue()
    for lyr in list(project.mapLayers().values()):
        project.removeMapLayer(lyr.id())


@pytest.mark.parametrize("load_order", ["as given", "reversed", "structure lines first", "structure lines last"])
def test_a_runs_layers_stand_in_one_order_in_the_layer_tree_whatever_order_qgis_loads_them(qgis_app, load_order):
    """QGIS loads a run's results in an order of its own (by their temporary names); in the tree
    they end up valleys, ridges, nodes, skeleton, pruned branches, arcs, top to bottom, beside a
    layer that was there before, in a results group too."""
    lyr = QgsVectorLayer(f"{DEMO}|layername=contours", "baranja", "ogr")
    project = QgsProject.instance()
    project.addMapLayer(lyr)
    try:
        lyr.selectByIds([f.id() for f in lyr.getFeatures() if f["elev"] >= 190])
        alg = QgsApplication.processingRegistry().createAlgorithmById("terrainskeleton:skeleton3d")
        context = QgsProcessingContext()
        context.setProject(project)
        params = {"INPUT": QgsProcessingFeatureSourceDefinition(lyr.id(), True)}
        for key in ("SKELETON", "PRUNED", "ARCS", "NODES", "VALLEYS", "RIDGES"):
            params[key] = qgis_core.QgsProcessingOutputLayerDefinition("TEMPORARY_OUTPUT", project)
        result, ok = alg.run(params, context, Recording())
        assert ok
        details = list(context.layersToLoadOnCompletion().items())
        kinds = {dest: d.name.split(" — ")[1].split(" 1:")[0] for dest, d in details}
        order = {"as given": details, "reversed": details[::-1],
                 "structure lines first": sorted(details, key=lambda t: kinds[t[0]] not in ("valleys", "ridges")),
                 "structure lines last": sorted(details, key=lambda t: kinds[t[0]] in ("valleys", "ridges"))}
        group = project.layerTreeRoot().insertGroup(0, "results") if load_order == "reversed" else None
        for dest, d in order[load_order]:
            out = context.getMapLayer(dest)
            d.setOutputLayerName(out)          # as QGIS loads a result
            context.temporaryLayerStore().takeMapLayer(out)
            if group is not None:          # Processing's "results group" setting: appended to the group
                project.addMapLayer(out, False)
                group.addLayer(out)
            else:
                project.addMapLayer(out)
            d.postProcessor().postProcessLayer(out, context, Recording())
        parent = group or project.layerTreeRoot()
        tree = [n.layer().name() for n in parent.children()]
        assert tree[:6] == ["baranja — valleys 1:50 000", "baranja — ridges 1:50 000", "baranja — nodes 1:50 000",
                            "baranja — skeleton 1:50 000", "baranja — pruned branches 1:50 000",
                            "baranja — arcs between levels 1:50 000"], tree
        if group is None:
            assert tree[6:] == ["baranja"], tree          # the input stays where it was, below
        checked = {n.layer().name(): n.itemVisibilityChecked() for n in parent.findLayers()}
        assert [name for name, on in checked.items() if on] == ["baranja — valleys 1:50 000",
                                                                 "baranja — ridges 1:50 000"] + (
            [] if group else ["baranja"])
    finally:
        for other in list(project.mapLayers().values()):
            project.removeMapLayer(other.id())
        project.layerTreeRoot().removeAllChildren()


def loaded_names(alg_id, params, outputs):
    """The layer-tree names QGIS would give the ``outputs`` of one run (loaded as the toolbox does)."""
    alg = QgsApplication.processingRegistry().createAlgorithmById(alg_id)
    context = QgsProcessingContext()
    context.setProject(QgsProject.instance())
    params = dict(params)
    for key in outputs:
        params[key] = qgis_core.QgsProcessingOutputLayerDefinition("TEMPORARY_OUTPUT", QgsProject.instance())
    result, ok = alg.run(params, context, Recording())
    assert ok
    # a temporary output is always given the name (QGIS would name it after its file, OUTPUT)
    assert all(context.layerToLoadOnCompletionDetails(result[key]).forceName for key in outputs)
    return [context.layerToLoadOnCompletionDetails(result[key]).name for key in outputs]


def test_loaded_layers_are_named_after_the_input_and_what_differs(qgis_app, tmp_path):
    """Three runs with other parameters load three names, not "Skeleton (1:50000)" thrice."""
    lyr = QgsVectorLayer(f"{DEMO}|layername=contours", "baranja", "ogr")
    QgsProject.instance().addMapLayer(lyr)
    try:
        lyr.selectByIds([f.id() for f in lyr.getFeatures() if f["elev"] >= 190])
        src = QgsProcessingFeatureSourceDefinition(lyr.id(), True)
        skel = "terrainskeleton:skeleton3d"
        assert loaded_names(skel, {"INPUT": src}, ["SKELETON", "NODES"]) == [
            "baranja — skeleton 1:50 000", "baranja — nodes 1:50 000"]
        assert loaded_names(skel, {"INPUT": src, "TARGET_SCALE": 25000}, ["SKELETON"]) == [
            "baranja — skeleton 1:25 000"]
        assert loaded_names(skel, {"INPUT": src, "SOURCE_SCALE": 5000, "SVO_DIAMETER": 0.5}, ["SKELETON"]) == [
            "baranja — skeleton 1:5 000 → 1:50 000 D 0.5 mm"]
        assert loaded_names(skel, {"INPUT": src, "THRESHOLD": 40}, ["SKELETON"]) == ["baranja — skeleton residual ≥ 40"]
        # the structure lines follow the kept skeleton (the demo's valley lines differ between
        # 1:25 000 and 1:50 000): named after its pruning, and their own minimum area when given
        assert loaded_names(skel, {"INPUT": src, "THRESHOLD": 40}, ["SKELETON", "VALLEYS", "RIDGES"]) == [
            "baranja — skeleton residual ≥ 40", "baranja — valleys residual ≥ 40", "baranja — ridges residual ≥ 40"]
        assert loaded_names(skel, {"INPUT": src, "TARGET_SCALE": 25000}, ["SKELETON", "VALLEYS"]) == [
            "baranja — skeleton 1:25 000", "baranja — valleys 1:25 000"]
        assert loaded_names(skel, {"INPUT": src, "MIN_AREA": 250000}, ["SKELETON", "VALLEYS"]) == [
            "baranja — skeleton 1:50 000", "baranja — valleys 1:50 000 area ≥ 250000"]
        gen = "terrainskeleton:liopenshaw"
        assert loaded_names(gen, {"INPUT": src, "TARGET_SCALE": 100000}, ["OUTPUT"]) == [
            "baranja — generalized 1:100 000"]
        assert loaded_names(gen, {"INPUT": src, "METHOD": 1, "TOPOLOGY": False}, ["OUTPUT"]) == [
            "baranja — generalized 1:50 000 (raster) crossings allowed"]
        dem = {"INPUT": src, "RESOLUTION": 50, "OUTPUT": str(tmp_path / "d.tif")}
        context = QgsProcessingContext()
        context.setProject(QgsProject.instance())
        alg = QgsApplication.processingRegistry().createAlgorithmById("terrainskeleton:contourdem")
        for extra, name in (({}, "baranja — DEM 50 m"), ({"CAP": 0}, "baranja — DEM 50 m plain TIN")):
            out = dem["OUTPUT"]
            context.addLayerToLoadOnCompletion(
                out, QgsProcessingContext.LayerDetails("DEM", QgsProject.instance(), "OUTPUT"))
            _, ok = alg.run({**dem, **extra}, context, Recording())
            assert ok and context.layerToLoadOnCompletionDetails(out).name == name
    finally:
        QgsProject.instance().removeMapLayer(lyr.id())


def test_skeleton_without_landform_is_graduated_by_level(qgis_app):
    """An output without ``landform`` (an older file restyled) is coloured by level: every level
    in exactly one of at most 8 classes, bounded by levels, distinct colours."""
    from terrain_skeleton.algorithms.styles import skeleton_renderer
    levels = [100.5 + 10 * k for k in range(12)]
    lyr = memory_layer("LineStringZ?crs=EPSG:32634&field=elevation:double&field=class:string",
                       [(f"LINESTRINGZ(0 {k} {z}, 5 {k} {z})", [z, "internal"]) for k, z in enumerate(levels)])
    renderer = skeleton_renderer(lyr)
    assert renderer.type() == "graduatedSymbol" and renderer.classAttribute() == "elevation"
    ranges = renderer.ranges()
    assert 1 < len(ranges) <= 8
    for z in levels:
        assert sum(r.lowerValue() <= z <= r.upperValue() for r in ranges) == 1, z
    assert ranges[0].lowerValue() == levels[0] and ranges[-1].upperValue() == levels[-1]
    assert len({r.symbol().color().name() for r in ranges}) == len(ranges)


def drawn_at(lyr, renderer, scale):
    """The values of ``name`` of the features ``renderer`` draws at map scale 1:``scale``, as a
    map canvas evaluates it (the map's scope gives @map_scale)."""
    from qgis.core import QgsExpressionContext, QgsExpressionContextUtils, QgsMapSettings, QgsRenderContext
    from qgis.PyQt.QtCore import QSize
    settings = QgsMapSettings()
    settings.setLayers([lyr])
    settings.setDestinationCrs(lyr.crs())
    settings.setOutputSize(QSize(1000, 1000))
    e = lyr.extent()
    settings.setExtent(e)
    # the extent of a 1000 px map at that scale, centred on the layer
    half = scale * 1000 / settings.outputDpi() * 0.0254 / 2
    c = e.center()
    settings.setExtent(qgis_core.QgsRectangle(c.x() - half, c.y() - half, c.x() + half, c.y() + half))
    context = QgsRenderContext.fromMapSettings(settings)
    expr = QgsExpressionContext()
    expr.appendScope(QgsExpressionContextUtils.mapSettingsScope(settings))
    expr.appendScope(QgsExpressionContextUtils.layerScope(lyr))
    context.setExpressionContext(expr)
    assert context.rendererScale() == pytest.approx(scale, rel=0.02)
    renderer.startRender(context, lyr.fields())
    out = set()
    for f in lyr.getFeatures():
        context.expressionContext().setFeature(f)
        if renderer.willRenderFeature(f, context):
            out.add(f["name"])
    renderer.stopRender(context)
    return out


def test_skeleton_with_landform_field_is_coloured_by_landform_and_follows_the_scale(qgis_app):
    """Ridges and valleys in two colours. Internal branches are drawn at every scale; another
    branch where its residual reaches 10 mm and its length 4 mm on the map: at 1:25 000, 250 m
    and 100 m (worked by hand for these four branches)."""
    from terrain_skeleton.algorithms.styles import skeleton_renderer
    fields = ("LineStringZ?crs=EPSG:32634&field=elevation:double&field=class:string&field=landform:string"
              "&field=residual_min:double&field=length:double&field=name:string")
    lyr = memory_layer(fields, [
        ("LINESTRINGZ(0 0 10, 5 5 10)", [10.0, "internal", "ridge", 40.0, 7.0, "short internal"]),
        ("LINESTRINGZ(9 0 20, 509 1 20)", [20.0, "external", "valley", 1000.0, 500.0, "main external"]),
        ("LINESTRINGZ(9 5 20, 19 5 20)", [20.0, "external", "ridge", 40.0, 10.0, "short external"]),
        ("LINESTRINGZ(0 9 30, 150 9 30)", [30.0, "background", "valley", None, 150.0, "background"])])
    renderer = skeleton_renderer(lyr)
    assert renderer.type() == "RuleRenderer"
    colours = {r.filterExpression().split("'")[1]: r.symbol().color().name() for r in renderer.rootRule().children()}
    assert {"ridge", "valley"} <= set(colours) and colours["ridge"] != colours["valley"]
    assert drawn_at(lyr, renderer, 25000) == {"short internal", "main external", "background"}
    assert drawn_at(lyr, renderer, 100000) == {"short internal", "main external"}
    assert drawn_at(lyr, renderer, 1000) == {"short internal", "main external", "short external", "background"}


def test_nodes_junctions_and_ends_appear_when_zoomed_in(qgis_app):
    from terrain_skeleton.algorithms.styles import nodes_renderer
    lyr = memory_layer("PointZ?crs=EPSG:32634&field=kind:string&field=name:string",
                       [(f"POINTZ({k} 0 10)", [kind, kind])
                        for k, kind in enumerate(("summit", "pit", "junction", "end"))])
    renderer = nodes_renderer(50000)
    assert drawn_at(lyr, renderer, 25000) == {"summit", "pit"}
    assert drawn_at(lyr, renderer, 5000) == {"summit", "pit", "junction", "end"}
    assert drawn_at(lyr, nodes_renderer(None), 200000) == {"summit", "pit", "junction", "end"}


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


@pytest.mark.parametrize("definition,feats,field,needle", [
    ("LineString?crs=EPSG:32634&field=name:string",
     [("LINESTRING(0 0, 10 0, 10 10)", ["a"])], "", "no Z values"),
    ("LineString?crs=EPSG:32634&field=elev:double", [], "elev", "no usable contour lines"),
    ("LineString?crs=EPSG:32634&field=name:string",
     [("LINESTRING(0 0, 10 0, 10 10)", ["a"])], "name", "is 'a', not a number"),
    ("LineStringZ?crs=EPSG:32634",
     [("LINESTRINGZ(0 0 1, 10 0 2, 10 10 1)", [])], "", "Z varies"),
])
def test_bad_input_raises_processing_exception(qgis_app, definition, feats, field, needle):
    lyr = memory_layer(definition, feats)
    with pytest.raises(QgsProcessingException) as err:
        run_alg("terrainskeleton:skeleton3d", {"INPUT": lyr, "ELEVATION_FIELD": field,
                                               "SKELETON": "TEMPORARY_OUTPUT", "PRUNED": "TEMPORARY_OUTPUT",
                                               "ARCS": "TEMPORARY_OUTPUT"})
    assert needle in str(err.value)


def test_geographic_layer_is_reprojected(qgis_app):
    src = shared_file("realworld", "westphila", "contours.shp")
    result, context = run_alg("terrainskeleton:skeleton3d", {
        "INPUT": src, "ELEVATION_FIELD": "elevation", "SKELETON": "TEMPORARY_OUTPUT",
        "PRUNED": "TEMPORARY_OUTPUT", "ARCS": "TEMPORARY_OUTPUT"})
    lyr = context.takeResultLayer(result["SKELETON"])
    assert lyr.crs().authid() == "EPSG:32618"
    ext = lyr.extent()
    assert 4.0e5 < ext.xMinimum() < 6.0e5 and 4.0e6 < ext.yMinimum() < 5.0e6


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


# --------------------------------------------------------------------------------------------
# headless qgis_process


def _text_inputs(tmp_path):
    """The same six rings with one elevation stored as text that is not a number: in a .dbf
    numeric field (GDAL reads 150 and warns) and in a GeoPackage REAL column (GDAL reads 0.0)."""
    import sqlite3

    import fiona
    from test_input_rules import _dbf_set, _rings_rows, _write
    shp = _write(tmp_path / "c.shp", _rings_rows(6), {"elev": "float"}, driver="ESRI Shapefile")
    _dbf_set(tmp_path / "c.dbf", 3, "elev", "150.00abc")
    gpkg = tmp_path / "g.gpkg"
    schema = {"geometry": "LineString", "properties": {"elev": "float"}}
    with fiona.open(gpkg, "w", driver="GPKG", schema=schema, crs="EPSG:32633", SPATIAL_INDEX="NO") as dst:
        for geom, props in _rings_rows(6):
            dst.write({"geometry": geom, "properties": props})
    con = sqlite3.connect(gpkg)
    con.execute("UPDATE g SET elev = 'about 150' WHERE fid = 4")
    con.commit()
    con.close()
    return (shp, "feature 3 is '150.00abc', not a number"), (str(gpkg), "feature 4 is 'about 150', not a number")


@pytest.mark.parametrize("alg_id, outputs", [
    ("terrainskeleton:skeleton3d", {"SKELETON": "TEMPORARY_OUTPUT"}),
    ("terrainskeleton:liopenshaw", {"OUTPUT": "TEMPORARY_OUTPUT"}),
    ("terrainskeleton:contourdem", {"RESOLUTION": 20}),
])
def test_text_that_is_not_a_number_is_refused_naming_the_feature(qgis_app, tmp_path, alg_id, outputs):
    """As the command line refuses it (test_input_rules), in one line naming the feature."""
    for path, says in _text_inputs(tmp_path):
        params = dict(outputs, INPUT=path, ELEVATION_FIELD="elev")
        if alg_id.endswith("contourdem"):
            params["OUTPUT"] = str(tmp_path / "d.tif")
        feedback = Recording()
        with pytest.raises(QgsProcessingException):
            run_alg(alg_id, params, feedback)
        assert any(says in e and "field 'elev'" in e and "\n" not in e for e in feedback.errors), feedback.errors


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


def test_every_algorithm_has_its_own_icon_and_a_name_the_toolbox_shows_whole(qgis_app):
    """The toolbox cuts names past about 32 characters; each algorithm is found by its icon."""
    _, provider = qgis_app
    algs = provider.algorithms()
    assert len(algs) >= 4
    icons = set()
    for alg in algs:
        assert len(alg.displayName()) <= 32, alg.displayName()
        path = alg.svgIconPath()
        assert os.path.exists(path) and path.endswith(f"{alg.name()}.svg"), path
        assert not alg.icon().isNull()
        icons.add(open(path, "rb").read())
        assert alg.shortDescription()
    assert len(icons) == len(algs)


def test_qgis_process_list_and_help(qgis_process_env):
    p = subprocess.run([QGIS_PROCESS, "list"], env=qgis_process_env, capture_output=True, text=True, timeout=120)
    assert "terrainskeleton:skeleton3d" in p.stdout and "terrainskeleton:crustfrompoints" in p.stdout
    p = subprocess.run([QGIS_PROCESS, "help", "terrainskeleton:skeleton3d"], env=qgis_process_env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0
    for key in ("INPUT", "ELEVATION_FIELD", "TARGET_SCALE", "SVO_DIAMETER", "THRESHOLD", "SKELETON", "SPHERES"):
        assert key in p.stdout
    # the help reads as text in a terminal: no markup, no entities, paragraphs kept apart
    assert "smallest visible object" in p.stdout.lower()
    for markup in ("<p>", "</p>", "<b>", "<i>", "&amp;", "&lt;", "&gt;", "&nbsp;"):
        assert markup not in p.stdout, markup
    assert "Scale rule." in p.stdout and "Gold and Snoeyink" in p.stdout


def test_qgis_process_run_json(qgis_process_env, tmp_path):
    outs = {k: str(tmp_path / f"{k.lower()}.gpkg") for k in ("SKELETON", "PRUNED", "ARCS", "SPHERES")}
    cmd = [QGIS_PROCESS, "run", "terrainskeleton:skeleton3d", "--json", "--", f"INPUT={DEMO}",
           "ELEVATION_FIELD=elev", "TARGET_SCALE=100000"] + [f"{k}={v}" for k, v in outs.items()]
    p = subprocess.run(cmd, env=qgis_process_env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    doc = json.loads(p.stdout[p.stdout.index("{"):])
    assert set(doc["results"]) >= set(outs)
    for path in outs.values():
        lyr = QgsVectorLayer(path, "x", "ogr")
        assert lyr.isValid() and lyr.featureCount() > 0


def demo_without_elevation_name(tmp_path):
    """The demo contours with their elevation field renamed to a name no rule guesses."""
    path = str(tmp_path / "renamed.gpkg")
    subprocess.run(["ogr2ogr", "-f", "GPKG", path, DEMO, "-nln", "contours", "-sql",
                    "SELECT elev AS hgt, geom FROM contours"], check=True, capture_output=True)
    return path


def test_qgis_process_bad_input_message(qgis_process_env, tmp_path):
    """Stopped by checkParameterValues: one line, no traceback, and no output file created."""
    src = demo_without_elevation_name(tmp_path)
    outs = [tmp_path / f"{k}.gpkg" for k in ("s", "p", "a")]
    cmd = [QGIS_PROCESS, "run", "terrainskeleton:skeleton3d", "--", f"INPUT={src}",
           f"SKELETON={outs[0]}", f"PRUNED={outs[1]}", f"ARCS={outs[2]}"]
    p = subprocess.run(cmd, env=qgis_process_env, capture_output=True, text=True, timeout=300)
    assert p.returncode != 0
    text = p.stdout + p.stderr
    assert "no Z values" in text and "numeric fields: hgt" in text and "Traceback" not in text
    assert not any(o.exists() for o in outs)
    # a threshold that is not a number is refused too, not silently dropped
    cmd = [QGIS_PROCESS, "run", "terrainskeleton:skeleton3d", "--", f"INPUT={DEMO}", "THRESHOLD=abc",
           f"SKELETON={outs[0]}", f"PRUNED={outs[1]}", f"ARCS={outs[2]}"]
    p = subprocess.run(cmd, env=qgis_process_env, capture_output=True, text=True, timeout=300)
    assert p.returncode != 0
    assert "must be a number, not 'abc'" in p.stdout + p.stderr
    assert not any(o.exists() for o in outs)


@pytest.mark.parametrize("alg_id, out", [("liopenshaw", "OUTPUT=o.gpkg"), ("contourdem", "OUTPUT=o.tif"),
                                        ("skeleton3d", "SKELETON=o.gpkg"), ("crustfrompoints", "OUTPUT=o.gpkg")])
def test_qgis_process_says_a_refused_input_once(qgis_process_env, tmp_path, alg_id, out):
    """Checked before the run, a problem is printed once (one raised during a run is printed
    three times by QGIS itself: docs/qgis.md says why)."""
    src = demo_without_elevation_name(tmp_path)
    name, value = out.split("=")
    cmd = [QGIS_PROCESS, "run", f"terrainskeleton:{alg_id}", "--", f"INPUT={src}", f"{name}={tmp_path / value}"]
    p = subprocess.run(cmd, env=qgis_process_env, capture_output=True, text=True, timeout=300)
    text = p.stdout + p.stderr
    assert p.returncode != 0 and text.count("no elevation field was chosen") == 1, text
    assert "numeric fields: hgt" in text and "fid" not in text.split("checking parameter values")[-1]
    assert not (tmp_path / value).exists()


def test_plugin_zip_installs_and_runs(tmp_path):
    """The zip of `make zip`, unpacked as a user's QGIS would, loads and runs headless."""
    import zipfile
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    from build_zip import build
    path = build(str(tmp_path / "dist"))
    names = zipfile.ZipFile(path).namelist()
    assert "terrain_skeleton/metadata.txt" in names and "terrain_skeleton/core/skeleton/skeleton.py" in names
    assert {"terrain_skeleton/help/skeleton3d.html", "terrain_skeleton/help/crustfrompoints.html"} <= set(names)
    assert not any("/tests/" in n or "__pycache__" in n or n.endswith(".gpkg") for n in names)
    plugins = tmp_path / "plugins"
    zipfile.ZipFile(path).extractall(plugins)
    env = headless_env(tmp_path / "home", plugins)
    assert subprocess.run([QGIS_PROCESS, "plugins", "enable", "terrain_skeleton"], env=env,
                          capture_output=True, timeout=120).returncode == 0
    out = tmp_path / "s.gpkg"
    p = subprocess.run([QGIS_PROCESS, "run", "terrainskeleton:skeleton3d", "--", f"INPUT={DEMO}",
                        "ELEVATION_FIELD=elev", f"SKELETON={out}", f"PRUNED={tmp_path / 'p.gpkg'}",
                        f"ARCS={tmp_path / 'a.gpkg'}"], env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert QgsVectorLayer(str(out), "s", "ogr").featureCount() > 0


def test_threshold_and_points_mode_parameters(qgis_app):
    common = {"INPUT": DEMO, "ELEVATION_FIELD": "elev", "SKELETON": "TEMPORARY_OUTPUT",
              "PRUNED": "TEMPORARY_OUTPUT", "ARCS": "TEMPORARY_OUTPUT"}
    result, context = run_alg("terrainskeleton:skeleton3d", dict(common, THRESHOLD=0.0))
    # nothing pruned by its residual: only what reaches beyond the data domain (SPEC §15)
    pruned = context.takeResultLayer(result["PRUNED"])
    assert pruned.featureCount() > 0 and {f["bounded"] for f in pruned.getFeatures()} == {0}
    result, context = run_alg("terrainskeleton:skeleton3d", dict(common, THRESHOLD=1e9))
    kept = context.takeResultLayer(result["SKELETON"])
    assert {f["class"] for f in kept.getFeatures()} == {"background"}     # only infinite residuals
    # points mode: the contour vertices as bare samples, the crust rebuilt
    result, context = run_alg("terrainskeleton:skeleton3d", dict(common, MODE=1, CRUST="TEMPORARY_OUTPUT"))
    crust = context.takeResultLayer(result["CRUST"])
    assert crust.featureCount() > 50
    assert all(f["contour_id"] is None or (hasattr(f["contour_id"], "isNull") and f["contour_id"].isNull())
               for f in crust.getFeatures())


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


def test_crust_from_point_z_layer_matches_xyz(qgis_app, tmp_path):
    """Points with Z in a QGIS memory layer give the crust the command line gets from the same
    points as an .xyz file."""
    xyz = shared_file("contours", "olinda_5m_points.xyz")
    pts = np.loadtxt(xyz)
    lyr = QgsVectorLayer("PointZ?crs=EPSG:31985", "pts", "memory")
    feats = []
    for x, y, z in pts:
        f = QgsFeature()
        f.setGeometry(QgsGeometry(qgis_core.QgsPoint(x, y, z)))
        feats.append(f)
    lyr.dataProvider().addFeatures(feats)
    result, context = run_alg("terrainskeleton:crustfrompoints", {"INPUT": lyr, "OUTPUT": "TEMPORARY_OUTPUT"})
    crust = context.takeResultLayer(result["OUTPUT"])
    cli_out = tmp_path / "cli.gpkg"
    assert cli_main([xyz, "-o", str(cli_out), "--quiet"]) == 0
    c_lyr, c_rows = features(str(cli_out), "crust")
    q_counts = sorted(f.geometry().constGet().nCoordinates() for f in crust.getFeatures())
    assert crust.featureCount() == c_lyr.featureCount() > 500
    assert q_counts == sorted(r[1] for r in c_rows)


def test_plugin_lifecycle_without_iface(qgis_app):
    """classFactory with no iface (qgis_process) registers the provider and unload removes it."""
    import terrain_skeleton
    reg = QgsApplication.processingRegistry()
    _, provider = qgis_app
    reg.removeProvider(provider)
    assert reg.providerById("terrainskeleton") is None
    plugin = terrain_skeleton.classFactory(None)
    plugin.initGui()
    assert reg.providerById("terrainskeleton") is not None
    assert reg.algorithmById("terrainskeleton:skeleton3d") is not None
    plugin.unload()
    assert reg.providerById("terrainskeleton") is None
    # removeProvider deleted the fixture's provider: register a new one for later tests
    from terrain_skeleton.provider.provider import TerrainSkeletonProvider
    fresh = TerrainSkeletonProvider()
    reg.addProvider(fresh)
    _KEEP.append(fresh)


_KEEP = []


DESKTOP_SCRIPT = r'''
import json, os, time
from qgis.core import Qgis, QgsApplication, QgsProcessingFeedback, QgsProject, QgsVectorLayer
from qgis.PyQt.QtCore import QTimer
from qgis.PyQt.QtWidgets import QApplication
from qgis.utils import iface, plugins

critical = []
QgsApplication.messageLog().messageReceived.connect(
    lambda msg, tag, level: critical.append(f"{tag}: {msg}") if level >= Qgis.Critical else None)


class Errors(QgsProcessingFeedback):
    def __init__(self):
        super().__init__()
        self.errors = []

    def reportError(self, error, fatalError=False):
        self.errors.append(error)


def run():
    out = {"plugins": sorted(plugins), "iface": iface is not None, "runs": []}
    try:
        import processing
        reg = QgsApplication.processingRegistry()
        prov = reg.providerById("terrainskeleton")
        out["toolbox"] = prov.name() if prov else None
        out["algorithms"] = sorted(a.id() for a in prov.algorithms()) if prov else []
        lyr = QgsVectorLayer(DEMO + "|layername=contours", "contours", "ogr")
        QgsProject.instance().addMapLayer(lyr)
        # ten runs in a row with their outputs loaded, as a user trying target scales
        for k in range(10):
            fb = Errors()
            res = processing.runAndLoadResults("terrainskeleton:skeleton3d", {
                "INPUT": lyr, "TARGET_SCALE": 20000 + 10000 * k,
                "SKELETON": "TEMPORARY_OUTPUT", "PRUNED": "TEMPORARY_OUTPUT", "ARCS": "TEMPORARY_OUTPUT"},
                feedback=fb)
            QApplication.processEvents()
            out["runs"].append({"errors": fb.errors, "outputs": sorted(res)})
        # and the algorithm dialog, kept open and run twice more with other target scales
        from processing.core.ProcessingConfig import ProcessingConfig
        ProcessingConfig.setSettingValue(ProcessingConfig.KEEP_DIALOG_OPEN, True)
        dialog = processing.createAlgorithmDialog("terrainskeleton:skeleton3d", {})
        dialog.show()
        finished = []
        dialog.algorithmFinished.connect(lambda ok, results: finished.append(ok))
        for scale in (150000, 250000):
            dialog.setParameters({"INPUT": lyr, "TARGET_SCALE": scale, "SKELETON": "TEMPORARY_OUTPUT",
                                  "PRUNED": "TEMPORARY_OUTPUT", "ARCS": "TEMPORARY_OUTPUT"})
            n = len(finished)
            dialog.runAlgorithm()
            deadline = time.time() + 120
            while len(finished) == n and time.time() < deadline:
                QApplication.processEvents()
                time.sleep(0.05)
        out["dialog"] = finished
        from qgis.PyQt.QtWidgets import QTextEdit
        out["dialog_log"] = dialog.findChild(QTextEdit, "txtLog").toPlainText()[-3000:]
        if SHOT:
            dialog.grab().save(SHOT.replace(".png", "_dialog.png"))
        dialog.close()
        root = QgsProject.instance().layerTreeRoot()
        out["layers"] = sorted((l.name(), l.renderer().type(), l.featureCount(),
                                root.findLayer(l.id()).itemVisibilityChecked(), l.renderer3D() is not None)
                               for l in QgsProject.instance().mapLayers().values())
        # what the user sees: the main window with the last skeleton over the contours
        for l in QgsProject.instance().mapLayers().values():
            if "— skeleton" in l.name() and not l.name().endswith("skeleton 1:50 000"):
                root.findLayer(l.id()).setItemVisibilityChecked(False)
        canvas = iface.mapCanvas()
        canvas.setExtent(lyr.extent())
        canvas.refresh()
        deadline = time.time() + 20
        while time.time() < deadline:
            QApplication.processEvents()
            time.sleep(0.05)
            if not canvas.isDrawing():
                break
        if SHOT:
            iface.mainWindow().grab().save(SHOT)
    except Exception as exc:
        import traceback
        out["error"] = traceback.format_exc()
    out["critical"] = critical
    with open(RESULT + ".part", "w") as fh:
        json.dump(out, fh)
    os.replace(RESULT + ".part", RESULT)

QTimer.singleShot(3000, run)
'''


@pytest.mark.desktop
def test_desktop_qgis_installs_zip_and_loads_outputs(tmp_path):
    """The zip installed in desktop QGIS (real iface, under Xvfb): the toolbox has the provider,
    and a run loads the three layers, named and styled."""
    import zipfile
    xvfb = shutil.which("Xvfb")
    if xvfb is None or shutil.which("qgis") is None:
        if os.environ.get("TERRAIN_SKELETON_REQUIRE_DATA"):
            pytest.fail("Xvfb or the qgis desktop program is missing (scripts/setup.sh installs them)")
        pytest.skip("no Xvfb or desktop qgis")
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    from build_zip import build
    plugins = tmp_path / "plugins"
    zipfile.ZipFile(build(str(tmp_path / "dist"))).extractall(plugins)
    env = headless_env(tmp_path / "home", plugins)
    assert subprocess.run([QGIS_PROCESS, "plugins", "enable", "terrain_skeleton"], env=env,
                          capture_output=True, timeout=120).returncode == 0
    display = f":{200 + os.getpid() % 500}"
    server = subprocess.Popen([xvfb, display, "-screen", "0", "1280x800x24", "-nolisten", "tcp"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(1.0)
        result = tmp_path / "result.json"
        script = tmp_path / "startup.py"
        shot = os.environ.get("TERRAIN_SKELETON_DESKTOP_SHOT", "")     # a PNG of the window, to look at
        script.write_text(f"DEMO = {DEMO!r}\nRESULT = {str(result)!r}\nSHOT = {shot!r}\n" + DESKTOP_SCRIPT)
        env = dict(env, DISPLAY=display)
        env.pop("QT_QPA_PLATFORM", None)
        log = open(tmp_path / "qgis.log", "w")
        app = subprocess.Popen(["qgis", "--nologo", "--code", str(script)], env=env,
                               stdout=log, stderr=subprocess.STDOUT)
        deadline = time.time() + 400
        while time.time() < deadline and app.poll() is None and not result.exists():
            time.sleep(0.5)
        time.sleep(0.5)
        if app.poll() is None:               # the result is in; QGIS need not close cleanly
            app.kill()
        app.wait(timeout=30)
        log.close()
        assert result.exists(), (tmp_path / "qgis.log").read_text()[-3000:]
        out = json.loads(result.read_text())
    finally:
        server.terminate()
        server.wait(timeout=10)
    assert "error" not in out, out
    assert out["iface"] and "terrain_skeleton" in out["plugins"]
    assert out["toolbox"] == "Terrain skeleton"
    assert out["algorithms"] == ["terrainskeleton:contourdem", "terrainskeleton:crustfrompoints",
                                 "terrainskeleton:liopenshaw", "terrainskeleton:skeleton3d"]
    assert len(out["runs"]) == 10
    assert all(r["errors"] == [] and r["outputs"] == ["ARCS", "PRUNED", "SKELETON"] for r in out["runs"]), out["runs"]
    bad = [m for m in out["critical"] if "terrain" in m.lower() or "deleted" in m or "Traceback" in m]
    assert not bad, out["critical"]
    assert out["dialog"] == [True, True], out["dialog_log"]
    assert "not correctly generated" not in out["dialog_log"] and "deleted" not in out["dialog_log"]
    layers = out["layers"]
    # the contours, skeleton, pruned and arcs of 10 scripted and 2 dialog runs, and the nodes,
    # valleys and ridges the dialog adds by default; with the structure lines the dialog's
    # skeleton and nodes are loaded unticked
    nodes = [row for row in layers if "— nodes" in row[0]]
    assert len(nodes) == 2 and all(r[1] == "RuleRenderer" and r[2] > 100 and not r[3] for r in nodes), nodes
    for name in ("valleys", "ridges"):
        rows = [row for row in layers if re.search("— " + name + " 1:[0-9 ]+$", row[0])]
        assert len(rows) == 2 and all(r[1] == "singleSymbol" and r[2] > 10 and r[3] and r[4] for r in rows), rows
    assert len(layers) == 1 + 3 * 12 + 3 * 2
    from terrain_skeleton.algorithms.naming import scale_text
    for scale in [20000 + 10000 * k for k in range(10)] + [150000, 250000]:
        skel, pruned = (f"contours — {what} {scale_text(scale)}" for what in ("skeleton", "pruned branches"))
        rows = {name: (renderer, count, shown, has_3d) for name, renderer, count, shown, has_3d in layers
                if name in (skel, pruned)}
        assert rows[skel][0] == "RuleRenderer" and rows[skel][1] > 100
        assert rows[skel][2:] == (scale < 150000, True)
        assert rows[pruned][0] == "singleSymbol"
        assert rows[pruned][2:] == (False, True)
    arcs = [row for row in layers if "— arcs between levels" in row[0]]
    assert len(arcs) == 12 and all(r[2] > 1000 and not r[3] for r in arcs)


def test_crust_from_points_chooses_field_and_checks_it(qgis_app):
    """2D points on three circles with an ``Elevation`` field: the field is chosen by its name
    and each circle becomes one closed contour; a missing field is refused before the run."""
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    feats = [(f"POINT({r * np.cos(a)} {r * np.sin(a)})", [z, 7])
             for z, r in ((100.0, 300.0), (110.0, 200.0), (120.0, 100.0)) for a in t]
    lyr = memory_layer("Point?crs=EPSG:32634&field=Elevation:double&field=fid:integer", feats)
    fb = Logging()
    result, context = run_alg("terrainskeleton:crustfrompoints", {"INPUT": lyr, "OUTPUT": "TEMPORARY_OUTPUT"}, fb)
    assert any("'Elevation'" in line and "chosen" in line for line in fb.info), fb.info
    out = context.takeResultLayer(result["OUTPUT"])
    rings = sorted((f["elevation"], bool(f["closed"]), f.geometry().constGet().nCoordinates())
                   for f in out.getFeatures())
    assert rings == [(100.0, True, 41), (110.0, True, 41), (120.0, True, 41)]
    alg = QgsApplication.processingRegistry().createAlgorithmById("terrainskeleton:crustfrompoints")
    ok, msg = alg.checkParameterValues({"INPUT": lyr, "ELEVATION_FIELD": "height", "OUTPUT": "TEMPORARY_OUTPUT"},
                                       QgsProcessingContext())
    assert not ok and "no field 'height'" in msg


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


def test_qgis_process_domain_without_polygons_is_refused_once(qgis_process_env, tmp_path):
    """A DOMAIN layer of lines: refused while the parameters are checked, named once, nothing
    written (for the skeleton and the DEM alike)."""
    lines = str(tmp_path / "lines.gpkg")
    subprocess.run(["ogr2ogr", "-f", "GPKG", lines, DEMO, "-sql", "SELECT * FROM contours LIMIT 3"],
                   check=True, capture_output=True)
    for alg, outs in (("skeleton3d", {k: tmp_path / f"{k}.gpkg" for k in ("SKELETON", "PRUNED", "ARCS")}),
                      ("contourdem", {"OUTPUT": tmp_path / "dem.tif"})):
        cmd = [QGIS_PROCESS, "run", f"terrainskeleton:{alg}", "--", f"INPUT={DEMO}", "ELEVATION_FIELD=elev",
               f"DOMAIN={lines}"] + [f"{k}={v}" for k, v in outs.items()]
        p = subprocess.run(cmd, env=qgis_process_env, capture_output=True, text=True, timeout=300)
        text = p.stdout + p.stderr
        assert p.returncode != 0, alg
        assert text.count("the domain layer holds no polygon") == 1, text[-1500:]
        assert "Traceback" not in text
        assert not any(o.exists() for o in outs.values())


def test_geojson_domain_holding_metres_is_taken_in_the_contours_crs(qgis_app, tmp_path, capsys):
    """A GeoJSON domain without "crs" is WGS 84 by definition; holding the data's metres it is
    taken in the contours' CRS, with a warning, by both doors alike (it was reprojected as
    degrees into infinities), and the kept skeleton is that of the same polygon in EPSG:32634."""
    import json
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
