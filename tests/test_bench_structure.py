"""The structure benchmark's measures (scripts/structure_scores.py, scripts/bench_structure.py)
on small cases whose answers are worked out by hand; no GRASS."""
import importlib.util
import math
import os
import sys

import numpy as np
import pytest
import shapely

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _load(name):
    spec = importlib.util.spec_from_file_location(name, os.path.join(ROOT, "scripts", f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module       # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


ss = _load("structure_scores")


def line(*xy):
    return shapely.linestrings(np.asarray(xy, dtype=float))


# --- precision, recall, F1 -------------------------------------------------------------------

@pytest.mark.parametrize("buffer, expected", [(0.9, 0.0), (1.1, 1.0)])
def test_parallel_lines_at_distance_d_are_all_out_or_all_in(buffer, expected):
    # two parallel lines 10 long, 1 apart: every point of one is exactly 1 from the other
    method, truth = [line((0, 0), (10, 0))], [line((0, 1), (10, 1))]
    s = ss.score(method, truth, buffer)
    assert s.precision == pytest.approx(expected)
    assert s.recall == pytest.approx(expected)
    assert s.f1 == pytest.approx(expected)
    assert s.method_length == pytest.approx(10) and s.truth_length == pytest.approx(10)


def test_a_line_half_inside():
    # truth (0,0)-(10,0); method (5,0.2)-(15,0.2), buffer 0.5: the method is within the buffer
    # over x in [5, 10] and past the truth's end up to x = 10 + sqrt(0.5² - 0.2²)
    cap = math.sqrt(0.5 ** 2 - 0.2 ** 2)
    s = ss.score([line((5, 0.2), (15, 0.2))], [line((0, 0), (10, 0))], 0.5, step=0.001)
    assert s.precision == pytest.approx((5 + cap) / 10, abs=1e-3)
    assert s.recall == pytest.approx((5 + cap) / 10, abs=1e-3)
    p = r = (5 + cap) / 10
    assert s.f1 == pytest.approx(2 * p * r / (p + r), abs=1e-3)


def test_the_default_step_is_exact_to_half_a_piece_per_boundary():
    cap = math.sqrt(0.5 ** 2 - 0.2 ** 2)
    s = ss.score([line((5, 0.2), (15, 0.2))], [line((0, 0), (10, 0))], 0.5)
    assert abs(s.precision - (5 + cap) / 10) <= (0.5 / 8) / 10


def test_an_empty_method_has_no_precision_and_no_f1():
    s = ss.score([], [line((0, 0), (1, 0))], 1.0)
    assert math.isnan(s.precision) and s.recall == 0 and s.f1 == 0


def test_length_weights_not_line_counts():
    # one long line on the truth, one short one far away: precision by length, 10 / 11
    truth = [line((0, 0), (10, 0))]
    method = [line((0, 0.1), (10, 0.1)), line((50, 50), (51, 50))]
    assert ss.score(method, truth, 0.5).precision == pytest.approx(10 / 11, abs=1e-9)


# --- components --------------------------------------------------------------------------------

def test_components_join_at_ends_and_at_a_touch():
    lines = [line((0, 0), (1, 0)), line((1, 0), (1, 1)),      # meet at an end
             line((0.5, 0), (0.5, -1)),                        # its end touches the first's middle
             line((5, 5), (6, 5))]                             # on its own
    c = ss.components(lines, 1e-6)
    assert c.count == 2
    assert c.largest_share == pytest.approx(3 / 4)
    assert len(set(c.label[:3])) == 1 and c.label[3] != c.label[0]


def test_components_tolerance():
    lines = [line((0, 0), (1, 0)), line((1.05, 0), (2, 0))]
    assert ss.components(lines, 0.01).count == 2
    assert ss.components(lines, 0.1).count == 1


def test_components_of_multi_parts_count_each_part():
    assert ss.components([shapely.multilinestrings([line((0, 0), (1, 0)), line((3, 0), (4, 0))])], 1e-6).count == 2
    assert ss.components([], 1.0).count == 0


# --- contour spacing ---------------------------------------------------------------------------

def test_spacing_is_the_median_distance_to_the_next_level_up():
    # level 1: 3 vertices 5 below level 2; level 2: 5 vertices 10 below level 3; level 3 (the
    # highest) not counted: pooled distances 5, 5, 5, 10, 10, 10, 10, 10 -> median 10
    lines = [line((0, 0), (5, 0), (10, 0)), line(*[(x, 5) for x in (0, 2.5, 5, 7.5, 10)]),
             line((-100, 15), (100, 15))]
    assert ss.contour_spacing(lines, [1, 2, 3]) == pytest.approx(10)
    # the other way round (3 vertices at 10, 5 at 5): median 5
    lines = [line(*[(x, 0) for x in (0, 2.5, 5, 7.5, 10)]), line((0, 5), (5, 5), (10, 5)),
             line((-100, 15), (100, 15))]
    assert ss.contour_spacing(lines, [1, 2, 3]) == pytest.approx(5)


def test_spacing_skips_a_ring_closing_vertex_and_goes_to_the_next_value():
    # a square ring (level 0) inside a rectangle x in [-3, 7], y in [-1, 7] (level 20, the next
    # distinct value): its corners (0,0), (4,0), (4,4), (0,4) lie 1, 1, 3, 3 from the rectangle,
    # median 2; counting the closing repeat of (0,0) would make it 1
    inner = shapely.linestrings([(0, 0), (4, 0), (4, 4), (0, 4), (0, 0)])
    outer = shapely.linestrings([(-3, -1), (7, -1), (7, 7), (-3, 7), (-3, -1)])
    assert ss.contour_spacing([inner, outer], [0, 20]) == pytest.approx(2)
    with pytest.raises(ValueError):
        ss.contour_spacing([inner], [0])


def test_spacing_counts_the_closing_vertex_of_an_open_line_once():
    # open line level 0 with 2 vertices at distance 1 and 2 from level 1's line; a ring would
    # drop its last vertex, an open line must not: median of (1, 3) = 2
    lines = [line((0, 1), (0, 3)), line((-10, 0), (10, 0))]
    assert ss.contour_spacing(lines, [0, 1]) == pytest.approx(2)


# --- crossings, V-ness, plain slopes --------------------------------------------------------

def test_crossings_on_long_lines_found_once():
    # a line of 100 segments (cut into pieces of 32) crossed at a vertex the pieces share
    xs = np.arange(101.0)
    long_line = shapely.linestrings(np.c_[xs, np.zeros_like(xs)])
    contours = [line((32, -1), (32, 1)), line((50.5, -1), (50.5, 1))]
    c = ss.crossings([long_line], contours)
    assert sorted(c.along.tolist()) == pytest.approx([32, 50.5])
    assert sorted(c.at.tolist()) == pytest.approx([1, 1])
    assert sorted(c.contour.tolist()) == [0, 1]


def test_v_ness_of_a_right_angled_v_pointing_uphill():
    # contour V with apex (0, 0) and arms toward (±10, 10); the terrain rises toward -y, so the
    # V points uphill: V-ness cos 45° at arm 5·sqrt(2)
    contour = line((-10, 10), (0, 0), (10, 10))
    cross = ss.crossings([line((0, -5), (0, 5))], [contour])
    arm = 5 * math.sqrt(2)
    v = ss.v_ness([contour], cross, arm, lambda xy: -xy[:, 1])
    assert v == pytest.approx([math.cos(math.pi / 4)])
    # the same contour where the terrain rises toward +y: a spur, negative
    assert ss.v_ness([contour], cross, arm, lambda xy: xy[:, 1]) == pytest.approx([-math.cos(math.pi / 4)])


def test_v_ness_of_a_straight_contour_is_zero_and_nan_near_its_end():
    contour = line((-10, 0), (10, 0))
    cross = ss.crossings([line((0, -1), (0, 1)), line((9, -1), (9, 1))], [contour])
    v = ss.v_ness([contour], cross, 4.0, lambda xy: -xy[:, 1])
    by_x = dict(zip(np.round(cross.xy[:, 0]).tolist(), v.tolist()))
    assert by_x[0] == pytest.approx(0)
    assert math.isnan(by_x[9])    # 1 to the contour's end, under half an arm


def test_v_ness_wraps_around_a_closed_ring():
    # a square ring crossed near its start vertex (0, 0) on the bottom side, at (1, 0): the arm
    # of 2 back along the ring goes round the corner to (0, 1), the other to (3, 0); chord
    # midpoint (1.5, 0.5), distance sqrt(0.5) from (1, 0); terrain rising toward -y
    ring = shapely.linestrings([(0, 0), (4, 0), (4, 4), (0, 4), (0, 0)])
    cross = ss.crossings([line((1, -1), (1, 0.5))], [ring])
    v = ss.v_ness([ring], cross, 2.0, lambda xy: -xy[:, 1] - xy[:, 0])
    assert v == pytest.approx([math.sqrt(0.5) / 2])


def test_no_valley_needs_both_nearest_crossings_flat_or_none_near():
    # a line along x crossed at x = 2 (flat), 5 (a V), 8 (flat), 11 (flat): past x = 8 the two
    # nearest crossings are 8 and 11, both flat; before it one of the two is the V at 5. A
    # second line 30 away crosses nothing: its nearest crossing is farther than 10
    lines = [line((0, 0), (14, 0)), line((0, 30), (14, 30))]
    contours = [line((x, -1), (x, 1)) for x in (2, 5, 8, 11)]
    cross = ss.crossings(lines, contours)
    flat = cross.xy[:, 0] != 5
    samples = ss.line_samples(lines, 0.5)
    got = ss.no_valley(samples.xy, cross, flat, far=10.0)
    x, first = samples.xy[:, 0], samples.line == 0
    assert got[first & (x > 8)].all() and not got[first & (x < 8)].any()
    assert got[~first].all()
    # with every crossing near, the second line is judged by the first line's crossings
    near_all = ss.no_valley(samples.xy, cross, flat, far=100.0)
    assert near_all[~first & (x > 8)].all() and not near_all[~first & (x < 8)].any()


def test_straight_runs_are_steps_of_one_direction_long_enough():
    # a D8 line turning at every cell (a valley's), a diagonal of 10 cells then a turn east
    # for 1 cell (a plane's), and an east run of 7 cells: with runs from 8 cells of 10 only the
    # diagonal's points are straight; the turn east and the 7-cell run are too short
    zig = line(*[(10.0 * i, 10.0 * (i % 2)) for i in range(12)])
    diag = line(*[(200.0 + 10 * i, 10.0 * i) for i in range(11)], (310.0, 100.0))
    east = line(*[(10.0 * i, 300.0) for i in range(8)])
    pts = np.array([[55.0, 5.0], [250.0, 50.0], [201.0, 1.0], [305.0, 100.0], [35.0, 300.0]])
    got = ss.straight_runs([zig, diag, east], pts, 80.0)
    assert got.tolist() == [False, True, True, False, False]
    # a run does not go on from one line into the next, though they meet in one direction
    a, b = line((0.0, 0.0), (50.0, 0.0)), line((50.0, 0.0), (100.0, 0.0))
    assert not ss.straight_runs([a, b], np.array([[25.0, 0.0], [75.0, 0.0]]), 80.0).any()
    assert ss.straight_runs([a, b], np.array([[25.0, 0.0]]), 50.0).all()
    assert ss.straight_runs([], np.array([[0.0, 0.0]]), 1.0).tolist() == [False]
    # the steps themselves, for the picture: the diagonal's 10 steps straight, its turn east not
    a, b, straight = ss.straight_steps([diag], 80.0)
    assert len(a) == 11 and straight.tolist() == [True] * 10 + [False]
    assert len(ss.straight_steps([], 1.0)[2]) == 0


def test_the_straight_runs_picture_is_drawn(tmp_path):
    # a plane tilted to the south-east, its D8 truth a diagonal down it, our line across it
    pytest.importorskip("matplotlib")
    pytest.importorskip("PIL")
    from affine import Affine
    bs = _load("bench_structure")
    sr = _load("structure_report")
    yy, xx = np.mgrid[0:40, 0:40]
    grid = bs.Grid(z=(xx - yy).astype(float), transform=Affine(10.0, 0, 0, 0, -10.0, 400.0), cell=10.0, crs="")
    diag = line(*[(300.0 - 10 * i, 300.0 - 10 * i) for i in range(20)])
    truth_lines = dict(valleys=np.array([diag]), ridges=np.array([line((50.0, 350.0), (50.0, 250.0))]))
    contours = np.array([line((0.0, 400.0 - 40 * k), (40 * k, 0.0)) for k in range(1, 10)])
    truth = bs.Truth(None, "", "", {}, contours, np.arange(9.0), None, truth_lines)
    xy = shapely.get_coordinates(diag)
    samples = {k: dict(xy=xy, length=np.ones(len(xy)), straight=np.ones(len(xy), bool),
                       far=np.zeros(len(xy), bool)) for k in ("valleys", "ridges")}
    ours = dict(valleys=np.array([line((100.0, 200.0), (200.0, 100.0))]), ridges=np.array([], dtype=object))
    nets = {label: {k: dict(recall_straight=0.5, recall_turning=0.9) for k in ("valleys", "ridges")}
            for label in bs.WORKFLOWS.values()}
    r = dict(name="plane", interval=1.0, truth={k: dict(straight=0.4) for k in ("valleys", "ridges")}, networks=nets)
    drawn = dict(truth=truth, samples=samples, lines={bs.WORKFLOWS["tin"]: truth_lines, bs.WORKFLOWS["lines"]: ours},
                 missed={bs.WORKFLOWS["lines"]: {k: np.ones(len(xy), bool) for k in ("valleys", "ridges")}})
    png = tmp_path / "straight.png"
    sr.straight_picture(r, drawn, grid, str(png), bs.WORKFLOWS, 80.0, 200.0)
    assert png.stat().st_size > 1000


# --- pieces of lines ---------------------------------------------------------------------------

def test_explode_lines_takes_apart_multi_parts_rings_and_collections():
    ring = shapely.linearrings([(0, 0), (1, 0), (1, 1), (0, 0)])
    coll = shapely.geometrycollections([shapely.points(5, 5), line((2, 0), (3, 0))])
    multi = shapely.multilinestrings([line((0, 5), (1, 5)), line((0, 6), (1, 6))])
    out = ss.explode_lines([ring, coll, multi, None, line((7, 7), (7, 7))])
    assert len(out) == 4
    assert set(shapely.get_type_id(out)) == {1}
    assert shapely.length(out).sum() == pytest.approx((2 + math.sqrt(2)) + 1 + 2)


def test_line_samples_lengths_and_positions():
    s = ss.line_samples([line((0, 0), (3, 0), (3, 1)), line((10, 0), (10, 2))], 1.0)
    assert s.length.sum() == pytest.approx(6)
    assert s.length.max() <= 1.0 + 1e-12
    first = s.line == 0
    assert s.along[first].tolist() == pytest.approx([0.5, 1.5, 2.5, 3.5])
    assert s.along[~first].tolist() == pytest.approx([0.5, 1.5])


# --- the benchmark's settings ------------------------------------------------------------------

def test_nice_interval_one_digit_cell_and_utm_zone():
    bs = _load("bench_structure")
    assert bs.nice(25) == 25 and bs.nice(2) == 2 and bs.nice(30) == 25 and bs.nice(10) == 10
    assert bs.one_digit(0.000833333 * 111320) == 90 and bs.one_digit(0.0001 * 111320) == 10
    assert bs.utm_epsg(-84.25, 36.6) == 32616      # zone 16 ends at 84° W
    assert bs.utm_epsg(-83.9, 36.6) == 32617
    assert bs.utm_epsg(18.7, 45.8) == 32634        # Baranja
    assert bs.utm_epsg(-35.0, -8.0) == 32725       # Olinda


def test_a_given_dem_spec(tmp_path):
    import rasterio
    from rasterio.transform import from_origin
    bs = _load("bench_structure")
    geo = tmp_path / "hill dem.tif"
    with rasterio.open(geo, "w", driver="GTiff", width=4, height=4, count=1, dtype="float32",
                       crs="EPSG:4326", transform=from_origin(7.0, 46.5, 0.00025, 0.00025)) as r:
        r.write(np.zeros((1, 4, 4), dtype="float32"))
    ds = bs.given_set(f"{geo}:25", None, None, set())
    assert (ds.name, ds.epsg, ds.res, ds.interval) == ("hill_dem", 32632, 30, 25)
    ds = bs.given_set(f"{geo}:2:25", None, None, {"hill_dem"})
    assert (ds.name, ds.res, ds.interval) == ("hill_dem_2", 25, 2)
    with pytest.raises(bs.BenchError, match="no such file"):
        bs.given_set(str(tmp_path / "absent.tif"), None, None, set())


def test_the_shared_sets_come_from_the_dem_benchmark():
    """bench_structure takes bench_dem's sets (DEM, UTM zone, cell, interval) by name."""
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    bench = _load("bench_structure")
    sets = bench.SETS
    found = bench.shared_sets("baranja,jacksboro")
    if not found:
        pytest.skip("no shared DEMs")
    by_name = {s.name: s for s in found}
    b = by_name["baranja"]
    assert (b.epsg, b.res, b.interval) == (sets["baranja"].epsg, sets["baranja"].cell, sets["baranja"].interval)
    assert b.path.endswith(sets["baranja"].dem)


def test_a_partial_run_keeps_the_earlier_rows_marked_in_workflow_order():
    """--workflows lines still writes the whole table: the TIN and DEM rows come from the
    cache's last run, marked with a dagger; a fresh row gets no time ratio against an earlier TIN row."""
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    bench = _load("bench_structure")
    report = _load("structure_report")
    tin, dem, lines = (bench.WORKFLOWS[k] for k in ("tin", "dem", "lines"))
    scores = {k: dict(precision=0.5, recall=0.5, f1=0.5, missed=0.5, missed_no_valley=0.5,
                      components=1, largest=1.0, length=1000.0) for k in ("valleys", "ridges")}
    kept = {tin: dict(time=10.0, **scores), dem: dict(note="failed: x", time=None), lines: dict(time=99.0, **scores)}
    fig = dict(name="s", cell=10.0, interval=5.0, spacing=20.0, area=1e4, threshold_cells=100.0, buffer=20.0,
               truth=dict(time=1.0, valleys=dict(scores["valleys"], no_valley=0.1, far=0.0),
                          ridges=dict(scores["ridges"], no_valley=0.1, far=0.0)),
               networks={lines: dict(time=20.0, code="commit new", **scores)})
    merged = bench.with_earlier_rows(fig, kept)
    assert list(merged["networks"]) == [tin, lines]          # the failed earlier DEM row left out
    assert merged["networks"][tin]["earlier"] and "earlier" not in merged["networks"][lines]
    assert merged["networks"][lines]["time"] == 20.0          # this run's row, not the cache's
    text = report.table([merged], bench.WORKFLOWS, dict(V_MIN=0.2, V_ARMS=[1], FAR_BUFFERS=4, JOIN_CELLS=0.01,
                                                         bin="commit new"))
    rows = [r for r in text.splitlines() if r.startswith("| |")]
    assert f"{tin} † (code not recorded)" in rows[0]
    assert rows[1].startswith(f"| | {lines} |") and rows[1].endswith("| 20.0 |")


def test_the_cache_key_is_the_dems_bytes_not_its_path_or_time(tmp_path):
    """A fresh copy of the same DEM elsewhere finds the cached truth; other bytes do not."""
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    bench = _load("bench_structure")
    a, b = tmp_path / "a.tif", tmp_path / "sub" / "b.tif"
    b.parent.mkdir()
    a.write_bytes(b"DEM bytes" * 100)
    b.write_bytes(b"DEM bytes" * 100)
    os.utime(b, (1, 1))
    key = bench.source_key(bench.DemSet("s", str(a), 32634, 10.0, 5.0))
    assert key == bench.source_key(bench.DemSet("s", str(b), 32634, 10.0, 5.0))
    assert "path" not in key and "mtime" not in key
    b.write_bytes(b"DEM bytez" * 100)
    assert key != bench.source_key(bench.DemSet("s", str(b), 32634, 10.0, 5.0))
    assert key != bench.source_key(bench.DemSet("s", str(a), 32634, 10.0, 2.0))


def test_a_cached_set_is_found_again_by_name(tmp_path):
    """prepare's stamp keeps where the DEM lies (``--score --set NAME`` of a set not shared),
    without it being part of the key."""
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    bench = _load("bench_structure")
    dem = tmp_path / "x.tif"
    dem.write_bytes(b"DEM bytes")
    ds = bench.DemSet("x", str(dem), None, None, 2.0)
    stamp = tmp_path / "x_source.json"
    import json
    stamp.write_text(json.dumps(dict(bench.source_key(ds), path=str(dem))))

    class Args:
        cache = str(tmp_path)
    assert bench.set_by_name("x", Args) == ds
