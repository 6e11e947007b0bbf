"""terrainskeleton:liopenshaw — Generalize contours (Li–Openshaw), never making them cross."""
from __future__ import annotations

import numpy as np
from qgis.core import (
    QgsFeatureRequest,
    QgsProcessing,
    QgsProcessingException,
    QgsProcessingParameterBoolean,
    QgsProcessingParameterDistance,
    QgsProcessingParameterEnum,
    QgsProcessingParameterFeatureSink,
    QgsWkbTypes,
)

from .base import GROUP_GENERALIZATION, TerrainSkeletonAlgorithm
from .common import SinkWriter, read_source
from .console import RunLog
from .naming import generalize_details, output_name, set_name

HELP_TEXT = """Generalizes contour lines for a smaller map scale with Li and Openshaw's natural
principle, so that no two contours of one level, or of adjacent levels, cross.

Method. Vector: a circle whose radius is the smallest visible object (SVO) walks along each
contour; each chord between where the contour enters and leaves it is replaced by its midpoint.
Raster: a grid of SVO-sized cells, one point per passage of the contour through a cell.
SVO = D × (target scale − source scale), D the smallest diameter you can draw on the target map
(1:10 000 to 1:50 000 with 0.6 mm: 24 m), or given directly as a distance. End points are kept
and rings stay closed; a ring too small for three points is kept as a minimal ring of three of
its own points unless you let it vanish.

Topology safety. Every contour may move only inside the region of points nearer to it than to
any other contour of its level and of the levels just above and below. These regions do not
overlap, so the generalized contours cannot cross (when the input had no crossings). Stretches
that would leave their region are generalized again more finely, down to the original vertices;
the log says how many. Turn it off for plain Li–Openshaw.

Output: the generalized contours with the input's fields, one feature per input feature and
level."""


class LiOpenshaw(TerrainSkeletonAlgorithm):
    HELP = HELP_TEXT
    GROUP = GROUP_GENERALIZATION
    METHOD = "METHOD"
    SVO = "SVO"
    TOPOLOGY = "TOPOLOGY"
    DROP_SMALL_RINGS = "DROP_SMALL_RINGS"
    OUTPUT = "OUTPUT"

    METHODS = ("vector", "raster")

    HELP_PAGE = "liopenshaw"

    def name(self) -> str:
        return "liopenshaw"

    def shortDescription(self) -> str:  # noqa: N802
        return self.tr("Contours simplified for a smaller map scale, never crossing each other.")

    def tags(self) -> list:
        return [self.tr(t) for t in ("generalize", "generalization", "simplify", "smooth", "li-openshaw",
                                      "contour", "topology", "voronoi", "scale", "cartography")]

    def displayName(self) -> str:  # noqa: N802
        return self.tr("Generalize contours")

    def initAlgorithm(self, config=None) -> None:  # noqa: N802
        add = self.add_parameter

        self.add_input()
        self.add_elevation_field()
        add(QgsProcessingParameterEnum(
            self.METHOD, self.tr("Method"), [self.tr("Vector (circle of radius SVO)"),
                                             self.tr("Raster (grid of SVO cells)")], defaultValue=0),
            "Vector: the midpoint of each chord of a circle of radius SVO walking the line. "
            "Raster: one point per passage through a cell of an SVO grid.")
        self.add_scales()
        add(QgsProcessingParameterDistance(
            self.SVO, self.tr("Smallest visible object (replaces the scales)"), None, self.INPUT,
            optional=True),
            "When given, the circle radius or cell size in the layer's units, whatever the scales.",
            advanced=True, decimals=2)
        add(QgsProcessingParameterBoolean(
            self.TOPOLOGY, self.tr("Keep contours from crossing (topology safety)"), defaultValue=True),
            "Each contour stays in the region nearer to it than to any other contour of its level and "
            "the adjacent levels; off: plain Li–Openshaw.")
        add(QgsProcessingParameterBoolean(
            self.DROP_SMALL_RINGS, self.tr("Drop rings smaller than the SVO"), defaultValue=False),
            "A ring too small for three points vanishes instead of staying as a minimal ring.", advanced=True)
        self.addParameter(QgsProcessingParameterFeatureSink(
            self.OUTPUT, self.tr("Generalized contours"), QgsProcessing.TypeVectorLine))

    def params_of(self, parameters, context):
        """The core's :class:`~..core.generalize.params.GeneralizeParams` of a run, by their
        rules; a value breaking one is refused naming the parameter (InputError)."""
        from ..core.generalize.params import GeneralizeParams
        return self.core_rule(GeneralizeParams, {**self.SCALE_KEYS, "svo": self.SVO}, parameters, context,
                              method=self.METHODS[self.parameterAsEnum(parameters, self.METHOD, context)],
                              topology=self.parameterAsBoolean(parameters, self.TOPOLOGY, context),
                              drop_small_rings=self.parameterAsBoolean(parameters, self.DROP_SMALL_RINGS, context))

    def problem(self, parameters, context) -> str:
        self.params_of(parameters, context)
        return self.input_problem(parameters, context)

    def processAlgorithm(self, parameters, context, feedback) -> dict:  # noqa: N802
        from ..core.generalize.params import GeneralizeParams
        from ..core.generalize.run import LAYER, contour_geometry, run_generalize
        from ..core.model import Cancelled, InputError

        source, field, chosen = self.elevation_field_of(parameters, context)
        log = RunLog(feedback)
        try:
            params = self.params_of(parameters, context)
        except InputError as exc:
            raise QgsProcessingException(str(exc)) from None
        try:
            contours, crs = read_source(self, source, field, "lines", context, feedback, field_chosen=chosen,
                                       layer=self.parameterAsVectorLayer(parameters, self.INPUT, context))
            geometry = contour_geometry(contours)
            wkb_type = QgsWkbTypes.MultiLineString if geometry.startswith("Multi") else QgsWkbTypes.LineString
            if geometry.endswith(" Z"):
                wkb_type = QgsWkbTypes.addZ(wkb_type)
            sink, dest = self.parameterAsSink(parameters, self.OUTPUT, context, source.fields(), wkb_type, crs)
            if sink is None:
                raise QgsProcessingException(self.invalidSinkError(parameters, self.OUTPUT))
            writer = SinkWriter({LAYER: sink}, feedback)
            report = run_generalize(contours, params, writer, attributes=_attributes(source),
                                    progress=lambda done, total, _res: feedback.setProgress(10.0 + 90.0 * done / total),
                                    cancelled=feedback.isCanceled, log=lambda line: log.lines([line]))
            log.info(f"contours: {report.features} features")
            set_name(context, dest, output_name(source.sourceName(), "generalized",
                                                generalize_details(params, GeneralizeParams())))
        except Cancelled:
            log.info("Cancelled")
            return {}
        except InputError as exc:
            raise QgsProcessingException(str(exc)) from None
        return {self.OUTPUT: dest}


def _attributes(source):
    """The fields of every feature of a Processing source, by feature id, for the output."""
    from ..core.io.vector import AttributeTable
    fids, rows = [], []
    for f in source.getFeatures(QgsFeatureRequest().setFlags(QgsFeatureRequest.NoGeometry)):
        fids.append(f.id())
        rows.append(f.attributes())
    names = tuple(f.name() for f in source.fields())
    columns = []
    for k in range(len(names)):
        col = np.empty(len(rows), dtype=object)
        col[:] = [r[k] if k < len(r) else None for r in rows]
        columns.append(col)
    fids = np.asarray(fids, dtype=np.int64)
    order = np.argsort(fids, kind="stable")
    return AttributeTable(names, tuple(columns), fids[order], order)
