"""Styles and names for the outputs when QGIS loads them.

Valleys and ridges (the structure lines) are blue and brown, wider with their Strahler order,
higher orders on top; with them the per-level skeleton and its nodes are loaded unticked, and
a run's layers stand in the layer tree in :data:`TREE_ORDER` (the structure lines on top),
whatever order QGIS loads them in. The
skeleton is drawn by rules that follow the map's scale: internal branches always, the
other branches only where they still read at the scale shown (their contour length, the
potential residual, at least :data:`SHOWN_RESIDUAL_MM` on the map, and the branch itself at
least :data:`SHOWN_LENGTH_MM` long), so that an overview shows the main ridges and valleys and
the short branches of every level appear as one zooms in. Ridges and valleys are two colours
(or, without the ``landform`` field, levels are graduated colours); the class is the line
style (internal solid and wide, external dashed, background dotted). Junctions and ends of the
nodes likewise appear when zoomed in; summits and pits always. Pruned branches and arcs are
loaded but hidden in the layer tree. Every output gets a 3D renderer at its absolute Z, and
its decimal fields are shown rounded. A DEM is coloured by elevation and shaded by a hillshade
layer above it (:class:`DemStyler`).
"""
import math

import numpy as np
from qgis.core import (
    QgsColorRampShader,
    QgsEditorWidgetSetup,
    QgsFeatureRequest,
    QgsGradientColorRamp,
    QgsGradientStop,
    QgsGraduatedSymbolRenderer,
    QgsHillshadeRenderer,
    QgsLineSymbol,
    QgsMarkerSymbol,
    QgsPainting,
    QgsProcessingLayerPostProcessorInterface,
    QgsProperty,
    QgsRasterBandStats,
    QgsRasterDataProvider,
    QgsRasterLayer,
    QgsRasterPipe,
    QgsRasterShader,
    QgsRendererRange,
    QgsRuleBasedRenderer,
    QgsSingleBandPseudoColorRenderer,
    QgsSingleSymbolRenderer,
    QgsSymbolLayer,
    QgsUnitTypes,
    QgsWkbTypes,
)
from qgis.PyQt import sip
from qgis.PyQt.QtCore import QVariant
from qgis.PyQt.QtGui import QColor

#: class -> (stroke width mm, dash pattern mm "dash;gap"): the line style of a skeleton branch,
#: internal solid and wide, external dashed, background dotted (a pattern in mm stays visible at
#: any zoom, unlike Qt's pen styles, which scale with the thin width)
CLASS_LINES = {"internal": ("0.7", "1;0"), "external": ("0.25", "2.5;1.2"), "background": ("0.2", "0.4;1.0")}
#: drawn last = on top
CLASS_ORDER = {"internal": 2, "external": 1, "background": 0}
#: landform -> colour (SPEC's LANDFORM_NAMES)
LANDFORM_COLOURS = (("ridge", "#b2182b"), ("valley", "#2166ac"), ("unknown", "#8c8c8c"))
#: low to high levels
LEVEL_RAMP = ("#1b7837", "#a6dba0", "#dfc27d", "#8c510a")
LEVEL_CLASSES = 8
SIMPLE_STYLES = {
    "pruned": (QgsLineSymbol, {"color": "#b4b4b4", "width": "0.2"}),
    "arcs": (QgsLineSymbol, {"color": "#80555555", "width": "0.1"}),
    "crust": (QgsLineSymbol, {"color": "#6b4f2a", "width": "0.4"}),
    "spheres": (QgsMarkerSymbol, {"color": "#9467bd", "size": "1.2"}),
}
#: node kind -> (marker, colour, size mm): summits and pits stand out, junctions and ends small
NODE_MARKERS = (("summit", "triangle", "#b2182b", "2.6"), ("pit", "triangle", "#2166ac", "2.6"),
                ("junction", "circle", "#000000", "0.9"), ("end", "circle", "#8c8c8c", "0.6"))
#: loaded unticked in the layer tree: there, but not drawn over the skeleton
HIDDEN = ("pruned", "arcs")
#: a run's outputs in the layer tree, top to bottom: the structure lines read first (SPEC §18)
TREE_ORDER = ("valleys", "ridges", "nodes", "skeleton", "pruned", "arcs", "crust", "spheres")
#: 3D colour of each output
COLOURS_3D = {"skeleton": "#b2182b", "pruned": "#b4b4b4", "arcs": "#777777", "crust": "#6b4f2a",
              "spheres": "#9467bd", "valleys": "#1f5fb4", "ridges": "#8c510a"}
#: structure lines (SPEC §18): colour, and the stroke width in mm of order 1 and of each order
#: above it, up to a cap: main valleys thick and blue, ridges brown
STRUCTURE_STYLES = {"valleys": ("#1f5fb4", 0.3, 0.35, 2.2), "ridges": ("#8c510a", 0.25, 0.3, 1.8)}
#: decimals of the decimal fields in the attribute table (as in the algorithm's parameters); the
#: legend shows levels with as few decimals as they need, up to these
DECIMALS = 2
#: a branch other than an internal one is drawn when the contour length it stands for (its
#: potential residual) is at least this long on the map, and the branch itself at least
#: SHOWN_LENGTH_MM: at 1:25 000, 250 m of contour and 100 m of branch
SHOWN_RESIDUAL_MM = 10.0
SHOWN_LENGTH_MM = 4.0
#: junctions and ends are drawn at scales larger than this share of the target scale
NODES_SHOWN_BELOW = 0.2
#: a DEM's colours by elevation, low to high (a terrain ramp)
DEM_RAMP = ("#2b83ba", "#abdda4", "#ffffbf", "#fdae61", "#a6611a", "#f5f5f5")
#: the hillshade over the colours: its opacity and blend mode (multiply keeps the colours' hue)
HILLSHADE_OPACITY = 0.55


def _class_expression(index):
    cases = " ".join(f"WHEN \"class\" = '{name}' THEN '{spec[index]}'" for name, spec in CLASS_LINES.items())
    return f"CASE {cases} ELSE '{CLASS_LINES['background'][index]}' END"


def skeleton_symbol(colour):
    """A line symbol whose width and dash pattern follow the branch's class."""
    symbol = QgsLineSymbol.createSimple({"color": colour, "width": CLASS_LINES["internal"][0],
                                         "capstyle": "flat", "joinstyle": "round"})
    line = symbol.symbolLayer(0)
    line.setUseCustomDashPattern(True)
    line.setCustomDashPatternUnit(QgsUnitTypes.RenderMillimeters)
    line.setCustomDashVector([1.0, 0.0])
    line.setDataDefinedProperty(QgsSymbolLayer.PropertyStrokeWidth, QgsProperty.fromExpression(_class_expression(0)))
    line.setDataDefinedProperty(QgsSymbolLayer.PropertyCustomDash, QgsProperty.fromExpression(_class_expression(1)))
    return symbol


def _draw_order(renderer):
    """Internal branches on top of external ones, background at the bottom."""
    cases = " ".join(f"WHEN \"class\" = '{name}' THEN {rank}" for name, rank in CLASS_ORDER.items())
    renderer.setOrderBy(QgsFeatureRequest.OrderBy([QgsFeatureRequest.OrderByClause(f"CASE {cases} ELSE 0 END", True)]))
    renderer.setOrderByEnabled(True)
    return renderer


def shown_at_scale(metres_per_unit=1.0):
    """The expression that tells whether a branch reads at the map's scale (``@map_scale``):
    internal branches always; another when its residual and its length on the map reach
    :data:`SHOWN_RESIDUAL_MM` and :data:`SHOWN_LENGTH_MM` (a NULL residual is infinite).
    ``metres_per_unit``: the layer's ground unit in metres."""
    k = float(metres_per_unit) if metres_per_unit and math.isfinite(metres_per_unit) else 1.0
    # (a render without the map's scope, @map_scale NULL, draws every branch)
    return (f"\"class\" = 'internal' OR (coalesce(\"residual_min\" * {k!r}, 1e300) >= "
            f"{SHOWN_RESIDUAL_MM / 1000.0!r} * coalesce(@map_scale, 0) AND \"length\" * {k!r} >= "
            f"{SHOWN_LENGTH_MM / 1000.0!r} * coalesce(@map_scale, 0))")


def _metres_per_unit(layer) -> float:
    crs = layer.crs()
    if not crs.isValid() or crs.isGeographic():
        return 1.0
    factor = QgsUnitTypes.fromUnitToUnitFactor(crs.mapUnits(), QgsUnitTypes.DistanceMeters)
    return factor if factor and math.isfinite(factor) else 1.0


def skeleton_renderer(layer):
    """Ridges and valleys in two colours when the layer has ``landform`` (else graduated by
    level), drawn by rules that follow the map's scale (:func:`shown_at_scale`)."""
    if layer.fields().indexOf("landform") >= 0:
        root = QgsRuleBasedRenderer.Rule(None)
        shown = shown_at_scale(_metres_per_unit(layer))
        for name, colour in LANDFORM_COLOURS:
            label = {"ridge": "Ridges", "valley": "Valleys"}.get(name, "Unknown side")
            root.appendChild(QgsRuleBasedRenderer.Rule(
                skeleton_symbol(colour), 0, 0, f"\"landform\" = '{name}' AND ({shown})", label,
                "internal branches always; the others where they read at the scale shown"))
        return _draw_order(QgsRuleBasedRenderer(root))
    ramp = QgsGradientColorRamp(QColor(LEVEL_RAMP[0]), QColor(LEVEL_RAMP[-1]), False,
                                [QgsGradientStop(k / (len(LEVEL_RAMP) - 1), QColor(c))
                                 for k, c in enumerate(LEVEL_RAMP[1:-1], start=1)])
    idx = layer.fields().indexOf("elevation")
    levels = sorted(float(v) for v in layer.uniqueValues(idx) if v is not None) if idx >= 0 else []
    ranges = []
    places = next((d for d in range(DECIMALS) if all(abs(round(v, d) - v) < 1e-9 for v in levels)), DECIMALS)
    # consecutive levels in at most LEVEL_CLASSES classes, bounded by levels (no 109.25)
    groups = [g for g in np.array_split(np.asarray(levels), min(len(levels), LEVEL_CLASSES)) if len(g)] \
        if levels else []
    for j, group in enumerate(groups):
        lower, upper = float(group[0]), float(group[-1])
        symbol = skeleton_symbol(ramp.color(j / (len(groups) - 1) if len(groups) > 1 else 0.0).name())
        label = f"{lower:.{places}f}" if lower == upper else \
            f"{lower:.{places}f} – {upper:.{places}f}"
        ranges.append(QgsRendererRange(lower, upper, symbol, label))
    renderer = QgsGraduatedSymbolRenderer("elevation", ranges)
    renderer.setSourceSymbol(skeleton_symbol(LEVEL_RAMP[0]))
    renderer.setSourceColorRamp(ramp)
    if layer.fields().indexOf("residual_min") >= 0 and layer.fields().indexOf("length") >= 0:
        shown = QgsProperty.fromExpression(shown_at_scale(_metres_per_unit(layer)))
        for r in renderer.ranges():
            r.symbol().symbolLayer(0).setDataDefinedProperty(QgsSymbolLayer.PropertyLayerEnabled, shown)
    return _draw_order(renderer)


def structure_renderer(kind):
    """Valleys or ridges: one colour, the stroke width growing with the Strahler order, higher
    orders drawn on top (so that at overview scales the main lines read first)."""
    colour, base, step, cap = STRUCTURE_STYLES[kind]
    symbol = QgsLineSymbol.createSimple({"color": colour, "width": str(base), "capstyle": "round",
                                         "joinstyle": "round"})
    symbol.symbolLayer(0).setDataDefinedProperty(
        QgsSymbolLayer.PropertyStrokeWidth,
        QgsProperty.fromExpression(f'min({cap}, {base} + {step} * (coalesce("order", 1) - 1))'))
    renderer = QgsSingleSymbolRenderer(symbol)
    renderer.setOrderBy(QgsFeatureRequest.OrderBy([QgsFeatureRequest.OrderByClause('"order"', True)]))
    renderer.setOrderByEnabled(True)
    return renderer


def nodes_renderer(target_scale=None):
    """Nodes by kind: summits red triangles, pits blue triangles pointing down, always;
    junctions and ends at scales larger than :data:`NODES_SHOWN_BELOW` of ``target_scale``
    (all scales when it is None)."""
    root = QgsRuleBasedRenderer.Rule(None)
    for kind, shape, colour, size in NODE_MARKERS:
        symbol = QgsMarkerSymbol.createSimple({"name": shape, "color": colour, "size": size,
                                               "outline_color": "#202020", "outline_width": "0.1",
                                               "angle": "180" if kind == "pit" else "0"})
        # (a rule's "minimum scale" is the largest denominator it is drawn at)
        coarsest = NODES_SHOWN_BELOW * target_scale if target_scale and kind in ("junction", "end") else 0
        root.appendChild(QgsRuleBasedRenderer.Rule(symbol, 0, int(coarsest), f"\"kind\" = '{kind}'", kind))
    return QgsRuleBasedRenderer(root)


def renderer_3d(kind, layer):
    """A 3D renderer at the features' own Z; None when QGIS was built without 3D."""
    try:
        from qgis._3d import (
            Qgs3DTypes,
            QgsLine3DSymbol,
            QgsPhongMaterialSettings,
            QgsPoint3DSymbol,
            QgsVectorLayer3DRenderer,
        )
    except ImportError:
        return None
    material = QgsPhongMaterialSettings()
    colour = QColor(COLOURS_3D.get(kind, "#555555"))
    material.setAmbient(colour)
    material.setDiffuse(colour)
    if layer.geometryType() == QgsWkbTypes.PolygonGeometry:
        return None
    if layer.geometryType() == QgsWkbTypes.PointGeometry:
        symbol = QgsPoint3DSymbol()
        symbol.setShape(QgsPoint3DSymbol.Sphere)
        idx = layer.fields().indexOf("radius")
        radii = sorted(float(r) for r in layer.uniqueValues(idx) if r is not None) if idx >= 0 else []
        # a tenth of the median distinct radius: the centres stand out without hiding the skeleton
        radius = radii[len(radii) // 2] / 10.0 if radii else 1.0
        symbol.setShapeProperties({"radius": max(float(radius), 0.5)})
    else:
        symbol = QgsLine3DSymbol()
        symbol.setRenderAsSimpleLines(True)
        symbol.setWidth(3.0 if kind in ("skeleton", "valleys", "ridges") else 1.0)
    symbol.setAltitudeClamping(Qgs3DTypes.AltClampAbsolute)
    symbol.setMaterial(material)
    return QgsVectorLayer3DRenderer(symbol)


def round_decimal_fields(layer, decimals=DECIMALS):
    """Show the decimal fields with ``decimals`` decimals (display only; values are kept)."""
    for idx, field in enumerate(layer.fields()):
        if field.type() == QVariant.Double:
            layer.setEditorWidgetSetup(idx, QgsEditorWidgetSetup("Range", {
                "Precision": decimals, "Style": "SpinBox", "AllowNull": True,
                "Min": -1.0e300, "Max": 1.0e300, "Step": 1.0}))


class RunLayers:
    """The loaded outputs of one run, kept together in the layer tree in :data:`TREE_ORDER`:
    QGIS loads a run's results in an order of its own (by their temporary names), so the
    ridges could come under the skeleton in one run and above it in the next."""

    def __init__(self):
        self.ids = {}

    def add(self, kind: str, layer, project) -> None:
        """``layer`` (output ``kind``) is in ``project``'s layer tree: put the run's layers
        loaded so far, those beside it, in order from where the topmost of them is."""
        self.ids[kind] = layer.id()
        root = project.layerTreeRoot()
        node = root.findLayer(layer.id())
        if node is None or node.parent() is None:
            return
        parent = node.parent()
        ours = [(TREE_ORDER.index(k), root.findLayer(i)) for k, i in self.ids.items() if k in TREE_ORDER]
        ours = sorted((rank, n) for rank, n in ours if n is not None and n.parent() is parent)
        children = parent.children()
        at = min(children.index(n) for _, n in ours)
        for _, n in ours:
            # the copy goes in first: a layer that left the tree would leave the project
            parent.insertChildNode(at, n.clone())
            parent.removeChildNode(n)
            at += 1


class OutputStyler(QgsProcessingLayerPostProcessorInterface):
    """Gives one loaded output layer of one run its style (a new styler per output per run);
    ``run``: the :class:`RunLayers` of the run's outputs, to keep them in order."""

    def __init__(self, kind, project=None, target_scale=None, hidden=False, run=None):
        super().__init__()
        self.kind = kind
        self.project = project
        self.target_scale = target_scale
        self.hidden = hidden
        self.run = run

    def postProcessLayer(self, layer, context, feedback):  # noqa: N802
        if self.kind == "skeleton":
            layer.setRenderer(skeleton_renderer(layer))
        elif self.kind in STRUCTURE_STYLES:
            layer.setRenderer(structure_renderer(self.kind))
        elif self.kind == "nodes":
            layer.setRenderer(nodes_renderer(self.target_scale))
        elif self.kind in SIMPLE_STYLES:
            symbol_type, spec = SIMPLE_STYLES[self.kind]
            layer.setRenderer(QgsSingleSymbolRenderer(symbol_type.createSimple(spec)))
        # an output kind without a style of its own keeps QGIS's default symbol
        r3d = renderer_3d(self.kind, layer)
        if r3d is not None:
            layer.setRenderer3D(r3d)
        round_decimal_fields(layer)
        project = self.project or layer.project() or context.project()
        if (self.kind in HIDDEN or self.hidden) and project is not None:
            node = project.layerTreeRoot().findLayer(layer.id())
            if node is not None:
                node.setItemVisibilityChecked(False)
        if self.run is not None and project is not None:
            self.run.add(self.kind, layer, project)
        layer.triggerRepaint()


def style_output(context, dest, kind, name, target_scale=None, hide_skeleton=False, run=None):
    """Name and style ``dest`` if QGIS is going to load it; ``target_scale``: the map scale the
    skeleton was pruned for (the nodes' junctions and ends appear at larger scales); with
    ``hide_skeleton`` (the structure lines are made) the per-level skeleton and its nodes are
    loaded unticked; ``run``: the run's :class:`RunLayers` (its outputs kept in order)."""
    if not context.willLoadLayerOnCompletion(dest):
        return
    from .naming import name_details
    details = context.layerToLoadOnCompletionDetails(dest)
    name_details(details, dest, name)
    styler = OutputStyler(kind, details.project, target_scale,
                          hidden=hide_skeleton and kind in ("skeleton", "nodes"), run=run)
    details.setPostProcessor(styler)
    # the context owns the C++ side and deletes it when the run's context ends. The Python side
    # would be collected as soon as this function returns (``details`` is a temporary wrapper)
    # and QGIS would then call a dead post-processor: tie its life to the C++ object's instead
    # (sip drops this self-reference when the context deletes the post-processor)
    sip.transferto(styler, styler)


# --------------------------------------------------------------------------------------------
# the DEM

def dem_colours(layer) -> QgsSingleBandPseudoColorRenderer:
    """Colours by elevation (:data:`DEM_RAMP`), stretched over the band's minimum to maximum."""
    provider = layer.dataProvider()
    stats = provider.bandStatistics(1, QgsRasterBandStats.Min | QgsRasterBandStats.Max)
    lo, hi = stats.minimumValue, stats.maximumValue
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        lo, hi = (lo, lo + 1.0) if math.isfinite(lo) else (0.0, 1.0)
    ramp = QgsColorRampShader(lo, hi)
    ramp.setColorRampType(QgsColorRampShader.Interpolated)
    n = len(DEM_RAMP) - 1
    items = [QgsColorRampShader.ColorRampItem(lo + (hi - lo) * k / n, QColor(c), f"{lo + (hi - lo) * k / n:.0f}")
             for k, c in enumerate(DEM_RAMP)]
    ramp.setColorRampItemList(items)
    shader = QgsRasterShader()
    shader.setRasterShaderFunction(ramp)
    renderer = QgsSingleBandPseudoColorRenderer(provider, 1, shader)
    renderer.setClassificationMin(lo)
    renderer.setClassificationMax(hi)
    return renderer


def resample_early(layer) -> None:
    """Resampling by the data provider, before the renderer (cubic zoomed in, bilinear zoomed
    out): QGIS's hillshade works on the block it is handed at the map's pixel size, and with
    the default (nearest neighbour, applied after rendering) two or three pixels share a cell's
    value and the next one takes the whole step, which draws stripes along every row and column
    of cells at every zoom. Cubic keeps the slope continuous across cells (bilinear patches
    shade each cell as a square of its own when zoomed far in)."""
    provider = layer.dataProvider()
    provider.setZoomedInResamplingMethod(QgsRasterDataProvider.ResamplingMethod.Cubic)
    provider.setZoomedOutResamplingMethod(QgsRasterDataProvider.ResamplingMethod.Bilinear)
    layer.setResamplingStage(QgsRasterPipe.ResamplingStage.Provider)


def dem_hillshade(layer) -> QgsHillshadeRenderer:
    """A multidirectional hillshade of band 1 (the light from the north-west, 45° high)."""
    renderer = QgsHillshadeRenderer(layer.dataProvider(), 1, 315.0, 45.0)
    renderer.setMultiDirectional(True)
    renderer.setOpacity(HILLSHADE_OPACITY)
    return renderer


class DemStyler(QgsProcessingLayerPostProcessorInterface):
    """A loaded DEM is coloured by elevation, and a hillshade of the same file is put above it
    in the layer tree, multiplied onto the colours (a new styler per run)."""

    def __init__(self, shade_name="Hillshade", project=None):
        super().__init__()
        self.shade_name = shade_name
        self.project = project

    def postProcessLayer(self, layer, context, feedback):  # noqa: N802
        resample_early(layer)
        layer.setRenderer(dem_colours(layer))
        layer.triggerRepaint()
        project = self.project or context.project()
        if project is None:
            return
        shade = QgsRasterLayer(layer.source(), self.shade_name, layer.providerType())
        if not shade.isValid():
            return
        resample_early(shade)
        shade.setRenderer(dem_hillshade(shade))
        shade.setBlendMode(QgsPainting.getCompositionMode(QgsPainting.BlendMultiply))
        project.addMapLayer(shade, False)
        root = project.layerTreeRoot()
        node = root.findLayer(layer.id())
        parent = node.parent() if node is not None else root
        at = parent.children().index(node) if node is not None else 0
        parent.insertLayer(at, shade)          # above the colours
