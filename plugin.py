"""The QGIS plugin: registers the Processing provider, nothing else (no GUI of its own)."""
from qgis.core import QgsApplication


class TerrainSkeletonPlugin:
    def __init__(self, iface):
        self.iface = iface          # None under qgis_process: never used beyond this
        self.provider = None

    def initProcessing(self):  # noqa: N802 (QGIS's name)
        from .provider.provider import TerrainSkeletonProvider
        if self.provider is None:
            self.provider = TerrainSkeletonProvider()
            QgsApplication.processingRegistry().addProvider(self.provider)

    def initGui(self):  # noqa: N802
        self.initProcessing()

    def unload(self):
        if self.provider is not None:
            QgsApplication.processingRegistry().removeProvider(self.provider)
            self.provider = None
