"""Pictures of the plugin as a user meets it, to look at after changing the QGIS door.

Runs skeleton3d on the shipped demo twice with its outputs loaded (as processing.runAndLoadResults
does in the desktop), then writes to OUT_DIR (default demo_output/):

- qgis_map.png: the shown layers of the last run (skeleton, nodes, ...) over the contours, rendered with
  QgsMapRendererParallelJob, the whole demo and a zoom on its centre side by side;
- qgis_dialog.png: the algorithm dialog as it opens.

Run with QGIS's Python: QT_QPA_PLATFORM=offscreen .venv/bin/python scripts/qgis_screenshots.py [OUT_DIR]
"""
import os
import sys

from qgis.testing import start_app

app = start_app()
sys.path.insert(0, "/usr/share/qgis/python/plugins")
from processing.core.Processing import Processing  # noqa: E402

Processing.initialize()
import processing  # noqa: E402
from qgis.core import (  # noqa: E402
    QgsApplication,
    QgsExpressionContext,
    QgsExpressionContextUtils,
    QgsLineSymbol,
    QgsMapRendererParallelJob,
    QgsMapSettings,
    QgsProject,
    QgsRectangle,
    QgsSingleSymbolRenderer,
    QgsVectorLayer,
)
from qgis.PyQt.QtCore import QSize  # noqa: E402
from qgis.PyQt.QtGui import QColor, QImage, QPainter  # noqa: E402
from qgis.PyQt.QtWidgets import QApplication  # noqa: E402

from terrain_skeleton.provider.provider import TerrainSkeletonProvider  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEMO = os.path.join(ROOT, "data", "baranja_contours_10m.gpkg")


def render(layers, extent, crs, size):
    settings = QgsMapSettings()
    settings.setLayers(layers)
    settings.setDestinationCrs(crs)
    settings.setExtent(extent)
    settings.setOutputSize(size)
    settings.setBackgroundColor(QColor("white"))
    # the map's scope, as a canvas gives it (the skeleton's rules follow @map_scale)
    context = QgsExpressionContext()
    context.appendScope(QgsExpressionContextUtils.globalScope())
    context.appendScope(QgsExpressionContextUtils.projectScope(QgsProject.instance()))
    context.appendScope(QgsExpressionContextUtils.mapSettingsScope(settings))
    settings.setExpressionContext(context)
    job = QgsMapRendererParallelJob(settings)
    job.start()
    job.waitForFinished()
    return job.renderedImage()


def main(out_dir):
    os.makedirs(out_dir, exist_ok=True)
    provider = TerrainSkeletonProvider()
    QgsApplication.processingRegistry().addProvider(provider)
    project = QgsProject.instance()
    contours = QgsVectorLayer(DEMO + "|layername=contours", "contours", "ogr")
    contours.setRenderer(QgsSingleSymbolRenderer(QgsLineSymbol.createSimple({"color": "#9a9a9a", "width": "0.15"})))
    project.addMapLayer(contours)
    before = set()
    for scale in (100000, 50000):
        before = set(project.mapLayers())
        processing.runAndLoadResults("terrainskeleton:skeleton3d", {
            "INPUT": contours, "TARGET_SCALE": scale, "SKELETON": "TEMPORARY_OUTPUT",
            "PRUNED": "TEMPORARY_OUTPUT", "ARCS": "TEMPORARY_OUTPUT", "NODES": "TEMPORARY_OUTPUT"})
    # the layers of the last run over the contours, in the layer tree's order (as QGIS draws them)
    root = project.layerTreeRoot()
    shown = [node.layer() for node in root.findLayers()
             if node.isVisible() and (node.layer() is contours or node.layer().id() not in before)]
    extent = contours.extent()
    whole = render(shown, extent, contours.crs(), QSize(800, 900))
    c, half = extent.center(), extent.width() / 8
    zoom = render(shown, QgsRectangle(c.x() - half, c.y() - half, c.x() + half, c.y() + half),
                  contours.crs(), QSize(900, 900))
    picture = QImage(1700, 900, QImage.Format_ARGB32)
    picture.fill(QColor("white"))
    painter = QPainter(picture)
    painter.drawImage(0, 0, whole)
    painter.drawImage(800, 0, zoom)
    painter.end()
    picture.save(os.path.join(out_dir, "qgis_map.png"))

    from processing.gui.AlgorithmDialog import AlgorithmDialog
    dialog = AlgorithmDialog(QgsApplication.processingRegistry().createAlgorithmById("terrainskeleton:skeleton3d"))
    dialog.resize(1000, 750)
    dialog.show()
    for _ in range(20):
        QApplication.processEvents()
    dialog.grab().save(os.path.join(out_dir, "qgis_dialog.png"))
    dialog.close()
    print("wrote", os.path.join(out_dir, "qgis_map.png"), "and", os.path.join(out_dir, "qgis_dialog.png"))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "demo_output"))
    os._exit(0)       # QGIS's teardown after a Processing session may crash; the pictures are written
