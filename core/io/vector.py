"""Contours from a vector file (fiona; pyogrio for JSON-typed fields), or an ``x y z`` file.

Reading turns a vector file (or an ``x y z`` text file, :mod:`.xyz`) into
:class:`~..model.Contours`, with every input rule of :mod:`..contours` applied: what is skipped
is counted and said, what cannot be used is refused with one line naming the file, field or
feature.
"""
from __future__ import annotations

import dataclasses
import functools
import os
from typing import Any, Callable

import numpy as np

from ..contours import NUMBER_TEXT_FEATURES, PartCollector, as_elevation, holds_numbers, resolve_elevation_field
from ..model import InputError
from . import wkb
from .crs import finish_read
from .fieldtext import SQLITE_DRIVERS, refuse_incomplete, refuse_sqlite_text
from .gdal import ReaderErrors, fiona_module, gdal_path, pyogrio_module, short_error
from .xyz import read_xyz

LINE_TYPES = {"LineString", "MultiLineString", "Polygon", "MultiPolygon", "LinearRing"}
POINT_TYPES = {"Point", "MultiPoint"}


def is_xyz(path: str) -> bool:
    """Is ``path`` an ``x y z`` text file (points mode) by its name?"""
    return path.lower().endswith((".xyz", ".txt"))


def holds_points(path: str, layer: str | None = None) -> bool:
    """Does the vector layer of ``path`` (``layer``, or its only layer) hold points by its
    schema (Point or MultiPoint, with or without Z)? False where that cannot be told (several
    layers and none chosen, a file that cannot be read: the read then says why)."""
    fiona = fiona_module()
    try:
        with gdal_path(path) as name:
            layers = list(fiona.listlayers(name))
            if layer is None and len(layers) != 1:
                return False
            with fiona.open(name, layer=layer or layers[0]) as src:
                geometry = str(src.schema.get("geometry", ""))
    except Exception:
        return False
    return geometry.removeprefix("3D ") in POINT_TYPES


def list_layers(path: str):
    fiona = fiona_module()
    try:
        return list(fiona.listlayers(path))
    except Exception as exc:
        raise InputError(f"{path}: cannot read as a vector file ({short_error(exc)})") from None


def geometry_parts(geom: dict):
    """Coordinate sequences of a GeoJSON-like geometry, each with its 'ring' flag."""
    gtype = geom.get("type")
    coords: Any = geom.get("coordinates")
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
        return [p for g in geom.get("geometries", []) for p in geometry_parts(g)]
    return []


def geometry_dict(g):
    """A fiona geometry as a plain dict (type, coordinates or geometries); None if empty."""
    if g is None:
        return None
    gtype = g.type if hasattr(g, "type") else g.get("type")
    if gtype == "GeometryCollection":
        subs = [geometry_dict(x) for x in (g.geometries if hasattr(g, "geometries") else g.get("geometries", []))]
        return {"type": gtype, "geometries": [x for x in subs if x is not None]}
    coords = g.coordinates if hasattr(g, "coordinates") else g.get("coordinates")
    if gtype is None or coords is None:
        return None
    return {"type": gtype, "coordinates": coords}


def numeric_fields(fields: dict) -> list:
    """The numeric fields of a fiona schema's properties."""
    return [f for f, t in fields.items() if str(t).split(":")[0] in ("int", "float", "int32", "int64")]


def number_text_fields(name: str, layer: str, fields: dict) -> list:
    """The text fields of ``layer`` (opened by the GDAL name ``name``; ``fields`` its fiona
    schema's properties) whose values in its first :data:`NUMBER_TEXT_FEATURES` features all
    read as numbers (:func:`~..contours.holds_numbers`): fields a user can name as the
    elevation field. Empty when they cannot be read (the hint is then left out)."""
    text = [f for f, t in fields.items() if str(t).split(":")[0] == "str"]
    if not text:
        return []
    import warnings
    try:
        import pyogrio.raw
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            meta, _, _, values = pyogrio.raw.read(name, layer=layer, columns=text, read_geometry=False,
                                                  max_features=NUMBER_TEXT_FEATURES)
    except Exception:
        return []
    held = {str(f) for f, col in zip(meta["fields"], values) if holds_numbers(col.tolist())}
    return [f for f in text if f in held]


def number_text_of(info: LayerInfo):
    """:func:`number_text_fields` of the layer of ``info``, as the callable a refusal calls."""
    return functools.partial(number_text_fields, info.name, info.layer, info.fields)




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
    fiona = fiona_module()
    try:
        layers = list(fiona.listlayers(name))
    except Exception as exc:
        raise InputError(f"{path}: cannot read as a vector file ({short_error(exc)})") from None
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
        raise InputError(f"{path}: cannot open layer {layer!r} ({short_error(exc)})") from None
    with src:
        try:
            fields = dict(src.schema.get("properties", {}))
        except UnicodeDecodeError as exc:
            raise InputError(f"{path}: its field names are not in the encoding it declares ({exc.encoding}); "
                             "fix or remove its .cpg (a shapefile's code page file)") from None
        geometry = str(src.schema.get("geometry", ""))
        field, chosen = resolve_elevation_field(path, list(fields), numeric_fields(fields), elevation_field,
                                                geometry.startswith("3D"),
                                                functools.partial(number_text_fields, name, layer, fields))
        crs_wkt = src.crs_wkt if src.crs_wkt else None
        driver = str(src.driver)
    if field is not None and driver in SQLITE_DRIVERS:
        # SQLite keeps text in a REAL column, which GDAL reads as 0.0 without a word
        refuse_sqlite_text(name, layer, field, source=path)
    return LayerInfo(name, layer, fields, field, chosen, crs_wkt, geometry, driver)


def open_fiona(path, info: LayerInfo):
    """The layer of ``info`` opened with fiona (a one-line refusal if it cannot be)."""
    try:
        return fiona_module().open(info.name, layer=info.layer)
    except Exception as exc:
        raise InputError(f"{path}: cannot open layer {info.layer!r} ({short_error(exc)})") from None




def _read_vector_named(path, name, layer, elevation_field, mode, crs):
    """Read ``path`` (named so in messages) through the GDAL name ``name``."""
    info = open_layer(path, name, layer, elevation_field)
    layer, fields, field, chosen, crs_wkt = info.layer, info.fields, info.field, info.chosen, info.crs_wkt
    if any(str(t).startswith("json") for t in fields.values()):
        # a GeoJSON property holding numbers in some features and text in others is typed JSON,
        # and fiona stops on its text values: pyogrio reads only the elevation field, as text
        collect = PartCollector(path, mode, field, numeric_fields(fields), field_chosen=chosen,
                                number_text=number_text_of(info))
        _read_with_pyogrio(path, name, layer, field, mode, collect)
        return finish_read(collect, crs_wkt, crs)
    with open_fiona(path, info) as src:
        collect = PartCollector(path, mode, field, numeric_fields(fields), field_chosen=chosen,
                                number_text=number_text_of(info))
        collect_features(path, src, field, mode, collect)
    return finish_read(collect, crs_wkt, crs)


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
    errors = ReaderErrors()
    try:
        with errors:
            for feat in src:
                fid = feat.id
                try:
                    fid = int(fid)
                except (TypeError, ValueError):
                    pass
                geom = geometry_dict(feat.geometry)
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
                if field and errors.warnings:
                    # (GDAL warns while it reads the feature that fiona then hands out)
                    refuse_incomplete(path, field, fid, errors.take_warnings())
                collect.add(fid, geometry_parts(geom), z_attr)
                if on_batch is not None and collect.pending >= batch:
                    on_batch(collect)
    except (InputError, NotStreamable):
        raise
    except Exception as exc:
        raise InputError(f"{path}: cannot read feature {collect.features + 1} ({short_error(exc)})") from None
    # (the header's count alone proves nothing: it includes a shapefile's deleted records)
    collect.refuse_read_errors(errors.messages, expected)
    if on_batch is not None:
        on_batch(collect)


_WKB_NAMES = {1: "Point", 2: "LineString", 3: "Polygon", 4: "MultiPoint", 5: "MultiLineString",
              6: "MultiPolygon", 7: "GeometryCollection"}


def _read_with_pyogrio(path, name, layer, field, mode, collect: PartCollector) -> None:
    """Every feature of ``layer`` into ``collect``, read by pyogrio as WKB (only ``field``)."""
    try:
        pyogrio = pyogrio_module()
        _, fids, geoms, values = pyogrio.raw.read(name, layer=layer, columns=[field] if field else [],
                                                  return_fids=True)
    except Exception as exc:
        raise InputError(f"{path}: cannot read layer {layer!r} ({short_error(exc)})") from None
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




@dataclasses.dataclass(frozen=True)
class AttributeTable:
    """The input layer's fields by feature id (the ids the reader gives as ``contour_id``).

    ``nulls``: per column the mask of its NULLs, or None (a column of Python objects holds its
    NULLs as None); empty: no masks at all."""

    names: tuple
    columns: tuple
    fids: np.ndarray          # sorted
    order: np.ndarray         # row of each sorted fid
    nulls: tuple = ()

    def rows(self, fids: np.ndarray) -> np.ndarray:
        """Rows of ``fids`` in the columns; -1 where a feature id is unknown."""
        if len(self.fids) == 0:
            return np.full(len(fids), -1, dtype=np.int64)
        k = np.clip(np.searchsorted(self.fids, fids), 0, len(self.fids) - 1)
        return np.where(self.fids[k] == fids, self.order[k], -1)

    def columns_for(self, fids: np.ndarray) -> list:
        """The field values of features ``fids``: per field ``(values, null)``, ``null`` the
        mask of NULLs (a feature id that is unknown is NULL too) or None where there is none;
        a column of objects holds its NULLs as None."""
        rows = self.rows(np.asarray(fids, dtype=np.int64))
        unknown = rows < 0
        values = []
        for k, col in enumerate(self.columns):
            col = np.asarray(col)
            take = col[np.maximum(rows, 0)] if len(col) else np.zeros(len(rows), dtype=col.dtype)
            mask = self.nulls[k] if k < len(self.nulls) else None
            null = mask[np.maximum(rows, 0)] | unknown if mask is not None and len(col) else unknown.copy()
            if take.dtype == object:
                take = take.copy()
                take[null] = None
            values.append((take, null if null.any() else None))
        return values


def read_attributes(path: str, layer: str | None) -> AttributeTable:
    """Every field of the input layer, without geometries (pyogrio), keyed by feature id."""
    pyogrio = pyogrio_module()

    if layer is None:
        layer = list_layers(path)[0]
    try:
        meta, fids, _, columns = pyogrio.raw.read(path, layer=layer, read_geometry=False, return_fids=True)
    except Exception as exc:
        raise InputError(f"{path}: cannot read the fields of layer {layer!r} ({short_error(exc)})") from None
    fids = np.asarray(fids, dtype=np.int64)
    order = np.argsort(fids, kind="stable")
    typed, nulls = [], []
    for col, declared in zip(columns, meta["dtypes"]):
        col, null = _as_declared(col, declared)
        typed.append(col)
        nulls.append(null)
    return AttributeTable(tuple(meta["fields"]), tuple(typed), fids[order], order, tuple(nulls))


def _as_declared(col: np.ndarray, declared) -> tuple:
    """A column in its field's declared type and the mask of its NULLs: pyogrio reads an
    integer or boolean field holding NULLs as floats with NaN, which would be written back as
    Real; a float field's NaN are its NULLs."""
    col = np.asarray(col)
    try:
        want = np.dtype(declared)
    except TypeError:               # a type numpy does not name (datetime with a zone, ...)
        return col, None
    if col.dtype.kind != "f":
        return col, None
    null = np.isnan(col)
    if want.kind in "iub" and col.dtype != want:
        col = np.where(null, 0, col).astype(want)
    return col, null if null.any() else None
