"""The QGIS door, in real QGIS: provider, both algorithms, identity with the command line,
a graphical model, batch runs, bad input, cancellation, and headless qgis_process."""
import json
import os
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import ROOT, shared_file

qgis_core = pytest.importorskip("qgis.core", reason="needs PyQGIS (QGIS's Python)")
pytestmark = pytest.mark.qgis

from qgis.core import (QgsApplication, QgsFeature, QgsGeometry,  # noqa: E402
                       QgsProcessingContext, QgsProcessingException, QgsProcessingFeatureSourceDefinition,
                       QgsProcessingFeedback, QgsProcessingModelAlgorithm, QgsProject, QgsVectorLayer)

from terrain_skeleton.core.cli import main as cli_main  # noqa: E402

DEMO = os.path.join(ROOT, "data", "baranja_contours_10m.gpkg")
MODEL = os.path.join(ROOT, "tests", "skeleton_background.model3")
FIELDS = ["elevation", "class", "residual_min", "residual_max", "length", "contour_id", "layer"]


@pytest.fixture(scope="module")
def qgis_app():
    from qgis.testing import start_app
    app = start_app()
    sys.path.insert(0, "/usr/share/qgis/python/plugins")
    from processing.core.Processing import Processing
    Processing.initialize()
    from terrain_skeleton.provider.provider import TerrainSkeletonProvider
    registry = QgsApplication.processingRegistry()
    provider = registry.providerById("terrainskeleton")
    if provider is None:
        provider = TerrainSkeletonProvider()     # keep a reference: QGIS does not own the Python side
        registry.addProvider(provider)
    yield app, provider


class Recording(QgsProcessingFeedback):
    """Feedback that keeps the error messages the algorithm reports."""

    def __init__(self):
        super().__init__()
        self.errors = []

    def reportError(self, error, fatalError=False):  # noqa: N802,N803
        self.errors.append(error)
        super().reportError(error, fatalError)


def run_alg(alg_id, params, feedback=None):
    alg = QgsApplication.processingRegistry().createAlgorithmById(alg_id)
    assert alg is not None, alg_id
    context = QgsProcessingContext()
    context.setProject(QgsProject.instance())
    feedback = feedback or Recording()
    ok_params, msg = alg.checkParameterValues(params, context)
    if not ok_params:
        raise QgsProcessingException(msg)
    result, ok = alg.run(params, context, feedback)
    if not ok:
        raise QgsProcessingException("; ".join(getattr(feedback, "errors", [])) or "algorithm failed")
    return result, context


def features(path, layer=None):
    uri = f"{path}|layername={layer}" if layer else path
    lyr = QgsVectorLayer(uri, "x", "ogr")
    assert lyr.isValid(), uri
    rows = []
    for f in lyr.getFeatures():
        attrs = {name: f[name] for name in [fld.name() for fld in lyr.fields()] if name != "fid"}
        attrs = {k: (None if (v is None or (hasattr(v, "isNull") and v.isNull())) else v) for k, v in attrs.items()}
        geom = f.geometry().constGet()
        rows.append((attrs, geom.nCoordinates(), geom.vertexAt(qgis_core.QgsVertexId(0, 0, 0))))
    return lyr, rows


def test_provider_and_algorithms(qgis_app):
    reg = QgsApplication.processingRegistry()
    prov = reg.providerById("terrainskeleton")
    assert prov.name() == "Terrain skeleton" and prov.svgIconPath().endswith(".svg")
    assert sorted(a.id() for a in prov.algorithms()) == ["terrainskeleton:crustfrompoints", "terrainskeleton:skeleton3d"]
    alg = reg.algorithmById("terrainskeleton:skeleton3d")
    names = [p.name() for p in alg.parameterDefinitions()]
    assert names == ["INPUT", "ELEVATION_FIELD", "MODE", "OUTLIER_SIGMA", "SOURCE_SCALE", "TARGET_SCALE",
                     "SVO_DIAMETER", "THRESHOLD", "SKELETON", "PRUNED", "ARCS", "CRUST", "SPHERES"]
    assert {o.name() for o in alg.outputDefinitions()} >= {"SKELETON", "PRUNED", "ARCS", "CRUST", "SPHERES"}
    assert "smallest visible object" in alg.shortHelpString().lower()
    assert alg.canExecute()[0]


@pytest.mark.parametrize("name,parts,field", [
    ("demo", None, "elev"),
    ("jacksboro", ("contours", "jacksboro_utm17_20m.gpkg"), "ELEV"),
    ("olinda3d", ("contours", "olinda_5m_3d.gpkg"), None),
    ("westphila", ("realworld", "westphila", "contours.shp"), "elevation"),
])
def test_qgis_equals_command_line(qgis_app, tmp_path, name, parts, field):
    src = DEMO if parts is None else shared_file(*parts)
    cli_out = tmp_path / "cli.gpkg"
    args = [src, "-o", str(cli_out), "--quiet", "--spheres"] + (["--elevation-field", field] if field else [])
    assert cli_main(args) == 0
    outs = {k: str(tmp_path / f"q_{k}.gpkg") for k in ("SKELETON", "PRUNED", "ARCS", "CRUST", "SPHERES")}
    params = {"INPUT": src, "ELEVATION_FIELD": field or "", **outs}
    t0 = time.perf_counter()
    result, _ = run_alg("terrainskeleton:skeleton3d", params)
    assert set(result) == set(outs)
    for key, layer in (("SKELETON", "skeleton"), ("PRUNED", "pruned"), ("ARCS", "arcs"),
                       ("CRUST", "crust"), ("SPHERES", "spheres")):
        q, q_crs = table(outs[key])
        c, c_crs = table(str(cli_out), layer)
        assert q_crs == c_crs, key
        assert q.shape == c.shape and len(q) > 0, key
        assert np.allclose(q, c, rtol=1e-12, atol=1e-6, equal_nan=True), key
    assert time.perf_counter() - t0 < 300


def table(path, layer=None):
    """A layer as one sorted numeric matrix: its fields (class as a code, NULL as NaN), the
    vertex count and the first and last vertex of each feature; and its CRS."""
    import pyogrio
    import pyogrio.raw
    import shapely
    meta, _, wkb, values = pyogrio.raw.read(path, layer=layer)
    cols = []
    for name, v in zip(meta["fields"], values):
        if name == "fid":
            continue
        if v.dtype == object:
            v = np.array([["internal", "external", "background"].index(x) for x in v], dtype=float)
        cols.append(np.ma.filled(np.ma.asarray(v, dtype=float), np.nan))
    geoms = shapely.from_wkb(wkb)
    xyz, idx = shapely.get_coordinates(geoms, include_z=True, return_index=True)
    count = np.bincount(idx, minlength=len(geoms))
    first = xyz[np.searchsorted(idx, np.arange(len(geoms)))]
    last = xyz[np.cumsum(count) - 1]
    m = np.column_stack(cols + [count, first, last])
    m = m[np.lexsort(m.T[::-1])]
    return m, pyogrio.read_info(path, layer=layer)["crs"]


def test_loaded_outputs_get_names_and_styles(qgis_app):
    alg = QgsApplication.processingRegistry().createAlgorithmById("terrainskeleton:skeleton3d")
    context = QgsProcessingContext()
    context.setProject(QgsProject.instance())
    params = {"INPUT": DEMO, "ELEVATION_FIELD": "elev", "SKELETON": "TEMPORARY_OUTPUT",
              "PRUNED": "TEMPORARY_OUTPUT", "ARCS": "TEMPORARY_OUTPUT"}
    # ask QGIS to load the outputs, as the toolbox does
    for key in ("SKELETON", "PRUNED", "ARCS"):
        params[key] = qgis_core.QgsProcessingOutputLayerDefinition("TEMPORARY_OUTPUT", QgsProject.instance())
    result, ok = alg.run(params, context, Recording())
    assert ok
    details = context.layersToLoadOnCompletion()
    names = sorted(d.name for d in details.values())
    assert names == ["Arcs between levels", "Pruned branches (1:50000)", "Skeleton (1:50000)"]
    for dest, d in details.items():
        lyr = context.getMapLayer(dest)
        d.postProcessor().postProcessLayer(lyr, context, Recording())
        if d.name.startswith("Skeleton"):
            renderer = lyr.renderer()
            assert renderer.type() == "categorizedSymbol" and renderer.classAttribute() == "class"
            assert {c.value() for c in renderer.categories()} == {"internal", "external", "background"}
        else:
            assert lyr.renderer().type() == "singleSymbol"
            if d.name.startswith("Pruned"):
                assert lyr.renderer().symbol().color().name() == "#b4b4b4"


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


def memory_layer(definition, feats):
    lyr = QgsVectorLayer(definition, "mem", "memory")
    pr = lyr.dataProvider()
    out = []
    for wkt, attrs in feats:
        f = QgsFeature(lyr.fields())
        f.setGeometry(QgsGeometry.fromWkt(wkt))
        f.setAttributes(attrs)
        out.append(f)
    pr.addFeatures(out)
    lyr.updateExtents()
    return lyr


@pytest.mark.parametrize("definition,feats,field,needle", [
    ("LineString?crs=EPSG:32634&field=name:string",
     [("LINESTRING(0 0, 10 0, 10 10)", ["a"])], "", "no Z values"),
    ("LineString?crs=EPSG:32634&field=elev:double", [], "elev", "no usable contour lines"),
    ("LineString?crs=EPSG:32634&field=name:string",
     [("LINESTRING(0 0, 10 0, 10 10)", ["a"])], "name", "not numeric"),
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

QGIS_PROCESS = shutil.which("qgis_process.bin") or "/usr/bin/qgis_process.bin"


def headless_env(home, plugins):
    """A clean environment for qgis_process: its own profile (start_app's QGIS_* variables
    dropped), offscreen, the plugin found through QGIS_PLUGINPATH."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("QGIS_")}
    os.makedirs(home, exist_ok=True)
    run = os.path.join(home, "run")
    os.makedirs(run, mode=0o700, exist_ok=True)
    env.update(HOME=str(home), QT_QPA_PLATFORM="offscreen", QGIS_PLUGINPATH=str(plugins), XDG_RUNTIME_DIR=run)
    return env


@pytest.fixture(scope="module")
def qgis_process_env(tmp_path_factory):
    if not os.path.exists(QGIS_PROCESS):
        pytest.skip("qgis_process.bin not installed")
    base = tmp_path_factory.mktemp("qgis_process")
    plugins = base / "plugins"
    plugins.mkdir()
    os.symlink(ROOT, plugins / "terrain_skeleton")
    env = headless_env(base / "home", plugins)
    p = subprocess.run([QGIS_PROCESS, "plugins", "enable", "terrain_skeleton"], env=env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    return env


def test_qgis_process_list_and_help(qgis_process_env):
    p = subprocess.run([QGIS_PROCESS, "list"], env=qgis_process_env, capture_output=True, text=True, timeout=120)
    assert "terrainskeleton:skeleton3d" in p.stdout and "terrainskeleton:crustfrompoints" in p.stdout
    p = subprocess.run([QGIS_PROCESS, "help", "terrainskeleton:skeleton3d"], env=qgis_process_env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0
    for key in ("INPUT", "ELEVATION_FIELD", "TARGET_SCALE", "SVO_DIAMETER", "THRESHOLD", "SKELETON", "SPHERES"):
        assert key in p.stdout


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


def test_qgis_process_bad_input_message(qgis_process_env, tmp_path):
    cmd = [QGIS_PROCESS, "run", "terrainskeleton:skeleton3d", "--", f"INPUT={DEMO}",
           f"SKELETON={tmp_path / 's.gpkg'}", f"PRUNED={tmp_path / 'p.gpkg'}", f"ARCS={tmp_path / 'a.gpkg'}"]
    p = subprocess.run(cmd, env=qgis_process_env, capture_output=True, text=True, timeout=300)
    assert p.returncode != 0
    text = p.stdout + p.stderr
    assert "no Z values" in text and "Traceback" not in text


def test_plugin_zip_installs_and_runs(tmp_path):
    """The zip of `make zip`, unpacked as a user's QGIS would, loads and runs headless."""
    import zipfile
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    from build_zip import build
    path = build(str(tmp_path / "dist"))
    names = zipfile.ZipFile(path).namelist()
    assert "terrain_skeleton/metadata.txt" in names and "terrain_skeleton/core/skeleton.py" in names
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
    assert context.takeResultLayer(result["PRUNED"]).featureCount() == 0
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
import json
from qgis.core import QgsApplication, QgsProject, QgsVectorLayer
from qgis.PyQt.QtCore import QTimer
from qgis.utils import iface, plugins

def run():
    out = {"plugins": sorted(plugins), "iface": iface is not None}
    try:
        import processing
        reg = QgsApplication.processingRegistry()
        prov = reg.providerById("terrainskeleton")
        out["toolbox"] = prov.name() if prov else None
        out["algorithms"] = sorted(a.id() for a in prov.algorithms()) if prov else []
        lyr = QgsVectorLayer(DEMO + "|layername=contours", "contours", "ogr")
        QgsProject.instance().addMapLayer(lyr)
        processing.runAndLoadResults("terrainskeleton:skeleton3d", {"INPUT": lyr, "ELEVATION_FIELD": "elev",
            "SKELETON": "TEMPORARY_OUTPUT", "PRUNED": "TEMPORARY_OUTPUT", "ARCS": "TEMPORARY_OUTPUT"})
        out["layers"] = sorted((l.name(), l.renderer().type(), l.featureCount())
                               for l in QgsProject.instance().mapLayers().values())
    except Exception as exc:
        out["error"] = repr(exc)
    with open(RESULT + ".part", "w") as fh:
        json.dump(out, fh)
    import os
    os.replace(RESULT + ".part", RESULT)

QTimer.singleShot(3000, run)
'''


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
        script.write_text(f"DEMO = {DEMO!r}\nRESULT = {str(result)!r}\n" + DESKTOP_SCRIPT)
        env = dict(env, DISPLAY=display)
        env.pop("QT_QPA_PLATFORM", None)
        log = open(tmp_path / "qgis.log", "w")
        app = subprocess.Popen(["qgis", "--nologo", "--code", str(script)], env=env,
                               stdout=log, stderr=subprocess.STDOUT)
        deadline = time.time() + 180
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
    assert out["algorithms"] == ["terrainskeleton:crustfrompoints", "terrainskeleton:skeleton3d"]
    names = {name: (renderer, count) for name, renderer, count in out["layers"]}
    assert names["Skeleton (1:50000)"][0] == "categorizedSymbol" and names["Skeleton (1:50000)"][1] > 100
    assert names["Pruned branches (1:50000)"][1] > 100 and names["Arcs between levels"][1] > 1000
