"""Styles and names for the outputs when QGIS loads them: classes in colour, pruned faint."""
from qgis.PyQt import sip
from qgis.core import (QgsCategorizedSymbolRenderer, QgsLineSymbol, QgsMarkerSymbol,
                       QgsProcessingLayerPostProcessorInterface, QgsRendererCategory,
                       QgsSingleSymbolRenderer)

#: class, colour, width (mm): every level's skeleton is drawn at once, so the ridges and valleys
#: inside closed contours stand out and the rest stays thin
CLASS_STYLES = (("internal", "#d62728", "0.5"), ("external", "#1f77b4", "0.15"), ("background", "#2ca02c", "0.15"))
SIMPLE_STYLES = {
    "pruned": (QgsLineSymbol, {"color": "#b4b4b4", "width": "0.2"}),
    "arcs": (QgsLineSymbol, {"color": "#80555555", "width": "0.1"}),
    "crust": (QgsLineSymbol, {"color": "#6b4f2a", "width": "0.4"}),
    "spheres": (QgsMarkerSymbol, {"color": "#9467bd", "size": "1.2"}),
}


class OutputStyler(QgsProcessingLayerPostProcessorInterface):
    """Gives a loaded output layer a style that reads well over contours."""

    def __init__(self, kind):
        super().__init__()
        self.kind = kind

    def postProcessLayer(self, layer, context, feedback):  # noqa: N802
        if self.kind == "skeleton":
            cats = [QgsRendererCategory(value, QgsLineSymbol.createSimple({"color": colour, "width": width}), value)
                    for value, colour, width in CLASS_STYLES]
            layer.setRenderer(QgsCategorizedSymbolRenderer("class", cats))
        else:
            symbol_type, spec = SIMPLE_STYLES[self.kind]
            layer.setRenderer(QgsSingleSymbolRenderer(symbol_type.createSimple(spec)))
        layer.triggerRepaint()



def style_output(context, dest, kind, name):
    """Name and style ``dest`` if QGIS is going to load it."""
    if not context.willLoadLayerOnCompletion(dest):
        return
    details = context.layerToLoadOnCompletionDetails(dest)
    details.name = name
    styler = OutputStyler(kind)
    details.setPostProcessor(styler)
    # the context owns the C++ side and deletes it when the run's context ends; the Python side
    # would be collected as soon as this function returns (``details`` is a temporary wrapper)
    # and QGIS would then call a dead post-processor: tie it to the C++ object's life instead
    sip.transferto(styler, styler)
