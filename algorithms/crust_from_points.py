"""terrainskeleton:crustfrompoints — Contours from elevation points (the one-step crust)."""
from __future__ import annotations

import dataclasses

import numpy as np
from qgis.core import (
    QgsProcessing,
    QgsProcessingException,
    QgsProcessingParameterFeatureSink,
    QgsProcessingParameterNumber,
    QgsWkbTypes,
)

from .base import ELEVATION_HELP_OF, TerrainSkeletonAlgorithm
from .common import RunOutputs, fields_of, read_source, write_tables_bulk
from .console import RunLog
from .naming import number_text, output_name, set_name

HELP_TEXT = """Reconstructs contour lines from elevation points that carry no line information (for
example the vertices of digitized contours exported as x y z): the points of each elevation are
triangulated and every Delaunay edge passing Gold and Snoeyink's one-step crust test becomes part
of a contour. Edges much longer than the others of their level (mean + n·σ) are dropped, and
where more than two edges meet at a point the straightest pair is kept.

Output: one line per reconstructed contour, closed rings marked."""


class CrustFromPoints(TerrainSkeletonAlgorithm):
    HELP = HELP_TEXT
    HELP_PAGE = "crustfrompoints"
    OUTLIER_SIGMA = "OUTLIER_SIGMA"
    OUTPUT = "OUTPUT"

    def name(self) -> str:
        return "crustfrompoints"

    def displayName(self) -> str:  # noqa: N802
        return self.tr("Contours from elevation points")

    def shortDescription(self) -> str:  # noqa: N802
        return self.tr("Contour lines rebuilt from elevation points with the one-step crust.")

    def tags(self) -> list:
        return [self.tr(t) for t in ("contour", "crust", "points", "delaunay", "voronoi", "terrain",
                                      "reconstruction", "lines")]

    def initAlgorithm(self, config=None) -> None:  # noqa: N802
        self.add_input("Elevation points", (QgsProcessing.TypeVectorPoint, QgsProcessing.TypeVectorLine),
                       "Points with Z or an elevation field; the vertices of a line layer also work.")
        self.add_elevation_field(ELEVATION_HELP_OF.format(what="point"))
        self.add_parameter(QgsProcessingParameterNumber(
            self.OUTLIER_SIGMA, self.tr("Outlier factor n (mean + n·σ)"), QgsProcessingParameterNumber.Double, 6.0,
            ), "Edges longer than the mean plus n standard deviations of their level are dropped.",
            advanced=True, decimals=2)
        self.add_parameter(QgsProcessingParameterFeatureSink(self.OUTPUT, self.tr("Contour lines"),
                                                             QgsProcessing.TypeVectorLine),
                           "One 3D line per reconstructed contour: elevation, closed.")

    def params_of(self, parameters, context):
        """The core's :class:`~..core.model.Params` of the crust (points mode), by their rules."""
        from ..core.model import Params
        return self.core_rule(Params, {"outlier_sigma": self.OUTLIER_SIGMA}, parameters, context, mode="points")

    def problem(self, parameters, context) -> str:
        self.params_of(parameters, context)
        return self.input_problem(parameters, context, "points")

    def processAlgorithm(self, parameters, context, feedback) -> dict:  # noqa: N802
        from ..core.levels import build_layers
        from ..core.model import Cancelled, InputError
        from ..core.skeleton.crust import run_crust

        source, field, field_chosen = self.elevation_field_of(parameters, context, "points")
        log = RunLog(feedback)
        try:
            params = self.params_of(parameters, context)
            contours, crs = read_source(self, source, field, "points", context, feedback, field_chosen=field_chosen,
                                        layer=self.parameterAsVectorLayer(parameters, self.INPUT, context))
            layers, origin = build_layers(contours.xy, contours.offsets, contours.closed, contours.elevation,
                                          contours.contour_id, contours.part_index)
            if contours.report is not None:
                log.lines(dataclasses.replace(contours.report, levels=len(layers)).lines())
            chains = run_crust(layers, params, progress=lambda d, t, z: feedback.setProgress(10 + 80 * d / t),
                               cancelled=feedback.isCanceled)
        except Cancelled:
            return {}
        except InputError as exc:
            raise QgsProcessingException(str(exc)) from None
        table = _chains_table(chains, origin)
        made = RunOutputs(self, parameters, context)
        sink, dest = made.sink(self.OUTPUT, fields_of(["elevation", "closed"]), QgsWkbTypes.LineStringZ, crs)
        if sink is None:
            raise QgsProcessingException(self.invalidSinkError(parameters, self.OUTPUT))
        try:
            n = write_tables_bulk(table, sink, feedback, 90.0, 100.0)
        except Cancelled:
            return {}
        except Exception as exc:                     # no half output: remove what was written
            sink = None
            made.discard(log, exc)
            raise
        log.info(f"{n} contour lines")
        sigma = self.parameterAsDouble(parameters, self.OUTLIER_SIGMA, context)
        set_name(context, dest, output_name(source.sourceName(), "contours from points",
                                            [] if sigma == 6.0 else [f"n {number_text(sigma)}"]))
        return {self.OUTPUT: dest}


def _chains_table(chains, origin):
    """The reconstructed chains of every level as one table of 3D lines (elevation, closed)."""
    from ..core.io.tables import Column, Table
    coords, counts, elev, closed = [], [], [], []
    for z, xy, offs, cl in chains:
        coords.append(np.column_stack([xy + origin, np.full(len(xy), z)]))
        counts.append(np.diff(offs))
        elev.append(np.full(len(cl), z))
        closed.append(np.asarray(cl, dtype=bool))
    offsets = np.concatenate([[0], np.cumsum(np.concatenate(counts))]).astype(np.int64)
    return Table("crust", np.concatenate(coords).reshape(-1, 3), offsets,
                 (Column("elevation", np.concatenate(elev)), Column("closed", np.concatenate(closed))))
