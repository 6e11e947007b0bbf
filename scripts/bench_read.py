"""Reading contours: fiona feature by feature (what ``read_contours`` does) against pyogrio's
bulk WKB read parsed with ``core/io/wkb.py``, both through the same ``PartCollector``.

    .venv/bin/python scripts/bench_read.py [--repeat 3]

Prints one row per file of ``../shared/data`` with the best of ``--repeat`` runs and the ratio
to the fiona read in the same run.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(os.path.dirname(HERE)))

from terrain_skeleton.core import io  # noqa: E402
from terrain_skeleton.core.contours import PartCollector  # noqa: E402
from terrain_skeleton.core.io import wkb  # noqa: E402
from terrain_skeleton.core.io.crs import crs_info, reprojection  # noqa: E402

DATA = os.path.normpath(os.path.join(HERE, "..", "..", "shared", "data"))
FILES = [(("contours", "jacksboro_utm17_20m.gpkg"), "ELEV"),
         (("contours", "baranja_utm34_5m.shp"), "elev"),
         (("contours", "olinda_5m_3d.gpkg"), None)]


def with_fiona(path, field):
    return io.read_contours(path, elevation_field=field)


def with_pyogrio(path, field):
    import pyogrio.raw
    _, fids, geoms, values = pyogrio.raw.read(path, columns=[field] if field else [], return_fids=True)
    collect = PartCollector(path, "lines", field)
    zs = values[0].tolist() if field else [None] * len(geoms)
    for fid, g, z in zip(fids.tolist(), geoms, zs):
        collect.add(fid, wkb.parse(g), z)
    info = crs_info(pyogrio.read_info(path)["crs"], path)
    return collect.finish(info, reprojection(info) if info else None)


def best(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    print(f"{'file':32s} {'vertices':>9s} {'fiona s':>8s} {'pyogrio s':>9s} {'ratio':>6s}")
    for parts, field in FILES:
        path = os.path.join(DATA, *parts)
        if not os.path.exists(path):
            continue
        tf, a = best(lambda path=path, field=field: with_fiona(path, field), args.repeat)
        tp, b = best(lambda path=path, field=field: with_pyogrio(path, field), args.repeat)
        assert len(a.xy) == len(b.xy)
        print(f"{parts[-1]:32s} {len(a.xy):9d} {tf:8.3f} {tp:9.3f} {tf / tp:6.1f}")


if __name__ == "__main__":
    main()
