"""File input and output outside QGIS: fiona, pyproj and plain text.

Reading turns a vector file (or an ``x y z`` text file) into :class:`~.model.Contours`, with
every input rule of the README applied: what is skipped is counted and said, what cannot be
used is refused with one line naming the file, field or feature. Writing puts the result into
a GeoPackage through a temporary file that replaces the target only when complete.
"""
from __future__ import annotations

import dataclasses
import math
import os
from typing import Callable

import numpy as np

from .contours import PartCollector, as_elevation, guess_elevation_field
from .model import Contours, InputError, Result
from .report import ReadReport

LINE_TYPES = {"LineString", "MultiLineString", "Polygon", "MultiPolygon", "LinearRing"}
POINT_TYPES = {"Point", "MultiPoint"}


def is_xyz(path: str) -> bool:
    """Is ``path`` an ``x y z`` text file (points mode) by its name?"""
    return path.lower().endswith((".xyz", ".txt"))


def utm_epsg(lon: float, lat: float) -> int:
    """EPSG code of the WGS 84 UTM zone containing (lon, lat)."""
    zone = int(math.floor((lon + 180.0) / 6.0)) % 60 + 1
    return (32600 if lat >= 0 else 32700) + zone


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
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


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
                  mode: str = "lines", log: Callable[[str], None] = print):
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
    log : callable taking one line of text for warnings and notes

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
    if os.path.isdir(path) and not path.lower().endswith((".gdb",)):
        # a folder of shapefiles is a valid fiona source; anything else is not
        if not any(f.lower().endswith(".shp") for f in os.listdir(path)):
            raise InputError(f"{path}: is a folder, not a vector file")
    if not os.access(path, os.R_OK):
        raise InputError(f"{path}: cannot be read (permission denied)")
    if is_xyz(path):
        return read_xyz(path, log=log)
    return _read_vector(path, layer, elevation_field, mode, log)


def _read_vector(path, layer, elevation_field, mode, log):
    fiona = _fiona()
    layers = list_layers(path)
    if not layers:
        raise InputError(f"{path}: contains no vector layer")
    if layer is None:
        if len(layers) > 1:
            raise InputError(f"{path}: has {len(layers)} layers ({', '.join(layers)}); choose one with --layer")
        layer = layers[0]
    elif layer not in layers:
        raise InputError(f"{path}: no layer {layer!r}; layers are: {', '.join(layers)}")
    try:
        src = fiona.open(path, layer=layer)
    except Exception as exc:
        raise InputError(f"{path}: cannot open layer {layer!r} ({_short(exc)})") from None
    with src:
        fields = dict(src.schema.get("properties", {}))
        field = _resolve_field(path, fields, elevation_field) if elevation_field else None
        chosen = False
        if field is None and not str(src.schema.get("geometry", "")).startswith("3D"):
            field = guess_elevation_field(_numeric_fields(fields))
            chosen = field is not None
        crs_wkt = src.crs_wkt if src.crs_wkt else None
        collect = PartCollector(f"{path}", mode, field, _field_hint(fields), field_chosen=chosen)
        try:
            for feat in src:
                fid = feat.id
                try:
                    fid = int(fid)
                except (TypeError, ValueError):
                    pass
                geom = _geom_dict(feat.geometry)
                if geom is None:
                    collect.skip("features with no geometry")
                    continue
                gtype = geom["type"]
                if gtype in POINT_TYPES and mode == "lines":
                    collect.skip(f"{gtype} features in a line layer")
                    continue
                if gtype not in LINE_TYPES and gtype not in POINT_TYPES and gtype != "GeometryCollection":
                    collect.skip(f"{gtype} features")
                    continue
                z_attr = as_elevation(path, field, fid, feat.properties[field]) if field else None
                collect.add(fid, _parts_of(geom), z_attr)
        except InputError:
            raise
        except Exception as exc:
            raise InputError(f"{path}: cannot read feature {collect.features + 1} ({_short(exc)})") from None
    return to_projected(collect.finish(crs_wkt), log)


def _field_hint(fields: dict) -> str:
    numeric = _numeric_fields(fields)
    return f"; give --elevation-field ({', '.join(numeric)})" if numeric else "; give --elevation-field"


def read_xyz(path: str, log: Callable[[str], None] = print):
    """Points of a whitespace-separated ``x y z`` text file; blank lines and ``#`` comments pass.

    A malformed line is refused with its line number.
    """
    rows = []
    with open(path, "rb") as fh:
        data = fh.read()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{path}: is not a text file of x y z lines") from None
    lines = text.splitlines()
    for no, line in enumerate(lines, start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        fields = line.replace(",", " ").split()
        if len(fields) < 3:
            raise InputError(f"{path}: line {no}: expected 'x y z', got {line[:60]!r}")
        rows.append(fields[:3])
    if not rows:
        raise InputError(f"{path}: contains no points")
    try:
        arr = np.asarray(rows, dtype=float)
    except ValueError:
        for no, line in enumerate(lines, start=1):
            f = line.split("#", 1)[0].replace(",", " ").split()[:3]
            try:
                [float(v) for v in f]
            except ValueError:
                raise InputError(f"{path}: line {no}: not numbers: {line.strip()[:60]!r}") from None
        raise
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        raise InputError(f"{path}: line {_line_of(lines, int(np.flatnonzero(bad)[0]))}: non-finite value")
    n = len(arr)
    prj = os.path.splitext(path)[0] + ".prj"
    crs_wkt = open(prj).read() if os.path.exists(prj) else None
    contours = Contours(arr[:, :2].copy(), np.arange(n + 1, dtype=np.int64), np.zeros(n, dtype=bool),
                        arr[:, 2].copy(), np.full(n, -1, dtype=np.int64), np.zeros(n, dtype=np.int64),
                        crs_wkt, path, report=ReadReport(source=path, features=n, parts=n, vertices=n,
                                                         mode="points"))
    return to_projected(contours, log)


def _line_of(lines, k):
    seen = -1
    for no, line in enumerate(lines, start=1):
        if line.split("#", 1)[0].strip():
            seen += 1
            if seen == k:
                return no
    return k + 1


def to_projected(c: Contours, log: Callable[[str], None] = print) -> Contours:
    """Reproject geographic contours to the UTM zone of their centre (SPEC §1)."""
    if c.crs_wkt is None:
        lo, hi = c.xy.min(axis=0), c.xy.max(axis=0)
        if lo[0] >= -180 and hi[0] <= 180 and lo[1] >= -90 and hi[1] <= 90 and (hi - lo).max() < 10:
            log("warning: the input has no CRS and its coordinates look like degrees; "
                "they are taken as metres")
        else:
            log("note: the input has no CRS; coordinates are taken as metres")
        return c
    from pyproj import CRS, Transformer
    try:
        crs = CRS.from_wkt(c.crs_wkt) if not c.crs_wkt.startswith("EPSG:") else CRS.from_user_input(c.crs_wkt)
    except Exception:
        log("warning: the input's CRS could not be parsed; coordinates are taken as metres")
        return c
    if not crs.is_geographic:
        axis = crs.axis_info[0] if crs.axis_info else None
        factor = float(axis.unit_conversion_factor) if axis and axis.unit_conversion_factor else 1.0
        if abs(factor - 1.0) > 1e-12:
            log(f"note: the CRS's unit is {axis.unit_name} ({factor:g} m); the smallest visible "
                f"object is converted to it, --threshold is in it")
        return dataclasses.replace(c, metres_per_unit=factor)
    lo, hi = c.xy.min(axis=0), c.xy.max(axis=0)
    if lo[0] < -360 or hi[0] > 360 or lo[1] < -90 or hi[1] > 90:
        # a GeoJSON without a "crs" member is WGS 84 by definition, yet often holds metres
        log(f"warning: the CRS ({crs.name}) is geographic but the coordinates are not degrees "
            f"(x {lo[0]:.6g} to {hi[0]:.6g}, y {lo[1]:.6g} to {hi[1]:.6g}); they are taken as metres "
            "and the output has no CRS")
        return dataclasses.replace(c, crs_wkt=None)
    geo = crs.geodetic_crs or crs
    to_lonlat = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    lon, lat = to_lonlat.transform(*(0.5 * (c.xy.min(axis=0) + c.xy.max(axis=0))))
    epsg = utm_epsg(lon, lat)
    dst = CRS.from_epsg(epsg)
    tr = Transformer.from_crs(crs, dst, always_xy=True)
    x, y = tr.transform(c.xy[:, 0], c.xy[:, 1])
    xy = np.column_stack([x, y])
    if not np.isfinite(xy).all():
        raise InputError(f"{c.source}: coordinates outside the valid range of {geo.name}")
    width = float(np.ptp(c.xy[:, 0]))
    log(f"note: geographic input ({crs.name}) reprojected to {dst.name} (EPSG:{epsg})"
        + (f"; it spans {width:.1f} degrees of longitude, expect distortion" if width > 6 else ""))
    return Contours(xy, c.offsets, c.closed, c.elevation, c.contour_id, c.part_index,
                    dst.to_wkt(), c.source, reprojected_to=f"EPSG:{epsg}")


# --------------------------------------------------------------------------------------------
# output: the tables and the GeoPackage writer live in :mod:`.output`

from .output import (ARC_FIELDS, CRUST_FIELDS, LAYER_NAMES, SKELETON_FIELDS,  # noqa: E402,F401
                     SPHERE_FIELDS, GeoPackageWriter, Table, arc_table, branch_table,
                     concat_tables, crust_table, sphere_table, write_tables)


def result_tables(result: Result, spheres: bool = True) -> list:
    """The output layers of a whole :class:`Result` as :class:`~.output.Table` s, one per layer."""
    origin = np.asarray(result.origin, dtype=float)
    out = [concat_tables([branch_table(name, lay, origin) for lay in result.layers])
           for name in ("skeleton", "pruned")]
    out.append(arc_table(result.arcs, origin))
    out.append(concat_tables([crust_table(lay, origin) for lay in result.layers]))
    if spheres:
        out.append(sphere_table(result.spheres, origin))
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
