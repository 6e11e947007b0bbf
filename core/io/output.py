"""The GeoPackage writer of the output tables (:mod:`.tables`, SPEC §13), for every product's
vector output: bulk appends to a file that replaces its target only when complete."""
from __future__ import annotations

import contextlib
import os
import warnings
from typing import Any

import numpy as np

from ..model import InputError, Result
from .atomic import AtomicFile
from .tables import (
    LAYER_NAMES,
    STRUCTURE_LAYERS,
    Table,
    arc_table,
    branch_table,
    concat_tables,
    crust_table,
    empty_table,
    id_bases,
    node_table,
    sphere_table,
    wkb_objects,
)


def _pyogrio():
    from .gdal import pyogrio_module
    try:
        return pyogrio_module()
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise InputError("writing GeoPackages needs the Python package pyogrio") from exc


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


def arrow_batch(pa, table: Table):
    """A table as one arrow record batch: its WKB (as ``geoarrow.wkb``), then its fields."""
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
    return pa.RecordBatch.from_arrays(arrays, schema=pa.schema(fields))


class GeoPackageWriter:
    """Streams tables into a GeoPackage, atomically, in bulk appends.

    Tables are buffered per layer and appended in batches of about ``batch`` features (one
    GDAL transaction each), through ``pyogrio.write_arrow`` when pyarrow is available, else
    ``pyogrio.raw.write``. Everything goes to a temporary file beside ``path``; :meth:`close`
    moves it into place, :meth:`abort` (or leaving a ``with`` block by an exception) removes
    it, so an earlier ``path`` stays as it was until the new file is complete.

    With a spatial index (and pyarrow) the batches of each layer go to a :class:`_Spool`
    instead, and :meth:`close` writes every layer in one call, in the order the appends would
    have created them: GDAL then builds the R-tree once from the whole layer, where each
    append to an indexed layer would update it feature by feature through SQLite's triggers
    (3.1–3.8 times the unindexed write on Jacksboro 20 m, now 1.4–1.6 times; docs/performance.md).

    Parameters
    ----------
    path : str, the .gpkg to write
    crs_wkt : str or None
    layers : names of the layers to create (each is created even when it stays empty); by
        default those of SPEC §13 but ``spheres``, ``valleys`` and ``ridges``, which come when
        they are written to (``run_skeleton(..., spheres=True)``, the structure lines), as on
        the command line
    batch : vertices (or features, when more) per append; one append costs a few tens of
        milliseconds beyond its data, a batch of 50 000 vertices holds about 6 MB (every layer
        has its own: 250 000 made a run of many levels peak 50 MB above one of its largest level)
    spatial_index : build the GeoPackage R-tree of each layer (off by default); with pyarrow
        the layers are spooled beside the file and written at :meth:`close`
    use_arrow : write through pyarrow (None: when it imports); False for fields of any type
        (text with NULLs, dates: a layer with the input's fields)
    templates : {layer: Table} the fields and geometry type of layers that are not SPEC §13's
        (created from them when they stay empty)
    prog : the command writing, in the temporary file's name
    """

    def __init__(self, path: str, crs_wkt: str | None, layers=None, batch: int = 50_000,
                 spatial_index: bool = False, use_arrow: bool | None = None,
                 templates: dict | None = None, prog: str = "terrain-skeleton"):
        self._pyogrio = _pyogrio()
        self.path = path
        self.crs_wkt = crs_wkt
        self._grow = layers is None          # spheres join the layers when they come
        self.layers = tuple(n for n in LAYER_NAMES if n not in ("spheres",) + STRUCTURE_LAYERS) \
            if layers is None else tuple(layers)
        self.batch = int(batch)
        self.spatial_index = bool(spatial_index)
        self._arrow = _pyarrow() if use_arrow in (None, True) else None
        if use_arrow and self._arrow is None:
            raise InputError("use_arrow needs the Python package pyarrow")
        self._file = AtomicFile(path, prog, ".gpkg")
        self._prog = prog
        self._tmp = self._file.tmp
        self._templates = dict(templates or {})
        self._pending: dict[str, list] = {name: [] for name in self.layers}
        self._pending_n = dict.fromkeys(self.layers, 0)
        self._created: list[str] = []           # the layers in the order they were created
        self._spools: dict[str, _Spool] = {}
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
                raise self._file.failure(exc) from exc
            raise

    def _flush(self, name: str) -> None:
        tables = self._pending[name]
        if not tables and name in self._created:
            return
        if tables:
            table = concat_tables(tables)
        else:
            table = self._templates[name].empty() if name in self._templates else empty_table(name)
        self._pending[name] = []
        self._pending_n[name] = 0
        append = name in self._created
        if self._arrow is not None and self.spatial_index:
            if name not in self._spools:
                self._spools[name] = _Spool(self._arrow, self._tmp, self._prog, name, table.geometry_type)
            self._spools[name].add(arrow_batch(self._arrow, table))
        else:
            self._write(table, table.name, append, new_file=not self._created)
        if not append:
            self._created.append(name)

    def _write(self, data, name: str, append: bool, geometry_type: str | None = None,
               new_file: bool = False) -> None:
        """Append ``data`` (a :class:`Table`, or an arrow record batch reader of one layer) to
        layer ``name``, creating it when ``append`` is False (and the file: ``new_file``)."""
        options = None if append else {"SPATIAL_INDEX": "YES" if self.spatial_index else "NO"}
        dataset = {"VERSION": "1.2"} if new_file else None
        with warnings.catch_warnings(), _unsynced(self._pyogrio):
            warnings.filterwarnings("ignore", message=".*crs.*was not provided")
            if isinstance(data, Table) and self._arrow is None:
                cols = data.columns
                self._pyogrio.raw.write(
                    self._tmp, wkb_objects(data), [c.values for c in cols], [c.name for c in cols],
                    field_mask=[c.null for c in cols], layer=name, driver="GPKG",
                    geometry_type=data.geometry_type, crs=self.crs_wkt, promote_to_multi=False,
                    append=append, layer_options=options, dataset_options=dataset)
                return
            if isinstance(data, Table):
                data, geometry_type = arrow_batch(self._arrow, data), data.geometry_type
            self._pyogrio.write_arrow(
                data, self._tmp, layer=name, driver="GPKG", geometry_name="geometry",
                geometry_type=geometry_type, crs=self.crs_wkt, append=append,
                layer_options=options, dataset_options=dataset)

    def close(self) -> None:
        """Write what is buffered (the spooled layers whole), create the empty layers, and move
        the file into place."""
        def finish():
            for name in self.layers:
                self._flush(name)
            for k, name in enumerate(self._created):   # spooled layers, in their order of creation
                spool = self._spools.pop(name, None)
                if spool is not None:
                    self._write(spool.reader(), name, False, spool.geometry_type, new_file=k == 0)
                    spool.remove()
            # the appends did not wait for the disk (_unsynced): the file is on it once, here
            fd = os.open(self._tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
            self._file.commit()
        self._guarded(finish)

    def abort(self) -> None:
        """Remove the temporary file and the spools (an earlier ``path`` stays as it was)."""
        for spool in self._spools.values():
            spool.remove()
        self._spools.clear()
        self._file.discard()


class _Spool:
    """One layer's record batches in an arrow IPC stream file beside the GeoPackage being
    written (a hidden file of :func:`~.atomic.partial_file`'s kind), read back as one stream."""

    def __init__(self, pa, beside: str, prog: str, name: str, geometry_type: str):
        from .atomic import partial_file
        self._pa, self.geometry_type = pa, geometry_type
        self.path = partial_file(os.path.dirname(os.path.abspath(beside)), prog, f".{name}.arrows")
        self._sink: Any = pa.OSFile(self.path, "wb")
        self._stream: Any = None
        self._schema: Any = None
        self._source: Any = None

    def add(self, batch) -> None:
        if self._stream is None:
            self._schema = batch.schema
            self._stream = self._pa.ipc.new_stream(self._sink, batch.schema)
        elif not batch.schema.equals(self._schema):      # the layer's fields have the first batch's types
            self._stream.write_table(self._pa.Table.from_batches([batch]).cast(self._schema))
            return
        self._stream.write_batch(batch)

    def reader(self):
        """The batches written, as an arrow record batch reader (read one batch at a time: a
        memory map would count the whole spool in the process's resident memory)."""
        self._stream.close()
        self._sink.close()
        self._source = self._pa.OSFile(self.path, "rb")
        return self._pa.ipc.open_stream(self._source)

    def remove(self) -> None:
        for handle in (self._stream, self._sink, self._source):
            if handle is not None:
                with contextlib.suppress(Exception):
                    handle.close()
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)


@contextlib.contextmanager
def _unsynced(pyogrio):
    """SQLite's appends without waiting for the disk (``OGR_SQLITE_SYNCHRONOUS=OFF``) for one
    write call, the option as it was afterwards: each append is a transaction, and a sync per
    transaction is a large share of the write (docs/performance.md). The file is a temporary
    one that a failure removes; :meth:`GeoPackageWriter.close` syncs it once before moving it
    into place."""
    name = "OGR_SQLITE_SYNCHRONOUS"
    try:
        before = pyogrio.get_gdal_config_option(name)
        pyogrio.set_gdal_config_options({name: "OFF"})
    except AttributeError:                  # a pyogrio without config options: synced appends
        yield
        return
    try:
        yield
    finally:
        pyogrio.set_gdal_config_options({name: before})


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


def write_geopackage(result: Result, path: str, crs_wkt: str | None, spheres: bool = True,
                     **options) -> None:
    """Write the output layers of SPEC §13 of a whole :class:`Result` to a GeoPackage, atomically.

    Everything goes to a temporary file beside ``path`` first; only a complete file replaces
    ``path`` (an existing file there is overwritten). On any failure or interruption the
    temporary file is removed and an earlier ``path`` is left as it was.
    """
    layers = tuple(n for n in LAYER_NAMES if n not in STRUCTURE_LAYERS and (spheres or n != "spheres"))
    write_tables(result_tables(result, spheres), path, crs_wkt, layers, **options)
