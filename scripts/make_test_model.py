"""Writes tests/skeleton_background.model3: skeleton3d chained with native:extractbyattribute.

Run with QGIS's Python (QT_QPA_PLATFORM=offscreen .venv/bin/python scripts/make_test_model.py);
the model file is checked in and run by tests/qgis/test_qgis_runs.py.
"""
import os
import sys

from qgis.testing import start_app

app = start_app()
from qgis.core import (  # noqa: E402
    QgsApplication,
    QgsProcessing,
    QgsProcessingModelAlgorithm,
    QgsProcessingModelChildAlgorithm,
    QgsProcessingModelChildParameterSource,
    QgsProcessingModelOutput,
    QgsProcessingModelParameter,
    QgsProcessingParameterField,
    QgsProcessingParameterVectorLayer,
)
from qgis.PyQt.QtCore import QPointF  # noqa: E402

sys.path.insert(0, "/usr/share/qgis/python/plugins")
from processing.core.Processing import Processing  # noqa: E402

Processing.initialize()
from terrain_skeleton.provider.provider import TerrainSkeletonProvider  # noqa: E402

QgsApplication.processingRegistry().addProvider(TerrainSkeletonProvider())

m = QgsProcessingModelAlgorithm("skeleton_background", "terrain skeleton tests")


def at(component, x, y):
    """Place a box of the model designer (inputs on the left, then the algorithms, outputs right)."""
    component.setPosition(QPointF(x, y))
    return component


m.addModelParameter(QgsProcessingParameterVectorLayer("contours", "Contours", [QgsProcessing.TypeVectorLine]),
                    at(QgsProcessingModelParameter("contours"), 120, 80))
m.addModelParameter(QgsProcessingParameterField("elevation", "Elevation field", None, "contours",
                                                QgsProcessingParameterField.Numeric, optional=True),
                    at(QgsProcessingModelParameter("elevation"), 120, 200))
static = QgsProcessingModelChildParameterSource.fromStaticValue
skel = QgsProcessingModelChildAlgorithm("terrainskeleton:skeleton3d")
skel.setChildId("skeleton")
skel.setDescription("3D terrain skeleton")
at(skel, 400, 140)
skel.addParameterSources("INPUT", [QgsProcessingModelChildParameterSource.fromModelParameter("contours")])
skel.addParameterSources("ELEVATION_FIELD", [QgsProcessingModelChildParameterSource.fromModelParameter("elevation")])
for key, value in (("MODE", 0), ("OUTLIER_SIGMA", 6.0), ("SOURCE_SCALE", 10000.0),
                   ("TARGET_SCALE", 50000.0), ("SVO_DIAMETER", 0.6)):
    skel.addParameterSources(key, [static(value)])
m.addChildAlgorithm(skel)
ext = QgsProcessingModelChildAlgorithm("native:extractbyattribute")
ext.setChildId("extract")
ext.setDescription("Background branches")
at(ext, 680, 140)
ext.addParameterSources("INPUT", [QgsProcessingModelChildParameterSource.fromChildOutput("skeleton", "SKELETON")])
ext.addParameterSources("FIELD", [static("class")])
ext.addParameterSources("OPERATOR", [static(0)])
ext.addParameterSources("VALUE", [static("background")])
out = at(QgsProcessingModelOutput("background", "Background skeleton"), 900, 220)
out.setChildId("extract")
out.setChildOutputName("OUTPUT")
ext.setModelOutputs({"background": out})
ext.setDependencies([])
m.addChildAlgorithm(ext)
path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "tests", "skeleton_background.model3")
assert m.toFile(path)
print("wrote", path)
