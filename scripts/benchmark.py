"""Benchmark: the engine on real contour sets of growing size, as ratios to a floor, with peers.

    .venv/bin/python scripts/benchmark.py [--shared ../shared/data] [--big] [--qgis] [--peers]

Every figure of a row comes from the same run, so the ratios compare like with like on a
shared, loaded machine (absolute seconds drift; ratios much less).

- **floor**: reading the file with ``pyogrio.raw.read`` plus a bare ``scipy.spatial.Delaunay``
  of every level's raw vertices, the irreducible cost of any Delaunay-based skeleton.
- **whole**: the command line with its default outputs (skeleton, pruned, arcs, crust), in a
  child process, with 1 worker and with all cores; peak RSS of that child (``wait4``: with
  workers, the largest of the parent and its worker processes, not their sum).
- **compute**: ``run_skeleton`` in this process, one worker, to a GeoPackage, less its reading
  and output stages; the **stages** table breaks that run down by the stages the engine times
  (``RunReport.stage_seconds``: each level's stages and the runner's own), as multiples of the
  floor.
- **QGIS** (``--qgis``): ``qgis_process.bin run terrainskeleton:skeleton3d`` to the same
  GeoPackages, against the command line.
- **peers** (``--peers``): ``pygeoops.centerline`` (PyPI, the ``bench`` extra) on every set's
  closed contours as polygons, against our whole skeleton of the same rings (every level, every
  output but the file); on :data:`PEER_LEVELS` levels of Jacksboro also ``centerline.Centerline``
  and GRASS ``v.voronoi -s`` (default smoothness) level by level when ``grass`` is on the PATH,
  within :data:`GRASS_BUDGET` seconds (then against ours on the levels it did).

Writes ``bench/results/benchmark.md`` (the tables) and ``bench/results/benchmark.png`` (time of
ours, the floor and the peers, and peak memory, against vertices). ``--big`` adds the 5 m and
2 m contours of Big Tujunga (about 2.5
and 6 million vertices; several minutes each).
"""
from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
import warnings

import numpy as np

#: levels of Jacksboro the peers get (evenly spread; the slowest peer takes minutes on all 54)
PEER_LEVELS = 8
HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def contours_from_dem(dem, interval, out):
    if not os.path.exists(out):
        subprocess.run(["gdal_contour", "-q", "-a", "ELEV", "-i", str(interval), "-off", "0.5", "-f", "GPKG",
                        "-nln", "contours", dem, out], check=True)
    return out


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


#: a small process that starts the measured commands and reports their rusage. Linux keeps a
#: process's peak RSS across exec (``execve`` records the peak of the image it replaces), so a
#: command started straight from this script would report at least this script's own peak
#: (the in-process compute run of the largest set so far); started from a process that never
#: grows, it reports its own.
_LAUNCHER = r"""
import json, os, subprocess, sys, time
for line in sys.stdin:
    job = json.loads(line)
    t = time.perf_counter()
    p = subprocess.Popen(job["cmd"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=job["env"])
    err = p.stderr.read()
    _, status, usage = os.wait4(p.pid, 0)
    sys.stdout.write(json.dumps([time.perf_counter() - t, usage.ru_maxrss, os.waitstatus_to_exitcode(status),
                                 err[-500:].decode(errors="replace")]) + "\n")
    sys.stdout.flush()
"""
_launcher = None


def launcher():
    """The launcher process, started on first use (call early, while this process is small)."""
    global _launcher
    if _launcher is None:
        _launcher = subprocess.Popen([sys.executable, "-S", "-c", _LAUNCHER], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True)
    return _launcher


def child(cmd, env=None):
    """Run a command from the launcher; (seconds, peak RSS in MB of that command alone)."""
    import json
    lp = launcher()
    lp.stdin.write(json.dumps({"cmd": cmd, "env": dict(os.environ if env is None else env)}) + "\n")
    lp.stdin.flush()
    seconds, maxrss_kb, code, err = json.loads(lp.stdout.readline())
    if code != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({code}): {err}")
    return seconds, maxrss_kb / 1024.0


def floor_of(path, field, repeat=3):
    """pyogrio read + Delaunay of every level's raw vertices (the fastest of ``repeat`` runs, so
    that one slow run on a shared machine does not shrink every ratio), and the vertex count."""
    import pyogrio.raw
    import shapely
    from scipy.spatial import Delaunay

    def work():
        meta, _, wkb, values = pyogrio.raw.read(path, columns=[field] if field else None)
        geoms = shapely.from_wkb(wkb)
        xy, idx = shapely.get_coordinates(geoms, return_index=True)
        z = np.asarray(values[0], dtype=float)[idx] if field else shapely.get_coordinates(geoms, include_z=True)[:, 2]
        order = np.argsort(z, kind="stable")
        zs = z[order]
        cuts = np.flatnonzero(np.diff(zs)) + 1
        for part in np.split(order, cuts):
            pts = np.unique(xy[part], axis=0)
            if len(pts) >= 3:
                try:
                    Delaunay(pts)
                except Exception:
                    pass
        return len(xy)
    runs = [timed(work) for _ in range(max(1, repeat))]
    return min(t for _, t in runs), runs[0][0]


def staged(path, field, out, workers=1):
    """The whole run in this process, ``workers`` workers, to a GeoPackage: (seconds, stage ->
    seconds, levels). With workers the levels' stages are summed over the worker processes and
    the runner's own (reading, waiting for workers, structure lines, output) are its wall
    time."""
    from terrain_skeleton.core import Params
    from terrain_skeleton.core.skeleton.run import run_skeleton
    report, t = timed(lambda: run_skeleton(path, Params(), out, elevation_field=field, workers=workers))
    return t, report.stage_seconds(), len(report.levels)


#: the stages the runner's own process spends with workers (the rest is in the workers and, with
#: workers, the structure lines' own process: its stage ``structure process``)
RUNNER_STAGES = ("read", "waiting for workers", "structure", "waiting for structure lines", "output")
#: the runner's stages spent waiting
WAITING = ("waiting for workers", "waiting for structure lines")


#: stages of the run that are not its computing
IO_STAGES = ("read", "output")


def cli_cmd(path, field, out, workers):
    exe = os.path.join(os.path.dirname(sys.executable), "terrain-skeleton")
    return ([exe, path, "-o", out, "--quiet", "--workers", str(workers)]
            + (["--elevation-field", field] if field else []))


def qgis_run(path, field, folder):
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen", QGIS_PLUGINPATH=os.path.dirname(ROOT))
    exe = shutil.which("qgis_process.bin") or shutil.which("qgis_process")
    subprocess.run([exe, "plugins", "enable", os.path.basename(ROOT)], env=env, capture_output=True)
    outs = [f"{k}={os.path.join(folder, k.lower() + '.gpkg')}" for k in ("SKELETON", "PRUNED", "ARCS", "CRUST")]
    cmd = [exe, "run", "terrainskeleton:skeleton3d", "--", f"INPUT={path}"] + \
        ([f"ELEVATION_FIELD={field}"] if field else []) + outs
    return child(cmd, env=env)


def closed_polygons(path, field, max_levels=None):
    """Closed contours of a file as shapely polygons, per level (for the peers)."""
    import pyogrio.raw
    import shapely
    meta, _, wkb, values = pyogrio.raw.read(path, columns=[field] if field else None)
    geoms = shapely.from_wkb(wkb)
    z = np.asarray(values[0], dtype=float)
    rings = shapely.is_closed(geoms) & (shapely.get_num_coordinates(geoms) >= 4)
    by_level = {}
    for g, zz in zip(geoms[rings], z[rings]):
        by_level.setdefault(float(zz), []).append(shapely.Polygon(shapely.get_coordinates(g)))
    levels = sorted(by_level)
    if max_levels:
        levels = levels[:: max(1, len(levels) // max_levels)][:max_levels]
    return {k: by_level[k] for k in levels}


def ours_on_rings(rings):
    """Seconds of our whole skeleton of (elevation, polygon) rings as one input (every output
    but the file)."""
    import shapely

    from terrain_skeleton.core import Params
    from terrain_skeleton.core.model import Contours
    from terrain_skeleton.core.skeleton.run import run_skeleton

    class Drop:
        def write(self, table):
            pass
    xy = np.concatenate([shapely.get_coordinates(p.exterior)[:-1] for _, p in rings])
    counts = np.array([len(shapely.get_coordinates(p.exterior)) - 1 for _, p in rings])
    m = len(rings)
    c = Contours(xy, np.concatenate([[0], np.cumsum(counts)]), np.ones(m, dtype=bool),
                 np.array([z for z, _ in rings]), np.arange(m), np.zeros(m, dtype=np.int64))
    return timed(lambda: run_skeleton(c, Params(), Drop()))[1]


def closed_peers(path, field):
    """pygeoops.centerline against our whole skeleton on every closed contour of a set:
    {closed contours, vertices, ours, pygeoops} (seconds; pygeoops None when not installed)."""
    import shapely
    polys = closed_polygons(path, field)
    rings = [(z, p) for z, ps in polys.items() for p in ps]
    out = {"closed contours": len(rings),
           "vertices": int(sum(shapely.get_num_coordinates(p) for _, p in rings)), "pygeoops": None}
    if not rings:
        return None
    out["ours"] = ours_on_rings(rings)
    try:
        import pygeoops
    except ImportError:
        return out
    _, out["pygeoops"] = timed(lambda: pygeoops.centerline(np.array([p for _, p in rings], dtype=object)))
    return out


def peers(path, field, tmp, centerline=True, grass_budget=None):
    """Seconds of each peer on the closed contours of :data:`PEER_LEVELS` levels, and ours on
    the same polygons (``centerline``: also centerline.Centerline; GRASS within
    ``grass_budget`` seconds, default :data:`GRASS_BUDGET`)."""
    import shapely
    polys = closed_polygons(path, field, max_levels=PEER_LEVELS)
    rings = [(z, p) for z, ps in polys.items() for p in ps]
    out = {"closed contours": len(rings),
           "vertices": int(sum(shapely.get_num_coordinates(p) for _, p in rings))}
    out["ours"] = ours_on_rings(rings)
    try:
        import pygeoops
        _, out["pygeoops"] = timed(lambda: pygeoops.centerline(np.array([p for _, p in rings], dtype=object)))
    except ImportError:
        out["pygeoops"] = None
    try:
        if not centerline:
            raise ModuleNotFoundError("not run (--no-centerline)")
        from centerline.geometry import Centerline

        def cl():
            for _, p in rings:
                try:
                    Centerline(p)
                except Exception:
                    pass
        _, out["centerline"] = timed(cl)
    except ImportError as exc:
        out["centerline"] = str(exc) if not centerline else None
    out["grass_budget"] = GRASS_BUDGET if grass_budget is None else grass_budget
    out["grass"] = grass_voronoi(polys, tmp, out["grass_budget"]) if shutil.which("grass") else None
    if isinstance(out["grass"], list):
        # the levels GRASS did within its budget, and ours on those levels alone
        done = list(polys)[:len(out["grass"])]
        sub = [(z, p) for z, p in rings if z in done]
        out["grass"] = {"seconds": float(sum(out["grass"])), "levels": len(done),
                        "vertices": int(sum(shapely.get_num_coordinates(p) for _, p in sub)),
                        "ours": out["ours"] if len(done) == len(polys) else ours_on_rings(sub)}
    return out


#: seconds of v.voronoi after which no further level is started (its default smoothness of
#: 0.25 map units samples the boundaries every 25 cm: minutes per Jacksboro level)
GRASS_BUDGET = 900.0

#: runs inside a GRASS session: imports each level's polygons, sets the region to them (GRASS
#: modules read only what lies in the current region: the throw-away XY location's default
#: 1 × 1 region held no vertex) and times ``v.voronoi -s`` alone (not the session's start);
#: prints one JSON line per level: seconds, or the reason it failed
_GRASS_STEP = r"""
import json, subprocess, sys, time
files, budget = json.loads(sys.argv[1]), float(sys.argv[2])
total = 0.0
for k, f in enumerate(files):
    if total > budget:
        break
    subprocess.run(["v.in.ogr", f"input={f}", f"output=l{k}", "-o", "--overwrite", "--quiet"], check=True)
    subprocess.run(["g.region", f"vector=l{k}"], check=True)
    t = time.perf_counter()
    run = subprocess.run(["v.voronoi", "-s", f"input=l{k}", f"output=s{k}", "--overwrite", "--quiet"],
                         capture_output=True, text=True)
    seconds = time.perf_counter() - t
    total += seconds
    if run.returncode != 0:
        lines = [x for x in run.stderr.splitlines() if "ERROR" in x] or run.stderr.splitlines()[-1:]
        print(json.dumps("failed: " + (lines[0].strip() if lines else f"exit {run.returncode}")), flush=True)
        break
    info = subprocess.run(["v.info", "-t", f"s{k}"], capture_output=True, text=True, check=True).stdout
    if "lines=0" in info.split():
        print(json.dumps(f"failed: no skeleton line for level {k}"), flush=True)
        break
    print(json.dumps(seconds), flush=True)
"""


def grass_voronoi(polys, tmp, budget=GRASS_BUDGET):
    """GRASS v.voronoi -s (skeleton of areas, default smoothness) level by level, in a
    throw-away XY location, until ``budget`` seconds are spent. Returns the seconds of each
    level's v.voronoi run (a process of its own, as GRASS runs its modules), or the reason it
    failed."""
    import json

    import pyogrio.raw
    import shapely
    loc = os.path.join(tmp, "grassloc")
    shutil.rmtree(loc, ignore_errors=True)
    subprocess.run(["grass", "-c", "XY", "-e", loc], check=True, capture_output=True)
    files = []
    for k, ps in enumerate(polys.values()):
        f = os.path.join(tmp, f"lev{k}.gpkg")
        wkb = shapely.to_wkb(np.array(ps, dtype=object))
        with warnings.catch_warnings():          # (no CRS: the location is XY)
            warnings.simplefilter("ignore")
            pyogrio.raw.write(f, wkb, [], [], driver="GPKG", geometry_type="Polygon", crs=None, layer="polygons")
        files.append(f)
    step = os.path.join(tmp, "grass_step.py")
    with open(step, "w") as fh:
        fh.write(_GRASS_STEP)
    run = subprocess.run(["grass", os.path.join(loc, "PERMANENT"), "--exec", "python3", step, json.dumps(files),
                          str(budget)], capture_output=True, text=True)
    out = [json.loads(x) for x in run.stdout.splitlines() if x.strip()]
    failed = [x for x in out if isinstance(x, str)]
    if failed:
        return failed[0]
    if run.returncode != 0 or not out:
        lines = [x for x in run.stderr.splitlines() if "ERROR" in x] or run.stderr.splitlines()[-1:]
        return "failed: " + (lines[0].strip() if lines else f"exit {run.returncode}")
    return out


def plot(rows, path, peer=None):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = sorted(rows, key=lambda r: r["vertices"])
    v = np.array([r["vertices"] for r in rows]) / 1e6
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.5))
    for key, label, style in (("floor", "floor (read + Delaunay)", "o-"), ("compute", "ours: compute, 1 worker", "o-"),
                              ("whole1", "ours: whole run, 1 worker", "o-"),
                              ("wholeN", "ours: whole run, all cores", "o-"),
                              ("dask", "ours: Dask, 2 local workers", "o--")):
        pts = [(x, r[key]) for x, r in zip(v, rows) if r.get(key)]
        if pts:
            a.plot(*zip(*pts), style, label=label)
    closed = [r["closed"] for r in rows if r.get("closed")]
    if closed:
        cv = np.array([c["vertices"] for c in closed]) / 1e6
        a.plot(cv, [c["ours"] for c in closed], "s:", label="ours on the closed contours alone")
        if all(c.get("pygeoops") for c in closed):
            a.plot(cv, [c["pygeoops"] for c in closed], "s:", label="pygeoops.centerline, closed contours")
    if peer and isinstance(peer.get("grass"), dict):
        g = peer["grass"]
        a.plot([g["vertices"] / 1e6], [g["seconds"]], "k^", label=f"GRASS v.voronoi -s ({g['levels']} levels)")
    a.set_xscale("log")
    a.set_yscale("log")
    a.set_xlabel("million vertices")
    a.set_ylabel("seconds")
    a.set_title("time")
    a.legend(fontsize=7)
    b.plot(v, [r["rss1"] for r in rows], "o-", label="whole run, 1 worker")
    b.plot(v, [r["rssN"] for r in rows], "o-", label="whole run, all cores (largest process)")
    b.axhline(350, color="grey", ls=":", label="goal: 350 MB")
    b.set_xscale("log")
    b.set_xlabel("million vertices")
    b.set_ylabel("peak RSS, MB")
    b.set_title("memory")
    b.set_ylim(bottom=0)
    b.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


class LocalDask:
    """A Dask scheduler with two local worker processes of one thread each, for the CLI's
    ``--scheduler`` (None when ``distributed`` is not installed)."""

    def __enter__(self):
        try:
            import distributed
        except ImportError:
            self.cluster = None
            return None
        self.cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                                dashboard_address=None, silence_logs=40)
        return self.cluster.scheduler_address

    def __exit__(self, *exc):
        if self.cluster is not None:
            self.cluster.close()
        return False


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", default=os.path.join(ROOT, "..", "shared", "data"))
    ap.add_argument("--big", action="store_true", help="add Big Tujunga at 5 m and 2 m")
    ap.add_argument("--qgis", action="store_true", help="time the QGIS door too")
    ap.add_argument("--peers", action="store_true",
                    help="time pygeoops on every set's closed contours, centerline and GRASS on Jacksboro")
    ap.add_argument("--no-dask", action="store_true", help="leave out the run on a local Dask cluster")
    ap.add_argument("--no-centerline", action="store_true",
                    help="leave out centerline.Centerline among the peers (about 20 minutes on its levels)")
    ap.add_argument("--grass-budget", type=float, default=GRASS_BUDGET,
                    help="seconds of GRASS v.voronoi after which it starts no further level")
    ap.add_argument("--only", nargs="*", help="names of the sets to run")
    ap.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "terrain_skeleton_bench"))
    ap.add_argument("--results", default=os.path.join(ROOT, "bench", "results"))
    a = ap.parse_args(argv)
    launcher()                           # while this process is small (see _LAUNCHER)
    os.makedirs(a.cache, exist_ok=True)
    os.makedirs(a.results, exist_ok=True)
    cores = os.cpu_count() or 1
    dem = os.path.join(a.shared, "dem", "bigtujunga_srtm30m_utm11.tif")
    sets = [("westphila", os.path.join(a.shared, "realworld", "westphila", "contours.shp"), "elevation"),
            ("nepal", os.path.join(a.shared, "realworld", "nepal", "contour.shp"), "ELEV"),
            ("jacksboro 20 m", os.path.join(a.shared, "contours", "jacksboro_utm17_20m.gpkg"), "ELEV")]
    for step in (50, 20, 10) + ((5, 2) if a.big else ()):
        path = contours_from_dem(dem, step, os.path.join(a.cache, f"tujunga_{step}m.gpkg"))
        sets.append((f"tujunga {step} m", path, "ELEV"))
    if a.only:
        sets = [s for s in sets if s[0] in a.only]
    rows = []
    peer = None
    with contextlib.ExitStack() as stack:
        dask = None if a.no_dask else stack.enter_context(LocalDask())
        for name, path, field in sets:
            out = os.path.join(a.cache, "out.gpkg")
            t_floor, n = floor_of(path, field)
            t_staged, stages, levels = staged(path, field, out)
            t_compute = t_staged - sum(stages.get(k, 0.0) for k in IO_STAGES)
            t_staged_n, stages_n, _ = staged(path, field, out, cores) if cores > 1 else (None, None, None)
            t1, rss1 = child(cli_cmd(path, field, out, 1))
            tn, rssn = child(cli_cmd(path, field, out, cores))
            row = dict(set=name, vertices=n, levels=levels, floor=t_floor, compute=t_compute, staged=t_staged,
                       stages=stages, stagedN=t_staged_n, stagesN=stages_n, whole1=t1, wholeN=tn, rss1=rss1, rssN=rssn)
            if dask:
                row["dask"], _ = child(cli_cmd(path, field, out, 1) + ["--scheduler", dask])
            if a.qgis:
                with tempfile.TemporaryDirectory(dir=a.cache) as d:
                    tq, _ = qgis_run(path, field, d)
                    tc, _ = child(cli_cmd(path, field, os.path.join(d, "cli.gpkg"), 1))
                row["qgis"] = tq / tc
            if a.peers:
                row["closed"] = closed_peers(path, field)
            rows.append(row)
            print(_line(row, cores), flush=True)
            _save(rows, cores, None, a.results)      # what is measured so far survives an interrupted run
    if a.peers:
        jb = [s for s in sets if s[0].startswith("jacksboro")]
        if jb:
            with tempfile.TemporaryDirectory(dir=a.cache) as d:
                peer = peers(jb[0][1], jb[0][2], d, centerline=not a.no_centerline,
                             grass_budget=a.grass_budget)
            print(peer)
    print(_save(rows, cores, peer, a.results))
    return 0


def _save(rows, cores, peer, folder):
    table = _markdown(rows, cores, peer)
    with open(os.path.join(folder, "benchmark.md"), "w") as fh:
        fh.write(table)
    plot(rows, os.path.join(folder, "benchmark.png"), peer)
    return table


def _line(r, cores):
    return (f"{r['set']}: {r['vertices']:,} vertices, floor {r['floor']:.2f} s, "
            f"compute {r['compute'] / r['floor']:.2f}x, "
            f"whole 1 worker {r['whole1'] / r['floor']:.2f}x, {cores} workers {r['wholeN'] / r['floor']:.2f}x, "
            f"RSS {r['rss1']:.0f}/{r['rssN']:.0f} MB" + (f", QGIS/CLI {r['qgis']:.2f}x" if "qgis" in r else "")
            + (f", Dask {r['dask'] / r['floor']:.2f}x" if r.get("dask") else ""))


#: the stages of the stage table, in the run's order; a stage the engine reports that is not
#: here (a new one) comes after them
STAGE_ORDER = ("read", "contours", "medial sampling", "crust", "triangulation", "skeleton", "faces",
               "bounded edges", "branches", "arcs", "spheres", "structure", "output")


def _markdown(rows, cores, peer):
    head = ["set", "vertices", "levels", "floor s", "compute", "whole, 1 worker", f"whole, {cores} workers",
            "peak RSS 1 worker", f"peak RSS {cores} workers (largest process)"]
    qgis = any("qgis" in r for r in rows)
    dask = any(r.get("dask") for r in rows)
    if dask:
        head.insert(7, "whole, Dask (2 local workers)")
    if qgis:
        head.append("QGIS / CLI")
    out = ["Times as multiples of the floor (pyogrio read + scipy Delaunay of every level), "
           "measured in the same run; whole = the command line with its default outputs.", "",
           "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r["set"], f"{r['vertices']:,}", str(r["levels"]), f"{r['floor']:.2f}",
                 f"{r['compute'] / r['floor']:.2f}×", f"{r['whole1'] / r['floor']:.2f}×",
                 f"{r['wholeN'] / r['floor']:.2f}×", f"{r['rss1']:.0f} MB", f"{r['rssN']:.0f} MB"]
        if dask:
            cells.insert(7, f"{r['dask'] / r['floor']:.2f}×" if r.get("dask") else "")
        if qgis:
            cells.append(f"{r['qgis']:.2f}×" if "qgis" in r else "")
        out.append("| " + " | ".join(cells) + " |")
    staged = [r for r in rows if r.get("stages")]
    if staged:
        names = [k for k in STAGE_ORDER if any(k in r["stages"] for r in staged)]
        names += sorted({k for r in staged for k in r["stages"]} - set(names))
        out += ["", "Stages of the whole run in this process (one worker, to a GeoPackage), as multiples of "
                "the floor; the last column is that run's wall time.", "",
                "| set | " + " | ".join(names) + " | run |", "|" + "---|" * (len(names) + 2)]
        for r in staged:
            cells = [f"{r['stages'].get(k, 0.0) / r['floor']:.2f}" for k in names]
            out.append(f"| {r['set']} | " + " | ".join(cells) + f" | {r['staged'] / r['floor']:.2f}× |")
    staged_n = [r for r in rows if r.get("stagesN")]
    if staged_n:
        out += ["", f"The same run with {cores} workers: the runner's own process (wall time, as multiples of "
                "the floor; it reads the levels, writes, and hands each level to the structure lines' process), "
                "the levels' stages summed over the workers and the structure lines' process's own time; "
                "the runner is the bottleneck when it seldom waits.", "",
                "| set | " + " | ".join(RUNNER_STAGES) + " | runner busy | levels' stages in the workers "
                "| structure lines' process | run |",
                "|" + "---|" * (len(RUNNER_STAGES) + 5)]
        for r in staged_n:
            st, fl = r["stagesN"], r["floor"]
            own = [st.get(k, 0.0) for k in RUNNER_STAGES]
            busy = sum(own) - sum(st.get(k, 0.0) for k in WAITING)
            lines = st.get("structure process", 0.0)
            work = sum(v for k, v in st.items() if k not in RUNNER_STAGES and k != "structure process")
            out.append(f"| {r['set']} | " + " | ".join(f"{v / fl:.2f}" for v in own)
                       + f" | {busy / r['stagedN']:.0%} of the run | {work / fl:.2f} | {lines / fl:.2f} "
                       f"| {r['stagedN'] / fl:.2f}× |")
    closed = [r for r in rows if r.get("closed")]
    if closed:
        out += ["", "On every closed contour of a set alone (as polygons): our whole skeleton (every level, "
                "every output but the file) against `pygeoops.centerline`, seconds.", "",
                "| set | closed contours | vertices | ours | pygeoops | ours faster by |", "|---|---|---|---|---|---|"]
        for r in closed:
            c = r["closed"]
            py = c.get("pygeoops")
            out.append(f"| {r['set']} | {c['closed contours']:,} | {c['vertices']:,} | {c['ours']:.2f} | "
                       + (f"{py:.2f} | {py / c['ours']:.2f}× |" if py else "not installed | |"))
    if peer:
        out += ["", f"Peers on {peer['closed contours']:,} closed contours of {PEER_LEVELS} Jacksboro levels "
                f"({peer['vertices']:,} vertices), seconds and our speed-up:", "",
                "| tool | seconds | ours faster by |", "|---|---|---|",
                f"| terrain_skeleton (whole skeleton, arcs) | {peer['ours']:.2f} | 1× |"]
        for key, label in (("pygeoops", "pygeoops.centerline"), ("centerline", "centerline.Centerline"),
                           ("grass", "GRASS v.voronoi -s (level by level)")):
            t = peer.get(key)
            if isinstance(t, dict):            # GRASS: the levels done within its budget
                part = "" if t["levels"] == PEER_LEVELS else \
                    (f": the first {t['levels']} of {PEER_LEVELS} levels ({t['vertices']:,} vertices) within its "
                     f"{peer.get('grass_budget', GRASS_BUDGET):.0f} s budget; ours on them {t['ours']:.2f} s")
                out.append(f"| {label}{part} | {t['seconds']:.2f} | {t['seconds'] / t['ours']:.1f}× |")
            else:
                out.append(f"| {label} | {t} | |" if isinstance(t, str)
                           else f"| {label} | {t:.2f} | {t / peer['ours']:.1f}× |" if t is not None
                           else f"| {label} | not installed | |")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    sys.exit(main())
