"""Writing the skeleton's output: the GeoPackage writer with and without its spatial index,
against FlatGeobuf and GeoParquet, on the tables of one run.

    .venv/bin/python scripts/bench_write.py [CONTOURS] [--elevation-field F] [--repeat 3]

The run (one worker, structure lines, no spheres: the command line's defaults) hands its tables
to a writer that keeps them; each format then writes those tables, ``--repeat`` times in turn.
Prints per format the median processor time of the write (the process's, which counts GDAL's
threads; a shared machine's load stretches wall time more), its wall time and the output's size,
and the processor time as a multiple of the GeoPackage write's. FlatGeobuf is one file per
layer, each written by one ``pyogrio.write_arrow`` call from the layer's batches; GeoParquet
(pyarrow, one file per layer, the ``geo`` metadata of GeoParquet 1.0) where pyarrow has Parquet.
The arrow batches of the other formats are made before they are timed; the GeoPackage writer's
time includes making its own.
"""
from __future__ import annotations

import argparse
import collections
import json
import os
import shutil
import statistics
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(os.path.dirname(HERE)))

from terrain_skeleton.core.cli.args import lean_pyogrio  # noqa: E402

lean_pyogrio()

from terrain_skeleton.core import Params  # noqa: E402
from terrain_skeleton.core.io.output import GeoPackageWriter, arrow_batch  # noqa: E402
from terrain_skeleton.core.io.tables import LAYER_NAMES, STRUCTURE_LAYERS, concat_tables  # noqa: E402
from terrain_skeleton.core.skeleton.run import run_skeleton  # noqa: E402

DEFAULT = os.path.normpath(os.path.join(HERE, "..", "..", "shared", "data", "contours", "jacksboro_utm17_20m.gpkg"))
#: the command line's layers without spheres
LAYERS = tuple(n for n in LAYER_NAMES if n != "spheres")


class Keep:
    """A writer that keeps the tables it is given."""

    def __init__(self):
        self.tables = []

    def write(self, table):
        self.tables.append(table)


def size_of(path: str) -> int:
    if os.path.isdir(path):
        return sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(path) for f in fs)
    return os.path.getsize(path)


def layer_batches(pa, tables, batch=50_000):
    """{layer: (arrow record batches of about ``batch`` vertices, geometry type)} in the order
    of the layers (the GeoPackage writer's batches)."""
    by = collections.defaultdict(list)
    for t in tables:
        if len(t):
            by[t.name].append(t)
    out = {}
    for name in LAYERS:
        if name not in by:
            continue
        batches, now, n = [], [], 0
        for t in by[name]:
            now.append(t)
            n += max(len(t), len(t.coords))
            if n >= batch:
                batches.append(arrow_batch(pa, concat_tables(now)))
                now, n = [], 0
        if now:
            batches.append(arrow_batch(pa, concat_tables(now)))
        out[name] = (batches, by[name][0].geometry_type)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("contours", nargs="?", default=DEFAULT)
    ap.add_argument("--elevation-field", default=None)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    import pyarrow as pa
    import pyogrio
    keep = Keep()
    run_skeleton(args.contours, Params(), keep, elevation_field=args.elevation_field, structure=True)
    from terrain_skeleton.core import io
    crs_wkt = io.open_source(args.contours, elevation_field=args.elevation_field).crs_wkt
    folder = tempfile.mkdtemp(prefix="bench_write_")
    layers = layer_batches(pa, keep.tables)
    features = sum(len(t) for t in keep.tables)

    def gpkg(index):
        def write(path):
            with GeoPackageWriter(path, crs_wkt, LAYERS, spatial_index=index) as writer:
                for t in keep.tables:
                    writer.write(t)
        return write

    def flatgeobuf(path):
        os.makedirs(path)
        for name, (batches, geometry_type) in layers.items():
            pyogrio.write_arrow(pa.RecordBatchReader.from_batches(batches[0].schema, batches),
                                os.path.join(path, f"{name}.fgb"), layer=name, driver="FlatGeobuf",
                                geometry_name="geometry", geometry_type=geometry_type, crs=crs_wkt,
                                layer_options={"SPATIAL_INDEX": "NO"})

    def geoparquet(path):
        import pyarrow.parquet as pq
        import pyproj
        os.makedirs(path)
        crs = pyproj.CRS.from_wkt(crs_wkt).to_json_dict() if crs_wkt else None
        for name, (batches, geometry_type) in layers.items():
            geo = {"version": "1.0.0", "primary_column": "geometry",
                   "columns": {"geometry": {"encoding": "WKB", "geometry_types": [geometry_type], "crs": crs}}}
            schema = batches[0].schema.with_metadata({"geo": json.dumps(geo)})
            with pq.ParquetWriter(os.path.join(path, f"{name}.parquet"), schema) as out:
                for b in batches:
                    out.write_batch(b.replace_schema_metadata(schema.metadata))

    formats = [("GeoPackage", gpkg(False), ".gpkg"), ("GeoPackage, spatial index", gpkg(True), ".gpkg"),
               ("FlatGeobuf (a file per layer, no index)", flatgeobuf, "_fgb")]
    try:
        import pyarrow.parquet  # noqa: F401
        import pyproj  # noqa: F401
        formats.append(("GeoParquet (pyarrow, a file per layer)", geoparquet, "_parquet"))
    except ImportError:
        pass
    took: dict[str, list] = {name: [] for name, _, _ in formats}
    sizes = {}
    try:
        for _ in range(args.repeat):
            for name, write, suffix in formats:
                path = os.path.join(folder, "out" + suffix)
                c, t = time.process_time(), time.perf_counter()
                write(path)
                took[name].append((time.process_time() - c, time.perf_counter() - t))
                sizes[name] = size_of(path)
                shutil.rmtree(path) if os.path.isdir(path) else os.remove(path)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    print(f"{os.path.basename(args.contours)}: {features:,} features in {len(LAYERS)} layers "
          f"({', '.join(n for n in LAYERS if n not in STRUCTURE_LAYERS)} and the structure lines)")
    base = statistics.median(c for c, _ in took["GeoPackage"])
    print(f"{'format':42s} {'CPU s':>7s} {'wall s':>7s} {'MB':>6s} {'CPU / GeoPackage':>17s}")
    for name, _, _ in formats:
        cpu = statistics.median(c for c, _ in took[name])
        wall = statistics.median(w for _, w in took[name])
        print(f"{name:42s} {cpu:7.2f} {wall:7.2f} {sizes[name] / 1e6:6.0f} {cpu / base:17.2f}")


if __name__ == "__main__":
    main()
