"""terrainskeleton:liopenshaw — Generalize contours (Li–Openshaw), never making them cross."""
from __future__ import annotations

import dataclasses

import numpy as np
from qgis.core import (QgsFeature, QgsFeatureRequest, QgsFeatureSink, QgsGeometry, QgsProcessing,
                       QgsProcessingException, QgsProcessingParameterBoolean,
                       QgsProcessingParameterEnum,
                       QgsProcessingParameterFeatureSink, QgsProcessingParameterFeatureSource,
                       QgsProcessingParameterDistance, QgsProcessingParameterField,
                       QgsProcessingParameterNumber, QgsProcessingParameterScale, QgsWkbTypes)

from .base import GROUP_GENERALIZATION, TerrainSkeletonAlgorithm, elevation_field
from .common import push_lines, read_source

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
    INPUT = "INPUT"
    ELEVATION_FIELD = "ELEVATION_FIELD"
    METHOD = "METHOD"
    SOURCE_SCALE = "SOURCE_SCALE"
    TARGET_SCALE = "TARGET_SCALE"
    SVO_DIAMETER = "SVO_DIAMETER"
    SVO = "SVO"
    TOPOLOGY = "TOPOLOGY"
    DROP_SMALL_RINGS = "DROP_SMALL_RINGS"
    OUTPUT = "OUTPUT"

    METHODS = ("vector", "raster")

    HELP_PAGE = "liopenshaw"

    def name(self):
        return "liopenshaw"

    def shortDescription(self):  # noqa: N802
        return self.tr("Contours simplified for a smaller map scale, never crossing each other.")

    def tags(self):
        return [self.tr(t) for t in ("generalize", "generalization", "simplify", "smooth", "li-openshaw",
                                      "contour", "topology", "voronoi", "scale", "cartography")]

    def displayName(self):  # noqa: N802
        return self.tr("Generalize contours (Li–Openshaw)")

    def initAlgorithm(self, config=None):  # noqa: N802
        add = self.add_parameter

        add(QgsProcessingParameterFeatureSource(
            self.INPUT, self.tr("Contour lines"), [QgsProcessing.TypeVectorLine, QgsProcessing.TypeVectorPolygon]),
            "Contour lines or polygons (every ring is a contour), 2D with an elevation field or 3D.")
        add(QgsProcessingParameterField(
            self.ELEVATION_FIELD, self.tr("Elevation field"), None, self.INPUT,
            QgsProcessingParameterField.Numeric, optional=True),
            "Numeric field holding each contour's elevation. Leave empty to use the geometry's Z.")
        add(QgsProcessingParameterEnum(
            self.METHOD, self.tr("Method"), [self.tr("Vector (circle of radius SVO)"),
                                             self.tr("Raster (grid of SVO cells)")], defaultValue=0),
            "Vector: the midpoint of each chord of a circle of radius SVO walking the line. "
            "Raster: one point per passage through a cell of an SVO grid.")
        add(QgsProcessingParameterScale(self.SOURCE_SCALE, self.tr("Source map scale"), 10000.0),
            "Scale of the map the contours come from (10000 for 1:10 000).")
        add(QgsProcessingParameterScale(self.TARGET_SCALE, self.tr("Target map scale"), 50000.0),
            "Scale of the map to generalize to; smaller than the source scale (a larger denominator).")
        add(QgsProcessingParameterNumber(
            self.SVO_DIAMETER, self.tr("Smallest visible diameter on the map (mm)"),
            QgsProcessingParameterNumber.Double, 0.6, minValue=0.01),
            "Smallest diameter that can be drawn and seen on the target map, 0.5–0.7 mm.", advanced=True,
            decimals=2)
        add(QgsProcessingParameterDistance(
            self.SVO, self.tr("Smallest visible object (replaces the scales)"), None, self.INPUT,
            optional=True, minValue=0.0),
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

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        from ..core.generalize.level import generalize_levels
        from ..core.generalize.params import GeneralizeParams, GeneralizeReport, svo_line
        from ..core.model import Cancelled, InputError
        from ..core.levels import build_layers, extent_of
        from ..core.report import ReadReport

        source = self.parameterAsSource(parameters, self.INPUT, context)
        if source is None:
            raise QgsProcessingException(self.invalidSourceError(parameters, self.INPUT))
        field, chosen, problem = elevation_field(source, self.parameterAsString(parameters, self.ELEVATION_FIELD, context))
        if problem:
            raise QgsProcessingException(problem)
        svo_text = self.parameterAsString(parameters, self.SVO, context)
        svo = self.parameterAsDouble(parameters, self.SVO, context) if svo_text not in ("", None, "None") else None
        try:
            params = GeneralizeParams(
                method=self.METHODS[self.parameterAsEnum(parameters, self.METHOD, context)],
                source_scale=self.parameterAsDouble(parameters, self.SOURCE_SCALE, context),
                target_scale=self.parameterAsDouble(parameters, self.TARGET_SCALE, context),
                svo_mm=self.parameterAsDouble(parameters, self.SVO_DIAMETER, context),
                svo=svo if svo else None,
                topology=self.parameterAsBoolean(parameters, self.TOPOLOGY, context),
                drop_small_rings=self.parameterAsBoolean(parameters, self.DROP_SMALL_RINGS, context))
        except InputError as exc:
            raise QgsProcessingException(str(exc)) from None
        try:
            contours, crs = read_source(self, source, field, "lines", context, feedback, field_chosen=chosen)
            params = dataclasses.replace(params, metres_per_unit=contours.metres_per_unit)
            layers, origin = build_layers(contours.xy, contours.offsets, contours.closed, contours.elevation,
                                          contours.contour_id, contours.part_index)
            read = dataclasses.replace(contours.report or ReadReport(source=source.sourceName()),
                                       levels=len(layers))
            push_lines(feedback, read.lines() + [svo_line(params)])
            _, tol, _ = extent_of(layers)
            z = not field
            multi = len(np.unique(contours.contour_id)) < len(contours.contour_id)
            wkb_type = QgsWkbTypes.MultiLineString if multi else QgsWkbTypes.LineString
            if z:
                wkb_type = QgsWkbTypes.addZ(wkb_type)
            sink, dest = self.parameterAsSink(parameters, self.OUTPUT, context, source.fields(), wkb_type, crs)
            if sink is None:
                raise QgsProcessingException(self.invalidSinkError(parameters, self.OUTPUT))
            attributes = {f.id(): f.attributes() for f in source.getFeatures(
                QgsFeatureRequest().setFlags(QgsFeatureRequest.NoGeometry))}

            def progress(done, total, res):
                feedback.setProgress(10.0 + 90.0 * done / total)

            done, written = [], 0
            for res in generalize_levels(layers, params, tol, origin=(0.0, 0.0), progress=progress,
                                         cancelled=feedback.isCanceled):
                written += _write_level(sink, res, origin, attributes, multi, z)
                done.append(res.report)
            push_lines(feedback, GeneralizeReport(tuple(done), params.radius, params).lines())
            if contours.reprojected_to:
                push_lines(feedback, [f"output CRS: {contours.reprojected_to}"])
            feedback.pushInfo(f"contours: {written} features")
        except Cancelled:
            feedback.pushInfo("Cancelled")
            return {}
        except InputError as exc:
            raise QgsProcessingException(str(exc)) from None
        return {self.OUTPUT: dest}


def _write_level(sink, level, origin, attributes, multi, z) -> int:
    """One generalized level as features: one per input feature, its parts in input order."""
    from ..core.io import wkb

    counts = np.diff(level.offsets)
    feats = []
    order = np.lexsort((np.asarray(level.part_index), np.asarray(level.contour_id)))
    fids = np.asarray(level.contour_id)[order]
    starts = np.flatnonzero(np.concatenate([[True], fids[1:] != fids[:-1]])) if len(fids) else []
    bounds = list(starts) + [len(fids)]
    groups = [order[bounds[g]:bounds[g + 1]] for g in range(len(starts))] if multi else [[k] for k in order]
    for group in groups:
        lines = []
        for k in group:
            xy = level.xy[level.offsets[k]:level.offsets[k] + counts[k]] + origin
            if level.closed[k]:
                xy = np.vstack([xy, xy[:1]])
            coords = np.column_stack([xy, np.full(len(xy), level.elevation)]) if z else xy
            lines.append(coords)
        geom = QgsGeometry()
        geom.fromWkb(wkb.multilinestring(lines, z) if multi else wkb.linestring(lines[0], z))
        feat = QgsFeature()
        feat.setGeometry(geom)
        feat.setAttributes(attributes.get(int(level.contour_id[group[0]]), []))
        feats.append(feat)
    if feats and not sink.addFeatures(feats, QgsFeatureSink.FastInsert):
        raise QgsProcessingException(f"could not write features: {sink.lastError()}")
    return len(feats)
