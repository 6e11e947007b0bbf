"""Processing provider ``terrainskeleton``."""
import os

from qgis.core import QgsProcessingProvider
from qgis.PyQt.QtGui import QIcon

ICON = os.path.join(os.path.dirname(os.path.dirname(__file__)), "icons", "terrain_skeleton.svg")


class TerrainSkeletonProvider(QgsProcessingProvider):
    def id(self) -> str:
        return "terrainskeleton"

    def name(self) -> str:
        return self.tr("Terrain skeleton")

    def longName(self) -> str:  # noqa: N802
        return self.tr("Terrain skeleton from contours")

    def versionInfo(self) -> str:  # noqa: N802
        from .. import __version__
        return __version__

    def icon(self):
        return QIcon(ICON)

    def svgIconPath(self) -> str:  # noqa: N802
        return ICON

    def loadAlgorithms(self) -> None:  # noqa: N802
        from ..algorithms.contourdem import ContourDem
        from ..algorithms.crust_from_points import CrustFromPoints
        from ..algorithms.liopenshaw import LiOpenshaw
        from ..algorithms.skeleton3d import Skeleton3D
        for alg in (Skeleton3D(), CrustFromPoints(), LiOpenshaw(), ContourDem()):
            self.addAlgorithm(alg)
