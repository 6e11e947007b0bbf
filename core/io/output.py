"""Output tables and their bulk writers (SPEC §13).

A level's result becomes small column tables (:class:`Table`): 3D world coordinates with
feature offsets and one column per field. The GeoPackage writer here and the QGIS sinks consume
the same tables, so both doors write the same features in the same order. Geometries are
encoded to WKB with numpy in one pass per table (no Python object per vertex or per feature on
the file path).
"""
from __future__ import annotations

import dataclasses
import os
import warnings
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..model import (CLASS_NAMES, LANDFORM_NAMES, NODE_KINDS, Arcs, InputError, LayerResult, OutputError, Result,
                     Spheres)
from ..runsafety import partial_file

SKELETON_FIELDS = ("elevation", "class", "residual_min", "residual_max", "length", "contour_id", "layer",
                   "branch_id", "from_node", "to_node", "landform", "bounded")
ARC_FIELDS = ("z_upper", "z_lower", "length_2d", "length_3d", "upper_branch", "lower_branch",
              "upper_node", "lower_node")
CRUST_FIELDS = ("elevation", "closed", "contour_id")
SPHERE_FIELDS = ("radius", "layer")
NODE_FIELDS = ("node_id", "kind", "elevation", "layer", "degree")
LAYER_NAMES = ("skeleton", "pruned", "arcs", "crust", "spheres", "nodes")
LAYER_FIELDS = {"skeleton": SKELETON_FIELDS, "pruned": SKELETON_FIELDS, "arcs": ARC_FIELDS,
                "crust": CRUST_FIELDS, "spheres": SPHERE_FIELDS, "nodes": NODE_FIELDS}
LAYER_GEOMETRY = {"skeleton": "LineString Z", "pruned": "LineString Z", "arcs": "LineString Z",
                  "crust": "LineString Z", "spheres": "Point Z", "nodes": "Point Z"}
_INT_FIELDS = ("contour_id", "layer", "branch_id", "from_node", "to_node", "bounded", "upper_branch",
               "lower_branch", "upper_node", "lower_node", "node_id", "degree")


@dataclass(frozen=True)
class Column:
    """One field of a table: values and the mask of NULLs (None: no NULL)."""

    name: str
    values: np.ndarray
    null: np.ndarray | None = None


@dataclass(frozen=True)
class Table:
    """Features of one output layer (all of it or one level's share).

    Attributes
    ----------
    name : output layer name (:data:`LAYER_NAMES`)
    coords : (v, 3) float array, world coordinates
    offsets : (f + 1,) int array, feature k has vertices ``offsets[k]:offsets[k+1]``
    columns : tuple of Column, in the layer's field order
    """

    name: str
    coords: np.ndarray
    offsets: np.ndarray
    columns: tuple

    @property
    def geometry_type(self) -> str:
        return LAYER_GEOMETRY[self.name]

    def __len__(self) -> int:
        return len(self.offsets) - 1

    @property
    def ids(self) -> np.ndarray:
        """(v,) the feature of each vertex."""
        return np.repeat(np.arange(len(self)), np.diff(self.offsets))

    def wkb(self):
        """ISO WKB of every feature: ``(data, starts)``, feature k is ``data[starts[k]:starts[k+1]]``."""
        if self.geometry_type == "Point Z":
            return points_z_wkb(self.coords)
        return linestrings_z_wkb(self.coords, self.offsets)


def empty_table(name: str) -> Table:
    dtypes = {"class": object, "closed": bool, "landform": object, "kind": object,
              **dict.fromkeys(_INT_FIELDS, np.int64)}
    cols = tuple(Column(f, np.zeros(0, dtype=dtypes.get(f, float))) for f in LAYER_FIELDS[name])
    return Table(name, np.zeros((0, 3)), np.zeros(1, dtype=np.int64), cols)


def concat_tables(tables) -> Table:
    """One table from several of the same layer, features in order."""
    tables = list(tables)
    if len(tables) == 1:
        return tables[0]
    name = tables[0].name
    counts = np.concatenate([np.diff(t.offsets) for t in tables])
    cols = []
    for k, col in enumerate(tables[0].columns):
        values = np.concatenate([t.columns[k].values for t in tables])
        masks = [t.columns[k].null for t in tables]
        null = None
        if any(m is not None for m in masks):
            null = np.concatenate([m if m is not None else np.zeros(len(t), dtype=bool)
                                   for m, t in zip(masks, tables)])
        cols.append(Column(col.name, values, null))
    return Table(name, np.concatenate([t.coords for t in tables]),
                 np.concatenate([[0], np.cumsum(counts)]).astype(np.int64), tuple(cols))


def _lines3d(coords2d, offsets, z, origin):
    coords2d = np.asarray(coords2d, dtype=float).reshape(-1, 2)
    return np.column_stack([coords2d + origin, np.full(len(coords2d), float(z))])


def id_bases(counts):
    """First id of each level from the per-level counts (ids are unique over the whole run)."""
    counts = np.asarray(list(counts), dtype=np.int64)
    return np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)


def _ids(local, base):
    """Column of global ids from local ids (-1: NULL) plus a base (scalar or per row)."""
    local = np.asarray(local, dtype=np.int64)
    return np.where(local >= 0, local + base, 0).astype(np.int64), local < 0


def branch_table(name: str, level: LayerResult, origin, branch_base: int = 0, node_base: int = 0) -> Table:
    """The ``skeleton`` (kept) or ``pruned`` branches of one level.

    Branch ids: a level's kept branches from ``branch_base`` on, then its pruned ones; node ids
    (``from_node``, ``to_node``) from ``node_base`` on (SPEC §15).
    """
    br = level.kept if name == "skeleton" else level.pruned
    b = len(br)
    first = branch_base + (len(level.kept) if name == "pruned" else 0)
    cid = np.asarray(br.contour_id, dtype=np.int64)
    cols = (Column("elevation", np.full(b, level.elevation)),
            Column("class", np.asarray(CLASS_NAMES, dtype=object)[br.cls.astype(np.int64)]),
            Column("residual_min", np.where(np.isfinite(br.residual_min), br.residual_min, 0.0),
                   ~np.isfinite(br.residual_min)),
            Column("residual_max", np.where(np.isfinite(br.residual_max), br.residual_max, 0.0),
                   ~np.isfinite(br.residual_max)),
            Column("length", np.asarray(br.length, dtype=float)),
            Column("contour_id", np.maximum(cid, 0), cid < 0),
            Column("layer", np.full(b, level.index, dtype=np.int64)),
            Column("branch_id", first + np.arange(b, dtype=np.int64)),
            Column("from_node", *_ids(br.from_node, node_base)),
            Column("to_node", *_ids(br.to_node, node_base)),
            Column("landform", np.asarray(LANDFORM_NAMES, dtype=object)[br.landform.astype(np.int64)]),
            Column("bounded", br.bounded.astype(np.int64)))
    return Table(name, _lines3d(br.coords, br.offsets, level.elevation, origin),
                 np.asarray(br.offsets, dtype=np.int64), cols)


def crust_table(level: LayerResult, origin) -> Table:
    m = len(level.crust_closed)
    cid = np.asarray(level.crust_contour_id, dtype=np.int64)
    cols = (Column("elevation", np.full(m, level.elevation)),
            Column("closed", np.asarray(level.crust_closed, dtype=bool)),
            Column("contour_id", np.maximum(cid, 0), cid < 0))
    return Table("crust", _lines3d(level.crust_coords, level.crust_offsets, level.elevation, origin),
                 np.asarray(level.crust_offsets, dtype=np.int64), cols)


def node_table(level: LayerResult, origin, node_base: int = 0) -> Table:
    """The nodes of one level (SPEC §15), ids from ``node_base`` on."""
    nd = level.nodes
    k = len(nd)
    if k == 0:
        return empty_table("nodes")
    xyz = np.column_stack([np.asarray(nd.xy, dtype=float) + origin, np.full(k, level.elevation)])
    cols = (Column("node_id", node_base + np.arange(k, dtype=np.int64)),
            Column("kind", np.asarray(NODE_KINDS, dtype=object)[nd.kind.astype(np.int64)]),
            Column("elevation", np.full(k, level.elevation)),
            Column("layer", np.full(k, level.index, dtype=np.int64)),
            Column("degree", np.asarray(nd.degree, dtype=np.int64)))
    return Table("nodes", xyz, np.arange(k + 1, dtype=np.int64), cols)


def arc_table(arcs: Arcs, origin, upper_bases=(0, 0), lower_bases=(0, 0)) -> Table:
    """Arcs; ``upper_bases`` and ``lower_bases`` are the (branch, node) id bases of the upper
    and lower level (scalars, or arrays per arc)."""
    k = len(arcs.upper)
    if k == 0:
        return empty_table("arcs")
    up = np.column_stack([arcs.upper + origin, arcs.z_upper])
    lo = np.column_stack([arcs.lower + origin, arcs.z_lower])
    cols = (Column("z_upper", np.asarray(arcs.z_upper, dtype=float)),
            Column("z_lower", np.asarray(arcs.z_lower, dtype=float)),
            Column("length_2d", arcs.length_2d), Column("length_3d", arcs.length_3d),
            Column("upper_branch", *_ids(arcs.upper_branch, upper_bases[0])),
            Column("lower_branch", *_ids(arcs.lower_branch, lower_bases[0])),
            Column("upper_node", *_ids(arcs.upper_node, upper_bases[1])),
            Column("lower_node", *_ids(arcs.lower_node, lower_bases[1])))
    return Table("arcs", np.stack([up, lo], axis=1).reshape(-1, 3),
                 np.arange(0, 2 * k + 1, 2, dtype=np.int64), cols)


def sphere_table(spheres: Spheres, origin) -> Table:
    s = len(spheres.radius)
    if s == 0:
        return empty_table("spheres")
    centre = np.asarray(spheres.centre, dtype=float) + np.append(origin, 0.0)
    cols = (Column("radius", np.asarray(spheres.radius, dtype=float)),
            Column("layer", np.asarray(spheres.layer, dtype=np.int64)))
    return Table("spheres", centre, np.arange(s + 1, dtype=np.int64), cols)


# --------------------------------------------------------------------------------------------
# WKB with numpy

_POINT_Z = np.dtype([("order", "u1"), ("code", "<u4"), ("x", "<f8"), ("y", "<f8"), ("z", "<f8")])


def points_z_wkb(coords: np.ndarray):
    """ISO WKB of Point Z features: ``(data uint8 array, starts (s + 1,))``."""
    coords = np.asarray(coords, dtype=float).reshape(-1, 3)
    rec = np.empty(len(coords), dtype=_POINT_Z)
    rec["order"], rec["code"] = 1, 1001
    rec["x"], rec["y"], rec["z"] = coords.T
    return rec.view(np.uint8), np.arange(len(coords) + 1, dtype=np.int64) * _POINT_Z.itemsize


def linestrings_z_wkb(coords: np.ndarray, offsets: np.ndarray):
    """ISO WKB of LineString Z features: ``(data uint8 array, starts (f + 1,))``.

    Each feature is a 9-byte header (byte order, type 1002, vertex count) followed by its
    vertices; the headers are inserted into the vertex bytes in one ``np.insert``.
    """
    coords = np.ascontiguousarray(coords, dtype="<f8").reshape(-1, 3)
    offsets = np.asarray(offsets, dtype=np.int64)
    counts = np.diff(offsets)
    f = len(counts)
    head = np.empty(f, dtype=np.dtype([("order", "u1"), ("code", "<u4"), ("n", "<u4")]))
    head["order"], head["code"], head["n"] = 1, 1002, counts
    body = coords.view(np.uint8).ravel()
    at = np.repeat(24 * offsets[:-1], 9)
    data = np.insert(body, at, head.view(np.uint8).ravel())
    starts = 24 * offsets + 9 * np.arange(f + 1, dtype=np.int64)
    return data, starts


def wkb_objects(table: Table) -> np.ndarray:
    """The features' WKB as an object array of bytes (for writers that want Python bytes)."""
    data, starts = table.wkb()
    raw = data.tobytes()
    return np.array([raw[a:b] for a, b in zip(starts[:-1].tolist(), starts[1:].tolist())], dtype=object)


# --------------------------------------------------------------------------------------------
# GeoPackage writer

def _pyogrio():
    try:
        import pyogrio
        import pyogrio.raw
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise InputError("writing GeoPackages needs the Python package pyogrio") from exc
    return pyogrio


def _pyarrow():
    """pyarrow when it imports (it needs a numpy it was built for), else None."""
    try:
        import pyarrow
    except Exception:  # ImportError, or a pyarrow built for another numpy
        return None
    return pyarrow


def arrow_array(pa, values: np.ndarray, null: np.ndarray | None = None):
    """One column as an arrow array, built from its numpy buffers.

    ``pa.array`` would import pandas (about 55 MB and half a second) to see whether the values
    are a pandas object. Text columns (the class, landform and kind names) become UTF-8 with
    offsets, booleans a bitmap; ``null`` marks missing values.
    """
    n = len(values)
    validity = None
    if null is not None and np.any(null):
        validity = pa.py_buffer(np.packbits(~np.asarray(null, dtype=bool), bitorder="little"))
    if values.dtype == object:
        text = np.char.encode(np.asarray(values, dtype=str), "utf-8") if n else np.zeros(0, dtype="S1")
        width = max(text.dtype.itemsize, 1)
        raw = np.ascontiguousarray(text).view(np.uint8).reshape(n, text.dtype.itemsize) if n else \
            np.zeros((0, width), dtype=np.uint8)
        lengths = np.char.str_len(text) if n else np.zeros(0, dtype=np.int64)
        data = raw[np.arange(raw.shape[1]) < lengths[:, None]]
        offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int32)
        return pa.Array.from_buffers(pa.string(), n, [validity, pa.py_buffer(offsets), pa.py_buffer(data)])
    if values.dtype == bool:
        return pa.Array.from_buffers(pa.bool_(), n, [validity, pa.py_buffer(np.packbits(values, bitorder="little"))])
    values = np.ascontiguousarray(values)
    return pa.Array.from_buffers(pa.from_numpy_dtype(values.dtype), n, [validity, pa.py_buffer(values)])


class GeoPackageWriter:
    """Streams tables into a GeoPackage, atomically, in bulk appends.

    Tables are buffered per layer and appended in batches of about ``batch`` features (one
    GDAL transaction each), through ``pyogrio.write_arrow`` when pyarrow is available, else
    ``pyogrio.raw.write``. Everything goes to a temporary file beside ``path``; :meth:`close`
    moves it into place, :meth:`abort` (or leaving a ``with`` block by an exception) removes
    it, so an earlier ``path`` stays as it was until the new file is complete.

    Parameters
    ----------
    path : str, the .gpkg to write
    crs_wkt : str or None
    layers : names of the layers to create (each is created even when it stays empty); by
        default those of SPEC §13 but ``spheres``, which comes when spheres are written to it
        (``run_skeleton(..., spheres=True)``), as on the command line
    batch : vertices (or features, when more) per append; one append costs a few tens of
        milliseconds beyond its data, a batch of 50 000 vertices holds about 6 MB (every layer
        has its own: 250 000 made a run of many levels peak 50 MB above one of its largest level)
    spatial_index : build the GeoPackage R-tree of each layer (costs about as much as the
        write itself on millions of features; off by default)
    """

    def __init__(self, path: str, crs_wkt: str | None, layers=None, batch: int = 50_000,
                 spatial_index: bool = False, use_arrow: bool | None = None):
        self._pyogrio = _pyogrio()
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder):
            raise OutputError(f"cannot write {path}: the folder {folder} does not exist")
        if not os.access(folder, os.W_OK):
            raise OutputError(f"cannot write {path}: the folder {folder} is not writable")
        self.path = path
        self._folder = folder
        self.crs_wkt = crs_wkt
        self._grow = layers is None          # spheres join the layers when they come
        self.layers = tuple(n for n in LAYER_NAMES if n != "spheres") if layers is None else tuple(layers)
        self.batch = int(batch)
        self.spatial_index = bool(spatial_index)
        self._arrow = _pyarrow() if use_arrow in (None, True) else None
        if use_arrow and self._arrow is None:
            raise InputError("use_arrow needs the Python package pyarrow")
        self._tmp = None
        try:
            self._tmp = partial_file(folder, "terrain-skeleton", ".gpkg")
        except OSError as exc:
            raise OutputError(f"cannot write {path}: {write_reason(exc, folder)}") from exc
        self._pending = {name: [] for name in self.layers}
        self._pending_n = dict.fromkeys(self.layers, 0)
        self._created = set()
        self.features = dict.fromkeys(self.layers, 0)

    def __enter__(self):
        return self

    def __exit__(self, kind, value, tb):
        if kind is None:
            self.close()
        else:
            self.abort()
        return False

    def write(self, table: Table) -> None:
        """Queue a table's features after those already written to its layer."""
        if table.name not in self._pending:
            if not (self._grow and table.name in LAYER_NAMES):
                return
            self.layers += (table.name,)
            self._pending[table.name], self._pending_n[table.name] = [], 0
            self.features[table.name] = 0
        if len(table) == 0:
            return
        self._pending[table.name].append(table)
        # a batch is counted in vertices and features, whichever fills first
        self._pending_n[table.name] += max(len(table), len(table.coords))
        self.features[table.name] += len(table)
        if self._pending_n[table.name] >= self.batch:
            self._guarded(self._flush, table.name)

    def _guarded(self, fn, *args):
        """Run a write step; a failure of the file system (full disk, file-size limit, vanished
        folder; OSError or GDAL's error through pyogrio) removes the temporary file and becomes
        one :class:`OutputError` line."""
        try:
            return fn(*args)
        except BaseException as exc:
            self.abort()
            if isinstance(exc, Exception) and not isinstance(exc, (InputError, MemoryError)):
                raise OutputError(f"cannot write {self.path}: {write_reason(exc, self._folder)}") from exc
            raise

    def _flush(self, name: str) -> None:
        tables = self._pending[name]
        if not tables and name in self._created:
            return
        table = concat_tables(tables) if tables else empty_table(name)
        self._pending[name] = []
        self._pending_n[name] = 0
        append = name in self._created
        options = {"SPATIAL_INDEX": "YES" if self.spatial_index else "NO"}
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*crs.*was not provided")
            if self._arrow is not None:
                self._write_arrow(table, append, options)
            else:
                self._write_raw(table, append, options)
        self._created.add(name)

    def _write_raw(self, table: Table, append: bool, options) -> None:
        cols = table.columns
        self._pyogrio.raw.write(
            self._tmp, wkb_objects(table), [c.values for c in cols], [c.name for c in cols],
            field_mask=[c.null for c in cols], layer=table.name, driver="GPKG",
            geometry_type=table.geometry_type, crs=self.crs_wkt, promote_to_multi=False,
            append=append, layer_options=None if append else options,
            dataset_options=None if (append or self._created) else {"VERSION": "1.2"})

    def _write_arrow(self, table: Table, append: bool, options) -> None:
        pa = self._arrow
        data, starts = table.wkb()
        n = len(table)
        geom = pa.Array.from_buffers(pa.large_binary(), n, [None, pa.py_buffer(starts.astype(np.int64)),
                                                           pa.py_buffer(data)])
        arrays, fields = [geom], [pa.field("geometry", pa.large_binary(),
                                           metadata={"ARROW:extension:name": "geoarrow.wkb"})]
        for c in table.columns:
            arr = arrow_array(pa, c.values, c.null)
            arrays.append(arr)
            fields.append(pa.field(c.name, arr.type))
        batch = pa.RecordBatch.from_arrays(arrays, schema=pa.schema(fields))
        self._pyogrio.write_arrow(
            batch, self._tmp, layer=table.name, driver="GPKG", geometry_name="geometry",
            geometry_type=table.geometry_type, crs=self.crs_wkt, append=append,
            layer_options=None if append else options,
            dataset_options=None if (append or self._created) else {"VERSION": "1.2"})

    def close(self) -> None:
        """Write what is buffered, create the empty layers, and move the file into place."""
        def finish():
            for name in self.layers:
                self._flush(name)
            os.replace(self._tmp, self.path)
        self._guarded(finish)

    def abort(self) -> None:
        """Remove the temporary file (an earlier ``path`` stays as it was)."""
        if self._tmp is None:
            return
        for leftover in (self._tmp, self._tmp + "-journal", self._tmp + "-wal", self._tmp + "-shm"):
            try:
                os.unlink(leftover)
            except FileNotFoundError:
                pass


def write_reason(exc: BaseException, folder: str) -> str:
    """One line for why a write failed, naming a full disk or a file-size limit when it is one
    (GDAL often reports only "Failed to commit transaction")."""
    import errno
    if isinstance(exc, OSError) and exc.strerror:
        if exc.errno in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT):
            return exc.strerror
        reason = exc.strerror
    else:
        text = str(exc).strip().splitlines()
        reason = text[0] if text else type(exc).__name__
    hints = []
    try:
        import resource
        soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
        if soft != resource.RLIM_INFINITY:
            hints.append(f"file-size limit {soft} bytes")
    except (ImportError, ValueError, OSError):  # pragma: no cover - not POSIX
        pass
    try:
        st = os.statvfs(folder)
        if st.f_bavail * st.f_frsize < 16 * 2 ** 20:
            hints.append(f"{st.f_bavail * st.f_frsize // 1024} KiB free on the disk")
    except (AttributeError, OSError):  # pragma: no cover
        pass
    return reason + (f" ({', '.join(hints)})" if hints else "")


def write_tables(tables, path: str, crs_wkt: str | None, layers=LAYER_NAMES, **options) -> None:
    """Write whole tables (one per layer) to a GeoPackage, atomically."""
    with GeoPackageWriter(path, crs_wkt, layers, **options) as writer:
        for table in tables:
            writer.write(table)


def result_tables(result: Result, spheres: bool = True) -> list:
    """The output layers of a whole :class:`Result` as :class:`~.output.Table` s, one per layer."""
    origin = np.asarray(result.origin, dtype=float)
    bb = id_bases(len(lay.kept) + len(lay.pruned) for lay in result.layers)
    nb = id_bases(len(lay.nodes) for lay in result.layers)
    out = [concat_tables([branch_table(name, lay, origin, bb[i], nb[i]) for i, lay in enumerate(result.layers)])
           for name in ("skeleton", "pruned")]
    up = np.asarray(result.arcs.upper_layer, dtype=np.int64)
    lo = np.maximum(up - 1, 0)
    out.append(arc_table(result.arcs, origin, (bb[up], nb[up]), (bb[lo], nb[lo])))
    out.append(concat_tables([crust_table(lay, origin) for lay in result.layers]))
    if spheres:
        out.append(sphere_table(result.spheres, origin))
    out.append(concat_tables([node_table(lay, origin, nb[i]) for i, lay in enumerate(result.layers)]))
    return out


def output_tables(result: Result):
    """The five output layers of SPEC §13 as columns: {name: (geometry type, coords, ids, fields)}.

    ``coords`` are 3D world coordinates and ``ids`` the feature of each vertex (points: one
    vertex each); ``fields`` maps a field name to ``(values, null_mask or None)``.
    """
    return {t.name: (t.geometry_type, t.coords, t.ids, {c.name: (c.values, c.null) for c in t.columns})
            for t in result_tables(result)}


def write_geopackage(result: Result, path: str, crs_wkt: str | None, spheres: bool = True,
                     **options) -> None:
    """Write the output layers of SPEC §13 of a whole :class:`Result` to a GeoPackage, atomically.

    Everything goes to a temporary file beside ``path`` first; only a complete file replaces
    ``path`` (an existing file there is overwritten). On any failure or interruption the
    temporary file is removed and an earlier ``path`` is left as it was.
    """
    layers = LAYER_NAMES if spheres else tuple(n for n in LAYER_NAMES if n != "spheres")
    write_tables(result_tables(result, spheres), path, crs_wkt, layers, **options)
