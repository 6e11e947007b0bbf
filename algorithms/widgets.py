"""Dialog widgets of the algorithms (QGIS's Processing GUI; never imported under qgis_process).

:class:`ElevationFieldWrapper` shows, as soon as a layer is chosen, the elevation field the
run will use: the field chosen before, else the numeric field named like an elevation (the
rule of :func:`~..core.contours.guess_elevation_field`, the same as at run time), or none when
the geometry's Z gives the elevations. ``fid`` is never offered; text fields holding numbers are.

:class:`AreaWrapper` shows beside an area the unit it is in, the unit of the layer's CRS squared
(m², ft²; :func:`~.common.coordinates_unit`), as QGIS shows a distance's unit.
"""
from processing.gui.NumberInputPanel import ModelerNumberInputPanel, NumberInputPanel
from processing.gui.wrappers import DIALOG_MODELER, DIALOG_STANDARD, WidgetWrapper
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
from qgis.PyQt.QtWidgets import QHBoxLayout, QLabel, QLineEdit, QWidget


def numeric_fields(layer) -> QgsFields:
    """The layer's numeric fields but ``fid`` (a GeoPackage's feature id)."""
    out = QgsFields()
    for field in layer.fields():
        if field.isNumeric() and field.name().casefold() != "fid":
            out.append(field)
    return out


def elevation_fields(layer) -> QgsFields:
    """The fields offered as the elevation field: the numeric ones (:func:`numeric_fields`),
    then the text fields holding numbers (:func:`~.base.number_text_fields`), which a run
    reads as numbers too."""
    from .base import number_text_fields
    out = numeric_fields(layer)
    fields = layer.fields()
    for name in number_text_fields(layer):
        out.append(fields.at(fields.lookupField(name)))
    return out


def layer_context():
    """A Processing context on the project, to hold a layer :func:`layer_of` loads from a file
    (the layer lives as long as it)."""
    context = dataobjects.createContext()
    context.setProject(QgsProject.instance())
    return context


def layer_of(value, context):
    """The vector layer a layer parameter's widget value names (a layer, its id or source, a
    feature source definition), or None; one read from a file belongs to ``context``
    (:func:`layer_context`), to be kept while the layer is used."""
    layer = value
    if isinstance(layer, QgsProcessingFeatureSourceDefinition):
        layer = layer.source.staticValue()
    if isinstance(layer, str) and layer:
        layer = QgsProcessingUtils.mapLayerFromString(layer, context)
    return layer if isinstance(layer, QgsVectorLayer) else None


def parent_wrapper(wrappers, name):
    """The wrapper of parameter ``name`` among ``wrappers`` (its dialog's), or None."""
    for other in wrappers:
        if other.parameterDefinition().name() == name:
            return other
    return None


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
        parent = parent_wrapper(wrappers, self.parameterDefinition().parentLayerParameterName())
        if parent is not None and self.dialogType == DIALOG_STANDARD:
            self.setLayer(parent.parameterValue())
            parent.widgetValueHasChanged.connect(lambda w: self.setLayer(w.parameterValue()))

    def setLayer(self, value):  # noqa: N802
        context = layer_context()
        layer = layer_of(value, context)
        if layer is None:
            self.widget.setFields(QgsFields())
            self._layer_id = None
            return
        if layer.id() == self._layer_id:
            return
        chosen = self.widget.currentField()
        self.widget.setFields(elevation_fields(layer))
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


class AreaWrapper(WidgetWrapper):
    """An area parameter's number, and in the dialog the unit it is in beside it, updated
    whenever another layer is chosen for the parent parameter (the metadata's ``parent``): the
    unit of the layer's CRS squared, as the run will take it. In a batch or the modeler, where
    a row's layer is not known to the widget, the number alone."""

    def createWidget(self, parent=None):  # noqa: N802
        # (the metadata's other keys come as arguments: ``parent``, the layer parameter's name)
        self.parent_name = parent
        param = self.parameterDefinition()
        if self.dialogType == DIALOG_MODELER:
            return ModelerNumberInputPanel(param, self.dialog)
        self.number = NumberInputPanel(param)
        self.number.spnValue.setDecimals(0)
        self.number.hasChanged.connect(lambda: self.widgetValueHasChanged.emit(self))
        if self.dialogType != DIALOG_STANDARD:
            return self.number
        widget = QWidget()
        layout = QHBoxLayout(widget)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.number, 1)
        self.unit = QLabel()
        layout.addWidget(self.unit)
        return widget

    def postInitialize(self, wrappers):  # noqa: N802
        if self.dialogType != DIALOG_STANDARD:
            return
        parent = parent_wrapper(wrappers, self.parent_name)
        if parent is not None:
            self.setLayer(parent.parameterValue())
            parent.widgetValueHasChanged.connect(lambda w: self.setLayer(w.parameterValue()))

    def setLayer(self, value):  # noqa: N802
        """Show the unit of ``value``'s layer's CRS squared (nothing without a layer)."""
        from ..core.units import area_unit
        from .common import coordinates_unit
        context = layer_context()
        layer = layer_of(value, context)
        self.unit.setText("" if layer is None else area_unit(coordinates_unit(layer)))

    def setValue(self, value):  # noqa: N802
        if value is not None and value != "":
            (self.number if self.dialogType != DIALOG_MODELER else self.widget).setValue(value)

    def value(self):
        return (self.number if self.dialogType != DIALOG_MODELER else self.widget).getValue()


def area_metadata(parent: str) -> dict:
    """The metadata that gives an area parameter :class:`AreaWrapper`, the unit shown after the
    CRS of parameter ``parent``'s layer."""
    return {"widget_wrapper": {"class": f"{__name__}.{AreaWrapper.__name__}", "parent": parent}}
