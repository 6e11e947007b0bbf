"""What every terrainskeleton algorithm shares: group, icon, translation, the dependency check,
and the parameter blocks (input, elevation field, map scales) with their one rule each."""
from __future__ import annotations

import os

from qgis.core import (
    QgsProcessing,
    QgsProcessingAlgorithm,
    QgsProcessingException,
    QgsProcessingParameterDefinition,
    QgsProcessingParameterFeatureSource,
    QgsProcessingParameterField,
    QgsProcessingParameterNumber,
    QgsProcessingParameterScale,
    QgsProperty,
    QgsWkbTypes,
)
from qgis.PyQt.QtCore import QCoreApplication
from qgis.PyQt.QtGui import QIcon

ICONS = os.path.join(os.path.dirname(os.path.dirname(__file__)), "icons")
ICON = os.path.join(ICONS, "terrain_skeleton.svg")
HELP_DIR = os.path.join(os.path.dirname(os.path.dirname(__file__)), "help")
#: the toolbox shows about this many characters of a name before it cuts it
MAX_NAME = 32

#: groups inside the provider (id, display name): an algorithm sets ``GROUP`` to one of the ids
GROUP_SKELETON = "skeleton"
GROUP_GENERALIZATION = "generalization"
GROUP_DEM = "dem"
GROUPS = {GROUP_SKELETON: "Skeleton", GROUP_GENERALIZATION: "Generalization", GROUP_DEM: "DEM"}

#: the input layer types of a contour input
CONTOUR_TYPES = (QgsProcessing.TypeVectorLine, QgsProcessing.TypeVectorPolygon)
CONTOURS_HELP = "Contour lines or polygons (every ring is a contour), 2D with an elevation field or 3D."
#: the elevation field's help ({what}: the input's features)
ELEVATION_HELP_OF = ("The numeric field (or a text field holding numbers) with each {what}'s elevation. As soon "
                     "as a layer is chosen it shows the field the run will use. Left empty, the geometry's Z is "
                     "used, or, without Z, the numeric field named like an elevation (elev, elevation, height, "
                     "hoehe, z, contour, level); a layer with neither is refused before the run, naming its "
                     "numeric fields and its text fields holding numbers.")
ELEVATION_HELP = ELEVATION_HELP_OF.format(what="contour")


def help_url(page: str) -> str:
    """file:// URL of a help page shipped with the plugin (help/PAGE.html)."""
    from qgis.PyQt.QtCore import QUrl
    return QUrl.fromLocalFile(os.path.join(HELP_DIR, f"{page}.html")).toString()


#: how a refusal's hint names the elevation field in QGIS (``{}``: a field), for the dialog
#: and for ``processing.run`` / ``qgis_process``
NAME_FIELD = "choose one as the elevation field (ELEVATION_FIELD={})"


def number_text_fields(source) -> list:
    """The names of the text fields of a Processing source (or vector layer) whose values in
    its first features all read as numbers (:func:`~..core.contours.holds_numbers`, as many
    features as the command line looks at): fields that can be chosen as the elevation field."""
    from qgis.core import QgsFeatureRequest
    from qgis.PyQt.QtCore import QVariant

    from ..core.contours import NUMBER_TEXT_FEATURES, holds_numbers
    fields = source.fields()
    text = [i for i in range(fields.count()) if fields.at(i).type() == QVariant.String]
    if not text:
        return []
    request = QgsFeatureRequest().setFlags(QgsFeatureRequest.NoGeometry).setSubsetOfAttributes(text)
    request.setLimit(NUMBER_TEXT_FEATURES)
    values: dict[int, list] = {i: [] for i in text}
    for feature in source.getFeatures(request):         # (a sample, for a refusal's hint)
        attributes = feature.attributes()
        for i in text:
            values[i].append(attributes[i])
    return [fields.at(i).name() for i in text if holds_numbers(values[i])]


def elevation_field(source, given: str | None, what: str = "contour lines") -> tuple:
    """The elevation field of a Processing source: ``(field, chosen, problem)``, by the core's
    rule (:func:`~..core.contours.resolve_elevation_field`, the command line's).

    ``given`` is the field the user chose ('' or None: none). ``problem`` is the one-line
    message when the input cannot give elevations, else None; ``what`` names the input's
    features in it ("contour lines", "points"), as the command line does.
    """
    from ..core.contours import no_elevation, resolve_elevation_field
    from ..core.model import InputError
    name = source.sourceName() or "input"
    fields = source.fields()
    numeric = [f.name() for f in fields if f.isNumeric() and f.name().casefold() != "fid"]
    if source.featureCount() == 0:
        # as the command line says it (core.contours), before any question about fields
        return None, False, f"{name}: no usable {what} (0 features read)"
    has_z = QgsWkbTypes.hasZ(source.wkbType())
    try:
        field, chosen = resolve_elevation_field(name, [f.name() for f in fields], numeric, given or None, has_z,
                                                lambda: number_text_fields(source), NAME_FIELD)
    except InputError as exc:
        return None, False, str(exc)
    if field is None and not has_z:
        return None, False, no_elevation(name, "the layer", numeric, number_text_fields(source), NAME_FIELD)
    return field, chosen, None


def crs_problem(source) -> str:
    """The run's refusal of a layer without a CRS whose coordinates look like degrees (the
    core's CRS plan, :func:`~..core.crs.plan_crs`, on the layer's extent), "" when there is
    none: said before the run, once, instead of three times by ``qgis_process`` from the run."""
    from ..core.crs import plan_crs
    from ..core.model import InputError
    from .common import crs_info
    if crs_info(source.sourceCrs()) is not None:
        return ""
    extent = source.sourceExtent()
    if extent.isNull():
        return ""
    corners = [[extent.xMinimum(), extent.yMinimum()], [extent.xMaximum(), extent.yMaximum()]]
    try:
        plan_crs(None, corners, source.sourceName() or "input", crs_hint="set the layer's CRS")
    except InputError as exc:
        return str(exc)
    return ""


class TerrainSkeletonAlgorithm(QgsProcessingAlgorithm):
    """Base of the provider's algorithms; subclasses give name, displayName, help and the work."""

    HELP = ""
    HELP_PAGE: str | None = None
    GROUP = GROUP_SKELETON
    INPUT = "INPUT"
    ELEVATION_FIELD = "ELEVATION_FIELD"
    SOURCE_SCALE = "SOURCE_SCALE"
    TARGET_SCALE = "TARGET_SCALE"
    SVO_DIAMETER = "SVO_DIAMETER"
    #: the core's names of the map scales' parameters (SPEC §8) and their keys here
    SCALE_KEYS = {"source_scale": SOURCE_SCALE, "target_scale": TARGET_SCALE, "svo_mm": SVO_DIAMETER}
    #: the algorithm's own icon, icons/NAME.svg (default: its name())
    ICON_NAME = None

    def tr(self, text: str) -> str:
        return QCoreApplication.translate(type(self).__name__, text)

    def add_parameter(self, param, help_text: str, advanced: bool = False, decimals: int | None = None) -> None:
        """Add ``param`` with its help text (translated); ``advanced`` puts it under Advanced
        parameters, ``decimals`` sets the number widget's decimals."""
        param.setHelp(self.tr(help_text))
        if decimals is not None:
            param.setMetadata({"widget_wrapper": {"decimals": decimals}})
        if advanced:
            param.setFlags(param.flags() | QgsProcessingParameterDefinition.FlagAdvanced)
        self.addParameter(param)

    # -- the shared parameter blocks

    def add_input(self, label: str = "Contour lines", types=CONTOUR_TYPES, help_text: str = CONTOURS_HELP) -> None:
        """INPUT: the contours (or points) layer."""
        self.add_parameter(QgsProcessingParameterFeatureSource(self.INPUT, self.tr(label), list(types)), help_text)

    def add_elevation_field(self, help_text: str = ELEVATION_HELP) -> None:
        """ELEVATION_FIELD: an optional numeric field of INPUT, with the dialog's widget that
        shows the field a run will use (:mod:`.widgets`)."""
        param = QgsProcessingParameterField(self.ELEVATION_FIELD, self.tr("Elevation field"), None, self.INPUT,
                                            QgsProcessingParameterField.Numeric, optional=True)
        try:
            from .widgets import elevation_field_metadata
        except ImportError:             # no Processing GUI here: the plain field widget
            pass
        else:
            param.setMetadata(elevation_field_metadata())
        self.add_parameter(param, help_text)

    def add_scales(self) -> None:
        """SOURCE_SCALE, TARGET_SCALE and SVO_DIAMETER: the smallest visible object (SPEC §8)."""
        self.add_parameter(QgsProcessingParameterScale(self.SOURCE_SCALE, self.tr("Source map scale"), 10000.0),
                           "Scale of the map the contours come from (10000 for 1:10 000; default 10000).")
        self.add_parameter(QgsProcessingParameterScale(self.TARGET_SCALE, self.tr("Target map scale"), 50000.0),
                           "Scale of the map to generalize to: at least the source scale (a larger "
                           "denominator; default 50000). Features smaller than the smallest visible object "
                           "at this scale go.")
        self.add_parameter(QgsProcessingParameterNumber(
            self.SVO_DIAMETER, self.tr("Smallest visible diameter on the map (mm)"),
            QgsProcessingParameterNumber.Double, 0.6),
            "Smallest diameter that can be drawn and seen on the target map, 0.5–0.7 mm (default 0.6).", advanced=True,
            decimals=2)

    def elevation_field_of(self, parameters, context, what: str = "contour lines") -> tuple:
        """``(source, field, chosen)`` of INPUT and ELEVATION_FIELD; a one-line refusal when
        the input is missing or cannot give elevations."""
        source = self.parameterAsSource(parameters, self.INPUT, context)
        if source is None:
            raise QgsProcessingException(self.invalidSourceError(parameters, self.INPUT))
        field, chosen, problem = elevation_field(
            source, self.parameterAsString(parameters, self.ELEVATION_FIELD, context), what)
        if problem:
            raise QgsProcessingException(problem)
        return source, field, chosen

    def input_problem(self, parameters, context, what: str = "contour lines") -> str:
        """Why INPUT and ELEVATION_FIELD cannot give elevations, or INPUT's coordinates cannot
        be placed (no CRS, degrees), "" when they can: for ``checkParameterValues``."""
        source = self.parameterAsSource(parameters, self.INPUT, context)
        if source is None:
            return ""
        takes = self.parameterDefinition(self.INPUT).dataTypes()
        if (QgsWkbTypes.geometryType(source.wkbType()) == QgsWkbTypes.PointGeometry
                and QgsProcessing.TypeVectorPoint not in takes):
            # refused here, once, by the core's words, not after the read began
            return f"{source.sourceName() or 'the input'}: holds only points, not contour lines"
        _, _, problem = elevation_field(source, self.parameterAsString(parameters, self.ELEVATION_FIELD, context),
                                        what)
        return problem or crs_problem(source)

    # -- checks before the run

    def parameter_words(self, key: str) -> str:
        """Parameter ``key`` as this door names it in a message: the dialog's label and the key
        that ``processing.run`` and ``qgis_process`` take (``"Residual threshold" (THRESHOLD)``)."""
        return f'"{self.parameterDefinition(key).description()}" ({key})'

    def number(self, parameters, key: str, context):
        """Number parameter ``key`` as the run reads it: None when empty (an optional one), the
        default when not given; text that is not a number, or not finite, raises InputError
        naming the parameter (QGIS would take it as no value). Its range is the core's rule."""
        from ..core.contours import as_number
        raw = parameters.get(key)
        if isinstance(raw, QgsProperty):
            if raw.propertyType() != QgsProperty.StaticProperty:
                return self.parameterAsDouble(parameters, key, context)     # an expression in a model
            raw = raw.staticValue()
        if raw is None or (isinstance(raw, str) and not raw.strip()):
            default = self.parameterDefinition(key).defaultValue()
            return None if default is None else float(default)
        return as_number(raw, self.parameter_words(key), strict=None)

    def core_rule(self, rule, keys: dict, parameters, context, **fixed):
        """``rule(**fixed, **values)``: the core's parameters (or one parameter's rule) built
        from this door's numbers, ``keys`` mapping each of the core's names to its QGIS key;
        a value breaking its rule is refused with the core's words, the parameter named by
        :meth:`parameter_words`.

        Raises
        ------
        InputError
        """
        from ..core.model import InputError, ParameterError
        values = {name: self.number(parameters, key, context) for name, key in keys.items()}
        try:
            return rule(**fixed, **values)
        except ParameterError as exc:
            if exc.parameter not in keys:
                raise
            raise InputError(self.refusal(exc, keys)) from None

    def refusal(self, exc, keys: dict) -> str:
        """The one-line message of InputError ``exc``; a :class:`~..core.model.ParameterError`
        of one of ``keys`` (the core's names to QGIS keys) names the parameter in this door's
        words (:meth:`parameter_words`)."""
        from ..core.model import ParameterError
        if isinstance(exc, ParameterError) and exc.parameter in keys:
            return exc.worded(self.parameter_words(keys[exc.parameter]))
        return str(exc)

    def problem(self, parameters, context) -> str:
        """Why the run cannot go as given, in one line ("" when it can): each algorithm's rules
        (its core parameters, the input's elevations, the domain), checked before the run."""
        return ""

    def checkParameterValues(self, parameters, context):  # noqa: N802
        # ours first: QGIS's own check says "Incorrect parameter value for X" without a reason
        from ..core.model import InputError
        try:
            problem = self.problem(parameters, context)
        except InputError as exc:
            problem = str(exc)
        if problem:
            return False, problem
        return super().checkParameterValues(parameters, context)

    # -- QgsProcessingAlgorithm

    def createInstance(self):  # noqa: N802
        return type(self)()

    def group(self) -> str:
        return QCoreApplication.translate("TerrainSkeletonAlgorithm", GROUPS[self.GROUP])

    def groupId(self) -> str:  # noqa: N802
        return self.GROUP

    def svgIconPath(self) -> str:  # noqa: N802
        own = os.path.join(ICONS, f"{self.ICON_NAME or self.name()}.svg")
        return own if os.path.exists(own) else ICON

    def icon(self) -> QIcon:
        return QIcon(self.svgIconPath())

    def shortHelpString(self) -> str:  # noqa: N802
        # plain text, for the dialog and for `qgis_process help` alike: QGIS makes each line a
        # paragraph, so the help's paragraphs (blank-line separated) flow into one line each
        paragraphs = [" ".join(p.split()) for p in self.HELP.split("\n\n")]
        return self.tr("\n".join(p for p in paragraphs if p))

    def helpUrl(self) -> str:  # noqa: N802
        return help_url(self.HELP_PAGE) if self.HELP_PAGE else ""

    def canExecute(self) -> tuple:  # noqa: N802
        try:
            import numpy  # noqa: F401
            import scipy.sparse.csgraph  # noqa: F401
            import scipy.spatial  # noqa: F401
        except ImportError as exc:
            return False, self.tr("Terrain skeleton needs the Python packages numpy and scipy "
                                  "(missing: {})").format(exc.name or exc)
        return True, ""
