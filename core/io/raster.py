"""GeoTIFF input and output outside QGIS, with rasterio.

Why rasterio: the core runs without QGIS, where GDAL's own Python bindings are not available
(Debian ships them only as python3-gdal, and pip's ``gdal`` needs a matching libgdal to build);
pyogrio and fiona read and write vectors only. rasterio's wheels carry their own GDAL, install on
numpy 1.24 (rasterio 1.4) and on current releases, and write tiled, compressed GeoTIFFs by
windows, so a large DEM is written strip by strip. The QGIS door writes with QGIS's own GDAL
instead (see ``algorithms/contourdem.py``).
"""
from __future__ import annotations

import os
from typing import Callable, Iterable

import numpy as np

from ..model import NODATA, Grid, InputError
from .atomic import AtomicFile


def _rasterio():
    try:
        import rasterio
        import rasterio.errors
        import rasterio.transform
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise InputError("writing GeoTIFFs needs the Python package rasterio (pip install rasterio)") from exc
    return rasterio


def read_grid(path: str):
    """The grid and CRS (WKT or None) of an existing raster, for ``--like``.

    Raises
    ------
    InputError when the file is missing, not a raster, or its grid is rotated.
    """
    rasterio = _rasterio()
    if not os.path.exists(path):
        raise InputError(f"{path}: no such file")
    try:
        with rasterio.open(path) as src:
            t = src.transform
            crs = src.crs.to_wkt() if src.crs else None
            width, height = src.width, src.height
    except Exception as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(f"{path}: cannot read as a raster ({first})") from None
    if t.b != 0 or t.d != 0:
        raise InputError(f"{path}: the raster's grid is rotated or sheared; only north-up grids can be copied")
    if not (t.a > 0):
        raise InputError(f"{path}: the raster has no georeferenced cell size")
    if t.e > 0:   # south-up: the top edge is at the last row
        return Grid(t.c, t.f + t.e * height, t.a, t.e, width, height), crs
    return Grid(t.c, t.f, t.a, -t.e, width, height), crs


#: two CRSs that map sample points onto themselves within this (in the unit of the first:
#: a millimetre, or about a millimetre of arc) are one CRS written two ways
SAME_PLACE_METRES, SAME_PLACE_DEGREES = 1e-3, 1e-8


def _crs(text):
    from pyproj import CRS
    try:
        return CRS.from_user_input(text)
    except Exception:
        return None


def same_crs(a: str | None, b: str | None, at=None) -> bool:
    """Do two CRS descriptions mean the same CRS (both absent counts as the same)?

    Compared by what they do, not by how they are written: equal as pyproj sees them (axis
    order aside), or else a transform from ``a`` to ``b`` that moves the sample points ``at``
    ((k, 2) in ``a``'s coordinates, x/east first) by less than a millimetre. A CRS given as a
    PROJ string and the same as EPSG code or WKT, or names that differ because another PROJ
    database is in use, are the same CRS.
    """
    if a is None or b is None:
        return a is None and b is None
    ca, cb = _crs(a), _crs(b)
    if ca is None or cb is None:
        return False
    try:
        if ca == cb or ca.equals(cb, ignore_axis_order=True):
            return True
    except Exception:
        pass
    if at is None or len(at) == 0 or ca.is_geographic != cb.is_geographic:
        return False
    at = np.asarray(at, dtype=float).reshape(-1, 2)
    try:
        moved = transformer(a, b)(at)
    except Exception:
        return False
    if ca.is_geographic:
        tol = SAME_PLACE_DEGREES
    else:
        unit = ca.axis_info[0].unit_conversion_factor if ca.axis_info else 1.0
        tol = SAME_PLACE_METRES / (unit or 1.0)
    return bool(np.all(np.isfinite(moved)) and np.max(np.abs(moved - at)) <= tol)


def is_geographic(text: str | None) -> bool:
    """Is a CRS description a geographic CRS (coordinates in degrees)?"""
    c = _crs(text) if text is not None else None
    return bool(c is not None and c.is_geographic)


def describe_crs(text: str | None) -> str:
    """A CRS for a message: its name and authority code, or its PROJ string when it has neither."""
    if text is None:
        return "none"
    c = _crs(text)
    if c is None:
        return str(text)[:80]
    auth = c.to_authority(min_confidence=90)
    if auth:
        return f"{c.name} ({auth[0]}:{auth[1]})"
    if c.name and c.name != "unknown":
        return c.name
    import warnings
    with warnings.catch_warnings():       # pyproj warns that a PROJ string loses detail: it is only said
        warnings.simplefilter("ignore", UserWarning)
        return c.to_proj4() or c.name


def transformer(src: str, dst: str):
    """(k, 2) -> (k, 2): coordinates of CRS ``src`` in CRS ``dst`` (x/east first in both)."""
    from pyproj import Transformer
    t = Transformer.from_crs(_crs(src), _crs(dst), always_xy=True)

    def to_dst(xy):
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        x, y = t.transform(xy[:, 0], xy[:, 1])
        return np.column_stack([x, y])
    return to_dst


def write_geotiff(path: str, grid: Grid, blocks: Iterable, crs_wkt: str | None,
                  progress: Callable[[int], None] | None = None) -> None:
    """Write strips ``(row0, (rows, width) float32)`` as a Float32 GeoTIFF, atomically.

    Deflate-compressed with the floating-point predictor, tiled, nodata NODATA, in ``crs_wkt``.
    Everything goes to a temporary file beside ``path``; only a complete file replaces it, and
    on any failure or interruption the temporary file is removed.
    """
    rasterio = _rasterio()
    out = AtomicFile(path, "terrain-dem", ".tif")
    tiled = grid.width >= 256 and grid.height >= 256
    profile = dict(driver="GTiff", width=grid.width, height=grid.height, count=1, dtype="float32",
                   nodata=NODATA, crs=crs_wkt, compress="deflate", predictor=3, BIGTIFF="IF_SAFER",
                   transform=rasterio.transform.Affine(grid.res_x, 0.0, grid.left, 0.0, -grid.res_y, grid.top))
    if tiled:
        profile.update(tiled=True, blockxsize=256, blockysize=256)
    try:
        with rasterio.Env(GDAL_NUM_THREADS="1"):
            with rasterio.open(out.tmp, "w", **profile) as dst:
                for row0, block in blocks:
                    block = np.asarray(block, dtype=np.float32)
                    dst.write(block, 1, window=((row0, row0 + block.shape[0]), (0, grid.width)))
                    if progress:
                        progress(row0 + block.shape[0])
        out.commit()
    except BaseException as exc:
        out.discard()
        if isinstance(exc, (OSError, rasterio.errors.RasterioIOError)):
            raise out.failure(exc) from exc
        raise
