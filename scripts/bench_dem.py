"""Benchmark of terrain-dem (SPEC §16) against the DEMs the contours came from, and its peers.

For every set: warp the DEM to UTM where it is geographic (that grid is the truth), contour it
with ``gdal_contour -off 0.5`` (as ../shared/data/README.md says), then interpolate the contours
back onto the truth's grid with each method, each run as its users run it (a program reading the
contour file and writing a GeoTIFF, timed as a whole, its processor time and peak memory taken
from the kernel):

- ours: ``terrain-dem CONTOURS --like TRUTH``, the defaults;
- the plain TIN of the contour vertices: ``gdal_grid linear`` (= QGIS's TIN interpolation);
- SAGA Multilevel B-Spline: ``saga_cmd shapes_points 5`` (the lines' vertices to points), then
  ``saga_cmd grid_spline 4`` with its defaults;
- GRASS ``v.surf.rst`` (defaults, the lines as input), ``r.surf.contour`` (on the contours
  rasterized to the grid), ``v.surf.bspline`` (the vertices as points, spline steps of 4 cells);
- ``gdal_grid invdistnn`` (power 2, the 12 nearest within 20 cells).

The errors are compared on the cells where the truth lies within the levels and the plain TIN
and every method have a value: RMSE, MAE, p99 and max of |error|. A truth stored in whole units
(every height a multiple of one unit u) carries its own rounding error, uniform over ±u/2: its
RMSE is reported as the excess over that floor, sqrt(RMSE² − u²/12). Coverage is the share of the
TIN's cells (truth within the levels) a method gives a height. Ratios: RMSE and p99 against the
best peer (the lowest of each), max and time against the plain TIN. The time is the clock's and
the processor's (user and system): on a machine shared with other work the load stretches the
clock's, hardly the processor's, so the processor time's ratio is the one to compare across runs.

    python scripts/bench_dem.py [--sets jacksboro,olinda,...] [--peers saga,rst,...] [--cache DIR]
        [--quick | --reuse-peers] [--repeat N] [--picture SET] [--results DIR]

``--repeat N`` runs the plain TIN and ours N times in turn and keeps each one's fastest time.
``--quick`` takes the slow peers' results (GRASS ``v.surf.rst`` and ``v.surf.bspline``,
``gdal_grid invdistnn``: about three quarters of a full run) from an earlier run in ``--cache``
where it has them, and runs the others; ``--reuse-peers`` takes every peer's but the plain TIN's
(for trying changes to ours). The table marks each row so taken: its time and memory are that
earlier run's, and its errors those of its raster then (the truth and contours are made the same
way each run).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SHARED = os.environ.get("TERRAIN_SKELETON_SHARED", os.path.join(ROOT, "..", "shared", "data"))
NODATA = -9999.0


@dataclass(frozen=True)
class BenchSet:
    """A benchmark set: a DEM of ../shared/data/dem, the grid it is warped to, the contour interval."""

    dem: str
    interval: float
    epsg: int | None = None          # UTM zone to warp a geographic DEM to (None: as it is)
    cell: float | None = None        # the warped grid's cell size (None: the DEM's own)
    what: str = ""


#: the shared DEMs as the contours' users have them, and analogues of the two kinds of input
#: the goal names: steep map contours (25 m on a 25 m grid) and dense contours of gentle terrain
SETS = {
    "jacksboro": BenchSet("jacksboro_dem.tif", 20.0, 32617, 90.0, "USGS 3\" DEM, 90 m cells"),
    "olinda": BenchSet("olinda_dem_utm25s.tif", 5.0, None, None, "SRTM, 90 m cells"),
    "baranja": BenchSet("baranja_dem.tif", 5.0, 32634, 10.0, "10 m cells"),
    "bigtujunga": BenchSet("bigtujunga_srtm30m_utm11.tif", 20.0, None, None, "SRTM, 30 m cells"),
    "bigtujunga-25m": BenchSet("bigtujunga_srtm30m_utm11.tif", 25.0, 32611, 25.0,
                               "steep map contours: 25 m contours on a 25 m grid"),
    "baranja-2m": BenchSet("baranja_dem.tif", 2.0, 32634, 10.0, "dense contours: 2 m on 10 m cells"),
    "olinda-2m": BenchSet("olinda_dem_utm25s.tif", 2.0, None, None,
                          "dense contours of gentle terrain, truth in whole metres"),
}

#: the peers, each with its settings (the label names them)
PEERS = {
    "tin": "plain TIN (gdal_grid linear = QGIS TIN)",
    "saga": "SAGA Multilevel B-Spline (defaults)",
    "rst": "GRASS v.surf.rst (defaults, lines)",
    "contour": "GRASS r.surf.contour",
    "bspline": "GRASS v.surf.bspline (4-cell steps)",
    "idw": "gdal_grid invdistnn (20 cells, 12 points)",
}
OURS = "ours: terrain-dem (defaults)"
#: the peers ``--quick`` takes from the cache: minutes each on the larger sets
SLOW_PEERS = ("rst", "bspline", "idw")
#: the mark of a row taken from an earlier run
REUSED = " †"


#: a small launcher that runs a program and reports its peak memory and its processor time: a
#: child forked from this process would start with this process's resident memory as its
#: high-water mark
_LAUNCH = ("import os, sys\n"
           "pid = os.fork()\n"
           "if pid == 0:\n"
           "    os.execvp(sys.argv[2], sys.argv[2:])\n"
           "_, status, usage = os.wait4(pid, 0)\n"
           "open(sys.argv[1], 'w').write(f'{usage.ru_maxrss * 1024} {usage.ru_utime + usage.ru_stime!r}')\n"
           "sys.exit(os.waitstatus_to_exitcode(status))\n")


@dataclass(frozen=True)
class Measured:
    """A program's run: its time on the clock, its processor time (user and system, of it and
    the children it waited for: on a shared machine the load stretches the first, hardly the
    second) and its peak resident memory in bytes. ``cpu`` is None for a row cached before the
    benchmark took it."""

    seconds: float
    memory: int
    cpu: float | None = None

    def __add__(self, other: "Measured") -> "Measured":
        """Two programs run one after the other."""
        cpu = None if self.cpu is None or other.cpu is None else self.cpu + other.cpu
        return Measured(self.seconds + other.seconds, max(self.memory, other.memory), cpu)


def fastest(runs) -> Measured:
    """The fastest of several runs of one program: the least clock and the least processor time."""
    cpus = [r.cpu for r in runs if r.cpu is not None]
    return Measured(min(r.seconds for r in runs), max(r.memory for r in runs), min(cpus) if cpus else None)


def run_measured(cmd, **kw) -> Measured:
    """Run a program to its end and measure it (:class:`Measured`)."""
    fd, report = tempfile.mkstemp(prefix="bench-dem-rss-")
    os.close(fd)
    try:
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-c", _LAUNCH, report, *cmd], stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, **kw)
        dt = time.perf_counter() - t0
        if proc.returncode != 0:
            raise subprocess.CalledProcessError(proc.returncode, cmd, stderr=proc.stderr)
        with open(report) as fh:
            memory, cpu = fh.read().split()
        return Measured(dt, int(memory), float(cpu))
    finally:
        os.unlink(report)


def prepare(name, cache):
    """The truth raster and its contours (cached in ``cache``); None when the DEM is missing."""
    s = SETS[name]
    src = os.path.join(SHARED, "dem", s.dem)
    if not os.path.exists(src):
        return None
    truth = os.path.join(cache, f"{name}_truth.tif")
    contours = os.path.join(cache, f"{name}_{s.interval:g}m.gpkg")
    if not os.path.exists(truth):
        if s.epsg:
            run_measured(["gdalwarp", "-q", "-overwrite", "-t_srs", f"EPSG:{s.epsg}", "-tr", str(s.cell), str(s.cell),
                          "-r", "bilinear", "-dstnodata", str(NODATA), src, truth])
        else:
            shutil.copy(src, truth)
            os.chmod(truth, 0o644)
    if not os.path.exists(contours):
        run_measured(["gdal_contour", "-q", "-a", "ELEV", "-i", str(s.interval), "-off", "0.5", "-f", "GPKG",
                      "-nln", "contours", truth, contours])
    return truth, contours


@dataclass(frozen=True)
class Truth:
    z: np.ndarray                   # (rows, cols) heights
    valid: np.ndarray               # (rows, cols) bool
    transform: object               # rasterio Affine
    crs_wkt: str
    unit: float                     # the unit the heights are stored in (0: not whole units)

    @property
    def shape(self):
        return self.z.shape

    @property
    def bounds(self):
        t = self.transform
        rows, cols = self.shape
        return t.c, t.f + t.e * rows, t.c + t.a * cols, t.f


def stored_unit(z: np.ndarray) -> float:
    """The unit a raster's heights are whole multiples of (1, 0.1 or 0.01), 0 when none."""
    for unit in (1.0, 0.1, 0.01):
        q = z / unit
        if len(z) and np.all(np.abs(q - np.round(q)) < 1e-3):
            return unit
    return 0.0


def read_truth(path) -> Truth:
    import rasterio
    with rasterio.open(path) as r:
        a = r.read(1).astype(float)
        valid = np.ones(a.shape, dtype=bool) if r.nodata is None else a != r.nodata
        return Truth(a, valid, r.transform, r.crs.to_wkt(), stored_unit(a[valid]))


def read_raster(path, shape):
    import rasterio
    with rasterio.open(path) as r:
        a = r.read(1).astype(float)
        if a.shape != shape:
            raise RuntimeError(f"{path}: shape {a.shape}, expected {shape}")
        ok = np.isfinite(a) if r.nodata is None else (a != r.nodata) & np.isfinite(a)
    return np.where(ok, a, np.nan)


def gdal_grid_args(truth: Truth):
    xmin, ymin, xmax, ymax = truth.bounds
    rows, cols = truth.shape
    return ["-txe", repr(xmin), repr(xmax), "-tye", repr(ymax), repr(ymin), "-outsize", str(cols), str(rows)]


def peer_gdal_grid(algorithm, contours, truth, out):
    return run_measured(["gdal_grid", "-q", "-a", algorithm, "-zfield", "ELEV", "-l", "contours", "-ot", "Float32",
                         "-of", "GTiff", *gdal_grid_args(truth), contours, out])


def peer_tin(contours, truth, out, tmp):
    # radius 0: nodata outside the triangles (by default gdal_grid fills the rest from the nearest
    # vertex, which QGIS's TIN interpolation does not)
    return peer_gdal_grid(f"linear:radius=0:nodata={NODATA}", contours, truth, out)


def peer_idw(contours, truth, out, tmp):
    radius = 20 * truth.transform.a
    return peer_gdal_grid(f"invdistnn:power=2:smoothing=0:radius={radius!r}:max_points=12:min_points=1"
                          f":nodata={NODATA}", contours, truth, out)


def peer_saga(contours, truth, out, tmp):
    """SAGA's Multilevel B-Spline (Lee, Wolberg & Shin 1997) of the contour vertices."""
    points = os.path.join(tmp, "saga_points.shp")
    first = run_measured(["saga_cmd", "shapes_points", "5", "-LINES", contours, "-POINTS", points])
    xmin, ymin, xmax, ymax = truth.bounds
    res = truth.transform.a
    rows, cols = truth.shape
    # SAGA's user grid is given by the centres of its corner cells
    second = run_measured(["saga_cmd", "grid_spline", "4", "-SHAPES", points, "-FIELD", "ELEV",
                           "-TARGET_DEFINITION", "0", "-TARGET_USER_SIZE", repr(res),
                           "-TARGET_USER_XMIN", repr(xmin + res / 2),
                           "-TARGET_USER_XMAX", repr(xmin + res * (cols - 0.5)),
                           "-TARGET_USER_YMIN", repr(ymax - res * (rows - 0.5)),
                           "-TARGET_USER_YMAX", repr(ymax - res / 2),
                           "-TARGET_OUT_GRID", out])
    return first + second


def _grass(script_lines, truth_path, truth, tmp, out):
    grass = shutil.which("grass")
    if not grass:
        raise FileNotFoundError("grass")
    xmin, ymin, xmax, ymax = truth.bounds
    rows, cols = truth.shape
    script = os.path.join(tmp, "grass.sh")
    with open(script, "w") as fh:
        fh.write("set -e\n"
                 f"g.region n={ymax!r} s={ymin!r} e={xmax!r} w={xmin!r} rows={rows} cols={cols}\n"
                 + "".join(line + "\n" for line in script_lines)
                 + f"r.out.gdal input=surf output={out} type=Float32 nodata={NODATA} createopt=COMPRESS=DEFLATE "
                   "--quiet --overwrite -f\n")
    env = dict(os.environ, GRASS_MESSAGE_FORMAT="silent")
    return run_measured([grass, "--tmp-location", truth_path, "--exec", "bash", script], env=env, cwd=tmp)


def _import(contours):
    return f"v.in.ogr input={contours} layer=contours output=c -o --quiet --overwrite"


def peer_rst(contours, truth, out, tmp, truth_path):
    return _grass([_import(contours), "v.surf.rst input=c zcolumn=ELEV elevation=surf --quiet --overwrite"],
                  truth_path, truth, tmp, out)


def peer_contour(contours, truth, out, tmp, truth_path):
    return _grass([_import(contours),
                   "v.to.rast input=c output=cr use=attr attribute_column=ELEV type=line --quiet --overwrite",
                   "r.surf.contour input=cr output=surf --quiet --overwrite"], truth_path, truth, tmp, out)


def peer_bspline(contours, truth, out, tmp, truth_path):
    step = 4 * truth.transform.a
    return _grass([_import(contours), "v.to.points input=c output=cp use=vertex --quiet --overwrite",
                   f"v.surf.bspline input=cp layer=1 column=ELEV raster_output=surf ew_step={step!r} "
                   f"ns_step={step!r} --quiet --overwrite"], truth_path, truth, tmp, out)


def run_ours(contours, truth_path, out, extra=()):
    exe = os.path.join(os.path.dirname(sys.executable), "terrain-dem")
    return run_measured([exe, contours, "--elevation-field", "ELEV", "--like", truth_path, "-o", out, "--quiet",
                         *extra])


def run_peer(key, contours, truth_path, truth, cache, name, reuse):
    """A peer's raster (NaN where it gives none), its :class:`Measured` and whether it was taken
    from ``cache`` (where each run is kept)."""
    out = os.path.join(cache, f"{name}_{key}.tif")
    meta = out + ".json"
    if reuse and os.path.exists(out) and os.path.exists(meta):
        with open(meta) as fh:
            m = json.load(fh)
        return read_raster(out, truth.shape), Measured(m["seconds"], m["memory"], m.get("cpu")), True
    tmp = tempfile.mkdtemp(prefix=f"bench-dem-{key}-")
    try:
        fn = globals()[f"peer_{key}"]
        if key in ("rst", "contour", "bspline"):
            run = fn(contours, truth, out, tmp, truth_path)
        else:
            run = fn(contours, truth, out, tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    with open(meta, "w") as fh:
        json.dump(dict(seconds=run.seconds, memory=run.memory, cpu=run.cpu), fh)
    return read_raster(out, truth.shape), run, False


def stats(err, unit):
    e = np.abs(err)
    rmse = float(np.sqrt((err ** 2).mean()))
    if unit:
        rmse = float(np.sqrt(max(rmse ** 2 - unit ** 2 / 12.0, 0.0)))
    return dict(rmse=rmse, mae=float(e.mean()), p99=float(np.percentile(e, 99)), max=float(e.max()))


def compare(truth: Truth, levels, interval, results: dict, tin_label: str):
    """Per method: its statistics on the cells every method covers (and the TIN, and the truth
    within the levels), and its coverage of the TIN's cells there."""
    lo, hi = min(levels), max(levels)
    inside = truth.valid & (truth.z >= lo) & (truth.z <= hi + interval)
    base = inside & np.isfinite(results[tin_label][0])
    common = base.copy()
    for a, _ in results.values():
        common &= np.isfinite(a)
    rows = {}
    for label, (a, run) in results.items():
        s = stats(a[common] - truth.z[common], truth.unit)
        s.update(coverage=float((np.isfinite(a) & base).sum() / max(1, base.sum())), seconds=run.seconds,
                 cpu=run.cpu, memory=run.memory)
        rows[label] = s
    return rows, common


def bench_set(name, cache, peers, reuse, ours_extra=(), repeat=1):
    """One set's rows; ``reuse`` the peers taken from the cache where it has them; the plain TIN
    and ours run ``repeat`` times in turn, each timed by its fastest run (the machine's load
    only slows a run down)."""
    prep = prepare(name, cache)
    if prep is None:
        print(f"{name}: shared DEM missing, skipped")
        return None
    truth_path, contours = prep
    truth = read_truth(truth_path)
    import pyogrio
    info = pyogrio.read_info(contours, layer="contours")
    levels = np.unique(pyogrio.read_dataframe(contours, layer="contours", columns=["ELEV"],
                                              read_geometry=False)["ELEV"].to_numpy())
    results, reused = {}, set()
    for key in ["tin"] + [p for p in peers if p != "tin"]:
        try:
            *got, was = run_peer(key, contours, truth_path, truth, cache, name, key in reuse and key != "tin")
            results[PEERS[key]] = tuple(got)
            if was:
                reused.add(PEERS[key])
        except (subprocess.CalledProcessError, FileNotFoundError) as exc:
            why = exc.stderr.decode(errors="replace").strip()[-300:] if hasattr(exc, "stderr") and exc.stderr else exc
            print(f"{name}: {PEERS[key]} failed: {why}")
    out = os.path.join(cache, f"{name}_ours.tif")
    run = run_ours(contours, truth_path, out, ours_extra)
    tin = PEERS["tin"]
    if tin in results:
        runs = [results[tin][1]], [run]
        for _ in range(repeat - 1):
            runs[0].append(run_peer("tin", contours, truth_path, truth, cache, name, False)[1])
            runs[1].append(run_ours(contours, truth_path, out, ours_extra))
        results[tin] = (results[tin][0], fastest(runs[0]))
        run = fastest(runs[1])
    results[OURS] = (read_raster(out, truth.shape), run)
    rows, common = compare(truth, levels, SETS[name].interval, results, PEERS["tin"])
    return dict(name=name, rows=rows, cells=int(common.sum()), features=info["features"], levels=len(levels),
                interval=SETS[name].interval, unit=truth.unit, what=SETS[name].what, truth=truth,
                results=results, common=common, reused=reused)


def best_peer(rows, key):
    peers = {label: s for label, s in rows.items() if label != OURS}
    label = min(peers, key=lambda k: peers[k][key])
    return label, peers[label][key]


def ratios(res):
    rows = res["rows"]
    ours, tin = rows[OURS], rows[PEERS["tin"]]
    rmse_label, rmse_best = best_peer(rows, "rmse")
    p99_label, p99_best = best_peer(rows, "p99")
    return dict(rmse=ours["rmse"] / rmse_best, rmse_peer=rmse_label, p99=ours["p99"] / p99_best, p99_peer=p99_label,
                max=ours["max"] / tin["max"], coverage=ours["coverage"] / max(tin["coverage"], 1e-12),
                time=ours["seconds"] / tin["seconds"], memory=ours["memory"],
                cpu=ours["cpu"] / tin["cpu"] if ours["cpu"] and tin["cpu"] else None)


def _cpu(seconds) -> str:
    return "—" if seconds is None else f"{seconds:.1f}"


def _ratio(x) -> str:
    return "—" if x is None else f"{x:.2f}"


def table(res) -> str:
    unit = res["unit"]
    floor = (f"; truth in whole units of {unit:g} m, RMSE as the excess over its rounding floor "
             f"{unit / np.sqrt(12):.3f} m" if unit else "")
    head = (f"### {res['name']} ({res['what']}; contours every {res['interval']:g} m, {res['levels']} levels; "
            f"{res['cells']:,} cells compared{floor})")
    lines = [head, "", "| method | RMSE m | MAE m | p99 m | max m | coverage | time s | CPU s | peak memory |",
             "|---|---|---|---|---|---|---|---|---|"]
    for label, s in res["rows"].items():
        mark = REUSED if label in res.get("reused", ()) else ""
        lines.append(f"| {label}{mark} | {s['rmse']:.3f} | {s['mae']:.3f} | {s['p99']:.2f} | {s['max']:.2f} | "
                     f"{100 * s['coverage']:.1f} % | {s['seconds']:.1f} | {_cpu(s['cpu'])} | "
                     f"{s['memory'] / 2**20:,.0f} MB |")
    r = ratios(res)
    lines += ["", f"ours: RMSE {r['rmse']:.3f}× the best peer ({r['rmse_peer']}), p99 {r['p99']:.3f}× "
                  f"({r['p99_peer']}), max {r['max']:.3f}× the TIN's, coverage {100 * r['coverage']:.1f} % of the "
                  f"TIN's cells, time {r['time']:.2f}× the TIN's (CPU {_ratio(r['cpu'])}), "
                  f"peak memory {r['memory'] / 2**20:,.0f} MB", ""]
    return "\n".join(lines)


def picture(res, png):
    """The error maps of ours, the plain TIN and the best peer side by side, on the cells
    compared (the others grey)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    truth, results, rows = res["truth"], res["results"], res["rows"]
    peer, _ = best_peer({k: v for k, v in rows.items() if k != PEERS["tin"]}, "rmse")
    show = [OURS, PEERS["tin"], peer]
    common = res["common"]
    err = {k: np.where(common, results[k][0] - truth.z, np.nan) for k in show}
    lim = float(np.nanpercentile(np.abs(err[PEERS["tin"]]), 99))
    fig, axes = plt.subplots(1, 3, figsize=(16, 6.2), constrained_layout=True)
    xmin, ymin, xmax, ymax = truth.bounds
    for ax, k in zip(axes, show):
        ax.set_facecolor("0.85")
        im = ax.imshow(err[k], cmap="RdBu_r", vmin=-lim, vmax=lim, extent=(xmin, xmax, ymin, ymax),
                       interpolation="nearest")
        s = rows[k]
        ax.set_title(f"{k}\nRMSE {s['rmse']:.2f} m, p99 {s['p99']:.2f} m, max {s['max']:.1f} m", fontsize=10)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.colorbar(im, ax=axes, shrink=0.8, label="error (method − truth), m")
    fig.suptitle(f"{res['name']}: contours every {res['interval']:g} m interpolated back onto the DEM's grid "
                 f"(grey: not compared, the truth outside the levels or a method without a value)")
    fig.savefig(png, dpi=110)
    plt.close(fig)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sets", default=",".join(SETS), help="comma-separated: " + ", ".join(SETS))
    p.add_argument("--peers", default=",".join(PEERS), help="comma-separated: " + ", ".join(PEERS))
    p.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "terrain-dem-bench"),
                   help="folder for the warped DEMs, their contours and the rasters made (kept between runs)")
    how = p.add_mutually_exclusive_group()
    how.add_argument("--reuse-peers", action="store_true",
                     help="take every peer's results but the plain TIN's from an earlier run in --cache")
    how.add_argument("--quick", action="store_true",
                     help="take the slow peers' results (" + ", ".join(SLOW_PEERS) + ") from an earlier run in "
                          "--cache where it has them")
    p.add_argument("--repeat", type=int, default=1,
                   help="run the plain TIN and ours this many times in turn, each timed by its fastest run")
    p.add_argument("--picture", default="baranja", help="the set whose error maps are drawn")
    p.add_argument("--results", default=os.path.join(ROOT, "bench", "results"),
                   help="folder for dem.md and the error maps (dem_errors.png)")
    p.add_argument("--ours-args", default="", help="extra arguments for terrain-dem (trials)")
    args = p.parse_args(argv)
    os.makedirs(args.cache, exist_ok=True)
    peers = [k.strip() for k in args.peers.split(",") if k.strip()]
    text = ["# terrain-dem against its peers (scripts/bench_dem.py)", "",
            "Each method as its users run it (reading the contour file, writing a GeoTIFF on the truth's grid); "
            "errors on the cells every method covers; ratios: RMSE and p99 against the best peer, max and time "
            "against the plain TIN. Time s is the clock's, CPU s the processor's (user and system, the program's "
            "and its children's): the load of a shared machine stretches the first, hardly the second.", ""]
    reuse = set(PEERS) - {"tin"} if args.reuse_peers else set(SLOW_PEERS) if args.quick else set()
    if args.repeat > 1:
        text += [f"The plain TIN and ours ran {args.repeat} times in turn on each set; their times are the "
                 "fastest of those runs.", ""]
    if reuse:
        text += [f"Rows marked{REUSED} were taken from an earlier run in the same cache "
                 f"(`{'--reuse-peers' if args.reuse_peers else '--quick'}`): their time and memory are that run's "
                 "(the machine's load then may differ); every other row, ours and the plain TIN among them, ran in "
                 "this one.", ""]
    summary = []
    for name in [s.strip() for s in args.sets.split(",") if s.strip()]:
        res = bench_set(name, args.cache, peers, reuse, args.ours_args.split(), max(1, args.repeat))
        if res is None:
            continue
        t = table(res)
        print(t)
        sys.stdout.flush()
        text.append(t)
        summary.append((name, ratios(res)))
        if name == args.picture and args.results:
            os.makedirs(args.results, exist_ok=True)
            picture(res, os.path.join(args.results, "dem_errors.png"))
    text += ["## Ours against the goal", "",
             "| set | RMSE / best peer (≤ 0.85) | p99 / best peer (≤ 0.9) | max / TIN (≤ 1) | coverage / TIN (≥ 95 %) "
             "| time / TIN (≤ 3) | CPU time / TIN | peak memory |", "|---|---|---|---|---|---|---|---|"]
    for name, r in summary:
        text.append(f"| {name} | {r['rmse']:.3f} | {r['p99']:.3f} | {r['max']:.3f} | {100 * r['coverage']:.1f} % | "
                    f"{r['time']:.2f} | {_ratio(r['cpu'])} | {r['memory'] / 2**20:,.0f} MB |")
    print("\n".join(text[-(len(summary) + 3):]))
    if args.results and summary:
        os.makedirs(args.results, exist_ok=True)
        with open(os.path.join(args.results, "dem.md"), "w") as fh:
            fh.write("\n".join(text) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
