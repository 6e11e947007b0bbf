"""File input and output outside QGIS: fiona, pyproj and plain text.

Reading turns a vector file (or an ``x y z`` text file) into :class:`~.model.Contours`, with
every input rule of the README applied: what is skipped is counted and said, what cannot be
used is refused with one line naming the file, field or feature. Writing puts the result into
a GeoPackage through a temporary file that replaces the target only when complete.
"""
from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import re
import tempfile
from typing import Callable

import numpy as np

from ..contours import PartCollector, as_elevation, guess_elevation_field
from ..crs import CrsInfo, is_undefined, utm_epsg  # noqa: F401 (utm_epsg: for callers)
from ..model import Contours, InputError, Result
from . import wkb

LINE_TYPES = {"LineString", "MultiLineString", "Polygon", "MultiPolygon", "LinearRing"}
POINT_TYPES = {"Point", "MultiPoint"}


def is_xyz(path: str) -> bool:
    """Is ``path`` an ``x y z`` text file (points mode) by its name?"""
    return path.lower().endswith((".xyz", ".txt"))


def _fiona():
    try:
        import fiona
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise InputError("reading vector files needs the Python package fiona (pip install fiona)") from exc
    return fiona


def list_layers(path: str):
    fiona = _fiona()
    try:
        return list(fiona.listlayers(path))
    except Exception as exc:
        raise InputError(f"{path}: cannot read as a vector file ({_short(exc)})") from None


def _short(exc: Exception) -> str:
    """The first line of a reading error, without GDAL's open flags and the repeated path."""
    text = str(exc).strip().splitlines()
    if not text:
        return type(exc).__name__
    line = re.sub(r" \(flags=\d+\)", "", text[0])
    # "Failed to open dataset: /path/file.gpkg": the path is already at the start of the message
    return re.sub(r":\s*/\S*$|:\s*[A-Za-z]:\\\S*$", "", line) or line


def _parts_of(geom: dict):
    """Coordinate sequences of a GeoJSON-like geometry, each with its 'ring' flag."""
    gtype = geom.get("type")
    coords = geom.get("coordinates")
    if gtype == "Point":
        return [([coords], False)]
    if gtype == "MultiPoint":
        return [(coords, False)] if len(coords) else []
    if gtype in ("LineString", "LinearRing"):
        return [(coords, gtype == "LinearRing")]
    if gtype == "MultiLineString":
        return [(c, False) for c in coords]
    if gtype == "Polygon":
        return [(c, True) for c in coords]
    if gtype == "MultiPolygon":
        return [(r, True) for poly in coords for r in poly]
    if gtype == "GeometryCollection":
        return [p for g in geom.get("geometries", []) for p in _parts_of(g)]
    return []


def _geom_dict(g):
    """A fiona geometry as a plain dict (type, coordinates or geometries); None if empty."""
    if g is None:
        return None
    gtype = g.type if hasattr(g, "type") else g.get("type")
    if gtype == "GeometryCollection":
        subs = [_geom_dict(x) for x in (g.geometries if hasattr(g, "geometries") else g.get("geometries", []))]
        return {"type": gtype, "geometries": [x for x in subs if x is not None]}
    coords = g.coordinates if hasattr(g, "coordinates") else g.get("coordinates")
    if gtype is None or coords is None:
        return None
    return {"type": gtype, "coordinates": coords}


def _numeric_fields(fields: dict):
    return [f for f, t in fields.items() if str(t).split(":")[0] in ("int", "float", "int32", "int64")]


def _resolve_field(path, fields: dict, name: str) -> str:
    if name in fields:
        return name
    folded = [f for f in fields if f.lower() == name.lower()]
    if len(folded) == 1:
        return folded[0]
    raise InputError(f"{path}: no field {name!r}; numeric fields are: {', '.join(_numeric_fields(fields)) or 'none'}")


def read_contours(path: str, layer: str | None = None, elevation_field: str | None = None,
                  mode: str = "lines", log: Callable[[str], None] | None = None, crs: str | None = None):
    """Read contour lines (lines mode) or elevation points (points mode) from a file.

    Parameters
    ----------
    path : str
        Any vector file fiona reads, or a whitespace-separated ``x y z`` text file (``.xyz``,
        ``.txt``), which is points mode.
    layer : str, optional
        Layer of a multi-layer file.
    elevation_field : str, optional
        Numeric attribute with the elevation; when absent the geometry's Z is used.
    mode : {"lines", "points"}
    log : unused (kept for callers); warnings and notes are in the returned ``report``
    crs : str, optional
        The CRS the coordinates are in (anything pyproj reads: ``EPSG:32633``, WKT, PROJ);
        replaces the file's own CRS, if any. Needed for a CRS-less input in degrees.

    Returns
    -------
    Contours, in a projected CRS (geographic input is reprojected to its UTM zone)

    Raises
    ------
    InputError
        With a one-line message naming the problem.
    """
    if not os.path.exists(path):
        raise InputError(f"{path}: no such file")
    if os.path.isdir(path) and not path.rstrip("/\\").lower().endswith(".gdb"):
        # a folder of shapefiles is a valid fiona source; anything else is not
        if not any(f.lower().endswith(".shp") for f in os.listdir(path)):
            raise InputError(f"{path}: is a folder, not a vector file")
    if not os.access(path, os.R_OK):
        raise InputError(f"{path}: cannot be read (permission denied)")
    if is_xyz(path):
        return read_xyz(path, crs=crs)
    return _read_vector(path, layer, elevation_field, mode, crs)


def crs_info(text: str | None, source: str, given: bool = False) -> CrsInfo | None:
    """A CRS (WKT, ``EPSG:n``, PROJ string) as the :class:`~.crs.CrsInfo` of the CRS plan,
    read with pyproj; None when there is none or it is a GeoPackage "undefined" SRS.

    A CRS given by the user (``given``) that pyproj cannot read is refused; a file's
    unreadable CRS is taken as none (the plan then refuses coordinates that look like degrees).
    """
    if is_undefined(text):
        return None
    from pyproj import CRS
    try:
        crs = CRS.from_user_input(text)
    except Exception as exc:
        if given:
            raise InputError(f"--crs {text!r}: not a CRS pyproj knows ({_short(exc)})") from None
        return None
    if crs.is_geographic:
        return CrsInfo(crs.to_wkt(), crs.name, True, float("nan"), "degree")
    axis = next((a for a in crs.axis_info if a.unit_conversion_factor), None)
    factor = float(axis.unit_conversion_factor) if axis else 1.0
    return CrsInfo(crs.to_wkt(), crs.name, False, factor, axis.unit_name if axis else "metre")


def _reproject(info: CrsInfo):
    """The pyproj transform of the CRS plan: (xy, epsg) -> xy in EPSG:epsg."""
    def transform(xy, epsg):
        from pyproj import CRS, Transformer
        tr = Transformer.from_crs(CRS.from_wkt(info.wkt), CRS.from_epsg(epsg), always_xy=True)
        x, y = tr.transform(xy[:, 0], xy[:, 1])
        return np.column_stack([x, y])
    return transform


def _epsg_wkt(epsg: int) -> str:
    from pyproj import CRS
    return CRS.from_epsg(epsg).to_wkt()


def _finish(collect: PartCollector, file_wkt: str | None, crs: str | None) -> Contours:
    """Apply the CRS plan (the file's CRS, or ``crs`` given by the user) and finish."""
    info = crs_info(crs, collect.source, given=True) if crs else crs_info(file_wkt, collect.source)
    if crs and not is_undefined(file_wkt):
        collect.notes.append(f"note: --crs {crs} replaces the input's own CRS")
    elif not crs and not is_undefined(file_wkt) and info is None:
        collect.notes.append("warning: the input's CRS could not be read; it is taken as having none")
    return collect.finish(info, _reproject(info) if info else None, target_wkt=_epsg_wkt)


class _ReaderErrors(logging.Handler):
    """Collects the errors GDAL reports through fiona's logger while a file is read: GDAL goes
    on after a read error (a truncated ``.dbf`` ends the layer early), the reader must not."""

    def __init__(self):
        super().__init__(logging.ERROR)
        self.messages = []

    def emit(self, record):
        self.messages.append(record.getMessage())

    def __enter__(self):
        logging.getLogger("fiona").addHandler(self)
        return self

    def __exit__(self, *exc):
        logging.getLogger("fiona").removeHandler(self)


@contextlib.contextmanager
def gdal_path(path: str):
    """A name of ``path`` that GDAL can open.

    fiona and pyogrio pass file names to GDAL as UTF-8; a name holding other bytes (decoded
    by Python with ``surrogateescape``) cannot be encoded. Such a file and its sidecar files
    (same stem: ``.shp``, ``.dbf``, ``.shx``, ``.prj``, ``.cpg``, ...) are reached through
    symbolic links with an ASCII name in a temporary folder.
    """
    try:
        path.encode("utf-8")
    except UnicodeEncodeError:
        pass
    else:
        yield path
        return
    raw = os.fsencode(path)
    folder, name = os.path.split(raw)
    stem, ext = os.path.splitext(name)
    with tempfile.TemporaryDirectory(prefix="terrain-skeleton-") as tmp:
        if os.path.isdir(raw):
            link = os.path.join(tmp, "input" + ext.decode("ascii", "replace"))
            os.symlink(os.path.abspath(raw), link)
            yield link
            return
        for entry in os.listdir(folder or b"."):
            s, e = os.path.splitext(entry)
            if s == stem:
                os.symlink(os.path.abspath(os.path.join(folder, entry)),
                           os.path.join(tmp, "input" + e.decode("ascii", "replace")))
        yield os.path.join(tmp, "input" + ext.decode("ascii", "replace"))


def _read_vector(path, layer, elevation_field, mode, crs):
    with gdal_path(path) as name:
        return _read_vector_named(path, name, layer, elevation_field, mode, crs)


@dataclasses.dataclass(frozen=True)
class LayerInfo:
    """What is known of a vector layer before its features are read."""

    name: str               # the GDAL name it is opened by
    layer: str
    fields: dict
    field: str | None       # the elevation field (None: the geometry's Z)
    chosen: bool            # the field was chosen by its name
    crs_wkt: str | None
    geometry: str           # the schema's geometry type ("LineString", "3D MultiPolygon", ...)
    driver: str


def open_layer(path, name, layer, elevation_field) -> LayerInfo:
    """Open ``path`` (named so in messages) through the GDAL name ``name``: the layer, its
    fields, the elevation field, its CRS; refused in one line when any of it is wrong."""
    fiona = _fiona()
    try:
        layers = list(fiona.listlayers(name))
    except Exception as exc:
        raise InputError(f"{path}: cannot read as a vector file ({_short(exc)})") from None
    if not layers:
        raise InputError(f"{path}: contains no vector layer")
    if layer is None:
        if len(layers) > 1:
            raise InputError(f"{path}: has {len(layers)} layers ({', '.join(layers)}); choose one with --layer")
        layer = layers[0]
    elif layer not in layers:
        raise InputError(f"{path}: no layer {layer!r}; layers are: {', '.join(layers)}")
    try:
        src = fiona.open(name, layer=layer)
    except Exception as exc:
        raise InputError(f"{path}: cannot open layer {layer!r} ({_short(exc)})") from None
    with src:
        try:
            fields = dict(src.schema.get("properties", {}))
        except UnicodeDecodeError as exc:
            raise InputError(f"{path}: its field names are not in the encoding it declares ({exc.encoding}); "
                             "fix or remove its .cpg (a shapefile's code page file)") from None
        geometry = str(src.schema.get("geometry", ""))
        field = _resolve_field(path, fields, elevation_field) if elevation_field else None
        chosen = False
        if field is None and not geometry.startswith("3D"):
            field = guess_elevation_field(_numeric_fields(fields))
            chosen = field is not None
        crs_wkt = src.crs_wkt if src.crs_wkt else None
        driver = str(src.driver)
    return LayerInfo(name, layer, fields, field, chosen, crs_wkt, geometry, driver)


def open_fiona(path, info: LayerInfo):
    """The layer of ``info`` opened with fiona (a one-line refusal if it cannot be)."""
    try:
        return _fiona().open(info.name, layer=info.layer)
    except Exception as exc:
        raise InputError(f"{path}: cannot open layer {info.layer!r} ({_short(exc)})") from None


def field_hint(fields: dict) -> str:
    return _field_hint(fields)


def _read_vector_named(path, name, layer, elevation_field, mode, crs):
    """Read ``path`` (named so in messages) through the GDAL name ``name``."""
    info = open_layer(path, name, layer, elevation_field)
    layer, fields, field, chosen, crs_wkt = info.layer, info.fields, info.field, info.chosen, info.crs_wkt
    if any(str(t).startswith("json") for t in fields.values()):
        # a GeoJSON property holding numbers in some features and text in others is typed JSON,
        # and fiona stops on its text values: pyogrio reads only the elevation field, as text
        collect = PartCollector(f"{path}", mode, field, _field_hint(fields), field_chosen=chosen)
        _read_with_pyogrio(path, name, layer, field, mode, collect)
        return _finish(collect, crs_wkt, crs)
    with open_fiona(path, info) as src:
        collect = PartCollector(f"{path}", mode, field, _field_hint(fields), field_chosen=chosen)
        collect_features(path, src, field, mode, collect)
    return _finish(collect, crs_wkt, crs)


class NotStreamable(Exception):
    """Raised by :func:`collect_features`'s ``on_batch`` when a streaming reader meets what it
    cannot re-read by feature id; the caller then reads the whole file."""


def collect_features(path, src, field, mode, collect: PartCollector, batch: int = 0, on_batch=None,
                     collections: bool = True) -> None:
    """Every feature of the open fiona collection ``src`` into ``collect``, with the input
    rules; read errors that GDAL reports are refused.

    ``on_batch(collect)`` (optional) is called whenever ``batch`` vertices or more are pending
    and once at the end, so that a streaming reader can keep what it needs of them and drain
    the collector. ``collections=False``: a geometry collection raises :class:`NotStreamable`
    (its parts are not numbered alike by every reader).
    """
    try:
        expected = len(src)
    except Exception:
        expected = -1
    errors = _ReaderErrors()
    try:
        with errors:
            for feat in src:
                fid = feat.id
                try:
                    fid = int(fid)
                except (TypeError, ValueError):
                    pass
                geom = _geom_dict(feat.geometry)
                if geom is None:
                    collect.skip_feature("features with no geometry")
                    continue
                gtype = geom["type"]
                if gtype == "GeometryCollection" and not collections:
                    raise NotStreamable("geometry collection")
                if gtype in POINT_TYPES and mode == "lines":
                    collect.skip_feature("point features in a line layer")
                    continue
                if gtype not in LINE_TYPES and gtype not in POINT_TYPES and gtype != "GeometryCollection":
                    collect.skip_feature(f"{gtype} features")
                    continue
                z_attr = as_elevation(path, field, fid, feat.properties[field]) if field else None
                collect.add(fid, _parts_of(geom), z_attr)
                if on_batch is not None and collect.pending >= batch:
                    on_batch(collect)
    except (InputError, NotStreamable):
        raise
    except Exception as exc:
        raise InputError(f"{path}: cannot read feature {collect.features + 1} ({_short(exc)})") from None
    # (the header's count alone proves nothing: it includes a shapefile's deleted records)
    collect.refuse_read_errors(errors.messages, expected)
    if on_batch is not None:
        on_batch(collect)


_WKB_NAMES = {1: "Point", 2: "LineString", 3: "Polygon", 4: "MultiPoint", 5: "MultiLineString",
              6: "MultiPolygon", 7: "GeometryCollection"}


def _read_with_pyogrio(path, name, layer, field, mode, collect: PartCollector) -> None:
    """Every feature of ``layer`` into ``collect``, read by pyogrio as WKB (only ``field``)."""
    try:
        import pyogrio.raw
        _, fids, geoms, values = pyogrio.raw.read(name, layer=layer, columns=[field] if field else [],
                                                  return_fids=True)
    except Exception as exc:
        raise InputError(f"{path}: cannot read layer {layer!r} ({_short(exc)})") from None
    zs = values[0].tolist() if field else [None] * len(geoms)
    for fid, g, z in zip(fids.tolist(), geoms, zs):
        if g is None:
            collect.skip_feature("features with no geometry")
            continue
        kind = _WKB_NAMES.get(wkb.geometry_code(g))
        if kind in POINT_TYPES and mode == "lines":
            collect.skip_feature("point features in a line layer")
            continue
        if kind is None:
            collect.skip_feature("curved or other features")
            continue
        z_attr = as_elevation(path, field, fid, z) if field else None
        collect.add(fid, wkb.parse(g), z_attr)


def _field_hint(fields: dict) -> str:
    numeric = _numeric_fields(fields)
    return f"; give --elevation-field ({', '.join(numeric)})" if numeric else "; give --elevation-field"


_SEPARATORS = re.compile(r"\s*[,;]\s*|\s+")


def _xyz_fields(line: str, no: int, path: str) -> list:
    """The x, y, z texts of one line of an ``x y z`` file.

    Values are separated by white space, or by commas or semicolons (``x,y,z``). A line with
    commas that does not split into exactly three values is ambiguous (``502000,00 5000000,00
    100,0`` has decimal commas): it is refused, not guessed.
    """
    if "," in line or ";" in line:
        fields = _SEPARATORS.split(line)
        if len(fields) != 3:
            raise InputError(
                f"{path}: line {no}: {len(fields)} values separated by commas or semicolons in "
                f"{line[:60]!r}; decimal commas are ambiguous: write 'x y z' with decimal points")
        return fields
    fields = line.split()
    if len(fields) < 3:
        raise InputError(f"{path}: line {no}: expected 'x y z', got {line[:60]!r}")
    return fields[:3]


def read_xyz(path: str, log: Callable[[str], None] | None = None, crs: str | None = None):
    """Points of an ``x y z`` text file; blank lines and ``#`` comments pass.

    Values are separated by white space, commas or semicolons (see :func:`_xyz_fields`); a
    malformed or ambiguous line is refused with its line number. A ``.prj`` beside the file
    gives its CRS.
    """
    with open(path, "rb") as fh:
        data = fh.read()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{path}: is not a text file of x y z lines") from None
    rows, numbers = [], []
    for no, line in enumerate(text.splitlines(), start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        rows.append(_xyz_fields(line, no, path))
        numbers.append(no)
    if not rows:
        raise InputError(f"{path}: contains no points")
    try:
        arr = np.asarray(rows, dtype=float)
    except ValueError:
        for no, f in zip(numbers, rows):
            try:
                [float(v) for v in f]
            except ValueError:
                raise InputError(f"{path}: line {no}: not numbers: {' '.join(f)[:60]!r}") from None
        raise
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        raise InputError(f"{path}: line {numbers[int(np.flatnonzero(bad)[0])]}: non-finite value")
    prj = os.path.splitext(path)[0] + ".prj"
    crs_wkt = None
    if os.path.exists(prj):
        with open(prj, encoding="utf-8", errors="replace") as fh:
            crs_wkt = fh.read()
    collect = PartCollector(path, "points", None)
    collect.add(None, [(arr, False)])
    collect.features = len(arr)
    return _finish(collect, crs_wkt, crs)


def read_domain(path: str, crs_wkt: str | None, log: Callable[[str], None] = print):
    """The polygons of a vector file as the data domain (SPEC §15), in the contours' CRS.

    Every Polygon / MultiPolygon feature counts (their union by the even-odd rule of
    :class:`~.graph.Domain`); a file in another CRS than ``crs_wkt`` is reprojected.

    Raises
    ------
    InputError when the file cannot be read or holds no polygon.
    """
    from ..crs import degrees_fit
    from ..skeleton.graph import Domain
    fiona = _fiona()
    if not os.path.exists(path):
        raise InputError(f"{path}: no such file (--domain)")
    layers = list_layers(path)
    rings = []
    try:
        with fiona.open(path, layer=layers[0] if layers else None) as src:
            src_wkt = src.crs_wkt or None
            for feat in src:
                geom = _geom_dict(feat.geometry)
                if geom is None or geom["type"] not in ("Polygon", "MultiPolygon"):
                    continue
                rings.extend(np.asarray(c, dtype=float)[:, :2] for c, _ in _parts_of(geom))
    except InputError:
        raise
    except Exception as exc:
        raise InputError(f"{path}: cannot read the domain ({_short(exc)})") from None
    if not rings:
        raise InputError(f"{path}: the domain file holds no polygon")
    if src_wkt and crs_wkt:
        from pyproj import CRS, Transformer
        a, b = CRS.from_user_input(src_wkt), CRS.from_user_input(crs_wkt)
        if a != b:
            every = np.vstack(rings)
            lo, hi = every.min(axis=0), every.max(axis=0)
            if a.is_geographic and not degrees_fit(lo, hi):
                # as for the contours: a GeoJSON without "crs" is WGS 84 by definition, yet
                # often holds the projected coordinates of the data
                log(f"warning: domain {path}: its CRS ({a.name}) is geographic but its coordinates are "
                    "not degrees; they are taken in the contours' CRS")
            else:
                tr = Transformer.from_crs(a, b, always_xy=True)
                with np.errstate(invalid="ignore", over="ignore"):
                    rings = [np.column_stack(tr.transform(r[:, 0], r[:, 1])) for r in rings]
                if not all(np.isfinite(r).all() for r in rings):
                    raise InputError(f"{path}: the domain cannot be reprojected from {a.name} to the "
                                     "contours' CRS (coordinates outside its area of use)")
                log(f"note: domain {path} reprojected to the contours' CRS")
    domain = Domain.from_rings(rings)
    if domain is None:
        raise InputError(f"{path}: the domain's polygons have no area")
    return domain


# --------------------------------------------------------------------------------------------
# output: the tables and the GeoPackage writer live in :mod:`.output`

from .output import (ARC_FIELDS, CRUST_FIELDS, LAYER_NAMES, NODE_FIELDS,  # noqa: E402,F401
                     SKELETON_FIELDS, SPHERE_FIELDS, GeoPackageWriter, Table, arc_table,
                     branch_table, concat_tables, crust_table, id_bases, node_table, sphere_table,
                     write_tables)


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
