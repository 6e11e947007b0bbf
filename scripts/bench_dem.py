"""Benchmark of terrain-dem (SPEC §16) against the real DEMs the contours came from.

For every shared DEM: warp it to UTM where it is geographic (that grid is the truth),
contour it with gdal_contour (``-off 0.5``, as ../shared/data/README.md says), then
interpolate the contours back onto the truth's grid with

- ours: TIN of contour vertices plus heighted skeleton points (core.dem), the side of each point
  from the vertices of the neighbour levels in sight (default, "sight"), and for comparison from
  the slope at its contour ("slope") and the landform of its branch (SPEC §15, "landform");
- the plain TIN of the contour vertices (scipy LinearNDInterpolator = QGIS's TIN interpolation);
- GRASS r.surf.contour (on the contours rasterized to the same grid), where GRASS is installed;
- gdal_grid linear and gdal_grid invdist (invdistnn: power 2, the 12 nearest within a radius);

and compare on the cells where the truth and every method have a value: RMSE, MAE, p99 and
max of |error|, the time of each (ours and the plain TIN from the same vertex arrays in this
process; the tools as subprocesses, reading the contour file), and the share of cells in flat
triangles before (plain TIN) and after (ours). Ratios are against the plain TIN of the same run.

    python scripts/bench_dem.py [--sets jacksboro,olinda,...] [--no-grass] [--no-side-variants] [--cache DIR]
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SHARED = os.environ.get("TERRAIN_SKELETON_SHARED", os.path.join(ROOT, "..", "shared", "data"))

#: name -> (DEM file in ../shared/data/dem, UTM EPSG to warp to or None, cell size, interval)
SETS = {
    "jacksboro": ("jacksboro_dem.tif", 32617, 90.0, 20.0),
    "olinda": ("olinda_dem_utm25s.tif", None, None, 5.0),
    "baranja": ("baranja_dem.tif", 32634, 10.0, 5.0),
    "bigtujunga": ("bigtujunga_srtm30m_utm11.tif", None, None, 20.0),
}
NODATA = -9999.0


def run(cmd, **kw):
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, **kw)


def prepare(name, cache):
    """The truth raster and its contours (cached)."""
    dem_file, epsg, res, interval = SETS[name]
    src = os.path.join(SHARED, "dem", dem_file)
    if not os.path.exists(src):
        return None
    truth = os.path.join(cache, f"{name}_truth.tif")
    contours = os.path.join(cache, f"{name}_{interval:g}m.gpkg")
    if not os.path.exists(truth):
        if epsg:
            run(["gdalwarp", "-q", "-overwrite", "-t_srs", f"EPSG:{epsg}", "-tr", str(res), str(res),
                 "-r", "bilinear", "-dstnodata", str(NODATA), src, truth])
        else:
            shutil.copy(src, truth)
    if not os.path.exists(contours):
        run(["gdal_contour", "-q", "-a", "ELEV", "-i", str(interval), "-off", "0.5", "-f", "GPKG",
             "-nln", "contours", truth, contours])
    return truth, contours, interval


def read_truth(path):
    import rasterio
    with rasterio.open(path) as r:
        a = r.read(1).astype(float)
        t = r.transform
        valid = np.ones(a.shape, dtype=bool) if r.nodata is None else a != r.nodata
        return a, valid, t, r.crs.to_wkt()


def read_raster(path, shape):
    import rasterio
    with rasterio.open(path) as r:
        a = r.read(1).astype(float)
        if a.shape != shape:
            raise RuntimeError(f"{path}: shape {a.shape}, expected {shape}")
        ok = np.isfinite(a) if r.nodata is None else (a != r.nodata) & np.isfinite(a)
    return a, ok


def method_ours(layers, origin, grid, params, cap, skeleton=True, side=None):
    from terrain_skeleton.core.dem.grid import rasterize
    from terrain_skeleton.core.dem.points import SIDE_SIGHT
    from terrain_skeleton.core.dem.surface import build_surface
    from terrain_skeleton.core.model import NODATA
    t0 = time.perf_counter()
    surf = build_surface(layers, params, origin, cap=cap, skeleton=skeleton, side=side or SIDE_SIGHT)
    out = np.concatenate([b for _, b in rasterize(surf, grid)]).astype(float)
    dt = time.perf_counter() - t0
    return out, out != NODATA, dt, surf


def method_scipy_tin(contours, grid):
    from scipy.interpolate import LinearNDInterpolator
    t0 = time.perf_counter()
    f = LinearNDInterpolator(contours.xy - contours.xy.min(axis=0),
                             np.repeat(contours.elevation, np.diff(contours.offsets)))
    h = f(grid.centres(0, grid.height) - contours.xy.min(axis=0)).reshape(grid.height, grid.width)
    dt = time.perf_counter() - t0
    return h, np.isfinite(h), dt


def grid_args(grid):
    xmin, ymin, xmax, ymax = grid.bounds
    return ["-txe", repr(xmin), repr(xmax), "-tye", repr(ymax), repr(ymin),
            "-outsize", str(grid.width), str(grid.height)]


def method_gdal_grid(contours_path, grid, algorithm, tmp, shape):
    out = os.path.join(tmp, "gdal_grid.tif")
    t0 = time.perf_counter()
    run(["gdal_grid", "-q", "-a", algorithm, "-zfield", "ELEV", "-l", "contours", "-ot", "Float32",
         "-of", "GTiff", *grid_args(grid), contours_path, out])
    dt = time.perf_counter() - t0
    a, ok = read_raster(out, shape)
    return a, ok, dt


def method_grass(contours_path, grid, georef, tmp, shape):
    grass = shutil.which("grass")
    if not grass:
        return None
    out = os.path.join(tmp, "grass.tif")
    xmin, ymin, xmax, ymax = grid.bounds
    script = os.path.join(tmp, "grass.sh")
    with open(script, "w") as fh:
        fh.write("set -e\n"
                 f"v.in.ogr input={contours_path} layer=contours output=c -o --quiet --overwrite\n"
                 f"g.region n={ymax!r} s={ymin!r} e={xmax!r} w={xmin!r} rows={grid.height} cols={grid.width}\n"
                 "v.to.rast input=c output=cr use=attr attribute_column=ELEV type=line --quiet --overwrite\n"
                 "r.surf.contour input=cr output=surf --quiet --overwrite\n"
                 f"r.out.gdal input=surf output={out} type=Float32 nodata={NODATA} createopt=COMPRESS=DEFLATE "
                 "--quiet --overwrite -f\n")
    env = dict(os.environ, GRASS_MESSAGE_FORMAT="silent")
    t0 = time.perf_counter()
    run([grass, "--tmp-location", georef, "--exec", "bash", script], env=env, cwd=tmp)
    dt = time.perf_counter() - t0
    a, ok = read_raster(out, shape)
    return a, ok, dt


def stats(err):
    e = np.abs(err)
    return dict(rmse=float(np.sqrt((err ** 2).mean())), mae=float(e.mean()),
                p99=float(np.percentile(e, 99)), max=float(e.max()))


def bench_set(name, cache, use_grass, cap, side_variants=True):
    from terrain_skeleton.core import build_layers, io
    from terrain_skeleton.core.dem.grid import flat_cells
    from terrain_skeleton.core.model import Grid
    prep = prepare(name, cache)
    if prep is None:
        print(f"{name}: shared DEM missing, skipped")
        return None
    truth_path, contours_path, interval = prep
    truth, tvalid, transform, crs_wkt = read_truth(truth_path)
    grid = Grid(transform.c, transform.f, transform.a, -transform.e, truth.shape[1], truth.shape[0])
    c = io.read_contours(contours_path, elevation_field="ELEV", log=lambda m: None)
    layers, origin = build_layers(c.xy, c.offsets, c.closed, c.elevation, c.contour_id, c.part_index)
    params = None
    results = {}
    ours, ok, dt, surf = method_ours(layers, origin, grid, params, cap)
    results[f"ours (default, side: {surf.report.side})"] = (ours, ok, dt)
    sides = side_accuracy(surf, [lay.elevation for lay in layers], origin, truth, tvalid, transform)
    others = (("slope", "landform") if has_landform() else ("slope",)) if side_variants else ()
    for side in (s for s in others if s != surf.report.side):
        a, ok_s, dt_s, _ = method_ours(layers, origin, grid, params, cap, side=side)
        results[f"ours (side: {side})"] = (a, ok_s, dt_s)
    plain, ok, dt, plain_surf = method_ours(layers, origin, grid, params, cap, skeleton=False)
    results["plain TIN (core, same code)"] = (plain, ok, dt)
    results["plain TIN (scipy = QGIS TIN)"] = method_scipy_tin(c, grid)
    tmp = tempfile.mkdtemp(prefix="bench-dem-")
    try:
        if use_grass:
            try:
                g = method_grass(contours_path, grid, truth_path, tmp, truth.shape)
                if g is not None:
                    results["GRASS r.surf.contour"] = g
            except subprocess.CalledProcessError as exc:
                print(f"{name}: GRASS failed: {exc.stderr.decode(errors='replace').strip()[:200]}")
        results["gdal_grid linear"] = method_gdal_grid(contours_path, grid, f"linear:nodata={NODATA}", tmp, truth.shape)
        radius = 8 * interval / max(1e-9, _mean_slope(truth, tvalid, transform.a))
        # invdist over every vertex for every cell is out of reach (10^10 pairs); invdistnn is
        # GDAL's inverse distance to a power with a nearest-neighbour search
        results["gdal_grid invdist (12 nearest)"] = method_gdal_grid(
            contours_path, grid, f"invdistnn:power=2:smoothing=0:radius={radius:.0f}"
                                 f":max_points=12:min_points=1:nodata={NODATA}", tmp, truth.shape)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    # the same cells for everyone: truth valid, every method valid, heights within the levels
    lo, hi = layers[0].elevation, layers[-1].elevation
    common = tvalid & (truth >= lo) & (truth <= hi + interval)
    for _, ok, _ in results.values():
        common &= ok
    rows = []
    for label, (a, _, dt) in results.items():
        rows.append((label, stats(a[common] - truth[common]), dt))
    inside_b, flat_b = flat_cells(plain_surf, grid)
    inside_a, flat_a = flat_cells(surf, grid)
    return dict(name=name, rows=rows, cells=int(common.sum()), vertices=len(c.xy), levels=len(layers),
                interval=interval, flat_before=flat_b / max(1, inside_b), flat_after=flat_a / max(1, inside_a),
                points=surf.report.points, sides=sides)


def sample_truth(truth, valid, transform, xy):
    """The truth raster's bilinear height at world points (NaN where a corner is nodata)."""
    from scipy.ndimage import map_coordinates
    col = (xy[:, 0] - transform.c) / transform.a - 0.5
    row = (xy[:, 1] - transform.f) / transform.e - 0.5
    a = np.where(valid, truth, np.nan)
    return map_coordinates(a, [row, col], order=1, mode="constant", cval=np.nan)


def side_accuracy(surf, levels, origin, truth, valid, transform):
    """How often each side source has the sign of (truth - level) at the heighted skeleton
    points, counting only points where the truth is at least a quarter interval off the level."""
    pts = surf.points
    lev_z = np.asarray(levels, dtype=float)[pts.level]
    t = sample_truth(truth, valid, transform, pts.xy + origin)
    off = t - lev_z
    clear = np.isfinite(off) & (np.abs(off) >= pts.interval / 4)
    true = np.sign(off[clear]).astype(np.int8)

    def rate(side):
        known = side != 0
        return (float(known.mean()) if len(side) else 0.0,
                float((side[known] == true[known]).mean()) if known.any() else float("nan"))

    return dict(points=len(pts), clear=int(clear.sum()), used=rate(pts.side[clear]),
                sight=rate(pts.sight[clear]), landform=rate(pts.landform[clear]), slope=rate(pts.slope[clear]))


def has_landform() -> bool:
    """Do the skeleton's branches carry the landform of SPEC §15 (the terrain graph)?"""
    import dataclasses

    from terrain_skeleton.core.model import Branches
    return any(f.name == "landform" for f in dataclasses.fields(Branches))


def _mean_slope(a, valid, res):
    gy, gx = np.gradient(np.where(valid, a, np.nan), res)
    s = np.hypot(gx, gy)
    return float(np.nanmedian(s)) if np.isfinite(s).any() else 1.0


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sets", default=",".join(SETS), help="comma-separated: " + ", ".join(SETS))
    p.add_argument("--no-grass", action="store_true", help="leave GRASS r.surf.contour out")
    p.add_argument("--cap", type=float, default=0.6)
    p.add_argument("--no-side-variants", action="store_true",
                   help="leave out ours with the side from the slope and from the landform (each costs a full run)")
    p.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "terrain-dem-bench"),
                   help="folder for the warped DEMs and their contours (kept between runs)")
    args = p.parse_args(argv)
    os.makedirs(args.cache, exist_ok=True)
    summary = []
    for name in args.sets.split(","):
        res = bench_set(name.strip(), args.cache, not args.no_grass, args.cap, not args.no_side_variants)
        if res is None:
            continue
        rows = dict((label, (s, dt)) for label, s, dt in res["rows"])
        # the time against the fastest run of the same plain TIN (three programs make it: on a
        # shared machine one of them can be slowed by another job)
        tin_s = rows["plain TIN (scipy = QGIS TIN)"][0]
        tin_dt = min(dt for label, (_, dt) in rows.items()
                     if label.startswith("plain TIN") or label == "gdal_grid linear")
        base = (tin_s, tin_dt)
        print(f"\n{res['name']}: {res['vertices']} contour vertices, {res['levels']} levels every "
              f"{res['interval']:g} m, {res['cells']} cells compared; cells in flat triangles "
              f"{100 * res['flat_before']:.1f} % (plain TIN) -> {100 * res['flat_after']:.1f} % "
              f"(ours, {res['points']} skeleton points)")
        print(f"  {'method':32s} {'RMSE':>7s} {'MAE':>7s} {'p99':>7s} {'max':>7s} {'time s':>7s}"
              f" | {'RMSE/TIN':>8s} {'p99/TIN':>8s} {'max/TIN':>8s} {'time/TIN':>8s} (the fastest plain TIN)")
        for label, s, dt in res["rows"]:
            b, bt = base
            print(f"  {label:32s} {s['rmse']:7.3f} {s['mae']:7.3f} {s['p99']:7.2f} {s['max']:7.2f} {dt:7.2f}"
                  f" | {s['rmse'] / b['rmse']:8.3f} {s['p99'] / b['p99']:8.3f} {s['max'] / b['max']:8.3f}"
                  f" {dt / bt:8.2f}")
        sd = res.get("sides")
        if sd:
            rates = "; ".join(f"{k} known at {100 * sd[k][0]:.1f} %, right at {100 * sd[k][1]:.1f} % of those"
                              for k in ("used", "sight", "landform", "slope"))
            print(f"  side s against the sign of truth - level at {sd['clear']} of the default's {sd['points']} "
                  f"skeleton points (|truth - level| >= interval/4): {rates}")
        summary.append(res)
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
