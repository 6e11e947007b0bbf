"""The plugin as a user installs it: the zip of `make zip` unpacked for qgis_process, loaded and
unloaded without iface, and installed in desktop QGIS under Xvfb."""
import json
import os
import re
import shutil
import subprocess
import sys
import time

import pytest

from paths import DEMO, ROOT

pytest.importorskip("qgis.core", reason="needs PyQGIS (QGIS's Python)")
pytestmark = pytest.mark.qgis

from qgis.core import QgsApplication, QgsVectorLayer  # noqa: E402

from qgis_helpers import QGIS_PROCESS, headless_env  # noqa: E402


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


def test_plugin_lifecycle_without_iface(qgis_app):
    """classFactory with no iface (qgis_process) registers the provider and unload removes it."""
    import terrain_skeleton
    reg = QgsApplication.processingRegistry()
    reg.removeProvider(reg.providerById("terrainskeleton"))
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
    # the dialog's log (its end) has the levels done after every level of the last run, up to its last
    levels = re.findall(r"Levels (\d+)/(\d+), ", out["dialog_log"])
    assert levels and levels[-1][0] == levels[-1][1], out["dialog_log"]
    done = [int(d) for d, _ in levels]
    last_run = done[len(done) - 1 - done[::-1].index(1):] if 1 in done else done
    assert last_run == list(range(last_run[0], done[-1] + 1)), levels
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
