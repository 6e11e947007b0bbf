"""Dialog widgets of the algorithms (QGIS's Processing GUI; never imported under qgis_process).

:class:`ElevationFieldWrapper` shows, as soon as a layer is chosen, the elevation field the
run will use: the field chosen before, else the numeric field named like an elevation (the
rule of :func:`~..core.contours.guess_elevation_field`, the same as at run time), or none when
the geometry's Z gives the elevations. ``fid`` is never offered.
"""
from processing.gui.wrappers import DIALOG_STANDARD, WidgetWrapper
from processing.tools import dataobjects
from qgis.core import (
    QgsFields,
    QgsProcessingFeatureSourceDefinition,
    QgsProcessingUtils,
    QgsProject,
    QgsVectorLayer,
    QgsWkbTypes,
)
from qgis.gui import QgsFieldComboBox
from qgis.PyQt.QtWidgets import QLineEdit


def numeric_fields(layer) -> QgsFields:
    """The layer's numeric fields but ``fid`` (a GeoPackage's feature id)."""
    out = QgsFields()
    for field in layer.fields():
        if field.isNumeric() and field.name().casefold() != "fid":
            out.append(field)
    return out


def field_to_use(layer) -> str:
    """The field a run on ``layer`` takes with no field chosen ('' when the Z is used or no
    field is named like an elevation)."""
    from ..core.contours import guess_elevation_field
    if layer is None or QgsWkbTypes.hasZ(layer.wkbType()):
        return ""
    return guess_elevation_field([f.name() for f in numeric_fields(layer)]) or ""


class ElevationFieldWrapper(WidgetWrapper):
    """A field combo box over the parent layer's numeric fields that selects the field the run
    will use whenever another layer is chosen; in a batch or the modeler, where a row's layer
    is not known to the widget, a field name typed in (empty: the same rule at run time)."""

    def createWidget(self):  # noqa: N802
        self._layer_id = None
        if self.dialogType == DIALOG_STANDARD:
            widget = QgsFieldComboBox()
            widget.setAllowEmptyFieldName(True)
            widget.fieldChanged.connect(lambda _: self.widgetValueHasChanged.emit(self))
            return widget
        widget = QLineEdit()
        widget.setPlaceholderText(self.tr("the field named like an elevation, or Z"))
        widget.textChanged.connect(lambda _: self.widgetValueHasChanged.emit(self))
        return widget

    def postInitialize(self, wrappers):  # noqa: N802
        parent = self.parameterDefinition().parentLayerParameterName()
        for wrapper in wrappers:
            if wrapper.parameterDefinition().name() == parent:
                if self.dialogType == DIALOG_STANDARD:
                    self.setLayer(wrapper.parameterValue())
                    wrapper.widgetValueHasChanged.connect(lambda w: self.setLayer(w.parameterValue()))
                break

    def setLayer(self, value):  # noqa: N802
        layer = value
        if isinstance(layer, QgsProcessingFeatureSourceDefinition):
            layer = layer.source.staticValue()
        if isinstance(layer, str) and layer:
            context = dataobjects.createContext()
            context.setProject(QgsProject.instance())
            layer = QgsProcessingUtils.mapLayerFromString(layer, context)
        if not isinstance(layer, QgsVectorLayer):
            self.widget.setFields(QgsFields())
            self._layer_id = None
            return
        if layer.id() == self._layer_id:
            return
        chosen = self.widget.currentField()
        self.widget.setFields(numeric_fields(layer))
        # a field the user chose that the new layer has stays; else the one the run would take
        if not chosen or layer.fields().lookupField(chosen) < 0:
            chosen = field_to_use(layer)
        self.widget.setField(chosen)
        self._layer_id = layer.id()

    def setValue(self, value):  # noqa: N802
        value = value[0] if isinstance(value, list) and value else value
        text = "" if value is None or value == [] else str(value)
        if isinstance(self.widget, QLineEdit):
            self.widget.setText(text)
        else:
            self.widget.setField(text)

    def value(self):
        text = self.widget.text() if isinstance(self.widget, QLineEdit) else self.widget.currentField()
        return text or None


def elevation_field_metadata() -> dict:
    """The metadata that gives an elevation field parameter :class:`ElevationFieldWrapper` (by
    its dotted name: a class object in the parameter's metadata crashes QGIS 3.22's dialog)."""
    return {"widget_wrapper": {"class": f"{__name__}.{ElevationFieldWrapper.__name__}"}}
