"""The QGIS tests: real QGIS (PyQGIS) in this process, started once for the session with this
plugin's provider registered, and headless ``qgis_process`` with a profile of its own."""
import os
import subprocess
import sys

import pytest

from paths import ROOT

try:
    import qgis.core  # noqa: F401
except ImportError:                        # no PyQGIS: nothing here to collect
    collect_ignore_glob = ["test_*.py"]

#: the provider's Python object must outlive the module that registered it: later modules use it
_KEEP = []


def pytest_collection_modifyitems(config, items):
    """Every test here needs QGIS (``-m "not qgis"`` leaves them out)."""
    here = os.path.dirname(os.path.abspath(__file__))
    for item in items:
        if str(item.fspath).startswith(here):
            item.add_marker(pytest.mark.qgis)


@pytest.fixture(scope="session")
def qgis_app():
    """QGIS: the application, Processing initialised, and this plugin's provider registered
    once for the session; (app, provider)."""
    from qgis.core import QgsApplication
    from qgis.testing import start_app
    app = start_app()
    sys.path.insert(0, "/usr/share/qgis/python/plugins")
    from processing.core.Processing import Processing
    Processing.initialize()
    from terrain_skeleton.provider.provider import TerrainSkeletonProvider
    registry = QgsApplication.processingRegistry()
    provider = registry.providerById("terrainskeleton")
    if provider is None:
        provider = TerrainSkeletonProvider()     # QGIS does not own the Python side: keep it
        registry.addProvider(provider)
        _KEEP.append(provider)
    yield app, provider


@pytest.fixture(scope="session")
def qgis_process_env(tmp_path_factory):
    """The environment of a qgis_process with this plugin enabled in a profile of its own."""
    from qgis_helpers import QGIS_PROCESS, headless_env
    if not os.path.exists(QGIS_PROCESS):
        pytest.skip("qgis_process.bin not installed")
    base = tmp_path_factory.mktemp("qgis_process")
    plugins = base / "plugins"
    plugins.mkdir()
    os.symlink(ROOT, plugins / "terrain_skeleton")
    env = headless_env(base / "home", plugins)
    p = subprocess.run([QGIS_PROCESS, "plugins", "enable", "terrain_skeleton"], env=env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    return env
