"""terrainskeleton:skeleton3d — Terrain skeleton from contours (the 3D skeleton, its nodes and arcs, the
structure lines)."""
from __future__ import annotations

from qgis.core import (
    QgsProcessing,
    QgsProcessingException,
    QgsProcessingParameterBoolean,
    QgsProcessingParameterDistance,
    QgsProcessingParameterEnum,
    QgsProcessingParameterFeatureSink,
    QgsProcessingParameterFeatureSource,
    QgsProcessingParameterNumber,
    QgsWkbTypes,
)

from .base import CONTOUR_TYPES, CONTOURS_HELP, TerrainSkeletonAlgorithm
from .common import (
    RunOutputs,
    SinkWriter,
    coordinates_unit,
    domain_problem,
    fields_of,
    read_domain,
    read_source,
)
from .console import LevelFeedback, RunLog
from .naming import output_name, skeleton_details, structure_details
from .styles import RunLayers, style_output

HELP_TEXT = """Computes the 3D terrain skeleton of contour lines: for every elevation level the medial
axis of its contours (Delaunay triangulation and Gold and Snoeyink's one-step crust/skeleton
test), pruned to the target map scale, and joined level to level by 3D arcs.

Scale rule. A skeleton branch describes a bend or lobe of a contour. It is kept only when that
feature would still be visible on the target map: its potential residual (the length of contour
it spans) must be at least SVO × π/2, where the smallest visible object
SVO = D × (target scale − source scale), D being the smallest diameter you can draw on the target
map. Going from 1:10 000 to 1:50 000 with D = 0.6 mm gives SVO = 24 m: contour bends shorter
than about 38 m are dropped. A larger target scale denominator keeps less.

Contours are densified first so that no skeleton edge can cross a contour. Geographic layers are
reprojected to the UTM zone of their centre. With no elevation field and no Z, a numeric field
named like an elevation (elev, elevation, height, z, contour, level, ...) is used; a point layer
is read in points mode.

Structure lines. The valley lines (thalwegs) and ridge lines as connected 3D networks: each
line runs from level to level along the skeleton between the contours, its height exact where
it crosses a contour; a line begins where the area draining into it reaches the minimum
contributing area (default: a square of 8 contour spacings a side), and carries its Strahler
order, the line it flows into and that area. They are loaded styled by order (main valleys
thick and blue, ridges brown); the per-level skeleton is then loaded unticked.

Outputs: Valleys and Ridges (the structure lines), Skeleton (kept branches, class
internal/external/background), Pruned branches (below the threshold; loaded hidden), Arcs
between levels (3D segments; loaded hidden), and optionally Crust (the contours as labelled)
and Spheres (terrain collision proxy)."""


class Skeleton3D(TerrainSkeletonAlgorithm):
    HELP = HELP_TEXT
    HELP_PAGE = "skeleton3d"
    MODE = "MODE"
    OUTLIER_SIGMA = "OUTLIER_SIGMA"
    THRESHOLD = "THRESHOLD"
    SKELETON = "SKELETON"
    PRUNED = "PRUNED"
    ARCS = "ARCS"
    CRUST = "CRUST"
    SPHERES = "SPHERES"
    NODES = "NODES"
    DOMAIN = "DOMAIN"
    MEDIAL_SAMPLING = "MEDIAL_SAMPLING"
    SPATIAL_INDEX = "SPATIAL_INDEX"
    VALLEYS = "VALLEYS"
    RIDGES = "RIDGES"
    MIN_AREA = "MIN_AREA"

    MODES = ("lines", "points")

    def name(self):
        return "skeleton3d"

    def displayName(self):  # noqa: N802
        return self.tr("Terrain skeleton from contours")

    def shortDescription(self):  # noqa: N802
        return self.tr("Ridges and valleys of contour lines as a 3D skeleton, pruned to a map scale.")

    def tags(self):
        return [self.tr(t) for t in ("medial axis", "skeleton", "ridge", "valley", "thalweg", "voronoi",
                                      "delaunay", "contour", "terrain", "generalize", "generalization",
                                      "3d", "crust")]

    def initAlgorithm(self, config=None):  # noqa: N802
        add = self.add_parameter

        self.add_input(types=CONTOUR_TYPES + (QgsProcessing.TypeVectorPoint,),
                       help_text=CONTOURS_HELP + " In points mode, elevation points.")
        self.add_elevation_field()
        add(QgsProcessingParameterEnum(
            self.MODE, self.tr("Input is"),
            [self.tr("Contour lines"), self.tr("Elevation points (reconstruct the contours)")],
            defaultValue=0),
            "Contour lines: the lines are the contours. Elevation points: the contours are "
            "reconstructed from the points of each level with the one-step crust. A point layer "
            "is always read as elevation points.")
        add(QgsProcessingParameterNumber(
            self.OUTLIER_SIGMA, self.tr("Points mode: crust outlier factor n (mean + n·σ)"),
            QgsProcessingParameterNumber.Double, 6.0),
            "Reconstructed contour edges longer than the mean plus n standard deviations of their "
            "level are dropped.", advanced=True, decimals=2)
        self.add_scales()
        add(QgsProcessingParameterDistance(
            self.THRESHOLD, self.tr("Residual threshold (replaces the scale rule)"), None, self.INPUT,
            optional=True),
            "When given, branches with a potential residual below this distance (in the layer's "
            "units) are pruned, whatever the scales.", advanced=True, decimals=2)
        add(self.area_parameter(QgsProcessingParameterNumber(
            self.MIN_AREA, self.tr("Structure lines: minimum contributing area"),
            QgsProcessingParameterNumber.Double, None, optional=True)),
            "A valley or ridge line begins where the area draining into it reaches this area, in the "
            "unit of the layer's CRS squared (as --min-area): m² for a metric CRS and for a geographic "
            "one (reprojected to UTM), ft² for feet; the dialog shows the unit beside the value once a "
            "layer is chosen. Empty: a square of 8 contour spacings a side, the spacing being the "
            "median distance from a level's contour vertices to the next lower level's lines.",
            advanced=True)
        add(QgsProcessingParameterFeatureSource(
            self.DOMAIN, self.tr("Data domain (polygons; default: convex hull of the contours)"),
            [QgsProcessing.TypeVectorPolygon], optional=True),
            "Skeleton edges whose empty disc reaches beyond this area depend on what lies beyond the "
            "data; they are never kept (written to the pruned output with bounded = 0).", advanced=True)
        add(QgsProcessingParameterBoolean(
            self.MEDIAL_SAMPLING, self.tr("Refine sparse contours for the medial axis"), True),
            "Split contour segments that are long against the empty circles beside them, so that "
            "the skeleton of sparsely digitized contours follows the true medial axis.", advanced=True)
        add(QgsProcessingParameterBoolean(
            self.SPATIAL_INDEX, self.tr("Give file outputs a spatial index"), False),
            "Build each GeoPackage, SQLite or FlatGeobuf output's spatial index (R-tree), as the "
            "command line's --spatial-index does. It makes zoomed-in display faster and costs "
            "about as much time as writing the features; temporary layers are not affected.",
            advanced=True)
        outputs = (
            (self.VALLEYS, "Valleys (structure lines)", QgsProcessing.TypeVectorLine, True, True,
             "Valley lines (thalwegs), 3D, one feature between meeting points, downhill: line_id, "
             "to_line (the line it flows into, which starts where it ends; NULL at an outlet: the "
             "data's border, or a closed depression no pass was found out of), order (Strahler), area "
             "(contributing area at its lower end), z_top, z_bottom, length_3d, levels (contour "
             "levels it crosses)."),
            (self.RIDGES, "Ridges (structure lines)", QgsProcessing.TypeVectorLine, True, True,
             "Ridge lines (divides), 3D, uphill toward their summit, with the fields of the valleys "
             "on the terrain turned upside down (to_line along the divides over the saddles from "
             "summit to summit: a ridge shares with it the end where that flow leaves it)."),
            (self.SKELETON, "Skeleton", QgsProcessing.TypeVectorLine, True, True,
             "Kept skeleton branches, 3D lines at their level's elevation: elevation, class "
             "(internal, external, background), residual_min, residual_max (NULL: infinite), "
             "length, contour_id, layer, branch_id, from_node and to_node (the nodes it joins), "
             "landform (ridge, valley, unknown), bounded (0: its empty disc reaches beyond the data)."),
            (self.PRUNED, "Pruned branches", QgsProcessing.TypeVectorLine, True, True,
             "Branches whose residual is below the threshold, with the skeleton's fields "
             "(loaded hidden)."),
            (self.ARCS, "Arcs between levels", QgsProcessing.TypeVectorLine, True, True,
             "3D segments joining the skeletons of consecutive levels: z_upper, z_lower, "
             "length_2d, length_3d, upper_branch and lower_branch (the branch_id at each end), "
             "upper_node and lower_node (a node_id where an end is a node; loaded hidden)."),
            (self.CRUST, "Crust (contours as labelled)", QgsProcessing.TypeVectorLine, True, False,
             "The contour parts as the triangulation labelled them: elevation, closed, contour_id."),
            (self.SPHERES, "Spheres", QgsProcessing.TypeVectorPoint, True, False,
             "Centres of the spheres through each kept skeleton triangle and the level above "
             "(radius, layer): a terrain collision proxy."),
            (self.NODES, "Nodes (summits, pits, junctions, ends)", QgsProcessing.TypeVectorPoint, True, True,
             "Nodes of the kept skeleton: node_id, kind (summit, pit, junction, end), elevation, "
             "layer, degree; branches refer to them by from_node and to_node."),
        )
        for key, label, kind, optional, by_default, help_text in outputs:
            add(QgsProcessingParameterFeatureSink(key, self.tr(label), kind, optional=optional,
                                                  createByDefault=by_default), help_text)

    def area_parameter(self, param):
        """``param``, an area in the unit of INPUT's CRS squared, with the dialog's widget that
        shows that unit beside it (:mod:`.widgets`)."""
        try:
            from .widgets import area_metadata
        except ImportError:             # no Processing GUI here (qgis_process): the plain number
            param.setMetadata({"widget_wrapper": {"decimals": 0}})
        else:
            param.setMetadata(area_metadata(self.INPUT))
        return param

    def params_of(self, parameters, context, **fixed):
        """The core's :class:`~..core.model.Params` of a run (``fixed``: mode, medial sampling),
        by their rules; a value breaking one is refused naming the parameter (InputError)."""
        from ..core.model import Params
        keys = {**self.SCALE_KEYS, "outlier_sigma": self.OUTLIER_SIGMA, "threshold": self.THRESHOLD}
        return self.core_rule(Params, keys, parameters, context, **fixed)

    def min_area_of(self, parameters, context) -> float | None:
        """MIN_AREA by the core's rule (None: the default), a refusal naming the area's unit
        when INPUT's CRS gives it (:func:`.common.coordinates_unit`)."""
        from ..core.structure import check_min_area
        source = self.parameterAsSource(parameters, self.INPUT, context)
        unit = coordinates_unit(source) if source is not None else None
        return self.core_rule(check_min_area, {"min_area": self.MIN_AREA}, parameters, context, unit=unit)

    def problem(self, parameters, context) -> str:
        source = self.parameterAsSource(parameters, self.INPUT, context)
        points = self.MODES[self.parameterAsEnum(parameters, self.MODE, context)] == "points" or (
            source is not None and QgsWkbTypes.geometryType(source.wkbType()) == QgsWkbTypes.PointGeometry)
        self.params_of(parameters, context, mode="points" if points else "lines")
        self.min_area_of(parameters, context)
        return (self.input_problem(parameters, context, "points" if points else "contour lines")
                or domain_problem(self, parameters, context) or self.output_problem(parameters, context))

    def output_problem(self, parameters, context) -> str:
        """Every output is optional (valleys and ridges alone are a run), but a run needs one."""
        keys = (self.VALLEYS, self.RIDGES, self.SKELETON, self.PRUNED, self.ARCS, self.CRUST, self.SPHERES,
                self.NODES)
        def given(key):
            # the value as given (parameterAsOutputLayer would register a layer to load)
            raw = parameters.get(key)
            return str(raw.sink.staticValue() if hasattr(raw, "sink") else raw or "")
        if any(given(k) for k in keys):
            return ""
        return "no output chosen: choose at least one of " + ", ".join(keys)

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        from ..core.io.tables import (
            ARC_FIELDS,
            CRUST_FIELDS,
            NODE_FIELDS,
            SKELETON_FIELDS,
            SPHERE_FIELDS,
            STRUCTURE_FIELDS,
        )
        from ..core.model import Cancelled, InputError, Params
        from ..core.skeleton.run import run_skeleton
        from ..core.source import ContoursSource

        source, field, field_chosen = self.elevation_field_of(parameters, context)
        log = RunLog(feedback)
        mode = self.MODES[self.parameterAsEnum(parameters, self.MODE, context)]
        if mode == "lines" and QgsWkbTypes.geometryType(source.wkbType()) == QgsWkbTypes.PointGeometry:
            mode = "points"
            log.info(self.tr("{} is a point layer: read in points mode (the contours are "
                             "reconstructed from the points)").format(source.sourceName() or "The input"))
        try:
            params = self.params_of(parameters, context, mode=mode,
                                    medial_sampling=self.parameterAsBool(parameters, self.MEDIAL_SAMPLING, context))
            min_area = self.min_area_of(parameters, context)
        except InputError as exc:
            raise QgsProcessingException(str(exc)) from None
        made = RunOutputs(self, parameters, context)
        spatial_index = self.parameterAsBool(parameters, self.SPATIAL_INDEX, context)
        sink = writer = None
        sinks, dests = {}, {}
        try:
            contours, crs = read_source(self, source, field, mode, context, feedback, field_chosen=field_chosen,
                                        layer=self.parameterAsVectorLayer(parameters, self.INPUT, context))
            plan = ((self.VALLEYS, "valleys", STRUCTURE_FIELDS, QgsWkbTypes.LineStringZ),
                    (self.RIDGES, "ridges", STRUCTURE_FIELDS, QgsWkbTypes.LineStringZ),
                    (self.SKELETON, "skeleton", SKELETON_FIELDS, QgsWkbTypes.LineStringZ),
                    (self.PRUNED, "pruned", SKELETON_FIELDS, QgsWkbTypes.LineStringZ),
                    (self.ARCS, "arcs", ARC_FIELDS, QgsWkbTypes.LineStringZ),
                    (self.CRUST, "crust", CRUST_FIELDS, QgsWkbTypes.LineStringZ),
                    (self.SPHERES, "spheres", SPHERE_FIELDS, QgsWkbTypes.PointZ),
                    (self.NODES, "nodes", NODE_FIELDS, QgsWkbTypes.PointZ))
            for key, table, names, wkb_type in plan:
                sink, dest = made.layer_file(key, table, contours.crs_wkt, spatial_index=spatial_index)
                if sink is None:
                    sink, dest = made.sink(key, fields_of(names), wkb_type, crs, spatial_index=spatial_index)
                if sink is None:
                    continue
                sinks[table], dests[key] = sink, dest
            writer = SinkWriter(sinks, feedback)

            # levels stream into the sinks as they are computed; spheres only when asked for
            domain_source = self.parameterAsSource(parameters, self.DOMAIN, context)
            domain = read_domain(domain_source, crs, context, log) if domain_source is not None else None
            structure = "valleys" in sinks or "ridges" in sinks
            levels = ContoursSource(contours, mode=mode)
            n_levels = max(len(levels.elevations), 1)
            # the bar moves inside a level too (one contour of millions of vertices is one level)
            # (the next level is computed before the one before it is reported done: never back)
            shown = [0.0]

            def forward(value):
                shown[0] = max(shown[0], value)
                feedback.setProgress(shown[0])

            # the structure lines after the last level: the bar's last tenth
            span = 85.0 if structure else 95.0
            run_skeleton(levels, params, writer, spheres="spheres" in sinks,
                         progress=LevelFeedback(log, forward, span=span),
                         stage=lambda level, fraction, _n: forward(5.0 + span * (level + fraction) / n_levels),
                         structure_stage=lambda fraction: forward(90.0 + 10.0 * fraction),
                         cancelled=feedback.isCanceled, domain=domain, log=lambda line: log.lines([line]),
                         structure=structure, min_area=min_area)
            writer.close()
            outputs = {}
            run = RunLayers()
            for key, table, _, _ in plan:
                if key not in dests:
                    continue
                log.info(f"{table}: {writer.features[table]} features")
                what = {"skeleton": "skeleton", "pruned": "pruned branches", "arcs": "arcs between levels",
                        "crust": "contours as labelled", "spheres": "spheres", "nodes": "nodes",
                        "valleys": "valleys", "ridges": "ridges"}[table]
                details = (structure_details(params, Params(), min_area) if table in ("valleys", "ridges")
                           else skeleton_details(params, Params()))
                style_output(context, dests[key], table, output_name(source.sourceName(), what, details),
                             target_scale=params.target_scale, hide_skeleton=structure, run=run)
                outputs[key] = dests[key]
            feedback.setProgress(100.0)
        except Cancelled:
            log.info("Cancelled")
            return {}
        except Exception as exc:                     # no half output: remove what was written
            sink = writer = None
            sinks.clear()
            made.discard(log, exc)
            if isinstance(exc, InputError):
                raise QgsProcessingException(str(exc)) from None
            raise
        return outputs
