"""Well-known binary to coordinate arrays and back, with numpy only.

The QGIS door hands geometries over as WKB (``QgsGeometry.asWkb()``) so that a layer becomes
arrays without one Python object per vertex: each part is one ``np.frombuffer``.
"""
from __future__ import annotations

import struct

import numpy as np

_POINT, _LINE, _POLYGON, _MPOINT, _MLINE, _MPOLYGON, _COLLECTION = 1, 2, 3, 4, 5, 6, 7


def _header(buf: bytes, pos: int):
    order = "<" if buf[pos] == 1 else ">"
    (code,) = struct.unpack_from(order + "I", buf, pos + 1)
    if code & 0x20000000:                      # EWKB SRID flag
        raise ValueError("EWKB with SRID is not supported")
    has_z = bool(code & 0x80000000)
    has_m = bool(code & 0x40000000)
    code &= 0x0FFFFFFF
    if code >= 1000:
        flag = code // 1000
        has_z |= flag in (1, 3)
        has_m |= flag in (2, 3)
        code %= 1000
    return order, code, 2 + has_z + has_m, has_z, pos + 5


def geometry_code(buf: bytes) -> int:
    """The OGC type code of a WKB geometry (1 Point ... 7 GeometryCollection; Z and M dropped)."""
    return _header(bytes(buf[:9]), 0)[1]


def parse(buf: bytes, keep_empty: bool = False):
    """Parts of a WKB geometry.

    ``keep_empty``: empty lines and rings are parts too (of no coordinates), as fiona gives
    them, so that part numbers are those of a fiona read.

    Returns
    -------
    list of (coords, ring) : coords is an (n, 2) or (n, 3) float array (x, y[, z]; M dropped),
        ring is True for polygon rings
    """
    parts: list[tuple[np.ndarray, bool]] = []
    _parse(bytes(buf), 0, parts, keep_empty)
    return parts


def _coords(buf, pos, order, n, dim, has_z):
    arr = np.frombuffer(buf, dtype=np.dtype(order + "f8"), count=n * dim, offset=pos).reshape(n, dim)
    keep = 3 if has_z else 2
    return arr[:, :keep].astype(float), pos + 8 * n * dim


def _parse(buf, pos, parts, keep_empty=False):
    order, code, dim, has_z, pos = _header(buf, pos)
    if code == _POINT:
        c, pos = _coords(buf, pos, order, 1, dim, has_z)
        if not np.isnan(c).all():            # POINT EMPTY is all NaN
            parts.append((c, False))
        return pos
    if code == _LINE:
        (n,) = struct.unpack_from(order + "I", buf, pos)
        c, pos = _coords(buf, pos + 4, order, n, dim, has_z)
        if n or keep_empty:
            parts.append((c, False))
        return pos
    if code == _POLYGON:
        (nr,) = struct.unpack_from(order + "I", buf, pos)
        pos += 4
        for _ in range(nr):
            (n,) = struct.unpack_from(order + "I", buf, pos)
            c, pos = _coords(buf, pos + 4, order, n, dim, has_z)
            if n or keep_empty:
                parts.append((c, True))
        return pos
    if code in (_MPOINT, _MLINE, _MPOLYGON, _COLLECTION):
        (ng,) = struct.unpack_from(order + "I", buf, pos)
        pos += 4
        for _ in range(ng):
            pos = _parse(buf, pos, parts, keep_empty)
        return pos
    raise ValueError(f"unsupported WKB geometry type {code}")


def linestring_z(coords: np.ndarray) -> bytes:
    """ISO WKB of a LineString Z from (n, 3) coordinates."""
    coords = np.ascontiguousarray(coords, dtype="<f8")
    return struct.pack("<BII", 1, 1002, len(coords)) + coords.tobytes()


def point_z(xyz) -> bytes:
    return struct.pack("<BIddd", 1, 1001, float(xyz[0]), float(xyz[1]), float(xyz[2]))


def linestring(coords: np.ndarray, z: bool = False) -> bytes:
    """ISO WKB of a LineString (z: LineString Z) from (n, 2) or (n, 3) coordinates."""
    coords = np.ascontiguousarray(coords, dtype="<f8")
    return struct.pack("<BII", 1, 1002 if z else 2, len(coords)) + coords.tobytes()


def multilinestring(lines, z: bool = False) -> bytes:
    """ISO WKB of a MultiLineString (z: Z) from a list of coordinate arrays."""
    return struct.pack("<BII", 1, 1005 if z else 5, len(lines)) + b"".join(linestring(c, z) for c in lines)
