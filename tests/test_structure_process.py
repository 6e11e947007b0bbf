"""The structure lines in a process of their own (core/structure/process.py, SPEC §18): with
workers the run's lines are the in-process builder's; the process's errors, a killed process,
cancellation and progress reach the run as they would in this process, and the process ends
with the run whatever ends it."""
import multiprocessing
import os
import signal

import numpy as np
import pytest

from terrain_skeleton.core import Params, io
from terrain_skeleton.core.model import Cancelled, OutputError
from terrain_skeleton.core.skeleton import run as run_module
from terrain_skeleton.core.skeleton.run import compute_skeleton, run_skeleton, structure_process_pays
from terrain_skeleton.core.source import ContoursSource
from terrain_skeleton.core.structure import StructureBuilder, StructureProcess, StructureProcessError

from collect import Collect, by_layer, same_tables
from paths import ROOT

DEMO = os.path.join(ROOT, "data", "baranja_contours_10m.gpkg")
FULL_DISK = "cannot write temporary files in /nowhere: No space left on device"


@pytest.fixture(autouse=True)
def spare_cores(monkeypatch):
    """The runs here go through the structure lines' process: a core to spare beside the two
    workers, whatever this machine has."""
    monkeypatch.setattr(run_module.os, "cpu_count", lambda: 8)


def test_the_process_only_where_a_core_is_spare_or_on_dask(monkeypatch):
    monkeypatch.setattr(run_module.os, "cpu_count", lambda: 2)
    assert not structure_process_pays(2, None, 10)        # two workers on two cores: in-process
    assert not structure_process_pays(1, None, 10)
    assert structure_process_pays(1, "tcp://scheduler:8786", 10)
    monkeypatch.setattr(run_module.os, "cpu_count", lambda: 4)
    assert structure_process_pays(2, None, 10) and structure_process_pays(3, None, 10)
    assert not structure_process_pays(4, None, 10) and not structure_process_pays(3, None, 1)


@pytest.fixture(scope="module")
def demo():
    return io.read_contours(DEMO, elevation_field="elev", log=lambda m: None)


@pytest.fixture(scope="module")
def levels(demo):
    return compute_skeleton(ContoursSource(demo), Params(), spheres=False).layers


class FullDisk:
    """A level's contour coordinates that fail as the process reads them (unpickled there): the
    error a full disk gives its temporary files."""

    def __array__(self, dtype=None, copy=None):
        raise OutputError(FULL_DISK)


class Killed:
    """... that end the process outright, as the kernel's out-of-memory killer would."""

    def __array__(self, dtype=None, copy=None):
        os.kill(os.getpid(), signal.SIGKILL)


def poisoned(level, what):
    import dataclasses
    return dataclasses.replace(level, crust_coords=what())


def children_alive():
    return [p for p in multiprocessing.active_children() if p.is_alive()]


def test_the_process_gives_the_builders_lines(levels):
    """The lines made in the process are those of the builder in this process, every array."""
    here = StructureBuilder()
    there = StructureProcess()
    try:
        for level in levels:
            here.add(level)
            there.add(level)
        a = here.finish()
        b = there.finish()
    finally:
        there.close()
    assert a[2] == b[2] and len(a[0]) > 10 and len(a[1]) > 10
    for x, y in zip(a[:2], b[:2]):
        for name in ("coords", "offsets", "to_line", "order", "area", "on_contour"):
            np.testing.assert_array_equal(getattr(x, name), getattr(y, name))
    assert dict(there.seconds)["structure process"] > 0.0
    assert not children_alive()


def _poison_level(monkeypatch, what, k=3):
    """The run's k-th level reaches the structure lines' process poisoned with ``what``."""
    real = StructureProcess.add
    sent = []

    def add(self, level):
        sent.append(level)
        real(self, poisoned(level, what) if len(sent) == k else level)
    monkeypatch.setattr(StructureProcess, "add", add)
    return sent


def test_a_runs_error_in_the_process_is_one_line(tmp_path, capsys, monkeypatch):
    """With workers, a full disk in the structure lines' process is the command's one line,
    exit 2, and no output; the process and the workers are gone."""
    from terrain_skeleton.core.cli.skeleton import main
    sent = _poison_level(monkeypatch, FullDisk)
    out = tmp_path / "o.gpkg"
    code = main([DEMO, "-o", str(out), "--elevation-field", "elev", "--workers", "2", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert len(sent) >= 3
    assert code == 2 and err == [f"terrain-skeleton: error: {FULL_DISK}; no output written"]
    assert os.listdir(tmp_path) == [] and not children_alive()


def test_a_killed_process_is_one_line(tmp_path, capsys, monkeypatch):
    from terrain_skeleton.core.cli.skeleton import main
    _poison_level(monkeypatch, Killed)
    out = tmp_path / "o.gpkg"
    code = main([DEMO, "-o", str(out), "--elevation-field", "elev", "--workers", "2", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1, err
    assert err[0] == ("terrain-skeleton: error: the structure lines' process ended before its lines were "
                      "made (killed, or out of memory); no output written")
    assert os.listdir(tmp_path) == [] and not children_alive()


@pytest.mark.parametrize("poison, at, error, match", [
    (FullDisk, 2, OutputError, f"^{FULL_DISK}$"),       # an error there comes back as raised
    (Killed, 1, StructureProcessError, None),           # a killed process is named so
])
def test_the_process_ending_badly_reaches_the_run(levels, poison, at, error, match):
    there = StructureProcess()
    try:
        with pytest.raises(error, match=match):
            for k, level in enumerate(levels):
                there.add(poisoned(level, poison) if k == at else level)
            there.finish()
    finally:
        there.close()
    assert not children_alive()


def test_progress_and_cancel_while_the_lines_are_made(demo):
    """With workers the lines say how far they are after the last level, from 0 to 1, and a
    cancel among them stops the run with no lines written and the process ended."""
    fractions, done, seen = [], [], []
    w = Collect()
    run_skeleton(ContoursSource(demo), Params(), w, workers=2,
                 progress=lambda d, total, n: (done.append(d), seen.append(len(children_alive()))),
                 structure_stage=lambda f: fractions.append((done[-1], f)))
    assert max(seen) >= 3                       # two workers and the structure lines' process
    assert fractions[0][1] == 0.0 and fractions[-1][1] == 1.0 and len(fractions) >= 4
    assert {d for d, _ in fractions} == {done[-1]}
    assert [f for _, f in fractions] == sorted(f for _, f in fractions)
    assert w.layer("valleys") and not children_alive()
    fractions.clear()
    w = Collect()
    with pytest.raises(Cancelled):
        run_skeleton(ContoursSource(demo), Params(), w, workers=2,
                     structure_stage=lambda f: fractions.append((0, f)),
                     cancelled=lambda: bool(fractions) and fractions[-1][1] > 0.0)
    assert not w.layer("valleys") and 0.0 < fractions[-1][1] < 1.0
    assert not children_alive()


def test_cancel_among_the_levels_ends_the_process(demo):
    done, seen = [], []
    with pytest.raises(Cancelled):
        run_skeleton(ContoursSource(demo), Params(), Collect(), workers=2,
                     progress=lambda d, total, n: (done.append(d), seen.append(len(children_alive()))),
                     cancelled=lambda: len(done) > 4)
    assert max(seen) >= 3 and not children_alive()


def test_forked_inside_an_application_embedding_python(levels, monkeypatch):
    """Where the executable is not a Python interpreter (QGIS) the process is forked, with the
    same lines."""
    import sys

    from terrain_skeleton.core.structure import process
    monkeypatch.setattr(sys, "executable", "/usr/bin/qgis")
    assert process._context().get_start_method() == "fork"
    here, there = StructureBuilder(), StructureProcess()
    try:
        for level in levels[:8]:
            here.add(level)
            there.add(level)
        a, b = here.finish(), there.finish()
    finally:
        there.close()
    for x, y in zip(a[:2], b[:2]):
        np.testing.assert_array_equal(x.coords, y.coords)
        np.testing.assert_array_equal(x.area, y.area)
    assert not children_alive()


def test_a_builder_handed_over_gives_its_lines_in_a_fresh_process(levels):
    """A builder whose levels were routed here gives, handed to a fresh process with its nodes'
    files, the lines it gives here, every array; its files are closed here once handed over."""
    from terrain_skeleton.core.structure import fresh_processes
    assert fresh_processes()                # (a Python interpreter on POSIX: spawned)
    here, handed = StructureBuilder(), StructureBuilder()
    for level in levels:
        here.add(level)
        handed.add(level)
    a = here.finish()
    there = StructureProcess.taking(handed)
    try:
        b = there.finish()
    finally:
        there.close()
    assert handed.valleys.candidates().size == 0            # closed here: nothing to read
    assert a[2] == b[2] and len(a[0]) > 10 and len(a[1]) > 10
    for x, y in zip(a[:2], b[:2]):
        for name in ("coords", "offsets", "to_line", "order", "area", "on_contour"):
            np.testing.assert_array_equal(getattr(x, name), getattr(y, name))
    assert not children_alive()


def test_a_large_runs_lines_are_made_apart_with_the_same_features(demo, monkeypatch):
    """With one worker a run of many nodes makes its lines in a fresh process after the last
    level (the lines' arrays then do not come on top of the heap the levels left): every
    layer as the run that makes them here, and the process gone after."""
    def run():
        seen, w = [], Collect()
        run_skeleton(ContoursSource(demo), Params(), w, workers=1,
                     structure_stage=lambda f: seen.append(len(children_alive())))
        return by_layer(w), max(seen)
    here, beside_here = run()
    monkeypatch.setattr(run_module, "LINES_APART_NODES", 0)
    apart, beside_apart = run()
    assert beside_here == 0 and beside_apart == 1
    assert {t[0] for t in apart} >= {"valleys", "ridges"}
    same_tables(here, apart)
    assert not children_alive()


def test_a_cancel_among_the_lines_made_apart_ends_their_process(demo, monkeypatch):
    monkeypatch.setattr(run_module, "LINES_APART_NODES", 0)
    fractions = []
    w = Collect()
    with pytest.raises(Cancelled):
        run_skeleton(ContoursSource(demo), Params(), w, workers=1,
                     structure_stage=lambda f: fractions.append(f),
                     cancelled=lambda: bool(fractions) and fractions[-1] > 0.0)
    assert not w.layer("valleys") and 0.0 < fractions[-1] < 1.0
    assert not children_alive()
