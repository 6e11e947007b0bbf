"""Benchmark of structure lines (SPEC §18): valleys and ridges against a real DEM's flow network.

Scoring a file while developing (the truth of the set is cached; a few seconds)::

    python scripts/bench_structure.py --score OUT.gpkg --set bigtujunga [--cache DIR] [--json]

scores the ``valleys`` and ``ridges`` layers of OUT.gpkg against the cached truth of the set
(made on first use; GRASS needed then) and prints P/R/F1, components and length, the reference
workflows' F1 of the last full run, and the contours and ``--min-area`` to make OUT.gpkg from::

    terrain-skeleton CACHE/bigtujunga_20m.gpkg --elevation-field ELEV --min-area A -o OUT.gpkg

The full benchmark (``make bench`` runs it with the defaults)::

    python scripts/bench_structure.py [DEM[:INTERVAL[:CELL]] ...] [--sets jacksboro,olinda,...|none]
        [--interval M] [--res M] [--bin DIR] [--cache DIR] [--out FILE.md] [--picture SET|none]
        [--workflows tin,dem,lines] [--straight-picture FILE.png [--straight-width M]]

For every shared DEM (``scripts/bench_dem.py``'s SETS) and every DEM given on the command line:

1. The truth grid and its contours as ``bench_dem.py`` makes them: a geographic DEM warped to
   the UTM zone of its centre (bilinear; cells of CELL metres, by default its latitude spacing
   rounded to one significant digit), a projected one used as it is (resampled in its CRS when
   CELL is given), contoured with ``gdal_contour -off 0.5`` every INTERVAL (default the one of
   1, 2, 2.5, 5 × 10^k nearest the cell size).
2. The contour spacing s (``structure_scores.contour_spacing``: the median, over the vertices
   of every level but the highest, of the distance to the nearest line of the next higher
   level), the threshold area A = (8 s)² and the buffer B = max(2 cells, s).
3. The truth: GRASS ``r.watershed -s -b`` (single flow direction, flats beautified) and
   ``r.stream.extract`` at a threshold of A in cells on the DEM (valleys) and on max − z
   (ridges), streams vectorized and clipped to the contours' convex hull.
4. The reference workflows: the same flow routing on ``terrain-dem --cap 0 --like TRUTH`` (the
   plain TIN) and on ``terrain-dem --like TRUTH`` (our DEM), clipped alike; and our structure
   lines, ``terrain-skeleton CONTOURS --min-area A``, layers ``valleys`` and ``ridges``
   ("not available" where the command has no ``--min-area`` or writes no such layer).
5. For each network: precision (share of its length within B of the truth), recall (share of
   the truth's length within B of it), F1; connected components (lines within a hundredth of a
   cell of each other joined) and the largest one's share of the length; total length; time
   (seconds and against the TIN workflow of the same run; the truth's is the routing alone).
6. Where the truth runs down plain slopes, where the contours show no valley: at every
   crossing of a truth line with a contour, the contour's V-ness (``structure_scores.v_ness``:
   how far it bends into a V pointing uphill, for ridges downhill, over arms of B, 2 B and 4 B
   along the contour; the largest of the three); a crossing whose V-ness stays below 0.2 (a
   contour turning by less than about 23 degrees) shows no valley. A point of the truth lies
   where the contours show no valley when its two nearest crossings (in plan, on the truth of
   its kind) both show none, or when no crossing lies within 4 B. Reported: that share of the
   truth's length, and of the truth each network misses.
7. Where the truth runs straight: a point of the truth whose nearest step (two consecutive
   vertices) lies in a run of steps of one direction at least 8 cells long
   (``structure_scores.straight_runs``). The router steps from cell to cell in one of eight
   directions; down a valley of the ground its line turns, down a plane it keeps one direction
   (the straight, parallel lines of a flow router on a plain slope). Reported: that share of the
   truth's length, and each network's recall on it and on the rest of the truth.

Writes the table to bench/results/structure.md and, for one set, the picture
bench/results/structure_<set>.png (truth, each workflow, and where the contours show no valley,
over a hillshade, in the window where the TIN workflow misses most); with ``--straight-picture``,
for that set, the truth's straight runs (step 7) against the TIN workflow's lines and ours over
the contours, in the window where ours miss most of them. The cache folder keeps the
truth grids, contours, truth lines and samples, and each network's last figures, keyed by the
source DEM and the settings.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)

import structure_report as sr  # noqa: E402
import structure_scores as ss  # noqa: E402
from bench_dem import NODATA, SETS, SHARED  # noqa: E402

#: bump when the truth's recipe changes: cached truths of another version are remade
TRUTH_VERSION = 2
#: the threshold area is a square of this many contour spacings a side (SPEC §18)
AREA_SPACINGS = 8
#: V-ness below which a contour shows no valley at a crossing, and the arms (in buffers) tried
V_MIN = 0.2
V_ARMS = (1.0, 2.0, 4.0)
#: a truth point farther than this many buffers from every contour crossing has no contour near
FAR_BUFFERS = 4.0
#: a truth line straight along one direction for this many cells or more runs as a grid router's
#: line runs down a plane (step 7 of the module docstring)
STRAIGHT_CELLS = 8
#: lines closer than this share of a cell belong to one component
JOIN_CELLS = 0.01
KINDS = ("valleys", "ridges")
WORKFLOWS = {"tin": "TIN → flow routing", "dem": "our DEM → flow routing", "lines": "our structure lines"}


class BenchError(Exception):
    """A bad input or a failed step, said in one line."""


@dataclass(frozen=True)
class DemSet:
    """A DEM to benchmark: its name, source file, the UTM EPSG to warp it to (None: used in
    its own CRS), the cell size to warp to (None: its own) and the contour interval."""

    name: str
    path: str
    epsg: int | None
    res: float | None
    interval: float


def shared_sets(names: str) -> list[DemSet]:
    """The shared DEMs of ``bench_dem.SETS`` named in a comma list ('none' for none)."""
    if names.strip().lower() == "none":
        return []
    out = []
    for name in (n.strip() for n in names.split(",") if n.strip()):
        if name not in SETS:
            raise BenchError(f"--sets: unknown set {name!r} (known: {', '.join(SETS)})")
        bench_set = SETS[name]
        path = os.path.join(SHARED, "dem", bench_set.dem)
        if not os.path.exists(path):
            print(f"{name}: shared DEM missing ({bench_set.dem}), skipped")
            continue
        out.append(DemSet(name, path, bench_set.epsg, bench_set.cell, bench_set.interval))
    return out


def nice(x: float, steps=(1.0, 2.0, 2.5, 5.0)) -> float:
    """The value of ``steps`` × 10^k nearest to ``x`` (in log scale)."""
    cands = [s * 10.0 ** k for k in range(math.floor(math.log10(x)) - 1, math.floor(math.log10(x)) + 2)
             for s in steps]
    return min(cands, key=lambda c: abs(math.log(c / x)))


def one_digit(x: float) -> float:
    """``x`` rounded to one significant digit."""
    p = 10.0 ** math.floor(math.log10(x))
    return round(x / p) * p


def utm_epsg(lon: float, lat: float) -> int:
    """The WGS 84 UTM zone's EPSG code at a point."""
    zone = min(60, int((lon + 180.0) // 6.0) + 1)
    return (32600 if lat >= 0 else 32700) + zone


def given_set(spec: str, interval: float | None, res: float | None, taken: set) -> DemSet:
    """A DEM from the command line: ``PATH[:INTERVAL[:CELL]]``."""
    import rasterio
    parts = spec.split(":")
    nums = []
    while len(parts) > 1 and len(nums) < 2 and re.fullmatch(r"[0-9.]+", parts[-1]):
        nums.insert(0, float(parts.pop()))
    path = ":".join(parts)
    if nums:
        interval = nums[0]
        res = nums[1] if len(nums) > 1 else res
    if not os.path.exists(path):
        raise BenchError(f"{path}: no such file")
    try:
        with rasterio.open(path) as r:
            crs, bounds, cell = r.crs, r.bounds, abs(r.transform.e)
    except rasterio.errors.RasterioIOError as exc:
        raise BenchError(f"{path}: not a raster GDAL reads ({exc})") from None
    if crs is None:
        raise BenchError(f"{path}: the DEM has no CRS")
    epsg = None
    if crs.is_geographic:
        lon, lat = (bounds.left + bounds.right) / 2, (bounds.bottom + bounds.top) / 2
        epsg = utm_epsg(lon, lat)
        res = res or one_digit(cell * 111320.0)
        cell_m = res
    else:
        cell_m = res or cell
        if res and abs(res - cell) < 1e-9 * cell:
            res = None
    interval = interval or nice(cell_m)
    base = re.sub(r"[^A-Za-z0-9_-]+", "_", os.path.splitext(os.path.basename(path))[0]) or "dem"
    name, k = base, 2
    while name in taken:
        name, k = f"{base}_{k}", k + 1
    return DemSet(name, os.path.abspath(path), epsg, res, interval)


def run(cmd, what, **kw):
    """Run a command; a failure raises BenchError with the last line it wrote."""
    try:
        return subprocess.run(cmd, check=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)
    except FileNotFoundError:
        raise BenchError(f"{what}: {cmd[0]} not found") from None
    except subprocess.CalledProcessError as exc:
        lines = [ln for ln in (exc.stderr or exc.stdout or "").strip().splitlines() if ln.strip()]
        raise BenchError(f"{what} failed: {lines[-1] if lines else f'exit {exc.returncode}'}") from None


def source_key(ds: DemSet) -> dict:
    """What a cached truth was made from: the set's settings and the DEM's bytes (their
    SHA-256), not where the file lies or when it was copied there, so a fresh checkout or a
    fresh copy of the same data finds the cache."""
    digest = hashlib.sha256()
    with open(ds.path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    settings = {k: v for k, v in asdict(ds).items() if k != "path"}
    return dict(settings, size=os.path.getsize(ds.path), sha256=digest.hexdigest(), version=TRUTH_VERSION)


def prepare(ds: DemSet, cache: str):
    """The truth raster and its contours, made with ``bench_dem.prepare``'s commands (cached)."""
    truth = os.path.join(cache, f"{ds.name}_truth.tif")
    contours = os.path.join(cache, f"{ds.name}_{ds.interval:g}m.gpkg")
    stamp = os.path.join(cache, f"{ds.name}_source.json")
    key = source_key(ds)
    # the stamp names where the DEM was (``--score --set`` finds a cached set's DEM by it); the
    # key it was made with is the rest
    fresh = os.path.exists(stamp) and {k: v for k, v in (_read_json(stamp) or {}).items() if k != "path"} == key
    if not fresh or not os.path.exists(truth):
        if os.path.exists(truth):
            os.chmod(truth, 0o644)
            os.remove(truth)
        if ds.epsg:
            run(["gdalwarp", "-q", "-overwrite", "-t_srs", f"EPSG:{ds.epsg}", "-tr", str(ds.res), str(ds.res),
                 "-r", "bilinear", "-dstnodata", str(NODATA), ds.path, truth], f"{ds.name}: gdalwarp")
        elif ds.res:
            run(["gdalwarp", "-q", "-overwrite", "-tr", str(ds.res), str(ds.res), "-r", "bilinear",
                 ds.path, truth], f"{ds.name}: gdalwarp")
        else:
            shutil.copy(ds.path, truth)
            os.chmod(truth, 0o644)
    if not fresh or not os.path.exists(contours):
        if os.path.exists(contours):
            os.remove(contours)
        run(["gdal_contour", "-q", "-a", "ELEV", "-i", str(ds.interval), "-off", "0.5", "-f", "GPKG",
             "-nln", "contours", truth, contours], f"{ds.name}: gdal_contour")
    if not fresh:
        _write_json(stamp, dict(key, path=ds.path))
    return truth, contours


def _read_json(path):
    try:
        with open(path) as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return None


def _write_json(path, data):
    with open(path + ".part", "w") as fh:
        json.dump(data, fh, indent=1)
    os.replace(path + ".part", path)


def read_lines(path, layer):
    """The geometries of a layer (shapely array) and its CRS (WKT or None)."""
    import pyogrio
    import shapely
    meta, _, geom, _ = pyogrio.raw.read(path, layer=layer, read_geometry=True, columns=[])
    if geom is None:
        return np.empty(0, dtype=object), meta.get("crs")
    # GRASS can write a one-vertex line, which is no geometry
    g = shapely.from_wkb(geom, on_invalid="ignore")
    return g[~shapely.is_missing(g)], meta.get("crs")


def write_lines(path, layer, lines, crs):
    import pyogrio
    import shapely
    pyogrio.raw.write(path, geometry=shapely.to_wkb(np.asarray(lines, dtype=object)), field_data=[], fields=[],
                      layer=layer, driver="GPKG", geometry_type="LineString", crs=crs, append=os.path.exists(path))


@dataclass
class Grid:
    """The truth raster: heights (NaN at nodata), transform, cell size and CRS."""

    z: np.ndarray
    transform: object
    cell: float
    crs: str

    def height(self, xy, sign=1.0):
        """Bilinear height at world points (NaN where a corner is nodata); ``sign`` −1 for the
        terrain upside down."""
        from scipy.ndimage import map_coordinates
        t = self.transform
        col = (xy[:, 0] - t.c) / t.a - 0.5
        row = (xy[:, 1] - t.f) / t.e - 0.5
        return sign * map_coordinates(self.z, [row, col], order=1, mode="constant", cval=np.nan)


def read_grid(path) -> Grid:
    import rasterio
    with rasterio.open(path) as r:
        z = r.read(1, masked=True).astype(float).filled(np.nan)
        return Grid(z, r.transform, float((abs(r.transform.a) + abs(r.transform.e)) / 2), r.crs.to_wkt())


@dataclass
class Truth:
    """A set's truth: the settings it was made with, its contours and grid, and its lines."""

    ds: DemSet
    truth_path: str
    contours_path: str
    meta: dict
    contours: np.ndarray
    elevation: np.ndarray
    hull: object
    lines: dict


def route(dem_path: str, threshold_cells: float, tmp: str, label: str):
    """GRASS flow routing on a DEM: valleys of r.watershed -s -b + r.stream.extract, and ridges
    of the same on max − z. Returns ({kind: shapely lines}, seconds)."""
    import shapely
    grass = shutil.which("grass")
    if not grass:
        raise BenchError("GRASS (grass) not found: the structure benchmark needs it")
    work = tempfile.mkdtemp(prefix=f"{label}-", dir=tmp)
    script = os.path.join(work, "route.sh")
    lines = ["set -e", f"r.in.gdal input={dem_path} output=dem -o --quiet", "g.region raster=dem",
             "eval $(r.univar -g map=dem | grep '^max=')",
             'r.mapcalc expression="inv = double($max) - dem" --quiet']
    for kind, elev in (("valleys", "dem"), ("ridges", "inv")):
        lines += [f"r.watershed -s -b elevation={elev} accumulation=acc_{kind} memory=2000 --quiet",
                  f"r.stream.extract elevation={elev} accumulation=acc_{kind} threshold={threshold_cells!r} "
                  f"stream_vector={kind} memory=2000 --quiet",
                  # as WKT: v.out.ogr refuses a CRS that OGR cannot rebuild from GRASS's (Olinda's)
                  f"v.out.ascii input={kind} type=line format=wkt output={work}/{kind}.wkt --quiet"]
    with open(script, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    env = dict(os.environ, GRASS_MESSAGE_FORMAT="silent")
    t0 = time.perf_counter()
    run([grass, "--tmp-location", dem_path, "--exec", "bash", script], f"{label}: GRASS flow routing",
        env=env, cwd=work)
    dt = time.perf_counter() - t0
    out = {}
    for kind in KINDS:
        with open(os.path.join(work, f"{kind}.wkt")) as fh:
            g = shapely.from_wkt([ln for ln in fh.read().splitlines() if ln.strip()], on_invalid="ignore")
        out[kind] = g[~shapely.is_missing(g)] if len(g) else np.empty(0, dtype=object)
    shutil.rmtree(work, ignore_errors=True)
    return out, dt


def clip(lines, hull):
    import shapely
    lines = ss.explode_lines(lines)
    return ss.explode_lines(shapely.intersection(lines, hull)) if len(lines) else lines


def read_contours(path):
    """The contour lines (LineStrings, multi-parts taken apart) and the ELEV of each."""
    import pyogrio
    import shapely
    _, _, geom, fields = pyogrio.raw.read(path, layer="contours", columns=["ELEV"])
    parts, idx = shapely.get_parts(shapely.from_wkb(geom), return_index=True)
    keep = (shapely.get_type_id(parts) == 1) & (shapely.length(parts) > 0)
    return parts[keep], np.asarray(fields[0], dtype=float)[idx[keep]]


def load_truth(ds: DemSet, cache: str, tmp: str, refresh: bool = False, log=print) -> Truth:
    """The truth of a set, from the cache where it was made with the same source and settings."""
    import shapely
    truth_path, contours_path = prepare(ds, cache)
    contours, elevation = read_contours(contours_path)
    meta_path = os.path.join(cache, f"{ds.name}_truth.json")
    lines_path = os.path.join(cache, f"{ds.name}_truth_lines.gpkg")
    meta = _read_json(meta_path)
    key = source_key(ds)
    if not refresh and meta and meta.get("key") == key and os.path.exists(lines_path):
        hull = shapely.from_wkt(meta["hull"])
        lines = {k: read_lines(lines_path, k)[0] for k in KINDS}
        return Truth(ds, truth_path, contours_path, meta, contours, elevation, hull, lines)
    log(f"{ds.name}: making the truth (GRASS flow routing)")
    grid = read_grid(truth_path)
    spacing = ss.contour_spacing(contours, elevation)
    area = (AREA_SPACINGS * spacing) ** 2
    hull = shapely.convex_hull(shapely.multipoints(shapely.get_coordinates(contours)))
    threshold = area / grid.cell ** 2
    raw, dt = route(truth_path, threshold, tmp, f"{ds.name}-truth")
    lines = {k: clip(v, hull) for k, v in raw.items()}
    if os.path.exists(lines_path):
        os.remove(lines_path)
    for k in KINDS:
        write_lines(lines_path, k, lines[k], grid.crs)
    meta = dict(key=key, cell=grid.cell, interval=ds.interval, spacing=spacing, area=area,
                threshold_cells=threshold, buffer=max(2 * grid.cell, spacing), levels=int(len(np.unique(elevation))),
                vertices=int(shapely.get_num_coordinates(contours).sum()), hull=hull.wkt, routing_time=dt)
    _write_json(meta_path, meta)
    return Truth(ds, truth_path, contours_path, meta, contours, elevation, hull, lines)


def network_stats(lines, cell):
    """Length, components and the largest component's share of the length of a network."""
    import shapely
    comp = ss.components(lines, JOIN_CELLS * cell)
    return dict(length=float(shapely.length(lines).sum()) if len(lines) else 0.0,
                components=comp.count, largest=comp.largest_share)


def truth_samples(truth: Truth, cache: str):
    """Per kind: the truth's samples (``structure_scores.line_samples``, step B / 8) with, for
    each, whether the contours show no valley there (step 6 of the module docstring) and
    whether that is because no contour crossing is near. Cached next to the truth."""
    path = os.path.join(cache, f"{truth.ds.name}_truth_samples.npz")
    key = json.dumps([truth.meta["key"], V_MIN, V_ARMS, FAR_BUFFERS, STRAIGHT_CELLS])
    if os.path.exists(path):
        with np.load(path, allow_pickle=False) as f:
            if str(f["key"]) == key:
                return {k: dict(xy=f[f"{k}_xy"], length=f[f"{k}_length"], no_valley=f[f"{k}_no_valley"],
                                far=f[f"{k}_far"], straight=f[f"{k}_straight"]) for k in KINDS}
    grid = read_grid(truth.truth_path)
    b = truth.meta["buffer"]
    out = {}
    for kind, sign in (("valleys", 1.0), ("ridges", -1.0)):
        lines = truth.lines[kind]
        samples = ss.line_samples(lines, b / 8)
        cross = ss.crossings(lines, truth.contours)
        v = np.full(len(cross.xy), np.nan)
        for arm in V_ARMS:
            v = np.fmax(v, ss.v_ness(truth.contours, cross, arm * b, lambda xy, s=sign: grid.height(xy, s)))
        flat = np.isfinite(v) & (v < V_MIN)     # unknown (the contour ends close by): not flat
        far = ss.no_valley(samples.xy, cross, np.zeros(len(cross.xy), dtype=bool), FAR_BUFFERS * b)
        out[kind] = dict(xy=samples.xy, length=samples.length,
                         no_valley=ss.no_valley(samples.xy, cross, flat, FAR_BUFFERS * b), far=far,
                         straight=ss.straight_runs(lines, samples.xy, STRAIGHT_CELLS * grid.cell))
    np.savez(path[:-4] + ".part.npz", key=key, **{f"{k}_{f}": v for k, d in out.items() for f, v in d.items()})
    os.replace(path[:-4] + ".part.npz", path)
    return out


def _share(weight, mask):
    total = weight.sum()
    return float(weight[mask].sum() / total) if total > 0 else float("nan")


def score_network(lines, truth: Truth, samples):
    """Per kind found in ``lines``: P/R/F1 against the truth, the network's stats, the share
    of the truth's length it misses (not within B) and the share of that where the contours
    show no valley; and the missed truth samples (for the picture)."""
    b = truth.meta["buffer"]
    out, missed = {}, {}
    for kind in KINDS:
        if kind not in lines:
            continue
        net = clip(lines[kind], truth.hull)
        sc = ss.score(net, truth.lines[kind], b)
        s = samples[kind]
        missed[kind] = ~ss.near(s["xy"], net, b)
        out[kind] = dict(precision=sc.precision, recall=sc.recall, f1=sc.f1,
                         missed=_share(s["length"], missed[kind]),
                         missed_no_valley=_share(s["length"][missed[kind]], s["no_valley"][missed[kind]]),
                         recall_straight=_share(s["length"][s["straight"]], ~missed[kind][s["straight"]]),
                         recall_turning=_share(s["length"][~s["straight"]], ~missed[kind][~s["straight"]]),
                         **network_stats(net, truth.meta["cell"]))
    return out, missed


def our_lines(bin_dir, contours, area, tmp, label):
    """``terrain-skeleton --min-area A``'s valleys and ridges, or the reason they are not
    available; and the run's seconds."""
    import pyogrio
    exe = os.path.join(bin_dir, "terrain-skeleton")
    help_text = run([exe, "--help"], f"{label}: terrain-skeleton --help").stdout
    if "--min-area" not in help_text:
        return "not available (terrain-skeleton has no --min-area)", None
    out = os.path.join(tmp, f"{label}-skeleton.gpkg")
    t0 = time.perf_counter()
    run([exe, contours, "--elevation-field", "ELEV", "--min-area", repr(area), "--quiet", "-o", out],
        f"{label}: terrain-skeleton")
    dt = time.perf_counter() - t0
    layers = {name for name, _ in pyogrio.list_layers(out)}
    if not any(k in layers for k in KINDS):
        return "not available (no valleys or ridges layer in the output)", dt
    return {k: read_lines(out, k)[0] for k in KINDS if k in layers}, dt


def workflow(kind, bin_dir, truth: Truth, tmp):
    """A reference workflow: terrain-dem on the truth's grid, then the truth's flow routing.
    Returns the lines and the seconds of each step."""
    exe = os.path.join(bin_dir, "terrain-dem")
    out = os.path.join(tmp, f"{truth.ds.name}-{kind}.tif")
    cmd = [exe, truth.contours_path, "--elevation-field", "ELEV", "--like", truth.truth_path, "--quiet", "-o", out]
    if kind == "tin":
        cmd += ["--cap", "0"]
    t0 = time.perf_counter()
    run(cmd, f"{truth.ds.name}: terrain-dem{' --cap 0' if kind == 'tin' else ''}")
    t_dem = time.perf_counter() - t0
    lines, t_route = route(out, truth.meta["threshold_cells"], tmp, f"{truth.ds.name}-{kind}")
    os.remove(out)
    return lines, t_dem, t_route


def bench_set(ds: DemSet, args, tmp):
    """Everything for one set: the truth, where its contours show no valley, and each
    workflow's scores. Returns the figures (JSON-able, also cached) and what the picture needs."""
    t0 = time.perf_counter()
    truth = load_truth(ds, args.cache, tmp, refresh=args.refresh)
    samples = truth_samples(truth, args.cache)
    m = truth.meta
    fig = dict(name=ds.name, cell=m["cell"], interval=ds.interval, spacing=m["spacing"], area=m["area"],
               threshold_cells=m["threshold_cells"], buffer=m["buffer"], levels=m["levels"],
               vertices=m["vertices"], truth=dict(time=m["routing_time"]), networks={})
    for kind in KINDS:
        s = samples[kind]
        fig["truth"][kind] = dict(network_stats(truth.lines[kind], m["cell"]),
                                  no_valley=_share(s["length"], s["no_valley"]), far=_share(s["length"], s["far"]),
                                  straight=_share(s["length"], s["straight"]))
    drawn = dict(lines={}, missed={})
    for wf in args.workflows:
        label = WORKFLOWS[wf]
        try:
            if wf == "lines":
                got, dt = our_lines(args.bin, truth.contours_path, m["area"], tmp, ds.name)
                if isinstance(got, str):
                    fig["networks"][label] = dict(note=got, time=dt)
                    continue
                times = dict(time=dt)
            else:
                got, t_dem, t_route = workflow(wf, args.bin, truth, tmp)
                times = dict(time=t_dem + t_route, time_dem=t_dem, time_route=t_route)
        except BenchError as exc:
            print(f"  {exc}")
            fig["networks"][label] = dict(note=f"failed: {exc}", time=None)
            continue
        scores, missed = score_network(got, truth, samples)
        fig["networks"][label] = dict(times, code=args.code, **scores)
        drawn["lines"][label] = {k: clip(v, truth.hull) for k, v in got.items()}
        drawn["missed"][label] = missed
    # the cache keeps the last figures of every network of this truth (--score shows them)
    path = os.path.join(args.cache, f"{ds.name}_results.json")
    last = _read_json(path) or {}
    kept = last.get("networks", {}) if last.get("key") == m["key"] else {}
    _write_json(path, dict(fig, key=m["key"], networks=dict(kept, **fig["networks"])))
    print(f"{ds.name}: done in {time.perf_counter() - t0:.0f} s")
    return with_earlier_rows(fig, kept), dict(drawn, truth=truth, samples=samples)


def with_earlier_rows(fig, kept):
    """The figures of this run with the workflows it did not run taken from the cache's last
    run of the same truth, marked ``earlier`` (a run of ``--workflows lines`` still writes the
    whole table), in the order of WORKFLOWS."""
    networks = {}
    for label in WORKFLOWS.values():
        if label in fig["networks"]:
            networks[label] = fig["networks"][label]
        elif label in kept and "note" not in kept[label]:
            networks[label] = dict(kept[label], earlier=True)
    return dict(fig, networks=networks)


# ---------------------------------------------------------------------------------------------
# --score


def score_file(args) -> int:
    """``--score FILE --set NAME``: one file's valleys and ridges against a set's cached truth."""
    import pyogrio
    if not os.path.exists(args.score):
        raise BenchError(f"{args.score}: no such file")
    try:
        layers = {name for name, _ in pyogrio.list_layers(args.score)}
    except Exception as exc:  # pyogrio raises its own DataSourceError and friends
        raise BenchError(f"{args.score}: not a vector file GDAL reads ({exc})") from None
    if not any(k in layers for k in KINDS):
        raise BenchError(f"{args.score}: no layer 'valleys' or 'ridges'")
    ds = set_by_name(args.set, args)
    tmp = tempfile.mkdtemp(prefix="bench-structure-")
    try:
        truth = load_truth(ds, args.cache, tmp, log=lambda msg: print(msg, file=sys.stderr))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    t0 = time.perf_counter()
    samples = truth_samples(truth, args.cache)
    found = {}
    truth_crs = read_grid(truth.truth_path).crs
    for kind in KINDS:
        if kind in layers:
            found[kind], crs = read_lines(args.score, kind)
            if crs and not _same_crs(crs, truth_crs):
                print(f"warning: {args.score} layer {kind}: another CRS than the truth of {ds.name}", file=sys.stderr)
    m = truth.meta
    scores, _ = score_network(found, truth, samples)
    for kind in scores:
        scores[kind]["truth"] = network_stats(truth.lines[kind], m["cell"])
    last = _read_json(os.path.join(args.cache, f"{ds.name}_results.json")) or {}
    reference = {label: {k: n[k] for k in KINDS if k in n}
                 for label, n in last.get("networks", {}).items() if "note" not in n}
    if args.json:
        print(json.dumps(dict(set=ds.name, file=args.score, contours=truth.contours_path, min_area=m["area"],
                              buffer=m["buffer"], scores=scores, reference=reference)))
        return 0
    print(f"{ds.name}: {m['cell']:g} m cells, {ds.interval:g} m contours; s = {m['spacing']:.1f} m, "
          f"--min-area {m['area']:.0f}, B = {m['buffer']:.1f} m; contours: {truth.contours_path} (field ELEV)")
    for kind in KINDS:
        if kind not in scores:
            print(f"  {kind:8s} no layer in {args.score}")
            continue
        s, t = scores[kind], scores[kind]["truth"]
        print(f"  {kind:8s} P {sr.fmt(s['precision'])}  R {sr.fmt(s['recall'])}  F1 {sr.fmt(s['f1'])}  | "
              f"components {s['components']} (truth {t['components']}), largest {sr.fmt(s['largest'], '{:.2f}')}  | "
              f"length {s['length'] / 1e3:.1f} km (truth {t['length'] / 1e3:.1f})  | misses "
              f"{sr.fmt(100 * s['missed'], '{:.1f}')} % of the truth, "
              f"{sr.fmt(100 * s['missed_no_valley'], '{:.0f}')} % of that where the contours show no valley")
    for label, n in reference.items():
        print(f"  {label} (last full run): F1 {' / '.join(sr.fmt(n[k]['f1']) for k in n)}, "
              f"components {' / '.join(str(n[k]['components']) for k in n)}")
    print(f"  scored in {time.perf_counter() - t0:.1f} s")
    return 0


def _same_crs(a, b):
    from pyproj import CRS
    try:
        return CRS.from_user_input(a) == CRS.from_user_input(b)
    except Exception:  # an unreadable CRS is not a reason to stop scoring
        return True


def set_by_name(name, args) -> DemSet:
    """The set ``--set`` names: a shared one, one the cache holds, or a DEM file."""
    if name in SETS:
        found = shared_sets(name)
        if not found:
            raise BenchError(f"--set {name}: the shared DEM is missing")
        return found[0]
    stamp = _read_json(os.path.join(args.cache, f"{name}_source.json"))
    if stamp:
        return DemSet(**{k: stamp[k] for k in ("name", "path", "epsg", "res", "interval")})
    if os.path.exists(name):
        return given_set(name, args.interval, args.res, set(SETS))
    raise BenchError(f"--set {name}: not a shared set ({', '.join(SETS)}), not in the cache {args.cache} "
                     "and not a DEM file; run the benchmark on its DEM first")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dems", nargs="*", metavar="DEM[:INTERVAL[:CELL]]", help="more DEMs to benchmark")
    p.add_argument("--sets", default=",".join(SETS), help="shared sets, comma-separated, or 'none' "
                                                          f"(default: {','.join(SETS)})")
    p.add_argument("--interval", type=float, help="contour interval for the DEMs given (default: nice to the cell)")
    p.add_argument("--res", type=float, help="cell size in metres to warp a geographic DEM given to")
    p.add_argument("--bin", default=os.path.join(ROOT, ".venv", "bin"),
                   help="folder of terrain-dem and terrain-skeleton (default: the repo's .venv/bin)")
    p.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "terrain-structure-bench"),
                   help="folder for truth grids, contours and lines (kept between runs)")
    p.add_argument("--out", default=os.path.join(ROOT, "bench", "results", "structure.md"))
    p.add_argument("--picture", default="bigtujunga", help="set to draw (default bigtujunga, else the first); 'none'")
    p.add_argument("--straight-picture", metavar="FILE.png",
                   help="also draw, for the --picture set, the truth's straight runs against the TIN "
                        "workflow's lines and ours (needs the workflows tin and lines)")
    p.add_argument("--straight-width", type=float, default=800.0, metavar="M",
                   help="with --straight-picture: the window's side in metres (default 800)")
    p.add_argument("--workflows", default="tin,dem,lines", help="of: " + ", ".join(WORKFLOWS))
    p.add_argument("--refresh", action="store_true", help="remake the cached truth")
    p.add_argument("--score", metavar="FILE.gpkg", help="score this file's valleys and ridges layers and stop")
    p.add_argument("--set", help="with --score: the set (name, or a DEM file) to score against")
    p.add_argument("--json", action="store_true", help="with --score: one line of JSON")
    args = p.parse_args(argv)
    try:
        os.makedirs(args.cache, exist_ok=True)
        if args.score:
            if not args.set:
                raise BenchError("--score needs --set NAME")
            return score_file(args)
        if not shutil.which("grass"):
            print("bench_structure: GRASS (grass) not found; the structure benchmark needs it: skipped")
            return 0
        args.workflows = [w.strip() for w in args.workflows.split(",") if w.strip()]
        bad = [w for w in args.workflows if w not in WORKFLOWS]
        if bad:
            raise BenchError(f"--workflows: unknown {', '.join(bad)} (known: {', '.join(WORKFLOWS)})")
        sets = shared_sets(args.sets)
        taken = {s.name for s in sets} | set(SETS)
        for spec in args.dems:
            sets.append(given_set(spec, args.interval, args.res, taken))
            taken.add(sets[-1].name)
        if not sets:
            raise BenchError("no DEM to benchmark")
        args.code = _bin_label(args.bin)
        draw = args.picture if args.picture in {ds.name for ds in sets} or args.picture == "none" else sets[0].name
        results, drawn = [], None
        tmp = tempfile.mkdtemp(prefix="bench-structure-")
        try:
            for ds in sets:
                try:
                    fig, lines = bench_set(ds, args, tmp)
                except BenchError as exc:
                    print(f"{ds.name}: {exc}")
                    continue
                results.append(fig)
                if ds.name == draw:
                    drawn = (fig, lines)
                print(sr.console(fig))
                sys.stdout.flush()
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        if not results:
            raise BenchError("no set could be benchmarked")
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        settings = dict(V_MIN=V_MIN, V_ARMS=V_ARMS, FAR_BUFFERS=FAR_BUFFERS, JOIN_CELLS=JOIN_CELLS,
                        STRAIGHT_CELLS=STRAIGHT_CELLS,
                        bin=args.code)
        with open(args.out, "w") as fh:
            fh.write(sr.table(results, WORKFLOWS, settings))
        print(f"table: {args.out}")
        if drawn:
            fig, lines = drawn
            png = os.path.join(os.path.dirname(os.path.abspath(args.out)), f"structure_{fig['name']}.png")
            sr.picture(fig, lines, read_grid(lines["truth"].truth_path), png, WORKFLOWS)
            print(f"picture: {png}")
            if args.straight_picture:
                sr.straight_picture(fig, lines, read_grid(lines["truth"].truth_path), args.straight_picture,
                                    WORKFLOWS, STRAIGHT_CELLS * fig["cell"], args.straight_width)
                print(f"picture: {args.straight_picture}")
        return 0
    except BenchError as exc:
        print(f"bench_structure: error: {exc}", file=sys.stderr)
        return 2


def _bin_label(bin_dir):
    """Which code the commands run, as the table names it: the commit of the checkout their
    package is installed from (with '+' where it has uncommitted changes)."""
    try:
        where = run([os.path.join(bin_dir, "python"), "-c",
                     "import os, terrain_skeleton; print(os.path.dirname(terrain_skeleton.__file__))"],
                    "locating terrain_skeleton").stdout.strip()
        head = run(["git", "-C", where, "rev-parse", "--short", "HEAD"], "git").stdout.strip()
        dirty = run(["git", "-C", where, "status", "--porcelain", "--untracked-files=no"], "git").stdout.strip()
        return f"commit {head}{'+' if dirty else ''}"
    except BenchError:
        return "an unknown build"


if __name__ == "__main__":
    sys.exit(main())
