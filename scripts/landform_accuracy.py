"""Landform of the kept skeleton against real DEMs (SPEC §15): contour a DEM with GDAL, run
the engine, sample the DEM at every kept vertex and count where the terrain lies on the side
``landform`` says, over vertices where |DEM − level| ≥ Δ/4.

``python scripts/landform_accuracy.py [DEM.tif INTERVAL RESOLUTION|-] ...`` (default: the shared
DEMs) prints one table row per DEM. Needs GDAL's command-line tools and Python bindings.
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SHARED = os.path.normpath(os.path.join(HERE, "..", "..", "shared", "data", "dem"))
DEFAULTS = (("olinda_dem_utm25s.tif", 5.0, None), ("baranja_dem.tif", 5.0, 10.0),
            ("jacksboro_dem.tif", 20.0, 90.0))


def contour(dem: str, interval: float, resolution: float | None, folder: str):
    """(projected DEM path, contour GeoPackage path): a UTM warp when the DEM is geographic."""
    from osgeo import gdal, osr
    ds = gdal.Open(dem)
    srs = osr.SpatialReference(wkt=ds.GetProjection())
    src = dem
    if srs.IsGeographic():
        gt = ds.GetGeoTransform()
        lon = gt[0] + gt[1] * ds.RasterXSize / 2
        lat = gt[3] + gt[5] * ds.RasterYSize / 2
        epsg = (32600 if lat >= 0 else 32700) + int((lon + 180) // 6) % 60 + 1
        src = os.path.join(folder, "utm.tif")
        subprocess.run(["gdalwarp", "-q", "-overwrite", "-t_srs", f"EPSG:{epsg}", "-tr", str(resolution),
                        str(resolution), "-r", "bilinear", "-dstnodata", "-9999", dem, src], check=True)
    out = os.path.join(folder, "contours.gpkg")
    subprocess.run(["gdal_contour", "-q", "-a", "elev", "-i", str(interval), "-off", "0.5", "-f", "GPKG",
                    "-nln", "contours", src, out], check=True)
    return src, out


def sample(dem: str, xy: np.ndarray) -> np.ndarray:
    """Bilinear DEM heights at world points (NaN outside or on nodata)."""
    from osgeo import gdal
    ds = gdal.Open(dem)
    band = ds.GetRasterBand(1)
    z = band.ReadAsArray().astype(float)
    nodata = band.GetNoDataValue()
    if nodata is not None:
        z[z == nodata] = np.nan
    gt = ds.GetGeoTransform()
    col = (xy[:, 0] - gt[0]) / gt[1] - 0.5
    row = (xy[:, 1] - gt[3]) / gt[5] - 0.5
    c0, r0 = np.floor(col).astype(int), np.floor(row).astype(int)
    ok = (c0 >= 0) & (r0 >= 0) & (c0 + 1 < z.shape[1]) & (r0 + 1 < z.shape[0])
    out = np.full(len(xy), np.nan)
    c0, r0, fc, fr = c0[ok], r0[ok], col[ok] - c0[ok], row[ok] - r0[ok]
    out[ok] = (z[r0, c0] * (1 - fc) * (1 - fr) + z[r0, c0 + 1] * fc * (1 - fr)
               + z[r0 + 1, c0] * (1 - fc) * fr + z[r0 + 1, c0 + 1] * fc * fr)
    return out


def d8_lines(dem: str, min_cells: int = 20, negate: bool = False):
    """(k, 2) world centres of the cells a D8 flow accumulation of the DEM (or of its negative:
    ridges) marks as lines (at least ``min_cells`` cells drain through them)."""
    from osgeo import gdal
    ds = gdal.Open(dem)
    band = ds.GetRasterBand(1)
    z = band.ReadAsArray().astype(float)
    nodata = band.GetNoDataValue()
    valid = np.isfinite(z) if nodata is None else (z != nodata) & np.isfinite(z)
    z = np.where(valid, -z if negate else z, np.inf)
    rows, cols = z.shape
    pad = np.pad(z, 1, constant_values=np.inf)
    best = np.full(z.shape, np.inf)
    target = np.full(z.shape, -1, dtype=np.int64)
    for dr in (-1, 0, 1):                       # the 8 neighbours, each a whole-array step
        for dc in (-1, 0, 1):
            if dr == dc == 0:
                continue
            nb = pad[1 + dr:1 + dr + rows, 1 + dc:1 + dc + cols]
            with np.errstate(invalid="ignore"):      # inf - inf beyond the data: no drop
                drop = (z - nb) / np.hypot(dr, dc)
            better = (drop > 0) & np.isfinite(nb) & ((best == np.inf) | (drop > best))
            best = np.where(better, drop, best)
            ni = np.clip(np.arange(rows)[:, None] + dr, 0, rows - 1) * cols + \
                np.clip(np.arange(cols)[None, :] + dc, 0, cols - 1)
            target = np.where(better, ni, target)
    order = np.argsort(-np.where(valid, z, -np.inf).ravel(), kind="stable")
    acc = valid.ravel().astype(float)
    tgt = target.ravel()
    for i in order:                              # downhill order: one pass (a script, not the engine)
        j = tgt[i]
        if j >= 0:
            acc[j] += acc[i]
    cells = np.flatnonzero((acc >= min_cells) & valid.ravel())
    gt = ds.GetGeoTransform()
    r, c = np.divmod(cells, cols)
    return np.column_stack([gt[0] + (c + 0.5) * gt[1], gt[3] + (r + 0.5) * gt[5]])


def accuracy(dem: str, interval: float, resolution: float | None = None):
    """Counts of kept vertices: (considered, agreeing, unknown) and the level count."""
    from terrain_skeleton.core import RIDGE, UNKNOWN, VALLEY, Params, build_layers, compute_skeleton, io
    from terrain_skeleton.core.source import ContoursSource
    with tempfile.TemporaryDirectory() as folder:
        src, gpkg = contour(dem, interval, resolution, folder)
        c = io.read_contours(gpkg, elevation_field="elev", log=lambda m: None)
        layers, origin = build_layers(c.xy, c.offsets, c.closed, c.elevation, c.contour_id, c.part_index)
        res = compute_skeleton(ContoursSource.from_layers(layers, origin), Params(metres_per_unit=c.metres_per_unit))
        xy, z, lf = [], [], []
        for lay in res.layers:
            k = lay.kept
            ids = np.repeat(np.arange(len(k)), np.diff(k.offsets))
            xy.append(k.coords + origin)
            z.append(np.full(len(ids), lay.elevation))
            lf.append(k.landform[ids])
        xy, z, lf = np.concatenate(xy), np.concatenate(z), np.concatenate(lf)
        h = sample(src, xy)
        from scipy.spatial import cKDTree
        ridge_t, valley_t = cKDTree(d8_lines(src, negate=True)), cKDTree(d8_lines(src))
        dist = {}
        for name, want in (("ridge", RIDGE), ("valley", VALLEY)):
            sel = lf == want
            dist[name] = (float(ridge_t.query(xy[sel])[0].mean()), float(valley_t.query(xy[sel])[0].mean()))
    side = h - z
    use = np.isfinite(side) & (np.abs(side) >= interval / 4)
    good = ((lf == RIDGE) & (side > 0)) | ((lf == VALLEY) & (side < 0))
    return int(use.sum()), int((good & use).sum()), int(((lf == UNKNOWN) & use).sum()), len(layers), dist


def main(argv) -> int:
    runs = [(argv[i], float(argv[i + 1]), float(argv[i + 2]) if argv[i + 2] != "-" else None)
            for i in range(0, len(argv) - 2, 3)] if argv else \
        [(os.path.join(SHARED, name), dz, res) for name, dz, res in DEFAULTS]
    print("agree: fraction of kept vertices (|DEM - level| >= Δ/4) on the side their landform says;")
    print("ridge/valley -> R/V: mean distance (m) of ridge (valley) vertices to D8 ridge (valley) lines")
    print(f"{'DEM':28s} {'Δ':>4s} {'levels':>6s} {'vertices':>9s} {'agree':>7s} {'unknown':>7s} "
          f"{'ridge->R':>9s} {'ridge->V':>9s} {'valley->V':>9s} {'valley->R':>9s}")
    for dem, dz, res in runs:
        n, good, unknown, levels, d = accuracy(dem, dz, res)
        print(f"{os.path.basename(dem):28s} {dz:4g} {levels:6d} {n:9d} {good / max(n, 1):7.4f} "
              f"{unknown / max(n, 1):7.4f} {d['ridge'][0]:9.1f} {d['ridge'][1]:9.1f} "
              f"{d['valley'][1]:9.1f} {d['valley'][0]:9.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
