"""A run never harms files or leaves processes behind: signals, full disks, linked paths,
numpy numbers as parameters."""
import os
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import fiona
import numpy as np
import pytest

from terrain_skeleton.core import InputError, Params
from terrain_skeleton.core.cli.skeleton import main

from paths import ROOT

BIN = os.path.dirname(sys.executable)
DEMO = os.path.join(ROOT, "data", "baranja_contours_10m.gpkg")
CLI = [os.path.join(BIN, "terrain-skeleton")]


def cli(args, capsys):
    code = main(args)
    return code, capsys.readouterr().err


def one_error(err):
    lines = [line for line in err.strip().splitlines() if line.startswith("terrain-skeleton: error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def leftovers(folder, keep):
    return sorted(set(os.listdir(folder)) - set(keep))


# --- parameters -----------------------------------------------------------------------------

def test_numpy_numbers_are_parameters():
    p = Params(target_scale=np.int64(50000), source_scale=np.float32(10000), svo_mm=np.float64(0.6),
               outlier_sigma=np.int32(6), threshold=np.float32(2.5), metres_per_unit=np.float64(1))
    assert p.svo == pytest.approx(24.0) and p.residual_threshold == pytest.approx(2.5)
    assert type(p.target_scale) is float and type(p.threshold) is float
    assert Params(target_scale=np.int64(50000)) == Params()
    for bad in (True, np.bool_(True), "50000", None, np.float64("nan")):
        with pytest.raises(InputError):
            Params(target_scale=bad)
    with pytest.raises(InputError):
        Params(threshold=np.bool_(False))


# --- the same-file check resolves links -----------------------------------------------------

def _input_copy(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    src = real / "contours.gpkg"
    shutil.copy(DEMO, src)
    return real, src


def test_symlinked_folder_does_not_replace_the_input(tmp_path, capsys):
    real, src = _input_copy(tmp_path)
    before = src.read_bytes()
    os.symlink(real, tmp_path / "alias")
    code, err = cli([str(src), "-o", str(tmp_path / "alias" / "contours.gpkg"), "--elevation-field", "elev"], capsys)
    assert code == 2 and "overwrite the input" in one_error(err)
    assert src.read_bytes() == before and os.listdir(real) == ["contours.gpkg"]


def test_symlinked_and_hard_linked_output_is_the_input(tmp_path, capsys):
    real, src = _input_copy(tmp_path)
    before = src.read_bytes()
    os.symlink(src, tmp_path / "link.gpkg")
    os.link(src, tmp_path / "hard.gpkg")
    for out in ("link.gpkg", "hard.gpkg"):
        code, err = cli([str(src), "-o", str(tmp_path / out), "--elevation-field", "elev"], capsys)
        assert code == 2 and "overwrite the input" in one_error(err), out
        # and the other way round: the link as input, the real file as output
        code, err = cli([str(tmp_path / out), "-o", str(src), "--elevation-field", "elev"], capsys)
        assert code == 2 and "overwrite the input" in one_error(err), out
    assert src.read_bytes() == before


def test_output_linked_to_a_shapefile_sidecar(tmp_path, capsys):
    shp = tmp_path / "c.shp"
    with fiona.open(DEMO) as src, fiona.open(shp, "w", driver="ESRI Shapefile", schema=src.schema,
                                             crs=src.crs) as dst:
        dst.writerecords(list(src)[:40])
    dbf = (tmp_path / "c.dbf").read_bytes()
    os.link(tmp_path / "c.dbf", tmp_path / "hard.gpkg")
    os.symlink(tmp_path / "c.shx", tmp_path / "soft.gpkg")
    for out in ("hard.gpkg", "soft.gpkg"):
        code, err = cli([str(shp), "-o", str(tmp_path / out), "--elevation-field", "elev"], capsys)
        assert code == 2 and "overwrite the input's file" in one_error(err), err
    assert (tmp_path / "c.dbf").read_bytes() == dbf
    # an unrelated name beside the shapefile is fine
    code, err = cli([str(shp), "-o", str(tmp_path / "c.skeleton.gpkg"), "--elevation-field", "elev", "--quiet"], capsys)
    assert code == 0, err


# --- unwritable OUTPUT ----------------------------------------------------------------------

def test_output_folder_not_writable(tmp_path, capsys, monkeypatch):
    folder = tmp_path / "ro"
    folder.mkdir()
    real = os.access
    # as root every folder is writable, so the check is made to answer no
    monkeypatch.setattr(os, "access", lambda p, mode: False if str(p) == str(folder) else real(p, mode))
    code, err = cli([DEMO, "-o", str(folder / "o.gpkg"), "--elevation-field", "elev"], capsys)
    assert code == 2 and "not writable" in one_error(err) and "cannot write" in one_error(err)
    assert os.listdir(folder) == []


def test_output_is_a_folder_or_a_device(tmp_path, capsys):
    (tmp_path / "d.gpkg").mkdir()
    code, err = cli([DEMO, "-o", str(tmp_path / "d.gpkg"), "--elevation-field", "elev"], capsys)
    assert code == 2 and "is a folder" in one_error(err)
    os.mkfifo(tmp_path / "fifo.gpkg")
    os.symlink("/dev/null", tmp_path / "null.gpkg")
    for out in ("fifo.gpkg", "null.gpkg"):
        code, err = cli([DEMO, "-o", str(tmp_path / out), "--elevation-field", "elev", "--quiet"], capsys)
        assert code == 2 and "not a regular file" in one_error(err)
    assert sorted(os.listdir(tmp_path)) == ["d.gpkg", "fifo.gpkg", "null.gpkg"]
    assert os.path.islink(tmp_path / "null.gpkg")


def test_vanishing_output_folder_is_an_output_error(tmp_path, capsys, monkeypatch):
    import terrain_skeleton.core.skeleton.run as engine
    folder = tmp_path / "gone"
    folder.mkdir()
    real = engine.crust_table

    def tables_then_rmdir(*args):
        t = real(*args)
        if folder.exists():          # the folder vanishes while the levels are written
            shutil.rmtree(folder)
        return t
    monkeypatch.setattr(engine, "crust_table", tables_then_rmdir)
    code, err = cli([DEMO, "-o", str(folder / "o.gpkg"), "--elevation-field", "elev", "--quiet"], capsys)
    assert code == 2 and one_error(err).startswith(f"terrain-skeleton: error: cannot write {folder / 'o.gpkg'}: ")


@pytest.mark.parametrize("limit", [4096, 150_000, 1_500_000])
def test_file_size_limit_while_writing(tmp_path, limit):
    out = tmp_path / "o.gpkg"
    out.write_bytes(b"earlier")

    def limited():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    p = subprocess.run(CLI + [DEMO, "-o", str(out), "--elevation-field", "elev", "--quiet"],
                       preexec_fn=limited, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    # the output, or the structure lines' temporary files before it, whichever the limit stops
    where = (f"cannot write {out}: ", f"cannot write temporary files in {tempfile.gettempdir()}: ")
    assert len(lines) == 1 and lines[0].startswith(tuple(f"terrain-skeleton: error: {w}" for w in where)), p.stderr
    assert "file-size limit" in lines[0] or "File too large" in lines[0]
    assert out.read_bytes() == b"earlier" and leftovers(tmp_path, ["o.gpkg"]) == []


# --- signals --------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def big_input(tmp_path_factory):
    """40 levels of wavy rings with 3000 vertices each: a run of several seconds."""
    path = tmp_path_factory.mktemp("big") / "big.gpkg"
    schema = {"geometry": "LineString", "properties": {"elev": "float"}}
    rng = np.random.default_rng(1)
    t = np.linspace(0, 2 * np.pi, 3000, endpoint=False)
    with fiona.open(path, "w", driver="GPKG", schema=schema, crs="EPSG:32633") as dst:
        for k in range(40):
            r = (3000 - 60 * k) * (1 + 0.05 * np.sin(7 * t + k) + 0.01 * rng.standard_normal(len(t)))
            xy = np.column_stack([5e5 + r * np.cos(t), 5e6 + r * np.sin(t)])
            dst.write({"geometry": {"type": "LineString", "coordinates": np.vstack([xy, xy[:1]]).tolist()},
                       "properties": {"elev": 10.0 * k}})
    return str(path)


def children(pid):
    """Pids whose parent is ``pid`` (Linux /proc)."""
    out = []
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                with open(f"/proc/{name}/stat") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                out.append(int(name))
    return out


def alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def kill_all(pids):
    """A failing test must not leave the processes it started behind."""
    for pid in pids:
        if alive(pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def wait_for(cond, timeout=60.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.05)
    return False


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_stop_signal_with_workers_leaves_nothing(big_input, tmp_path, sig):
    out = tmp_path / "o.gpkg"
    out.write_bytes(b"earlier")
    p = subprocess.Popen(CLI + [big_input, "-o", str(out), "--elevation-field", "elev", "--workers", "2"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    workers = []
    try:
        assert wait_for(lambda: len(children(p.pid)) >= 2), "the workers never started"
        workers = children(p.pid)
        time.sleep(0.5)
        p.send_signal(sig)
        _, err = p.communicate(timeout=60)
        orphans = not wait_for(lambda: not any(alive(w) for w in workers), 10)
    finally:
        p.kill()
        kill_all(workers)
    assert p.returncode == 128 + sig, err
    assert "Traceback" not in err and one_error(err).endswith("no output written")
    assert not orphans, "orphaned workers"
    assert out.read_bytes() == b"earlier" and leftovers(tmp_path, ["o.gpkg"]) == []


def test_sigterm_while_writing_leaves_the_earlier_output(big_input, tmp_path):
    out = tmp_path / "o.gpkg"
    out.write_bytes(b"earlier")
    p = subprocess.Popen(CLI + [big_input, "-o", str(out), "--elevation-field", "elev"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        # levels are written as they come: the hidden file appears with the first batch written
        assert wait_for(lambda: any(n.startswith(".terrain-skeleton-") for n in os.listdir(tmp_path)), 90)
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 128 + signal.SIGTERM, err
    assert "interrupted (SIGTERM)" in err
    assert out.read_bytes() == b"earlier" and leftovers(tmp_path, ["o.gpkg"]) == []


def test_workers_die_with_a_killed_parent(big_input, tmp_path):
    p = subprocess.Popen(CLI + [big_input, "-o", str(tmp_path / "o.gpkg"), "--elevation-field", "elev",
                                "--workers", "2", "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers = []
    try:
        assert wait_for(lambda: len(children(p.pid)) >= 2), "the workers never started"
        workers = children(p.pid)
        p.kill()
        p.wait(timeout=30)
        orphans = not wait_for(lambda: not any(alive(w) for w in workers), 10)
    finally:
        p.kill()
        kill_all(workers)
    assert not orphans, "orphaned workers"


# --- a stop signal whose exception is swallowed still stops the run --------------------------

@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_swallowed_interrupt_still_stops_the_run(sig, capsys):
    """A signal's exception raised inside a compiled module's finalizer is only reported as
    "Exception ignored" and the code goes on; the stop must still happen, through the run's
    polling, with the signal's exit status and no traceback printed."""
    from terrain_skeleton.core.cli.args import run_door
    from terrain_skeleton.core.cli.skeleton import parser
    from terrain_skeleton.core.model import Cancelled
    from terrain_skeleton.core.runsafety import stop_signal

    def run(args, log):
        try:
            os.kill(os.getpid(), sig)
            time.sleep(0.5)              # the handler runs here and raises ...
        except KeyboardInterrupt:
            pass                         # ... and the exception is swallowed
        if stop_signal() is not None:    # what the engine's cancelled() poll sees
            raise Cancelled("cancelled")
        return 0

    code = run_door("terrain-skeleton", parser(), run, ["in.gpkg", "-o", "out.gpkg"])
    err = capsys.readouterr().err
    assert code == 128 + sig, err
    assert one_error(err).endswith("no output written") and signal.Signals(sig).name in err
    assert signal.getsignal(signal.SIGTERM) is not None


def test_unraisable_interrupt_is_not_printed(capfd):
    """An Interrupted reported as unraisable (a finalizer) prints no traceback inside a run."""
    from terrain_skeleton.core.runsafety import Interrupted, signals_as_interrupt

    class Finalizer:
        def __del__(self):
            raise Interrupted(signal.SIGINT)

    with signals_as_interrupt():
        f = Finalizer()
        del f
    err = capfd.readouterr().err
    assert "Traceback" not in err and "Exception ignored" not in err


def test_killed_runs_leftovers_are_removed_by_the_next_run(tmp_path, capsys):
    """SIGKILL leaves a run's hidden temporary file behind (nothing can catch it); the next run
    in that folder removes the files of processes of this host that no longer exist, and keeps
    those of running processes and of other hosts."""
    import socket
    host = socket.gethostname().replace("-", "_")
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True)
    dead = int(gone.stdout)
    names = {"dead": f".terrain-skeleton-{host}-{dead}-abc123.gpkg",
             "dead_journal": f".terrain-skeleton-{host}-{dead}-abc123.gpkg-journal",
             "dead_dem": f".terrain-dem-{host}-{dead}-x1.tif",
             "alive": f".terrain-skeleton-{host}-{os.getppid()}-def456.gpkg",
             "other_host": f".terrain-skeleton-elsewhere-{dead}-ghi789.gpkg",
             "user_file": "contours-1-2-3.gpkg"}
    for name in names.values():
        (tmp_path / name).write_bytes(b"x")
    assert main([DEMO, "--elevation-field", "elev", "-o", str(tmp_path / "out.gpkg"), "--quiet"]) == 0
    left = set(os.listdir(tmp_path))
    assert not {names["dead"], names["dead_journal"], names["dead_dem"]} & left
    assert {names["alive"], names["other_host"], names["user_file"], "out.gpkg"} <= left
    assert len(left) == 4


def test_sigkill_leftover_then_next_run(tmp_path):
    """A real SIGKILL mid-run: the temporary file stays; the next run removes it."""
    out = tmp_path / "out.gpkg"
    exe = os.path.join(os.path.dirname(sys.executable), "terrain-skeleton")
    big = os.path.join(ROOT, "data", "baranja_contours_10m.gpkg")
    p = subprocess.Popen([exe, big, "--elevation-field", "elev", "-o", str(out), "--quiet", "--spheres"])
    deadline = time.time() + 60
    while time.time() < deadline and not [n for n in os.listdir(tmp_path) if n.startswith(".terrain-skeleton-")]:
        time.sleep(0.05)
    p.kill()
    p.wait()
    assert [n for n in os.listdir(tmp_path) if n.startswith(".terrain-skeleton-")], "no temporary file seen"
    assert not out.exists()
    assert main([big, "--elevation-field", "elev", "-o", str(out), "--quiet"]) == 0
    assert os.listdir(tmp_path) == ["out.gpkg"]
