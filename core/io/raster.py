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


def same_crs(a: str | None, b: str | None) -> bool:
    """Do two CRS descriptions mean the same CRS (both absent counts as the same)?"""
    if a is None or b is None:
        return a is None and b is None
    from pyproj import CRS
    try:
        return CRS.from_user_input(a) == CRS.from_user_input(b)
    except Exception:
        return False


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
