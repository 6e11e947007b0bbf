"""The streaming engine: same output serial, in worker processes and on Dask; bulk writers;
WKB encoding; progress on the command line."""
import io as stdio
import os
import subprocess
import sys

import numpy as np
import pytest
import shapely

from terrain_skeleton.core import InputError, Params, io
from terrain_skeleton.core.io.output import GeoPackageWriter
from terrain_skeleton.core.io.tables import (
    Column,
    Table,
    concat_tables,
    lines_wkb,
    linestrings_z_wkb,
    multilines_wkb,
    points_z_wkb,
    wkb_objects,
)
from terrain_skeleton.core.levels import build_layers
from terrain_skeleton.core.skeleton.run import compute_skeleton, run_skeleton
from terrain_skeleton.core.source import ContoursSource

from collect import Collect, assert_same_files, by_layer, read_back, same_tables, signature

HERE = os.path.dirname(__file__)
DEMO = os.path.join(HERE, "..", "data", "baranja_contours_10m.gpkg")


@pytest.fixture(scope="module")
def demo():
    return io.read_contours(DEMO, elevation_field="elev", log=lambda m: None)


@pytest.fixture(scope="module")
def serial(demo):
    w = Collect()
    report = run_skeleton(ContoursSource(demo), Params(), w, spheres=True)
    return w, report


def test_stream_equals_whole_run(demo, serial):
    """Streaming level by level gives the features of the whole-dataset run, in its order."""
    w, report = serial
    layers, origin = build_layers(demo.xy, demo.offsets, demo.closed, demo.elevation,
                                  demo.contour_id, demo.part_index)
    whole = io.result_tables(compute_skeleton(ContoursSource.from_layers(layers, origin), Params()))
    for t in whole:
        streamed = concat_tables(w.layer(t.name))
        same_tables(signature([streamed]), signature([t]))
    assert report.arcs == len(whole[2]) and report.spheres == len(whole[4])
    assert len(report.levels) == len(layers)


def test_compute_skeleton_reads_a_path_as_run_skeleton_does(serial):
    """docs/python.md: compute_skeleton takes the sources the runs take, a file path too,
    read with the same options; a field the file lacks is the runs' one-line InputError."""
    w, _ = serial
    whole = io.result_tables(compute_skeleton(DEMO, Params(), elevation_field="elev"))
    for t in whole:
        same_tables(signature([concat_tables(w.layer(t.name))]), signature([t]))
    with pytest.raises(InputError, match="no field 'hoehe'"):
        compute_skeleton(DEMO, Params(), elevation_field="hoehe")


def test_tables_come_in_level_order(serial):
    w, _ = serial
    for name in ("skeleton", "crust"):
        layer_of = np.concatenate([next(c for c in t.columns if c.name == "layer").values if name == "skeleton"
                                   else np.full(len(t), k) for k, t in enumerate(w.layer(name))])
        assert (np.diff(layer_of) >= 0).all()
    # arcs of level i (to i - 1) come after level i's skeleton and before level i + 1's; each
    # level's nodes close it
    names = [t.name for t in w.tables]
    assert names[:4] == ["skeleton", "pruned", "crust", "nodes"]
    assert names[4:10] == ["skeleton", "pruned", "crust", "arcs", "spheres", "nodes"]


def test_workers_give_identical_output(demo, serial):
    w1, r1 = serial
    w2 = Collect()
    r2 = run_skeleton(ContoursSource(demo), Params(), w2, workers=2, spheres=True)
    same_tables(by_layer(w1), by_layer(w2))
    assert r1 == r2
    z_upper = np.concatenate([t.columns[0].values for t in w2.layer("arcs")])
    assert (np.diff(z_upper) >= 0).all()                 # the arcs in level order


def test_dask_local_cluster_gives_identical_output(demo, serial):
    distributed = pytest.importorskip("distributed")
    w1, r1 = serial
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=40) as cluster:
        w3 = Collect()
        r3 = run_skeleton(ContoursSource(demo), Params(), w3, scheduler=cluster.scheduler_address,
                          spheres=True)
    same_tables(by_layer(w1), by_layer(w3))
    assert r1 == r3


def test_unreachable_scheduler_is_one_line(demo, monkeypatch):
    pytest.importorskip("distributed")
    from terrain_skeleton.core.model import InputError
    from terrain_skeleton.core.skeleton import executors
    monkeypatch.setattr(executors, "CONNECT_TIMEOUT", "1s")
    with pytest.raises(InputError, match="Dask scheduler"):
        run_skeleton(ContoursSource(demo), Params(), Collect(), scheduler="tcp://127.0.0.1:9")


def test_malformed_scheduler_address_is_bad_input(tmp_path, capsys):
    pytest.importorskip("distributed")
    from terrain_skeleton.core.cli.skeleton import main
    code = main([DEMO, "-o", str(tmp_path / "o.gpkg"), "--scheduler", "nonsense://"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) >= 1
    assert err[-1].startswith("terrain-skeleton: error: --scheduler nonsense://: not a Dask scheduler address")
    assert not (tmp_path / "o.gpkg").exists()


def test_cluster_without_workers_says_so_and_gives_up(demo, monkeypatch):
    """A scheduler with no worker: the run says it waits, then stops with one line (it used to
    wait for ever without a word)."""
    distributed = pytest.importorskip("distributed")
    from terrain_skeleton.core.model import ClusterError
    from terrain_skeleton.core.skeleton import executors
    monkeypatch.setattr(executors, "WORKER_TIMEOUT", 2.0)
    said = []
    with distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=None,
                                  silence_logs=50) as cluster:
        with pytest.raises(ClusterError, match="no worker joined the Dask cluster at .* within 2 s"):
            run_skeleton(ContoursSource(demo), Params(), Collect(), scheduler=cluster.scheduler_address,
                         log=said.append)
    # after what was read and the pruning rule, once
    assert sum("has no worker yet" in line for line in said) == 1 and "has no worker yet" in said[-1]


def test_cli_cluster_without_workers_exit_1_one_line(tmp_path, capsys, monkeypatch):
    distributed = pytest.importorskip("distributed")
    from terrain_skeleton.core.cli.skeleton import main
    from terrain_skeleton.core.skeleton import executors
    monkeypatch.setattr(executors, "WORKER_TIMEOUT", 1.0)
    with distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=None,
                                  silence_logs=50) as cluster:
        address = cluster.scheduler_address
        code = main([DEMO, "-o", str(tmp_path / "o.gpkg"), "--scheduler", address, "--workers", "2"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and not (tmp_path / "o.gpkg").exists()
    assert any("--workers 2 is not used with --scheduler" in line for line in err)
    assert err[-1].startswith(f"terrain-skeleton: error: no worker joined the Dask cluster at {address}")
    assert err[-1].endswith("within 1 s; no output written")


def test_lost_scheduler_is_one_line():
    """A level whose future was cancelled because the scheduler went away (FutureCancelledError
    is a CancelledError) or whose connection closed is a ClusterError, not an internal error."""
    import asyncio
    pytest.importorskip("distributed")
    from terrain_skeleton.core.model import ClusterError
    from terrain_skeleton.core.skeleton.executors import DaskExecutor

    class Gone:
        def __init__(self, exc):
            self.exc = exc

        def result(self):
            raise self.exc
    dask = DaskExecutor.__new__(DaskExecutor)
    dask.address = "tcp://10.0.0.1:8786"
    from distributed.client import FutureCancelledError
    from distributed.comm.core import CommClosedError
    for exc in (FutureCancelledError("compute_level-1", "scheduler-connection-lost"), CommClosedError("in tcp"),
                asyncio.CancelledError("x"), ConnectionRefusedError(111, "refused")):
        with pytest.raises(ClusterError, match=r"^lost the Dask cluster at tcp://10.0.0.1:8786 \("):
            dask.result(Gone(exc))
    with pytest.raises(ZeroDivisionError):          # a level's own failure stays what it is
        dask.result(Gone(ZeroDivisionError("x")))


def test_window_reads_each_level_once_in_order(demo):
    """The engine asks the source for each level once, ascending, and never holds more than the
    window ahead of what it has written."""
    src = ContoursSource(demo)
    asked = []
    written = []
    real = src.level

    def level(i):
        asked.append(i)
        # level i + 1 is needed for level i's task; a serial run reads no further ahead
        assert i <= len(written) + 2
        return real(i)
    src.level = level

    class W(Collect):
        def write(self, table):
            super().write(table)
            if table.name == "crust":
                written.append(1)
    run_skeleton(src, Params(), W())
    assert asked == list(range(len(src)))


def test_a_serial_run_holds_no_earlier_level_while_it_makes_the_next(demo, monkeypatch):
    """In this process a level is made once the one before it went out: while level k is
    made, no earlier level's whole result is held (only what arcs and the structure lines
    take of level k − 1, copies without its branches)."""
    import weakref

    from terrain_skeleton.core.skeleton import run as run_module
    made, checked = [], []
    real = run_module.for_neighbours

    def for_neighbours(res):        # (called with each level's whole result once it went out)
        made.append(weakref.ref(res))
        return real(res)
    monkeypatch.setattr(run_module, "for_neighbours", for_neighbours)

    def stage(level, fraction, n):
        checked.append(level)
        assert len(made) == level and all(r() is None for r in made), level
    run_skeleton(ContoursSource(demo), Params(), Collect(), stage=stage)
    assert len(made) == len(ContoursSource(demo).elevations) and checked[-1] == len(made) - 1


def test_cancel_stops_between_levels(demo):
    from terrain_skeleton.core.model import Cancelled
    w = Collect()
    calls = []

    def cancelled():
        calls.append(1)
        return len(w.layer("crust")) >= 3
    with pytest.raises(Cancelled):
        run_skeleton(ContoursSource(demo), Params(), w, cancelled=cancelled)
    assert len(w.layer("crust")) == 3


# --------------------------------------------------------------------------------------------
# WKB and the GeoPackage writer

def test_wkb_encoders_agree_with_shapely():
    rng = np.random.default_rng(3)
    coords = rng.normal(size=(17, 3)) * 1e6
    offsets = np.array([0, 2, 2 + 5, 7 + 10])
    data, starts = linestrings_z_wkb(coords, offsets)
    for k in range(3):
        g = shapely.from_wkb(data[starts[k]:starts[k + 1]].tobytes())
        assert g.geom_type == "LineString" and g.has_z
        assert np.array_equal(shapely.get_coordinates(g, include_z=True), coords[offsets[k]:offsets[k + 1]])
    data, starts = points_z_wkb(coords)
    for k in (0, 16):
        g = shapely.from_wkb(data[starts[k]:starts[k + 1]].tobytes())
        assert np.array_equal(shapely.get_coordinates(g, include_z=True)[0], coords[k])


@pytest.mark.parametrize("counts", [[2, 2, 2, 2], [3, 0, 5, 2, 4], [6], [0, 0], []])
@pytest.mark.parametrize("dim", [2, 3])
def test_wkb_bytes_are_shapelys_iso_wkb(counts, dim):
    """Every feature's bytes as shapely (GEOS) writes that line (an empty line: its 9-byte
    header), for lines of one vertex count (the arcs' records), of mixed counts with empty
    lines, and as MultiLineStrings."""
    rng = np.random.default_rng(5)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    coords = rng.normal(size=(int(offsets[-1]), dim)) * 1e5

    def head(code, n):
        return bytes([1]) + (code + (1000 if dim == 3 else 0)).to_bytes(4, "little") + n.to_bytes(4, "little")

    want = [shapely.to_wkb(shapely.LineString(coords[a:b]), flavor="iso", byte_order=1, output_dimension=dim)
            if b > a else head(2, 0) for a, b in zip(offsets[:-1], offsets[1:])]
    data, starts = lines_wkb(coords, offsets)
    assert len(starts) == len(counts) + 1 and starts[-1] == len(data)
    assert [data[starts[k]:starts[k + 1]].tobytes() for k in range(len(counts))] == want
    parts = np.array([0, min(1, len(counts)), len(counts)])
    data, starts = multilines_wkb(coords, offsets, parts)
    assert starts[-1] == len(data)
    for k in range(2):
        assert data[starts[k]:starts[k + 1]].tobytes() == \
            head(5, int(parts[k + 1] - parts[k])) + b"".join(want[parts[k]:parts[k + 1]])


def test_arrow_and_raw_writers_write_the_same_file(demo, serial, tmp_path):
    pytest.importorskip("pyarrow")
    w, _ = serial
    paths = []
    for use_arrow in (True, False):
        path = str(tmp_path / f"out_{use_arrow}.gpkg")
        with GeoPackageWriter(path, demo.crs_wkt, batch=10_000, use_arrow=use_arrow) as writer:
            for t in w.tables:
                writer.write(t)
        paths.append(path)
    assert_same_files(*paths)
    got = read_back(paths[0])
    assert len(got["arcs"][0]) == sum(len(t) for t in w.layer("arcs"))
    # NULL residuals (infinite) and NULL contour ids (background) survive
    fields = got["skeleton"][2]
    bg = fields["class"] == "background"
    cid = fields["contour_id"]
    # NULL integers read back as a float column with NaN
    assert np.isnan(cid[bg]).all() and np.isfinite(cid[~bg].astype(float)).all()
    inf_res = concat_tables(w.layer("skeleton")).columns[3].null
    assert inf_res.any() and np.isnan(fields["residual_max"][inf_res].astype(float)).all()


def test_spatial_index_is_built_once_per_layer_and_the_file_is_the_same(demo, serial, tmp_path):
    """With a spatial index the layers are spooled and written whole at the end: the same
    layers in the same order, features and fields as the unindexed file; every layer's R-tree
    holds each feature once, with the box of its own coordinates; no spool is left behind."""
    pytest.importorskip("pyarrow")
    import sqlite3

    import pyogrio
    w, _ = serial
    paths = {}
    for index in (False, True):
        paths[index] = str(tmp_path / f"out_{index}.gpkg")
        with GeoPackageWriter(paths[index], demo.crs_wkt, batch=3_000, spatial_index=index) as writer:
            for t in w.tables:
                writer.write(t)
    assert sorted(os.listdir(tmp_path)) == ["out_False.gpkg", "out_True.gpkg"]
    order = [[n for n, _ in pyogrio.list_layers(paths[index])] for index in (False, True)]
    assert order[0] == order[1] and order[0][:3] != ["skeleton", "pruned", "arcs"]   # (batches decide it)
    assert_same_files(paths[False], paths[True])
    got = read_back(paths[True])
    con = sqlite3.connect(paths[True])
    try:
        assert con.execute("SELECT COUNT(*) FROM gpkg_extensions WHERE extension_name = 'gpkg_rtree_index'"
                           ).fetchone()[0] == len(got)
        for name, (fids, _, _) in got.items():
            _, _, geoms, _ = pyogrio.raw.read(paths[True], layer=name)
            box = shapely.bounds(shapely.from_wkb(geoms))
            rows = np.array(con.execute(f'SELECT id, minx, maxx, miny, maxy FROM "rtree_{name}_geom" ORDER BY id'
                                        ).fetchall(), dtype=float).reshape(-1, 5)
            at = np.argsort(fids)
            assert len(rows) == len(fids) and np.array_equal(rows[:, 0], fids[at]), name
            # the R-tree keeps 32-bit floats rounded outwards
            assert (rows[:, 1] <= box[at, 0]).all() and (rows[:, 2] >= box[at, 2]).all(), name
            assert (rows[:, 3] <= box[at, 1]).all() and (rows[:, 4] >= box[at, 3]).all(), name
            assert np.allclose(rows[:, 1:], box[at][:, [0, 2, 1, 3]], rtol=1e-6, atol=1.0), name
    finally:
        con.close()
    assert not sqlite3.connect(paths[False]).execute(
        "SELECT name FROM sqlite_master WHERE name LIKE 'rtree_%'").fetchall()


def test_spatial_index_spools_go_with_a_failed_write(demo, serial, tmp_path):
    pytest.importorskip("pyarrow")
    w, _ = serial
    with pytest.raises(RuntimeError, match="stop"):
        with GeoPackageWriter(str(tmp_path / "o.gpkg"), demo.crs_wkt, batch=3_000, spatial_index=True) as writer:
            for t in w.tables:
                writer.write(t)
            assert any(f.endswith(".arrows") for f in os.listdir(tmp_path))
            raise RuntimeError("stop")
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("values,null", [
    (np.array(["internal", "background", "external", "ridge", ""], dtype=object), None),
    (np.array(["ä", "valley", "x"], dtype=object), np.array([False, True, False])),
    (np.array([], dtype=object), None),
    (np.array([True, False, True, True, False, False, True, False, True]), None),
    (np.arange(11, dtype=np.int64) - 5, np.arange(11) % 3 == 0),
    (np.array([1.5, np.inf, -2.0]), np.array([False, False, True])),
    (np.zeros(0), None),
])
def test_arrow_columns_from_buffers_equal_pyarrow(values, null):
    """The writer's columns, built from numpy buffers, are what ``pyarrow.array`` makes."""
    pa = pytest.importorskip("pyarrow")
    from terrain_skeleton.core.io.output import arrow_array
    got = arrow_array(pa, values, null)
    want = pa.array(values.tolist() if values.dtype == object else values, mask=null,
                    type=pa.string() if values.dtype == object else None)
    got.validate(full=True)
    assert got.type == want.type and got.to_pylist() == want.to_pylist()


def test_console_write_imports_no_pandas(tmp_path):
    """A console script's run (pyogrio imported lean, arrow writer) never imports pandas."""
    pytest.importorskip("pandas")
    pytest.importorskip("pyarrow")
    out = tmp_path / "o.gpkg"
    code = ("import sys; from terrain_skeleton.core.cli.args import lean_pyogrio; "
            "from terrain_skeleton.core.cli.skeleton import main; lean_pyogrio(); "
            f"code = main([{DEMO!r}, '--elevation-field', 'elev', '-o', {str(out)!r}, '--quiet']); "
            "print(code, 'pandas' in sys.modules)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0 and p.stdout.split() == ["0", "False"], p.stdout + p.stderr
    assert out.exists()


def test_writer_default_layers_as_the_command_line(demo, tmp_path):
    """The README's script: the default writer makes the command line's layers, and spheres
    only when the run computes them."""
    import pyogrio
    for spheres in (False, True):
        path = str(tmp_path / f"s_{spheres}.gpkg")
        with GeoPackageWriter(path, demo.crs_wkt) as writer:
            run_skeleton(ContoursSource(demo), Params(), writer, spheres=spheres)
        names = sorted(n for n, _ in pyogrio.list_layers(path))
        assert names == sorted(["arcs", "crust", "nodes", "pruned", "skeleton", "valleys", "ridges"]
                               + (["spheres"] if spheres else []))
        if spheres:
            assert pyogrio.read_info(path, layer="spheres")["features"] > 0


def test_writer_failure_leaves_no_file(tmp_path):
    path = tmp_path / "o.gpkg"
    with pytest.raises(RuntimeError):
        with GeoPackageWriter(str(path), None, batch=1) as writer:
            writer.write(Table("arcs", np.zeros((2, 3)), np.array([0, 2]),
                               tuple(Column(f, np.zeros(1)) for f in ("z_upper", "z_lower", "length_2d", "length_3d"))))
            raise RuntimeError("stop")
    assert os.listdir(tmp_path) == []


def test_wkb_objects_are_the_table_features():
    t = Table("spheres", np.arange(6, dtype=float).reshape(2, 3), np.arange(3), ())
    objs = wkb_objects(t)
    assert [shapely.from_wkb(o).z for o in objs] == [2.0, 5.0]


# --------------------------------------------------------------------------------------------
# the command line: identical files with workers, progress

def test_cli_workers_write_identical_files(tmp_path):
    from terrain_skeleton.core.cli.skeleton import main
    a, b = str(tmp_path / "a.gpkg"), str(tmp_path / "b.gpkg")
    assert main([DEMO, "-o", a, "--quiet", "--spheres"]) == 0
    assert main([DEMO, "-o", b, "--quiet", "--spheres", "--workers", "2"]) == 0
    assert_same_files(a, b)


def test_cli_spheres_are_optional(tmp_path):
    import pyogrio

    from terrain_skeleton.core.cli.skeleton import main
    a = str(tmp_path / "a.gpkg")
    assert main([DEMO, "-o", a, "--quiet"]) == 0
    assert sorted(n for n, _ in pyogrio.list_layers(a)) == ["arcs", "crust", "nodes", "pruned", "ridges", "skeleton",
                                                             "valleys"]


class _Tty(stdio.StringIO):
    def isatty(self):
        return True


def _fake_result(n):
    from types import SimpleNamespace
    return SimpleNamespace(report=SimpleNamespace(input_samples=n))


def test_progress_bar_on_a_terminal():
    from terrain_skeleton.core.cli.args import Progress
    stream = _Tty()
    p = Progress(4, 400, quiet=False, log=lambda m: None, stream=stream)
    for k in range(1, 5):
        p.update(k, 4, _fake_result(100))
    p.close()
    text = stream.getvalue()
    assert "400/400" in text and "vertices/s" in text and "level 4/4" in text


def test_progress_lines_when_not_a_terminal():
    from terrain_skeleton.core.cli.args import Progress
    lines = []
    p = Progress(100, 10_000, quiet=False, log=lines.append, stream=stdio.StringIO())
    for k in range(1, 101):
        p.update(k, 100, _fake_result(100))
    assert 10 <= len(lines) <= 12                     # about every tenth, and the last
    assert lines[-1].startswith("levels 100/100, 10,000 vertices")


def _run_on_a_pty(cmd, columns, rows):
    """Run ``cmd`` with stderr on a pseudo-terminal of ``columns`` x ``rows``; what it drew."""
    import fcntl
    import struct
    import termios
    import threading
    master, slave = os.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", rows, columns, 0, 0))
    chunks = []

    def drain():
        while True:
            try:
                data = os.read(master, 65536)
            except OSError:
                return
            if not data:
                return
            chunks.append(data)
    reader = threading.Thread(target=drain)
    reader.start()
    p = subprocess.run(cmd, stderr=slave, stdout=subprocess.DEVNULL, timeout=300)
    os.close(slave)
    reader.join(timeout=10)
    os.close(master)
    return p.returncode, b"".join(chunks).decode("utf-8", "replace")


@pytest.mark.parametrize("columns,rows", [(120, 24), (0, 0)])
def test_progress_bar_on_a_pty_ends_at_100_percent(tmp_path, columns, rows):
    """The command line's bar on a real terminal reaches its total (it counted the vertices the
    levels got against all vertices read, and ended at 95-97 %), also on a terminal that tells
    no size (0 x 0, as under ``script``: tqdm drew nothing)."""
    import fiona
    # closed rings repeat their first vertex, and one line has a repeated vertex: the levels get
    # fewer vertices than were read
    src = str(tmp_path / "rings.gpkg")
    schema = {"geometry": "LineString", "properties": {"elev": "float"}}
    with fiona.open(src, "w", driver="GPKG", schema=schema, crs="EPSG:32633", layer="contours") as dst:
        t = np.linspace(0, 2 * np.pi, 41)
        for k, r in enumerate((400.0, 300.0, 200.0, 100.0)):
            ring = np.column_stack([r * np.cos(t), r * np.sin(t)]) + 5e5
            dst.write({"geometry": {"type": "LineString", "coordinates": [tuple(p) for p in ring]},
                       "properties": {"elev": 10.0 * k}})
        line = [(5e5 - 600, 5e5 - 500), (5e5, 5e5 - 520), (5e5, 5e5 - 520), (5e5 + 600, 5e5 - 500)]
        dst.write({"geometry": {"type": "LineString", "coordinates": line}, "properties": {"elev": 0.0}})
    levels = 4
    code, drawn = _run_on_a_pty([os.path.join(os.path.dirname(sys.executable), "terrain-skeleton"), src,
                                 "-o", str(tmp_path / "o.gpkg")], columns, rows)
    assert code == 0
    frames = [f for f in drawn.replace("\n", "\r").split("\r") if "vertices" in f and "level " in f]
    assert frames, drawn[-500:]
    assert "100%" in frames[-1] and f"level {levels}/{levels}" in frames[-1], frames[-1]


def test_progress_after_the_last_level():
    """The structure lines after the last level: a line with the time left every ``every``
    seconds (the levels' last line said), a bar of their own on a terminal."""
    from terrain_skeleton.core.cli.args import Progress
    lines = []
    p = Progress(1, 100, quiet=False, log=lines.append, stream=stdio.StringIO(), every=0.0)
    p.update(1, 1, _fake_result(100))
    p.after("structure lines", 0.0)
    p.after("structure lines", 0.25)
    assert lines[-1].startswith("structure lines: 25%, about ") and lines[-1].endswith(" s left")
    p.after("structure lines", 1.0)
    assert len(lines) == 2
    stream = _Tty()
    p = Progress(1, 100, quiet=False, log=lambda m: None, stream=stream)
    p.update(1, 1, _fake_result(100))
    p.close()
    for f in (0.0, 0.5, 1.0):
        p.after("structure lines", f)
    p.close()
    assert "structure lines" in stream.getvalue() and "100/100" in stream.getvalue()


def test_progress_quiet_says_nothing():
    from terrain_skeleton.core.cli.args import Progress
    lines, stream = [], _Tty()
    p = Progress(3, 30, quiet=True, log=lines.append, stream=stream)
    for k in range(1, 4):
        p.update(k, 3, _fake_result(10))
    p.close()
    assert lines == [] and stream.getvalue() == ""


def test_progress_inside_a_level(demo):
    """A level of millions of vertices takes minutes: the engine says how far its stages are,
    in order, before the level's own progress."""
    calls = []
    run_skeleton(ContoursSource(demo), Params(), Collect(),
                 progress=lambda done, total, n: done and calls.append(("level", done - 1, 1.0)),
                 stage=lambda level, fraction, n: calls.append(("stage", level, fraction)))
    levels = [c for c in calls if c[0] == "level"]
    assert len(levels) == len(ContoursSource(demo).elevations)
    for i in range(len(levels)):
        mine = [c[2] for c in calls if c[1] == i and c[0] == "stage"]
        assert len(mine) >= 5 and mine == sorted(mine) and 0 < mine[0] and mine[-1] < 1
        at = calls.index(("level", i, 1.0))
        assert all(calls.index(("stage", i, f)) < at for f in mine)


def test_progress_lines_inside_a_long_level():
    """Without a terminal, a line comes inside a level when it runs long, and the level's end
    counts its vertices once."""
    from terrain_skeleton.core.cli.args import Progress
    lines = []
    p = Progress(1, 2_000_000, quiet=False, log=lines.append, stream=stdio.StringIO(), every=0.0,
                 sizes=[2_000_000])
    p.stage(0, 0.38)
    assert lines[-1].startswith("levels 0/1 and 38% of level 1, 760,000 vertices") and "s left" in lines[-1]
    p.update(1, 1, _fake_result(2_000_000))
    assert lines[-1].startswith("levels 1/1, 2,000,000 vertices")


def test_progress_bar_moves_inside_a_level():
    from terrain_skeleton.core.cli.args import Progress
    stream = _Tty()
    p = Progress(1, 1000, quiet=False, log=lambda m: None, stream=stream, sizes=[1000])
    p.stage(0, 0.5)
    assert p.bar is not None and p.bar.n == 500
    p.update(1, 1, _fake_result(1000))
    assert p.bar.n == 1000
    p.close()


def test_progress_bar_counts_each_level_once_when_the_next_runs_first():
    """The engine computes level k + 1 before it reports level k done: the bar counts each
    level's vertices once and ends at its total."""
    from terrain_skeleton.core.cli.args import Progress
    stream = _Tty()
    p = Progress(2, 300, quiet=False, log=lambda m: None, stream=stream)
    p.stage(0, 0.5, 100)
    p.stage(1, 0.5, 200)                      # level 1 runs before level 0 is reported
    assert p.bar.n == 150
    p.update(1, 2, None, vertices=100)
    assert p.bar.n == 200                     # level 0 whole, half of level 1
    p.update(2, 2, None, vertices=200)
    assert p.bar.n == 300
    p.close()
