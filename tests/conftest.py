import os
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from paths import shared_file  # noqa: E402  (tests/ is on the path from here on)


@pytest.fixture
def shared():
    return shared_file


@pytest.fixture(scope="session")
def skeleton_run(tmp_path_factory):
    """``skeleton_run(parts, args)``: the GeoPackage the command line writes (with spheres) for
    the shared data file ``parts``, made once in the session for all the test modules that
    read it."""
    from terrain_skeleton.core.cli.skeleton import main
    done = {}

    def run(parts, args=()):
        key = (tuple(parts), tuple(args))
        if key not in done:
            src = shared_file(*parts)
            out = str(tmp_path_factory.mktemp("skeleton_run") / "out.gpkg")
            assert main([src, "-o", out, "--quiet", "--spheres", *args]) == 0
            done[key] = out
        return done[key]

    return run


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
    from hypothesis import Phase
    from hypothesis import settings as _settings
    # no explain phase: on a failure it reruns the command line many times more after the
    # shrinking (itself capped by hypothesis at five minutes), for little
    _settings.register_profile("ci", derandomize=True, print_blob=True,
                               phases=[Phase.explicit, Phase.reuse, Phase.generate, Phase.target, Phase.shrink])
    if os.environ.get("CI"):
        _settings.load_profile("ci")
except ImportError:  # pragma: no cover
    pass
