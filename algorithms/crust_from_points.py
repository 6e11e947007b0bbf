"""terrainskeleton:crustfrompoints — contour lines from elevation points (one-step crust)."""
from __future__ import annotations

import dataclasses

import numpy as np
from qgis.core import (QgsProcessing, QgsProcessingException,
                       QgsProcessingParameterDefinition, QgsProcessingParameterFeatureSink,
                       QgsProcessingParameterFeatureSource, QgsProcessingParameterField,
                       QgsProcessingParameterNumber, QgsWkbTypes)

from .base import TerrainSkeletonAlgorithm
from .common import fields_of, push_lines, read_source, write_table

HELP_TEXT = """<p>Reconstructs contour lines from elevation points that carry no line information
(for example the vertices of digitized contours exported as x y z): the points of each
elevation are triangulated and every Delaunay edge passing Gold &amp; Snoeyink's one-step crust
test becomes part of a contour. Edges much longer than the others of their level
(mean + n·σ) are dropped, and where more than two edges meet at a point the straightest pair
is kept.</p><p>Output: one line per reconstructed contour, closed rings marked.</p>"""


class CrustFromPoints(TerrainSkeletonAlgorithm):
    HELP = HELP_TEXT
    INPUT = "INPUT"
    ELEVATION_FIELD = "ELEVATION_FIELD"
    OUTLIER_SIGMA = "OUTLIER_SIGMA"
    OUTPUT = "OUTPUT"

    def name(self):
        return "crustfrompoints"

    def displayName(self):  # noqa: N802
        return self.tr("Contour lines from elevation points (one-step crust)")

    def initAlgorithm(self, config=None):  # noqa: N802
        p = QgsProcessingParameterFeatureSource(self.INPUT, self.tr("Elevation points"),
                                                [QgsProcessing.TypeVectorPoint, QgsProcessing.TypeVectorLine])
        p.setHelp(self.tr("Points with Z or an elevation field; the vertices of a line layer also work."))
        self.addParameter(p)
        p = QgsProcessingParameterField(self.ELEVATION_FIELD, self.tr("Elevation field"), None, self.INPUT,
                                        QgsProcessingParameterField.Numeric, optional=True)
        p.setHelp(self.tr("Numeric field with the elevation; leave empty to use Z."))
        self.addParameter(p)
        p = QgsProcessingParameterNumber(self.OUTLIER_SIGMA, self.tr("Outlier factor n (mean + n·σ)"),
                                         QgsProcessingParameterNumber.Double, 6.0, minValue=0.01)
        p.setHelp(self.tr("Edges longer than the mean plus n standard deviations of their level are dropped."))
        p.setFlags(p.flags() | QgsProcessingParameterDefinition.FlagAdvanced)
        self.addParameter(p)
        self.addParameter(QgsProcessingParameterFeatureSink(self.OUTPUT, self.tr("Contour lines"),
                                                            QgsProcessing.TypeVectorLine))

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        from ..core.model import Cancelled, InputError, Params
        from ..core.pipeline import build_layers, run_crust

        source = self.parameterAsSource(parameters, self.INPUT, context)
        if source is None:
            raise QgsProcessingException(self.invalidSourceError(parameters, self.INPUT))
        field = self.parameterAsString(parameters, self.ELEVATION_FIELD, context) or None
        try:
            params = Params(mode="points", outlier_sigma=self.parameterAsDouble(parameters, self.OUTLIER_SIGMA, context))
            contours, crs = read_source(self, source, field, "points", context, feedback)
            layers, origin = build_layers(contours.xy, contours.offsets, contours.closed, contours.elevation,
                                          contours.contour_id, contours.part_index)
            if contours.report is not None:
                push_lines(feedback, dataclasses.replace(contours.report, levels=len(layers)).lines())
            chains = run_crust(layers, params, progress=lambda d, t, z: feedback.setProgress(10 + 80 * d / t),
                               cancelled=feedback.isCanceled)
        except Cancelled:
            return {}
        except InputError as exc:
            raise QgsProcessingException(str(exc)) from None
        coords, ids, elev, closed = [], [], [], []
        base = 0
        for z, xy, offs, cl in chains:
            counts = np.diff(offs)
            coords.append(np.column_stack([xy + origin, np.full(len(xy), z)]))
            ids.append(np.repeat(np.arange(len(cl)), counts) + base)
            base += len(cl)
            elev.append(np.full(len(cl), z))
            closed.append(cl)
        table = ("LineString Z", np.concatenate(coords), np.concatenate(ids),
                 {"elevation": (np.concatenate(elev), None), "closed": (np.concatenate(closed), None)})
        sink, dest = self.parameterAsSink(parameters, self.OUTPUT, context, fields_of(["elevation", "closed"]),
                                          QgsWkbTypes.LineStringZ, crs)
        if sink is None:
            raise QgsProcessingException(self.invalidSinkError(parameters, self.OUTPUT))
        try:
            n = write_table(table, sink, feedback, 90.0, 100.0)
        except Cancelled:
            return {}
        feedback.pushInfo(f"{n} contour lines")
        return {self.OUTPUT: dest}
