"""The command line ``terrain-generalize INPUT -o OUTPUT.gpkg`` (SPEC §12, §13, §17).

The same door as ``terrain-skeleton``: the same reading and input rules, CRS plan, report,
errors and exit statuses; levels are generalized one after the other (each with its two
neighbours) and written as they come to a temporary GeoPackage that replaces OUTPUT only when
complete.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
import warnings

import numpy as np

from .args import Parser, positive, run_door
from ..generalize.level import generalize_levels
from ..generalize.params import METHODS, GeneralizeParams, GeneralizeReport, svo_line
from ..model import InputError, OutputError
from ..runsafety import partial_file

PROG = "terrain-generalize"
LAYER = "contours"

EPILOG = """\
Li-Openshaw generalization: the vector method walks each contour with a circle of radius SVO
and keeps the midpoint of each chord; the raster method keeps one point per traversal of an
SVO-sized grid cell. SVO = D * (St - Ss) on the ground (D = --svo-mm, St and Ss the target and
source scale denominators; 1:10 000 -> 1:50 000 with 0.6 mm gives 24 m), or --svo in the CRS's
unit. End points are kept, rings stay closed; a ring too small for three points is kept as a
minimal ring (--drop-small-rings drops it).

Topology safety (default): every contour stays in the region of points nearer to it than to
any other contour of its level and of the levels just above and below, so no two generalized
contours of one level or of adjacent levels cross (when the input had no crossings); stretches
that would leave it are generalized again more finely, down to the original vertices.
--no-topology gives plain Li-Openshaw.

OUTPUT gets the layer contours with the input's fields, one feature per input feature and level,
in the input's CRS (or the UTM zone geographic input was reprojected to). Exit status: 0 done,
2 bad input or unwritable output (one line on stderr), 1 internal error, 130 interrupted.
"""


def parser() -> argparse.ArgumentParser:
    p = Parser(prog=PROG, description="Generalize contour lines (Li-Openshaw) so that they never cross.",
                epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("input", metavar="INPUT", help="contour file fiona reads (GeoPackage, Shapefile, GeoJSON, ...)")
    p.add_argument("-o", "--output", required=True, metavar="OUTPUT.gpkg", help="GeoPackage to write (replaced if present)")
    p.add_argument("--layer", metavar="NAME", help="layer of a multi-layer input file")
    p.add_argument("--elevation-field", metavar="FIELD", help="numeric field with the elevation (default: the geometry's Z)")
    p.add_argument("--crs", metavar="CRS",
                   help="CRS of the input's coordinates (EPSG:32633, WKT, PROJ), for a file without one (replaces the file's own)")
    p.add_argument("--method", choices=METHODS, default="vector",
                   help="vector: circle of radius SVO (default); raster: one point per SVO grid cell")
    p.add_argument("--source-scale", type=positive, default=10000.0, metavar="SS", help="source scale denominator (default 10000)")
    p.add_argument("--target-scale", type=positive, default=50000.0, metavar="ST", help="target scale denominator (default 50000)")
    p.add_argument("--svo-mm", type=positive, default=0.6, metavar="D", help="smallest visible diameter on the target map, mm (default 0.6)")
    p.add_argument("--svo", type=positive, metavar="DISTANCE",
                   help="smallest visible object in ground units, the CRS's unit (replaces the scales)")
    p.add_argument("--no-topology", action="store_true", help="plain Li-Openshaw: contours may cross")
    p.add_argument("--drop-small-rings", action="store_true",
                   help="rings too small for three points vanish (counted) instead of staying as minimal rings")
    p.add_argument("--quiet", action="store_true", help="no progress and no notes")
    return p


def main(argv=None) -> int:
    return run_door(PROG, parser(), _run, argv)


def tolerance(source) -> float:
    """The merge tolerance of the skeleton's levels (a 1e-9 fraction of the data's extent)."""
    from ..levels import REL_TOL
    lo, hi = source.extent
    diag = float(np.hypot(*(np.asarray(hi) - np.asarray(lo))))
    if not diag > 0:
        raise InputError("the contours have no extent (all vertices coincide)")
    return diag * REL_TOL


def _run(args, log) -> int:
    from .. import io
    from ..source import ContoursSource
    from ..runsafety import check_output

    inp, out = args.input, args.output
    if io.is_xyz(inp):
        raise InputError(f"{inp}: an x y z text file holds points, not contour lines")
    if not out.lower().endswith(".gpkg"):
        raise InputError(f"{out}: the output must be a GeoPackage (.gpkg)")
    check_output(out, [inp])
    params = GeneralizeParams(method=args.method, source_scale=args.source_scale,
                              target_scale=args.target_scale, svo_mm=args.svo_mm, svo=args.svo,
                              topology=not args.no_topology, drop_small_rings=args.drop_small_rings)
    t0 = time.perf_counter()
    contours = io.read_contours(inp, layer=args.layer, elevation_field=args.elevation_field,
                                mode="lines", log=log, crs=args.crs)
    params = dataclasses.replace(params, metres_per_unit=contours.metres_per_unit)
    source = ContoursSource(contours, mode="lines")
    read = source.report
    for line in read.lines() + [svo_line(params)]:
        log(line)
    tol = tolerance(source)
    origin = source.origin
    layers = source
    z_field = read.field
    table = read_attributes(inp, args.layer)
    multi = bool(len(contours.contour_id)) and len(np.unique(contours.contour_id)) < len(contours.contour_id)
    n = len(layers)

    def progress(done, total, res):
        if done == total or done % max(1, total // 10) == 0:
            log(f"levels {done}/{total}")

    done = []
    with ContoursWriter(out, contours.crs_wkt, table, multi=multi, z=z_field is None) as writer:
        for res in generalize_levels(layers, params, tol, origin=(0.0, 0.0), progress=progress):
            writer.write(res, origin)
            done.append(res.report)
    report = GeneralizeReport(tuple(done), params.radius, params)
    for line in report.lines():
        log(line)
    if contours.reprojected_to:
        log(f"output CRS: {contours.reprojected_to}")
    log(f"wrote {writer.features} features to {out} (layer {LAYER}) in {time.perf_counter() - t0:.1f} s"
        f" ({n} levels)")
    return 0


@dataclasses.dataclass(frozen=True)
class AttributeTable:
    """The input layer's fields by feature id (the ids the reader gives as ``contour_id``)."""

    names: tuple
    columns: tuple
    fids: np.ndarray          # sorted
    order: np.ndarray         # row of each sorted fid

    def rows(self, fids: np.ndarray) -> np.ndarray:
        """Rows of ``fids`` in the columns; -1 where a feature id is unknown."""
        if len(self.fids) == 0:
            return np.full(len(fids), -1, dtype=np.int64)
        k = np.clip(np.searchsorted(self.fids, fids), 0, len(self.fids) - 1)
        return np.where(self.fids[k] == fids, self.order[k], -1)


def read_attributes(path: str, layer: str | None) -> AttributeTable:
    """Every field of the input layer, without geometries (pyogrio), keyed by feature id."""
    import pyogrio.raw
    from .. import io
    from ..io.gdal import short_error

    if layer is None:
        layer = io.list_layers(path)[0]
    try:
        meta, fids, _, columns = pyogrio.raw.read(path, layer=layer, read_geometry=False, return_fids=True)
    except Exception as exc:
        raise InputError(f"{path}: cannot read the fields of layer {layer!r} ({short_error(exc)})") from None
    fids = np.asarray(fids, dtype=np.int64)
    order = np.argsort(fids, kind="stable")
    return AttributeTable(tuple(meta["fields"]), tuple(columns), fids[order], order)


class ContoursWriter:
    """Writes generalized levels as they come to layer ``contours`` of a temporary GeoPackage
    beside ``path``, which replaces ``path`` on a clean exit only (an error or interruption
    removes it and leaves an earlier ``path`` as it was).

    One feature per input feature and level: its generalized parts (rings closed), the input's
    fields; geometry MultiLineString when some input feature has several parts, 3D (Z = the
    level) when the elevation came from the geometry's Z.
    """

    def __init__(self, path: str, crs_wkt: str | None, table: AttributeTable, multi: bool, z: bool):
        self.path = path
        self.crs_wkt = crs_wkt
        self.table = table
        self.multi = multi
        self.z = z
        self.features = 0
        self._tmp = None
        self._folder = os.path.dirname(os.path.abspath(path))

    def __enter__(self):
        if not os.path.isdir(self._folder):
            raise OutputError(f"cannot write {self.path}: the folder {self._folder} does not exist")
        self._tmp = partial_file(self._folder, "terrain-generalize", ".gpkg")
        return self

    def __exit__(self, kind, exc, tb):
        try:
            if kind is None:
                if self.features == 0:
                    self._write_empty()
                os.replace(self._tmp, self.path)
                return False
        except Exception as err:
            self._remove()
            raise self._output_error(err) from err
        self._remove()
        return False

    def _remove(self):
        if self._tmp is None:
            return
        for leftover in (self._tmp, self._tmp + "-journal", self._tmp + "-wal", self._tmp + "-shm"):
            try:
                os.unlink(leftover)
            except FileNotFoundError:
                pass

    def _output_error(self, exc):
        from ..io.output import write_reason
        return OutputError(f"cannot write {self.path}: {write_reason(exc, self._folder)}")

    @property
    def geometry_type(self) -> str:
        return ("MultiLineString" if self.multi else "LineString") + (" Z" if self.z else "")

    def write(self, level, origin) -> None:
        """Append one :class:`~.generalize.GeneralizedLevel` (local coordinates + origin)."""
        import shapely
        m = len(level.closed)
        if m == 0:
            return
        counts = np.diff(level.offsets)
        closed = level.closed
        # rings repeat their first vertex
        idx = np.arange(len(level.xy))
        part = np.repeat(np.arange(m), counts)
        firsts = level.offsets[:-1]
        xy = np.concatenate([level.xy, level.xy[firsts[closed]]]) + np.asarray(origin, dtype=float)
        part = np.concatenate([part, np.flatnonzero(closed)])
        pos = np.concatenate([idx, level.offsets[1:][closed] - 0.5])
        order = np.lexsort((pos, part))
        xy, part = xy[order], part[order]
        coords = np.column_stack([xy, np.full(len(xy), level.elevation)]) if self.z else xy
        lines = shapely.linestrings(coords, indices=part)
        # one feature per input feature (parts in the order of the input)
        fid = np.asarray(level.contour_id, dtype=np.int64)
        by = np.lexsort((np.asarray(level.part_index), fid))
        ufid, feature = np.unique(fid[by], return_inverse=True)
        if self.multi:
            geoms = shapely.multilinestrings(lines[by], indices=feature)
        else:
            geoms = lines[by]
            ufid = fid[by]
        rows = self.table.rows(ufid)
        values = []
        for col in self.table.columns:
            col = np.asarray(col)
            take = col[np.maximum(rows, 0)] if len(col) else np.zeros(len(rows), dtype=col.dtype)
            if (rows < 0).any():
                take = take.astype(object)
                take[rows < 0] = None
            values.append(take)
        wkb = shapely.to_wkb(geoms, output_dimension=3 if self.z else 2)
        self._raw_write(wkb, values, append=self.features > 0)
        self.features += len(geoms)

    def _write_empty(self):
        self._raw_write(np.zeros(0, dtype=object),
                        [np.zeros(0, dtype=np.asarray(c).dtype) for c in self.table.columns], append=False)

    def _raw_write(self, wkb, values, append):
        import pyogrio.raw
        try:
            self._raw_write_unguarded(pyogrio.raw, wkb, values, append)
        except (InputError, MemoryError):
            raise
        except Exception as exc:
            # disk full, file-size limit, a vanished folder: the file system said no
            raise self._output_error(exc) from exc

    def _raw_write_unguarded(self, raw, wkb, values, append):
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*crs.*was not provided")
            raw.write(self._tmp, wkb, values, list(self.table.names), layer=LAYER, driver="GPKG",
                              geometry_type=self.geometry_type, crs=self.crs_wkt, promote_to_multi=self.multi,
                              append=append, dataset_options=None if append else {"VERSION": "1.2"})


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
