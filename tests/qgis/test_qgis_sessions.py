"""Several runs in one QGIS session, as a user makes them: the algorithm dialog run again with
another target scale, processing.runAndLoadResults again and again, and a batch of three rows
with "load layers on completion". Every run's outputs must be loaded, named and styled."""
import time

import pytest

from paths import DEMO

qgis_core = pytest.importorskip("qgis.core", reason="needs PyQGIS (QGIS's Python)")
pytestmark = pytest.mark.qgis

from qgis.core import QgsApplication, QgsProject  # noqa: E402

from qgis_helpers import Recording  # noqa: E402

ALG = "terrainskeleton:skeleton3d"


@pytest.fixture(scope="module")
def session(qgis_app):
    QgsProject.instance().clear()
    yield qgis_app
    QgsProject.instance().clear()


def settle(seconds=30):
    """Let QGIS finish its own tasks (the batch dialog's progress task ends when collected)."""
    import gc

    from qgis.PyQt.QtWidgets import QApplication
    deadline = time.time() + seconds
    while QgsApplication.taskManager().countActiveTasks() and time.time() < deadline:
        gc.collect()
        QApplication.processEvents()
        time.sleep(0.02)


def dialog_log(dialog):
    from qgis.PyQt.QtWidgets import QTextEdit
    return dialog.findChild(QTextEdit, "txtLog").toPlainText()


def name(what, scale):
    """The layer-tree name of an output of a run on the demo at 1:scale."""
    from terrain_skeleton.algorithms.naming import scale_text
    return f"baranja_contours_10m — {what} {scale_text(scale)}"


def loaded(scale):
    """{name: (renderer type, shown in the layer tree)} of the project's layers of a run at 1:scale."""
    root = QgsProject.instance().layerTreeRoot()
    names = {name("skeleton", scale), name("pruned branches", scale)}
    return {lyr.name(): (lyr.renderer().type(), root.findLayer(lyr.id()).itemVisibilityChecked())
            for lyr in QgsProject.instance().mapLayers().values() if lyr.name() in names}


def assert_styled(scale, structure=False):
    """The run's skeleton is loaded styled and shown, its pruned branches styled and hidden;
    with the structure lines (``structure``) the skeleton is loaded unticked."""
    got = loaded(scale)
    assert got == {name("skeleton", scale): ("RuleRenderer", not structure),
                   name("pruned branches", scale): ("singleSymbol", False)}, got


def test_run_and_load_results_three_times(session):
    import processing
    QgsProject.instance().clear()
    for scale in (20000, 50000, 100000):
        fb = Recording()
        processing.runAndLoadResults(ALG, {"INPUT": DEMO, "ELEVATION_FIELD": "elev", "TARGET_SCALE": scale,
                                           "SKELETON": "TEMPORARY_OUTPUT", "PRUNED": "TEMPORARY_OUTPUT",
                                           "ARCS": "TEMPORARY_OUTPUT"}, feedback=fb)
        assert fb.errors == []
        assert_styled(scale)
    assert len(QgsProject.instance().mapLayers()) == 9
    root = QgsProject.instance().layerTreeRoot()
    arcs = [lyr for lyr in QgsProject.instance().mapLayers().values() if "— arcs between levels" in lyr.name()]
    assert len(arcs) == 3 and not any(root.findLayer(lyr.id()).itemVisibilityChecked() for lyr in arcs)


def test_dialog_run_twice(session):
    """The algorithm dialog kept open and run again with another target scale (the dialog runs
    the algorithm in a background task, as in the desktop)."""
    from processing.core.ProcessingConfig import ProcessingConfig
    from processing.gui.AlgorithmDialog import AlgorithmDialog
    from qgis.PyQt.QtWidgets import QApplication
    QgsProject.instance().clear()
    keep = ProcessingConfig.getSetting(ProcessingConfig.KEEP_DIALOG_OPEN)
    ProcessingConfig.setSettingValue(ProcessingConfig.KEEP_DIALOG_OPEN, True)
    dialog = AlgorithmDialog(QgsApplication.processingRegistry().createAlgorithmById(ALG))
    try:
        dialog.show()
        finished = []
        dialog.algorithmFinished.connect(lambda ok, results: finished.append(ok))
        for scale in (25000, 75000):
            dialog.setParameters({"INPUT": DEMO, "ELEVATION_FIELD": "elev", "TARGET_SCALE": scale,
                                  "SKELETON": "TEMPORARY_OUTPUT", "PRUNED": "TEMPORARY_OUTPUT",
                                  "ARCS": "TEMPORARY_OUTPUT"})
            n = len(finished)
            dialog.runAlgorithm()
            deadline = time.time() + 120
            while len(finished) == n and time.time() < deadline:
                QApplication.processEvents()
                time.sleep(0.02)
            assert finished[n:] == [True]
            log = dialog_log(dialog)
            assert "not correctly generated" not in log and "has been deleted" not in log, log[-2000:]
            # the dialog makes the valleys and ridges by default: the skeleton comes unticked
            assert_styled(scale, structure=True)
    finally:
        dialog.close()
        dialog.deleteLater()
        ProcessingConfig.setSettingValue(ProcessingConfig.KEEP_DIALOG_OPEN, keep)


def test_batch_of_three_rows_loading_layers(session, tmp_path):
    from processing.gui.BatchAlgorithmDialog import BatchAlgorithmDialog
    from processing.tools import dataobjects
    QgsProject.instance().clear()
    dialog = BatchAlgorithmDialog(QgsApplication.processingRegistry().createAlgorithmById(ALG))
    try:
        dialog.show()
        panel = dialog.mainWidget()
        context = dataobjects.createContext()
        scales = (30000, 60000, 120000)
        panel.addRow(len(scales) - panel.batchRowCount())
        col = panel.parameter_to_column
        for row, scale in enumerate(scales):
            for key, value in (("INPUT", DEMO), ("ELEVATION_FIELD", "elev"), ("TARGET_SCALE", scale)):
                panel.wrappers[row][col[key]].setParameterValue(value, context)
            for key in ("SKELETON", "PRUNED", "ARCS"):
                panel.tblParameters.cellWidget(row + 1, col[key]).setValue(str(tmp_path / f"{key}_{row}.gpkg"))
        panel.checkLoadLayersOnCompletion.setChecked(True)
        dialog.runAlgorithm()
        settle()
        log = dialog_log(dialog)
        assert "failed" not in log and "not correctly generated" not in log, log[-2000:]
        for scale in scales:
            assert_styled(scale)
    finally:
        dialog.close()
        dialog.deleteLater()


def test_dialog_shows_the_elevation_field_as_soon_as_a_layer_is_chosen(session):
    """The field the run will use is shown when a layer is chosen, changes with the layer, is
    empty for 3D contours, keeps a field the user chose, and never offers ``fid``."""
    from processing.gui.AlgorithmDialog import AlgorithmDialog
    from qgis.core import QgsProcessingContext, QgsVectorLayer
    from qgis.PyQt.QtWidgets import QApplication

    from paths import shared_file
    project = QgsProject.instance()
    project.clear()
    demo = QgsVectorLayer(DEMO + "|layername=contours", "baranja", "ogr")
    jack = QgsVectorLayer(shared_file("contours", "jacksboro_utm17_20m.gpkg") + "|layername=contours",
                          "jacksboro", "ogr")
    olinda = QgsVectorLayer(shared_file("contours", "olinda_5m_3d.gpkg") + "|layername=contours", "olinda", "ogr")
    for lyr in (jack, olinda, demo):
        project.addMapLayer(lyr)
    context = QgsProcessingContext()
    context.setProject(project)
    for alg_id in ("terrainskeleton:skeleton3d", "terrainskeleton:liopenshaw", "terrainskeleton:contourdem"):
        dialog = AlgorithmDialog(QgsApplication.processingRegistry().createAlgorithmById(alg_id))
        try:
            dialog.show()
            wrappers = dialog.mainWidget().wrappers
            field = wrappers["ELEVATION_FIELD"]
            for lyr, shown in ((demo, "elev"), (jack, "ELEV"), (olinda, None)):
                wrappers["INPUT"].setParameterValue(lyr, context)
                QApplication.processEvents()
                assert field.parameterValue() == shown, (alg_id, lyr.name())
            wrappers["INPUT"].setParameterValue(demo, context)
            offered = [field.widget.itemText(i) for i in range(field.widget.count())]
            assert "elev" in offered and "ID" in offered and "fid" not in offered
            field.setParameterValue("ID", context)                 # the user's choice stays
            assert field.parameterValue() == "ID"
            wrappers["INPUT"].setParameterValue(demo, context)
            assert field.parameterValue() == "ID"
            assert "the field the run will use" in dialog.algorithm().parameterDefinition("ELEVATION_FIELD").help()
        finally:
            dialog.close()
            dialog.deleteLater()
    project.clear()
