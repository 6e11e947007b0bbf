"""terrainskeleton:crustfrompoints — contour lines from elevation points (one-step crust)."""
from __future__ import annotations

import dataclasses

import numpy as np
from qgis.core import (QgsProcessing, QgsProcessingException,
                       QgsProcessingParameterDefinition, QgsProcessingParameterFeatureSink,
                       QgsProcessingParameterFeatureSource, QgsProcessingParameterField,
                       QgsProcessingParameterNumber, QgsWkbTypes)

from .base import TerrainSkeletonAlgorithm, elevation_field
from .common import RunOutputs, fields_of, push_lines, read_source, write_table

HELP_TEXT = """Reconstructs contour lines from elevation points that carry no line information (for
example the vertices of digitized contours exported as x y z): the points of each elevation are
triangulated and every Delaunay edge passing Gold and Snoeyink's one-step crust test becomes part
of a contour. Edges much longer than the others of their level (mean + n·σ) are dropped, and
where more than two edges meet at a point the straightest pair is kept.

Output: one line per reconstructed contour, closed rings marked."""


class CrustFromPoints(TerrainSkeletonAlgorithm):
    HELP = HELP_TEXT
    HELP_PAGE = "crustfrompoints"
    INPUT = "INPUT"
    ELEVATION_FIELD = "ELEVATION_FIELD"
    OUTLIER_SIGMA = "OUTLIER_SIGMA"
    OUTPUT = "OUTPUT"

    def name(self):
        return "crustfrompoints"

    def displayName(self):  # noqa: N802
        return self.tr("Contour lines from elevation points (one-step crust)")

    def shortDescription(self):  # noqa: N802
        return self.tr("Contour lines rebuilt from elevation points with the one-step crust.")

    def tags(self):
        return [self.tr(t) for t in ("contour", "crust", "points", "delaunay", "voronoi", "terrain",
                                      "reconstruction", "lines")]

    def initAlgorithm(self, config=None):  # noqa: N802
        p = QgsProcessingParameterFeatureSource(self.INPUT, self.tr("Elevation points"),
                                                [QgsProcessing.TypeVectorPoint, QgsProcessing.TypeVectorLine])
        p.setHelp(self.tr("Points with Z or an elevation field; the vertices of a line layer also work."))
        self.addParameter(p)
        p = QgsProcessingParameterField(self.ELEVATION_FIELD, self.tr("Elevation field"), None, self.INPUT,
                                        QgsProcessingParameterField.Numeric, optional=True)
        p.setHelp(self.tr("Numeric field with the elevation; leave empty to use Z or, without Z, "
                          "a field named like an elevation."))
        self.addParameter(p)
        p = QgsProcessingParameterNumber(self.OUTLIER_SIGMA, self.tr("Outlier factor n (mean + n·σ)"),
                                         QgsProcessingParameterNumber.Double, 6.0, minValue=0.01)
        p.setMetadata({"widget_wrapper": {"decimals": 2}})
        p.setHelp(self.tr("Edges longer than the mean plus n standard deviations of their level are dropped."))
        p.setFlags(p.flags() | QgsProcessingParameterDefinition.FlagAdvanced)
        self.addParameter(p)
        p = QgsProcessingParameterFeatureSink(self.OUTPUT, self.tr("Contour lines"), QgsProcessing.TypeVectorLine)
        p.setHelp(self.tr("One 3D line per reconstructed contour: elevation, closed."))
        self.addParameter(p)

    def checkParameterValues(self, parameters, context):  # noqa: N802
        ok, message = super().checkParameterValues(parameters, context)
        if not ok:
            return ok, message
        source = self.parameterAsSource(parameters, self.INPUT, context)
        if source is not None:
            _, _, problem = elevation_field(source, self.parameterAsString(parameters, self.ELEVATION_FIELD, context), "points")
            if problem:
                return False, problem
        return True, ""

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        from ..core.model import Cancelled, InputError, Params
        from ..core.levels import build_layers
        from ..core.skeleton.crust import run_crust

        source = self.parameterAsSource(parameters, self.INPUT, context)
        if source is None:
            raise QgsProcessingException(self.invalidSourceError(parameters, self.INPUT))
        field, field_chosen, problem = elevation_field(
            source, self.parameterAsString(parameters, self.ELEVATION_FIELD, context), "points")
        if problem:
            raise QgsProcessingException(problem)
        try:
            params = Params(mode="points", outlier_sigma=self.parameterAsDouble(parameters, self.OUTLIER_SIGMA, context))
            contours, crs = read_source(self, source, field, "points", context, feedback, field_chosen=field_chosen)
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
        made = RunOutputs(self, parameters, context)
        sink, dest = made.sink(self.OUTPUT, fields_of(["elevation", "closed"]), QgsWkbTypes.LineStringZ, crs)
        if sink is None:
            raise QgsProcessingException(self.invalidSinkError(parameters, self.OUTPUT))
        try:
            n = write_table(table, sink, feedback, 90.0, 100.0)
        except Cancelled:
            return {}
        except Exception as exc:                     # no half output: remove what was written
            sink = None
            made.discard(feedback, exc)
            raise
        feedback.pushInfo(f"{n} contour lines")
        return {self.OUTPUT: dest}
