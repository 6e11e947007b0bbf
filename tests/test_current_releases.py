"""The core on the current PyPI releases (numpy 2, newest scipy), not only on Debian's.

`scripts/setup.sh` makes `.venv-current`, a virtual environment without Debian's packages;
this test runs the engine's test modules there. CI requires it (TERRAIN_SKELETON_REQUIRE_CURRENT=1).
The run starts when the suite has been collected and goes on beside it; the test waits for it."""
import atexit
import os
import shutil
import subprocess
import tempfile

import pytest

from paths import ROOT

PY = os.path.join(ROOT, ".venv-current", "bin", "python")
MODULES = ["test_analytic.py", "test_crust_oracle.py", "test_residual_classes.py", "test_geometry.py",
           "test_properties.py", "test_robustness.py", "test_cli.py", "test_real_data.py", "test_dem.py",
           "test_engine.py", "test_chains.py",
           "test_graph.py", "test_generalize.py", "test_stream.py", "test_structure.py", "test_structure_real.py"]
#: the two largest real sets (Nepal, Jacksboro: minutes each) run on Debian's releases only, and
#: so do the landform-against-DEM test and the tests marked ``gdal`` (they need GDAL's Python
#: bindings, which only QGIS's Python has)
DESELECT = "not nepal and not jacksboro and not landform_agrees_with_the_dem"
MARKS = "not gdal"


_RUN = {}


def start():
    """Start the run on the current releases in the background (conftest calls this when the
    test is collected, so that it runs beside the rest of the suite on a second core)."""
    if _RUN or not os.path.exists(PY):
        return
    env = {k: val for k, val in os.environ.items() if not k.startswith("QGIS_")}
    base = tempfile.mkdtemp(prefix="terrain-skeleton-current-")
    out = tempfile.TemporaryFile("w+")
    err = tempfile.TemporaryFile("w+")
    proc = subprocess.Popen([PY, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider", "--basetemp",
                             os.path.join(base, "t"), "-k", DESELECT, "-m", MARKS] +
                            [os.path.join(ROOT, "tests", m) for m in MODULES],
                            stdout=out, stderr=err, text=True, cwd=ROOT, env=env)
    _RUN.update(proc=proc, out=out, err=err, base=base)
    atexit.register(_stop)


def _stop():
    proc = _RUN.get("proc")
    if proc is not None and proc.poll() is None:
        proc.kill()
        proc.wait()
    shutil.rmtree(_RUN.get("base", ""), ignore_errors=True)


@pytest.mark.slow
def test_core_suite_on_current_releases():
    if not os.path.exists(PY):
        if os.environ.get("TERRAIN_SKELETON_REQUIRE_CURRENT"):
            pytest.fail(f"{PY} missing: scripts/setup.sh did not make the current-release environment")
        pytest.skip("no .venv-current (make setup creates it)")
    v = subprocess.run([PY, "-c", "import numpy, scipy; print(numpy.__version__, scipy.__version__)"],
                       capture_output=True, text=True, check=True).stdout.split()
    assert int(v[0].split(".")[0]) >= 2, f"numpy {v[0]} is not a current release"
    start()
    proc = _RUN["proc"]
    try:
        code = proc.wait(timeout=1200)
    finally:
        _stop()
    _RUN["out"].seek(0)
    _RUN["err"].seek(0)
    stdout, stderr = _RUN["out"].read(), _RUN["err"].read()
    tail = "\n".join(stdout.strip().splitlines()[-15:])
    assert code == 0, f"numpy {v[0]}, scipy {v[1]}:\n{tail}\n{stderr[-2000:]}"
    last = tail.splitlines()[-1]
    assert " passed" in last
    if os.environ.get("TERRAIN_SKELETON_REQUIRE_DATA"):
        # a skip here is missing data or a missing package, except a test that needs GDAL's
        # Python bindings and is not marked gdal: its reason says so
        skips = [line for line in stdout.splitlines() if line.startswith("SKIPPED")]
        missing = [line for line in skips if "GDAL's Python bindings" not in line]
        assert not missing, "\n".join(missing)
