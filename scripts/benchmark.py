"""Benchmark: the engine on real contour sets of growing size, timed as ratios to a baseline.

    .venv/bin/python scripts/benchmark.py [--shared ../shared/data] [--big]

The baseline, run in the same process, is a bare ``scipy.spatial.Delaunay`` of every level's
raw vertices: the irreducible cost of any Delaunay-based skeleton. Absolute times on shared
machines drift; the ratios are what to compare between versions. ``--big`` adds the 2 m
contours of Big Tujunga (about 6 million vertices).
"""
import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.spatial import Delaunay

from terrain_skeleton.core import Params, build_layers, io, run


def contours_from_dem(dem, interval, out):
    if not os.path.exists(out):
        subprocess.run(["gdal_contour", "-q", "-a", "ELEV", "-i", str(interval), "-off", "0.5", "-f", "GPKG",
                        "-nln", "contours", dem, out], check=True)
    return out


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", default=os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data"))
    ap.add_argument("--big", action="store_true")
    ap.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "terrain_skeleton_bench"))
    a = ap.parse_args(argv)
    os.makedirs(a.cache, exist_ok=True)
    dem = os.path.join(a.shared, "dem", "bigtujunga_srtm30m_utm11.tif")
    sets = [("jacksboro 20 m", os.path.join(a.shared, "contours", "jacksboro_utm17_20m.gpkg")),
            ("tujunga 10 m", contours_from_dem(dem, 10, os.path.join(a.cache, "tujunga_10m.gpkg")))]
    if a.big:
        sets.append(("tujunga 2 m", contours_from_dem(dem, 2, os.path.join(a.cache, "tujunga_2m.gpkg"))))
    rows = []
    for name, path in sets:
        c, t_read = timed(lambda: io.read_contours(path, elevation_field="ELEV", log=lambda m: None))
        layers, origin = build_layers(c.xy, c.offsets, c.closed, c.elevation, c.contour_id, c.part_index)
        _, t_base = timed(lambda: [Delaunay(lay.xy) for lay in layers if len(lay.xy) >= 3])
        res1, t1 = timed(lambda: run(layers, Params(), origin=origin, workers=1))
        res2, t2 = timed(lambda: run(layers, Params(), origin=origin, workers=2))
        out = os.path.join(a.cache, "out.gpkg")
        _, t_write = timed(lambda: io.write_geopackage(res1, out, c.crs_wkt))
        same = all(len(x.kept) == len(y.kept) and np.array_equal(x.kept.coords, y.kept.coords)
                   for x, y in zip(res1.layers, res2.layers))
        rows.append((name, len(c.xy), len(layers), t_base, t_read / t_base, t1 / t_base, t2 / t_base,
                     t_write / t_base, sum(len(x.kept) for x in res1.layers), len(res1.arcs.upper), same))
    head = ("set", "vertices", "levels", "baseline s", "read", "engine 1 worker", "engine 2 workers",
            "write gpkg", "kept branches", "arcs", "1 = 2 workers")
    print("times as multiples of the baseline (bare scipy Delaunay of every level)")
    print(" | ".join(head))
    for r in rows:
        print(" | ".join([r[0], f"{r[1]:,}", str(r[2]), f"{r[3]:.2f}", f"{r[4]:.2f}x", f"{r[5]:.2f}x",
                          f"{r[6]:.2f}x", f"{r[7]:.2f}x", f"{r[8]:,}", f"{r[9]:,}", str(r[10])]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
