import os
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SHARED = os.path.normpath(os.path.join(ROOT, "..", "shared", "data"))
sys.path.insert(0, HERE)


def shared_file(*parts):
    """Path of a file in ../shared/data; skips where it is absent (a user's clone), unless CI
    (TERRAIN_SKELETON_REQUIRE_DATA=1) demands it, where absence is an error."""
    path = os.path.join(SHARED, *parts)
    if not os.path.exists(path):
        if os.environ.get("TERRAIN_SKELETON_REQUIRE_DATA"):
            pytest.fail(f"shared data file missing: {path}")
        pytest.skip(f"shared data not available: {path}")
    return path


@pytest.fixture
def shared():
    return shared_file


#: the provider's Python object must outlive the module that registered it: later modules use it
_QGIS_KEEP = []


def start_qgis():
    """QGIS for a test module: the application, Processing initialised, and this plugin's
    provider registered once per session; returns (app, provider)."""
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
        _QGIS_KEEP.append(provider)
    return app, provider


def pytest_collection_modifyitems(session, config, items):
    """The test that waits for the run on the current releases comes last, so that the rest of
    the suite runs meanwhile."""
    last = [i for i in items if i.nodeid.endswith("::test_core_suite_on_current_releases")]
    items[:] = [i for i in items if i not in last] + last


def pytest_collection_finish(session):
    """The run on the current releases (minutes, another interpreter) starts at once, beside
    the rest of the suite, when its test is among those collected."""
    if session.config.option.collectonly:
        return
    if any(item.nodeid.endswith("::test_core_suite_on_current_releases") for item in session.items):
        import test_current_releases
        test_current_releases.start()


# CI runs the property tests on fixed examples (reproducible); elsewhere hypothesis explores
try:
    from hypothesis import settings as _settings
    _settings.register_profile("ci", derandomize=True, print_blob=True)
    if os.environ.get("CI"):
        _settings.load_profile("ci")
except ImportError:  # pragma: no cover
    pass
