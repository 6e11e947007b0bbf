"""The streaming engine: same output serial, in worker processes and on Dask; bulk writers;
WKB encoding; progress on the command line."""
import io as stdio
import os
import subprocess
import sys

import numpy as np
import pytest
import shapely

from terrain_skeleton.core import Params, io
from terrain_skeleton.core.engine import ContoursSource, run_skeleton
from terrain_skeleton.core.output import (Column, GeoPackageWriter, Table, concat_tables,
                                          linestrings_z_wkb, points_z_wkb, wkb_objects)
from terrain_skeleton.core.pipeline import build_layers, run

HERE = os.path.dirname(__file__)
DEMO = os.path.join(HERE, "..", "data", "baranja_contours_10m.gpkg")


class Collect:
    """A writer that keeps every table it is given, in order."""

    def __init__(self):
        self.tables = []

    def write(self, table):
        self.tables.append(table)

    def layer(self, name):
        return [t for t in self.tables if t.name == name]


def _signature(tables):
    """Everything a table list says, as plain arrays, in the order written (empty tables dropped)."""
    out = []
    for t in tables:
        if len(t) == 0:
            continue
        out.append((t.name, t.coords, t.offsets, [(c.name, c.values, c.null) for c in t.columns]))
    return out


def _same(a, b):
    assert len(a) == len(b)
    for (na, ca, oa, fa), (nb, cb, ob, fb) in zip(a, b):
        assert na == nb
        assert np.array_equal(ca, cb) and np.array_equal(oa, ob)
        for (xa, va, ma), (xb, vb, mb) in zip(fa, fb):
            assert xa == xb and np.array_equal(va, vb)
            assert (ma is None and mb is None) or np.array_equal(ma, mb)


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
    whole = io.result_tables(run(layers, Params(), origin=origin))
    for t in whole:
        streamed = concat_tables(w.layer(t.name))
        _same(_signature([streamed]), _signature([t]))
    assert report.arcs == len(whole[2]) and report.spheres == len(whole[4])
    assert len(report.levels) == len(layers)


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
    _same(_signature(w1.tables), _signature(w2.tables))
    assert r1 == r2


def test_dask_local_cluster_gives_identical_output(demo, serial):
    distributed = pytest.importorskip("distributed")
    w1, r1 = serial
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=40) as cluster:
        w3 = Collect()
        r3 = run_skeleton(ContoursSource(demo), Params(), w3, scheduler=cluster.scheduler_address,
                          spheres=True)
    _same(_signature(w1.tables), _signature(w3.tables))
    assert r1 == r3


def test_unreachable_scheduler_is_one_line(demo, monkeypatch):
    pytest.importorskip("distributed")
    from terrain_skeleton.core import engine
    from terrain_skeleton.core.model import InputError
    monkeypatch.setattr(engine, "CONNECT_TIMEOUT", "1s")
    with pytest.raises(InputError, match="Dask scheduler"):
        run_skeleton(ContoursSource(demo), Params(), Collect(), scheduler="tcp://127.0.0.1:9")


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


def _read_back(path):
    """{layer: (fids, 3D coordinates of all features, {field: values})} read with GDAL."""
    import pyogrio
    import pyogrio.raw
    out = {}
    for name, _ in pyogrio.list_layers(path):
        meta, fids, geoms, values = pyogrio.raw.read(path, layer=name, return_fids=True)
        g = shapely.from_wkb(geoms)
        out[name] = (fids, shapely.get_coordinates(g, include_z=True),
                     dict(zip(meta["fields"], values)))
    return out


def _assert_same_files(a, b):
    da, db = _read_back(a), _read_back(b)
    assert sorted(da) == sorted(db)
    for name in da:
        (fa, ca, va), (fb, cb, vb) = da[name], db[name]
        assert np.array_equal(fa, fb), name           # same fids
        assert np.array_equal(ca, cb), name
        assert list(va) == list(vb)
        for col in va:
            x, y = va[col], vb[col]
            if x.dtype == object:
                assert list(x) == list(y), (name, col)
            else:
                assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), (name, col)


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
    _assert_same_files(*paths)
    got = _read_back(paths[0])
    assert len(got["arcs"][0]) == sum(len(t) for t in w.layer("arcs"))
    # NULL residuals (infinite) and NULL contour ids (background) survive
    fields = got["skeleton"][2]
    bg = fields["class"] == "background"
    cid = fields["contour_id"]
    # NULL integers read back as a float column with NaN
    assert np.isnan(cid[bg]).all() and np.isfinite(cid[~bg].astype(float)).all()
    inf_res = concat_tables(w.layer("skeleton")).columns[3].null
    assert inf_res.any() and np.isnan(fields["residual_max"][inf_res].astype(float)).all()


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
    from terrain_skeleton.core.output import arrow_array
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
    code = ("import sys; from terrain_skeleton.core.cli import lean_pyogrio, main; lean_pyogrio(); "
            f"code = main([{DEMO!r}, '--elevation-field', 'elev', '-o', {str(out)!r}, '--quiet']); "
            "print(code, 'pandas' in sys.modules)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0 and p.stdout.split() == ["0", "False"], p.stdout + p.stderr
    assert out.exists()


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
    from terrain_skeleton.core.cli import main
    a, b = str(tmp_path / "a.gpkg"), str(tmp_path / "b.gpkg")
    assert main([DEMO, "-o", a, "--quiet", "--spheres"]) == 0
    assert main([DEMO, "-o", b, "--quiet", "--spheres", "--workers", "2"]) == 0
    _assert_same_files(a, b)


def test_cli_spheres_are_optional(tmp_path):
    import pyogrio
    from terrain_skeleton.core.cli import main
    a = str(tmp_path / "a.gpkg")
    assert main([DEMO, "-o", a, "--quiet"]) == 0
    assert sorted(n for n, _ in pyogrio.list_layers(a)) == ["arcs", "crust", "nodes", "pruned", "skeleton"]


class _Tty(stdio.StringIO):
    def isatty(self):
        return True


def _fake_result(n):
    from types import SimpleNamespace
    return SimpleNamespace(report=SimpleNamespace(input_samples=n))


def test_progress_bar_on_a_terminal():
    from terrain_skeleton.core.cli import Progress
    stream = _Tty()
    p = Progress(4, 400, quiet=False, log=lambda m: None, stream=stream)
    for k in range(1, 5):
        p.update(k, 4, _fake_result(100))
    p.close()
    text = stream.getvalue()
    assert "400/400" in text and "vertices/s" in text and "level 4/4" in text


def test_progress_lines_when_not_a_terminal():
    from terrain_skeleton.core.cli import Progress
    lines = []
    p = Progress(100, 10_000, quiet=False, log=lines.append, stream=stdio.StringIO())
    for k in range(1, 101):
        p.update(k, 100, _fake_result(100))
    assert 10 <= len(lines) <= 12                     # about every tenth, and the last
    assert lines[-1].startswith("levels 100/100, 10,000 vertices")


def test_progress_quiet_says_nothing():
    from terrain_skeleton.core.cli import Progress
    lines, stream = [], _Tty()
    p = Progress(3, 30, quiet=True, log=lines.append, stream=stream)
    for k in range(1, 4):
        p.update(k, 3, _fake_result(10))
    p.close()
    assert lines == [] and stream.getvalue() == ""
