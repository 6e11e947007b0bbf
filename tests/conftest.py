import os
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from paths import shared_file  # noqa: E402  (tests/ is on the path from here on)


@pytest.fixture
def shared():
    return shared_file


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
