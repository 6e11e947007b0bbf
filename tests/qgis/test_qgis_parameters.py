"""The QGIS door's parameters and their checks, in real QGIS: the provider and its algorithms as
the toolbox lists them, every parameter's rule checked before the run in this door's words, the
elevation field chosen or refused, bad input refused in one line."""
import os

import numpy as np
import pytest

from paths import DEMO, ROOT

pytest.importorskip("qgis.core", reason="needs PyQGIS (QGIS's Python)")
pytestmark = pytest.mark.qgis

from qgis.core import (  # noqa: E402
    QgsApplication,
    QgsProcessingContext,
    QgsProcessingException,
    QgsProject,
    QgsVectorLayer,
)

from qgis_helpers import Logging, Recording, memory_layer, run_alg  # noqa: E402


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
     '"Structure lines: minimum contributing area" (MIN_AREA) must be a positive number of m², not 0.0'),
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
    for alg_id, key in (("skeleton3d", "THRESHOLD"), ("skeleton3d", "SVO_DIAMETER"), ("skeleton3d", "MIN_AREA"),
                        ("contourdem", "RESOLUTION"), ("liopenshaw", "SVO")):
        dialog = AlgorithmDialog(QgsApplication.processingRegistry().createAlgorithmById(f"terrainskeleton:{alg_id}"))
        try:
            dialog.show()
            wrapper = dialog.mainWidget().wrappers[key]
            widget = getattr(wrapper, "widget", None) or wrapper.wrappedWidget()      # a Python wrapper's, or QGIS's
            spin = (widget.findChildren(QAbstractSpinBox) or [widget])[0]
            spin.lineEdit().selectAll()
            QTest.keyClicks(spin.lineEdit(), "-5")
            QTest.keyClick(spin.lineEdit(), Qt.Key_Tab)
            QApplication.processEvents()
            assert wrapper.parameterValue() == -5.0, (alg_id, key, wrapper.parameterValue())
        finally:
            dialog.close()
            dialog.deleteLater()


def test_the_dialog_shows_the_area_unit_of_the_layer_crs(qgis_app):
    """MIN_AREA is an area in the unit of the layer's CRS squared: the dialog shows it beside
    the value as soon as a layer or a file is chosen (m² for the demo's UTM, US ft² for a layer
    in EPSG:2263, New York Long Island in US survey feet), and the number typed is the
    parameter's value."""
    from processing.gui.AlgorithmDialog import AlgorithmDialog
    from qgis.PyQt.QtWidgets import QApplication
    demo = QgsVectorLayer(f"{DEMO}|layername=contours", "demo", "ogr")
    feet = memory_layer("LineString?crs=EPSG:2263&field=h:double", [("LINESTRING(0 0, 10 0, 10 10)", [1.0])])
    project = QgsProject.instance()
    for lyr in (demo, feet):            # chosen in the dialog from the project's layers
        project.addMapLayer(lyr)
    dialog = AlgorithmDialog(QgsApplication.processingRegistry().createAlgorithmById("terrainskeleton:skeleton3d"))
    context = QgsProcessingContext()
    try:
        dialog.show()
        wrappers = dialog.mainWidget().wrappers
        area = wrappers["MIN_AREA"]
        shown = []
        for lyr in (demo, feet, DEMO):         # a layer of the project, or a file
            wrappers["INPUT"].setParameterValue(lyr, context)
            QApplication.processEvents()
            shown.append(area.unit.text())
        assert shown == ["m²", "US ft²", "m²"], shown
        assert area.parameterValue() is None                      # "Not set": the default area
        area.setParameterValue(250000, context)
        assert area.parameterValue() == 250000.0
    finally:
        dialog.close()
        dialog.deleteLater()
        for lyr in (demo, feet):
            project.removeMapLayer(lyr.id())


def test_the_minimum_area_is_said_in_the_unit_of_the_layer_crs_squared(qgis_app):
    """A refusal before the run names the area's unit (US ft² in EPSG:2263, m² in the demo's UTM),
    and so does the run's log."""
    feet = memory_layer("LineString?crs=EPSG:2263&field=h:double", [("LINESTRING(0 0, 10 0, 10 10)", [1.0])])
    alg = QgsApplication.processingRegistry().createAlgorithmById("terrainskeleton:skeleton3d")
    for lyr, unit in ((feet, "US ft²"), (DEMO, "m²")):
        ok, msg = alg.checkParameterValues({"INPUT": lyr, "MIN_AREA": 0, "VALLEYS": "TEMPORARY_OUTPUT"},
                                           QgsProcessingContext())
        assert not ok and msg.endswith(f"(MIN_AREA) must be a positive number of {unit}, not 0.0"), msg
    fb = Logging()
    run_alg("terrainskeleton:skeleton3d", {"INPUT": DEMO, "ELEVATION_FIELD": "elev", "MIN_AREA": 250000,
                                           "SKELETON": None, "VALLEYS": "TEMPORARY_OUTPUT"}, fb)
    said = [line for line in fb.info if line.startswith("Structure lines: ")]
    assert len(said) == 1 and said[0].endswith("contributing area of 250000 m²"), fb.info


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


def test_a_text_field_holding_numbers_is_named_before_the_run(qgis_app, tmp_path):
    """The only elevations are text ("120"): the refusal before the run names that field and
    how to choose it; chosen, the run reads it as numbers (the levels of the text)."""
    alg = QgsApplication.processingRegistry().createAlgorithmById("terrainskeleton:skeleton3d")
    context = QgsProcessingContext()
    x, y = 500000, 5000000

    def diamond(r):
        return f"LINESTRING({x - r} {y}, {x} {y + r}, {x + r} {y}, {x} {y - r}, {x - r} {y})"
    rings = [(diamond(r), [f"ring {i}", z]) for i, (r, z) in enumerate([(300, "100"), (200, "110"), (100, "120.5")])]
    lyr = memory_layer("LineString?crs=EPSG:32634&field=name:string&field=elev:string", rings)
    outs = {"SKELETON": str(tmp_path / "s.gpkg"), "PRUNED": "TEMPORARY_OUTPUT", "ARCS": "TEMPORARY_OUTPUT"}
    ok, msg = alg.checkParameterValues({"INPUT": lyr, **outs}, context)
    assert not ok and msg.endswith("the layer has no Z values and no elevation field was chosen (it has no numeric "
                                   "field; text fields holding numbers: elev; choose one as the elevation field "
                                   "(ELEVATION_FIELD=elev))"), msg
    assert not os.path.exists(outs["SKELETON"])
    ok, msg = alg.checkParameterValues({"INPUT": lyr, "ELEVATION_FIELD": "elev", **outs}, context)
    assert ok, msg
    fb = Logging()
    run_alg("terrainskeleton:skeleton3d", {"INPUT": lyr, "ELEVATION_FIELD": "elev", "VALLEYS": None,
                                           "RIDGES": None, **outs}, fb)
    skeleton = QgsVectorLayer(outs["SKELETON"], "s", "ogr")
    assert sorted({f["elevation"] for f in skeleton.getFeatures()}) == [100.0, 110.0, 120.5]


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


def test_every_algorithm_has_its_own_icon_and_a_name_the_toolbox_shows_whole(qgis_app):
    """The toolbox cuts names past about 32 characters; each algorithm is found by its icon."""
    # the registry's: the plugin's lifecycle test replaces the session's provider
    algs = QgsApplication.processingRegistry().providerById("terrainskeleton").algorithms()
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
