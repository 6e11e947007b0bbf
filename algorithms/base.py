"""What every terrainskeleton algorithm shares: group, icon, translation, the dependency check."""
import os

from qgis.core import QgsProcessingAlgorithm, QgsProcessingParameterDefinition, QgsWkbTypes
from qgis.PyQt.QtCore import QCoreApplication
from qgis.PyQt.QtGui import QIcon

ICON = os.path.join(os.path.dirname(os.path.dirname(__file__)), "icons", "terrain_skeleton.svg")

#: groups inside the provider (id, display name): an algorithm sets ``GROUP`` to one of the ids
GROUP_SKELETON = "skeleton"
GROUP_GENERALIZATION = "generalization"
GROUP_DEM = "dem"
GROUPS = {GROUP_SKELETON: "Skeleton", GROUP_GENERALIZATION: "Generalization", GROUP_DEM: "DEM"}


def help_url(page):
    """file:// URL of a help page shipped with the plugin (help/PAGE.html)."""
    from qgis.PyQt.QtCore import QUrl
    return QUrl.fromLocalFile(os.path.join(HELP_DIR, f"{page}.html")).toString()


HELP_DIR = os.path.join(os.path.dirname(os.path.dirname(__file__)), "help")


def elevation_field(source, given, what="contour lines"):
    """The elevation field of a Processing source: ``(field, chosen, problem)``.

    ``given`` is the field the user chose ('' or None: none). With none and no Z in the
    geometry, a numeric field named like an elevation is chosen (``chosen`` True). ``problem``
    is a one-line message when the input cannot give elevations, else None; ``what`` names
    the input's features in it ("contour lines", "points"), as the command line does.
    """
    from ..core.contours import guess_elevation_field
    name = source.sourceName() or "input"
    fields = source.fields()
    numeric = [f.name() for f in fields if f.isNumeric() and f.name().casefold() != "fid"]
    listed = f" (numeric fields: {', '.join(numeric)})" if numeric else " (it has no numeric field)"
    if source.featureCount() == 0:
        # as the command line says it (core.contours), before any question about fields
        return None, False, f"{name}: no usable {what} (0 features read)"
    if given:
        idx = fields.lookupField(given)
        if idx < 0:
            return None, False, f"{name}: no field {given!r}{listed}"
        # a text field holding numbers is read as the command line reads it: value by value
        # (core.contours.as_elevation), a value that is not a number refused naming the feature
        return fields.at(idx).name(), False, None
    if QgsWkbTypes.hasZ(source.wkbType()):
        return None, False, None
    guess = guess_elevation_field(numeric)
    if guess is None:
        return None, False, f"{name}: the layer has no Z values and no elevation field was chosen{listed}"
    return guess, True, None


class TerrainSkeletonAlgorithm(QgsProcessingAlgorithm):
    """Base of the provider's algorithms; subclasses give name, displayName, help and the work."""

    HELP = ""
    GROUP = GROUP_SKELETON

    def tr(self, text):
        return QCoreApplication.translate(type(self).__name__, text)

    def add_parameter(self, param, help_text, advanced=False, decimals=None):
        """Add ``param`` with its help text (translated); ``advanced`` puts it under Advanced
        parameters, ``decimals`` sets the number widget's decimals."""
        param.setHelp(self.tr(help_text))
        if decimals is not None:
            param.setMetadata({"widget_wrapper": {"decimals": decimals}})
        if advanced:
            param.setFlags(param.flags() | QgsProcessingParameterDefinition.FlagAdvanced)
        self.addParameter(param)

    def createInstance(self):  # noqa: N802
        return type(self)()

    def group(self):
        return QCoreApplication.translate("TerrainSkeletonAlgorithm", GROUPS[self.GROUP])

    def groupId(self):  # noqa: N802
        return self.GROUP

    def icon(self):
        return QIcon(ICON)

    HELP_PAGE = None

    def shortHelpString(self):  # noqa: N802
        # plain text, for the dialog and for `qgis_process help` alike: QGIS makes each line a
        # paragraph, so the help's paragraphs (blank-line separated) flow into one line each
        paragraphs = [" ".join(p.split()) for p in self.HELP.split("\n\n")]
        return self.tr("\n".join(p for p in paragraphs if p))

    def helpUrl(self):  # noqa: N802
        return help_url(self.HELP_PAGE) if self.HELP_PAGE else ""

    def canExecute(self):  # noqa: N802
        try:
            import numpy  # noqa: F401
            import scipy.sparse.csgraph  # noqa: F401
            import scipy.spatial  # noqa: F401
        except ImportError as exc:
            return False, self.tr("Terrain skeleton needs the Python packages numpy and scipy "
                                  "(missing: {})").format(exc.name or exc)
        return True, ""
