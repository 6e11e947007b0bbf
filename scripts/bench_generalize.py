"""Benchmark: Li–Openshaw with topology safety against QGIS and GRASS generalization.

For each shared real contour set and target scale, every method generalizes the same copy of
the contours and the table gives

- reduction: 1 − output vertices / input vertices,
- max dev: the largest distance of a generalized contour from its original (ground units),
- crossings: pairs of contours of one level or of adjacent levels that intersect after
  generalization but did not before (shapely STRtree),
- time: wall time of the whole run as a user starts it (process start, reading, writing).

Methods: ours (`terrain-generalize`, vector and raster, with and without topology safety);
QGIS `native:simplifygeometries` (Douglas–Peucker) and GRASS `v.generalize` douglas, each at
the tolerance that gives the same reduction as ours (found by bisection on GEOS's Douglas–
Peucker, then run once); GRASS `v.generalize` sliding_averaging (threshold SVO, look_ahead 7 and
slide 0.5 by default; it moves vertices but keeps their number).

    python scripts/bench_generalize.py [--target 100000 ...] [--sets baranja olinda ...]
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
import pyogrio
import shapely

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SHARED = os.path.normpath(os.path.join(ROOT, "..", "shared", "data"))
BIN = os.path.dirname(sys.executable)

SETS = {
    "baranja": ("contours/baranja_utm34_5m.shp", "elev"),
    "olinda": ("contours/olinda_5m_3d.gpkg", None),
    "jacksboro": ("contours/jacksboro_utm17_20m.gpkg", "ELEV"),
    "westphila": ("realworld/westphila/contours.shp", "elevation"),
}


def prepare(name, folder):
    """A working copy: 2D lines, fields bench_id (row) and z (elevation), projected CRS."""
    rel, field = SETS[name]
    path = os.path.join(SHARED, rel)
    meta, _, geom, cols = pyogrio.raw.read(path)
    g = shapely.from_wkb(geom)
    if field is None:
        z = np.array([shapely.get_coordinates(x, include_z=True)[0, 2] for x in g])
    else:
        z = np.asarray(cols[list(meta["fields"]).index(field)], dtype=float)
    g2 = shapely.force_2d(g)
    crs = meta["crs"]
    if name == "westphila":                      # geographic: to UTM 18N like the CLI does
        from pyproj import Transformer
        tr = Transformer.from_crs(crs, "EPSG:32618", always_xy=True)
        g2 = shapely.transform(g2, lambda xy: np.column_stack(tr.transform(xy[:, 0], xy[:, 1])))
        crs = "EPSG:32618"
    from pyproj import CRS
    epsg = CRS.from_user_input(crs).to_epsg()
    crs = f"EPSG:{epsg}" if epsg else crs
    out = os.path.join(folder, f"{name}.gpkg")
    pyogrio.raw.write(out, shapely.to_wkb(g2), [np.arange(len(g2)), z], ["bench_id", "z"], layer="contours",
                      driver="GPKG", geometry_type="MultiLineString", crs=crs, promote_to_multi=True)
    return out


def load(path):
    meta, _, geom, cols = pyogrio.raw.read(path)
    names = [n.lower() for n in meta["fields"]]
    g = shapely.force_2d(shapely.from_wkb(geom))
    return g, np.asarray(cols[names.index("bench_id")], dtype=np.int64), np.asarray(cols[names.index("z")], dtype=float)


def level_index(z, levels):
    return np.searchsorted(levels, z)


def crossing_pairs(geoms, ids, lev):
    tree = shapely.STRtree(geoms)
    a, b = tree.query(geoms, predicate="intersects")
    keep = (ids[a] < ids[b]) & (np.abs(lev[a] - lev[b]) <= 1)
    return set(zip(ids[a][keep].tolist(), ids[b][keep].tolist()))


def measure(orig, out_path, svo):
    g0, id0, z0 = orig
    g, ids, z = load(out_path)
    levels = np.unique(z0)
    before = crossing_pairs(g0, id0, level_index(z0, levels))
    after = crossing_pairs(g, ids, level_index(z, levels))
    n0 = int(shapely.get_num_coordinates(g0).sum())
    n = int(shapely.get_num_coordinates(g).sum())
    by_id = dict(zip(id0.tolist(), g0))
    dense = shapely.segmentize(g, svo / 8)
    dev = 0.0
    for geom, i in zip(dense, ids.tolist()):
        pts = shapely.points(shapely.get_coordinates(geom))
        if len(pts):
            dev = max(dev, float(shapely.distance(pts, by_id[i]).max()))
    return 1.0 - n / n0, dev, len(after - before)


def timed(cmd, env=None):
    t0 = time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if res.returncode != 0:
        raise RuntimeError(f"{cmd[0]} failed: {res.stderr.strip()[-500:]}")
    return time.perf_counter() - t0, res.stderr


def dp_tolerance(geoms, target_reduction):
    """Douglas–Peucker tolerance (GEOS, as QGIS's simplify) giving the target reduction."""
    n0 = shapely.get_num_coordinates(geoms).sum()
    lo, hi = 0.0, 1.0

    def reduction(tolerance):
        return 1 - shapely.get_num_coordinates(shapely.simplify(geoms, tolerance, preserve_topology=False)).sum() / n0

    while reduction(hi) < target_reduction:
        hi *= 2
        if hi > 1e7:
            break
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        red = reduction(mid)
        lo, hi = (mid, hi) if red < target_reduction else (lo, mid)
    return hi


def qgis_env():
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    env.setdefault("QGIS_CUSTOM_CONFIG_PATH", tempfile.mkdtemp(prefix="bench-qgis-"))
    return env


def run_qgis_dp(src, out, tol):
    qp = shutil.which("qgis_process.bin") or shutil.which("qgis_process")
    return timed([qp, "run", "native:simplifygeometries", "--", f"INPUT={src}", "METHOD=0",
                  f"TOLERANCE={tol}", f"OUTPUT={out}"], env=qgis_env())[0]


def run_grass(src, out, method, threshold=None):
    args = [f"method={method}"] + ([f"threshold={threshold}"] if threshold is not None else [])
    script = (f"v.in.ogr input={src} output=c -o --quiet && "
              f"v.generalize input=c output=g {' '.join(args)} --quiet && "
              f"v.out.ogr input=g output={out} format=GPKG output_layer=contours --quiet")
    crs = pyogrio.read_info(src)["crs"]
    with tempfile.TemporaryDirectory(prefix="bench-grass-") as tmp:
        location = crs if crs and crs.startswith("EPSG:") else "XY"
        return timed(["grass", "--tmp-location", location, "--exec", "bash", "-c", script],
                     env=dict(os.environ, HOME=tmp))[0]


class _Rows(list):
    """Rows of the table, each printed as soon as it is measured."""

    def append(self, row):
        super().append(row)
        name, target, label, red, dev, cross, t, refined = row
        print(f"{name:10} {target:9.0f} {label:38} {100 * red:8.1f}% {dev:8.1f} {cross:9d} {t:7.1f} {refined:>7}",
              flush=True)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--target", type=float, nargs="+", default=[100_000.0])
    p.add_argument("--sets", nargs="+", default=["baranja", "olinda", "westphila", "jacksboro"])
    p.add_argument("--no-grass", action="store_true")
    p.add_argument("--no-qgis", action="store_true")
    args = p.parse_args(argv)
    rows = _Rows()
    print(f"{'set':10} {'1:target':>9} {'method':38} {'reduction':>9} {'max dev':>8} {'crossings':>9} "
          f"{'time s':>7} {'refined':>7}", flush=True)
    with tempfile.TemporaryDirectory(prefix="bench-generalize-") as folder:
        for name in args.sets:
            src = prepare(name, folder)
            orig = load(src)
            for target in args.target:
                svo = 0.6e-3 * (target - 10_000)
                ours = {}
                for label, extra in (("ours vector", []), ("ours vector, no topology", ["--no-topology"]),
                                     ("ours raster", ["--method", "raster"])):
                    out = os.path.join(folder, f"{name}-{target:g}-{len(rows)}.gpkg")
                    t, err = timed([os.path.join(BIN, "terrain-generalize"), src, "-o", out, "--elevation-field", "z",
                                    "--target-scale", f"{target:g}"] + extra)
                    red, dev, cross = measure(orig, out, svo)
                    refined = [ln for ln in err.splitlines() if "stretches left" in ln]
                    ours[label] = red
                    rows.append((name, target, label, red, dev, cross, t,
                                 refined[0].split("safety: ")[1].split(" stretches")[0] if refined else ""))
                target_red = ours["ours vector"]
                tol = dp_tolerance(orig[0], target_red)
                if not args.no_qgis:
                    out = os.path.join(folder, f"{name}-{target:g}-qgis.gpkg")
                    t = run_qgis_dp(src, out, tol)
                    red, dev, cross = measure(orig, out, svo)
                    rows.append((name, target, f"QGIS Douglas-Peucker (tol {tol:.3g})", red, dev, cross, t, ""))
                if not args.no_grass and shutil.which("grass"):
                    for method, thr in (("douglas", tol), ("sliding_averaging", svo)):
                        out = os.path.join(folder, f"{name}-{target:g}-grass-{method}.gpkg")
                        t = run_grass(src, out, method, thr)
                        red, dev, cross = measure(orig, out, svo)
                        label = f"GRASS {method} (thr {thr:.3g})"
                        rows.append((name, target, label, red, dev, cross, t, ""))
    print("reduction: 1 - vertices out / in; max dev: largest distance of a generalized contour from its "
          "original (ground units, SVO = 0.6 mm x (target - 10000)); crossings: pairs of contours of one or "
          "adjacent levels that intersect after but not before; time: whole run incl. process start and I/O.")


if __name__ == "__main__":
    main()
