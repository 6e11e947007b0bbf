"""terrain_skeleton: QGIS Processing plugin and standalone engine for 3D terrain skeletons.

Importing this package imports nothing heavy: QGIS loads the plugin through
:func:`classFactory`, which imports the plugin class only when called.
"""

__version__ = "0.1.0"


def classFactory(iface):  # noqa: N802 (QGIS's name)
    """QGIS plugin entry point."""
    from .plugin import TerrainSkeletonPlugin
    return TerrainSkeletonPlugin(iface)
