"""What every terrainskeleton algorithm shares: group, icon, translation, the dependency check."""
import os

from qgis.core import QgsProcessingAlgorithm
from qgis.PyQt.QtCore import QCoreApplication
from qgis.PyQt.QtGui import QIcon

ICON = os.path.join(os.path.dirname(os.path.dirname(__file__)), "icons", "terrain_skeleton.svg")

#: groups inside the provider (id, display name): an algorithm sets ``GROUP`` to one of the ids
GROUP_SKELETON = "skeleton"
GROUP_GENERALIZATION = "generalization"
GROUP_DEM = "dem"
GROUPS = {GROUP_SKELETON: "Skeleton", GROUP_GENERALIZATION: "Generalization", GROUP_DEM: "DEM"}


class TerrainSkeletonAlgorithm(QgsProcessingAlgorithm):
    """Base of the provider's algorithms; subclasses give name, displayName, help and the work."""

    HELP = ""
    GROUP = GROUP_SKELETON

    def tr(self, text):
        return QCoreApplication.translate(type(self).__name__, text)

    def createInstance(self):  # noqa: N802
        return type(self)()

    def group(self):
        return QCoreApplication.translate("TerrainSkeletonAlgorithm", GROUPS[self.GROUP])

    def groupId(self):  # noqa: N802
        return self.GROUP

    def icon(self):
        return QIcon(ICON)

    def shortHelpString(self):  # noqa: N802
        # QGIS shows a newline as a line break: the help is written wrapped, shown flowing
        return self.tr(" ".join(self.HELP.split()))

    def canExecute(self):  # noqa: N802
        try:
            import numpy  # noqa: F401
            import scipy.sparse.csgraph  # noqa: F401
            import scipy.spatial  # noqa: F401
        except ImportError as exc:
            return False, self.tr("Terrain skeleton needs the Python packages numpy and scipy "
                                  "(missing: {})").format(exc.name or exc)
        return True, ""
