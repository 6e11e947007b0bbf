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
import tempfile
import warnings
from typing import Callable

import numpy as np

from .contours import PartCollector, as_elevation, guess_elevation_field
from .model import CLASS_NAMES, Contours, InputError, OutputError, Result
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
# output

SKELETON_FIELDS = ("elevation", "class", "residual_min", "residual_max", "length", "contour_id", "layer")
ARC_FIELDS = ("z_upper", "z_lower", "length_2d", "length_3d")
CRUST_FIELDS = ("elevation", "closed", "contour_id")
SPHERE_FIELDS = ("radius", "layer")
LAYER_NAMES = ("skeleton", "pruned", "arcs", "crust", "spheres")


def _lines3d(coords2d, offsets, z):
    """(v, 3) vertices and (v,) line ids of polylines ``coords2d[offsets[k]:offsets[k+1]]`` at height z[k]."""
    counts = np.diff(offsets)
    ids = np.repeat(np.arange(len(counts)), counts)
    return np.column_stack([coords2d, np.asarray(z, dtype=float)[ids]]), ids


def output_tables(result: Result):
    """The five output layers of SPEC §13 as columns: {name: (geometry type, coords, ids, fields)}.

    ``coords`` are 3D world coordinates and ``ids`` the feature of each vertex (points: one
    vertex each); ``fields`` maps a field name to ``(values, null_mask or None)``. Used by the
    GeoPackage writer here and by the QGIS sinks, so both doors write the same features.
    """
    origin = np.append(result.origin, 0.0)
    tables = {}
    for name, which in (("skeleton", "kept"), ("pruned", "pruned")):
        parts = [(lay, getattr(lay, which)) for lay in result.layers]
        coords, ids, cols = [], [], {f: [] for f in SKELETON_FIELDS}
        base = 0
        for lay, br in parts:
            c, i = _lines3d(br.coords, br.offsets, np.full(len(br), lay.elevation))
            coords.append(c + origin)
            ids.append(i + base)
            base += len(br)
            cols["elevation"].append(np.full(len(br), lay.elevation))
            cols["class"].append(np.asarray(CLASS_NAMES, dtype=object)[br.cls.astype(np.int64)])
            cols["residual_min"].append(br.residual_min)
            cols["residual_max"].append(br.residual_max)
            cols["length"].append(br.length)
            cols["contour_id"].append(br.contour_id)
            cols["layer"].append(np.full(len(br), lay.index, dtype=np.int64))
        fields = {f: np.concatenate(v) if v else np.zeros(0) for f, v in cols.items()}
        out = {}
        for f, v in fields.items():
            if f in ("residual_min", "residual_max"):
                out[f] = (np.where(np.isfinite(v), v, 0.0), ~np.isfinite(v))
            elif f == "contour_id":
                out[f] = (np.maximum(v, 0).astype(np.int64), v < 0)
            elif f == "class":
                out[f] = (v.astype(object), None)
            else:
                out[f] = (v, None)
        tables[name] = ("LineString Z", np.concatenate(coords) if coords else np.zeros((0, 3)),
                        np.concatenate(ids) if ids else np.zeros(0, dtype=np.int64), out)
    a = result.arcs
    k = len(a.upper)
    up = np.column_stack([a.upper + result.origin, a.z_upper]) if k else np.zeros((0, 3))
    lo = np.column_stack([a.lower + result.origin, a.z_lower]) if k else np.zeros((0, 3))
    coords = np.stack([up, lo], axis=1).reshape(-1, 3)
    tables["arcs"] = ("LineString Z", coords, np.repeat(np.arange(k), 2),
                      {"z_upper": (a.z_upper, None), "z_lower": (a.z_lower, None),
                       "length_2d": (a.length_2d, None), "length_3d": (a.length_3d, None)})
    coords, ids, el, cl, cid = [], [], [], [], []
    base = 0
    for lay in result.layers:
        m = len(lay.crust_closed)
        c, i = _lines3d(lay.crust_coords, lay.crust_offsets, np.full(m, lay.elevation))
        coords.append(c + origin)
        ids.append(i + base)
        base += m
        el.append(np.full(m, lay.elevation))
        cl.append(lay.crust_closed)
        cid.append(lay.crust_contour_id)
    cid = np.concatenate(cid)
    tables["crust"] = ("LineString Z", np.concatenate(coords), np.concatenate(ids),
                       {"elevation": (np.concatenate(el), None), "closed": (np.concatenate(cl), None),
                        "contour_id": (np.maximum(cid, 0), cid < 0)})
    s = result.spheres
    tables["spheres"] = ("Point Z", s.centre + origin if len(s.centre) else np.zeros((0, 3)),
                         np.arange(len(s.radius)),
                         {"radius": (s.radius, None), "layer": (s.layer, None)})
    return tables


def _pyogrio():
    try:
        import pyogrio.raw
        import shapely
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise InputError("writing GeoPackages needs the Python packages pyogrio and shapely") from exc
    return pyogrio.raw, shapely


def write_geopackage(result: Result, path: str, crs_wkt: str | None,
                     progress: Callable[[str], None] | None = None) -> None:
    """Write the five output layers of SPEC §13 to a GeoPackage, atomically.

    Everything goes to a temporary file beside ``path`` first; only a complete file replaces
    ``path`` (an existing file there is overwritten). On any failure or interruption the
    temporary file is removed and an earlier ``path`` is left as it was.
    """
    raw, shapely = _pyogrio()
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise OutputError(f"cannot write {path}: the folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise OutputError(f"cannot write {path}: the folder {folder} is not writable")
    tables = output_tables(result)
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=".terrain-skeleton-", suffix=".gpkg", dir=folder)
        os.close(fd)
        os.unlink(tmp)
        for name, (gtype, coords, ids, fields) in tables.items():
            if progress:
                progress(name)
            if gtype == "Point Z":
                geoms = shapely.points(coords) if len(coords) else np.zeros(0, dtype=object)
            else:
                geoms = shapely.linestrings(coords, indices=ids) if len(coords) else np.zeros(0, dtype=object)
            wkb = shapely.to_wkb(geoms, output_dimension=3) if len(geoms) else np.zeros(0, dtype=object)
            names = list(fields)
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message=".*crs.*was not provided")
                raw.write(tmp, wkb, [fields[f][0] for f in names], names,
                          field_mask=[fields[f][1] for f in names], layer=name, driver="GPKG",
                          geometry_type=gtype, crs=crs_wkt, promote_to_multi=False,
                          dataset_options={"VERSION": "1.2"})
        os.replace(tmp, path)
    except BaseException as exc:
        if tmp is not None:
            for leftover in (tmp, tmp + "-journal", tmp + "-wal", tmp + "-shm"):
                try:
                    os.unlink(leftover)
                except FileNotFoundError:
                    pass
        if isinstance(exc, Exception) and not isinstance(exc, (InputError, MemoryError)):
            # disk full, file-size limit, read-only or vanished folder, OUTPUT a folder: the
            # file system said no (OSError, or GDAL's error through pyogrio)
            raise OutputError(f"cannot write {path}: {_write_reason(exc, folder)}") from exc
        raise


def _write_reason(exc: BaseException, folder: str) -> str:
    """One line for why a write failed, naming a full disk or a file-size limit when it is one
    (GDAL often reports only "Failed to commit transaction")."""
    import errno
    if isinstance(exc, OSError) and exc.strerror:
        if exc.errno in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT):
            return exc.strerror
        reason = exc.strerror
    else:
        reason = _short(exc)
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
