"""A picture of the structure lines: valleys and ridges over a hillshade (SPEC §18).

``python -m terrain_skeleton.core.pictures.structure RESULT.gpkg --dem DEM.tif -o PICTURE.png``

Valleys blue and ridges brown, their width growing with the Strahler order (as the QGIS style
draws them), over the hillshade of a DEM of the same place (``terrain-dem`` of the contours)
with the contours in grey.
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from .dem import hillshade

#: layer -> (colour, width of order 1 in points, width added per order)
STYLE = {"valleys": ("#1f5fb4", 0.5, 0.55), "ridges": ("#8c510a", 0.45, 0.45)}


def _dem(path: str, crs: str | None = None):
    """A DEM's heights (NaN at nodata), extent (left, right, bottom, top) and cell sizes; in
    ``crs`` (the lines' CRS) when the DEM is in another one (a DEM in degrees, say), warped
    bilinearly."""
    import rasterio
    from rasterio.vrt import WarpedVRT
    from rasterio.warp import Resampling
    with rasterio.open(path) as src:
        r = src
        if crs and src.crs and src.crs != rasterio.crs.CRS.from_user_input(crs):
            r = WarpedVRT(src, crs=crs, resampling=Resampling.bilinear)
        with r:
            z = r.read(1, masked=True).astype(float).filled(np.nan)
            t = r.transform
            return z, (t.c, t.c + t.a * r.width, t.f + t.e * r.height, t.f), (t.a, -t.e)


def read_lines(gpkg: str, layer: str, include_z: bool = False):
    """A line layer's coordinates (one array per feature, with Z when ``include_z``) and its
    fields by name."""
    import pyogrio.raw
    import shapely
    meta, _, wkb, values = pyogrio.raw.read(gpkg, layer=layer)
    fields = dict(zip(meta["fields"], values))
    geoms = [shapely.get_coordinates(g, include_z=include_z) for g in shapely.from_wkb(wkb)] if len(wkb) else []
    return geoms, fields


def render(gpkg: str, png: str, dem: str | None = None) -> tuple:
    """Draw the valleys and ridges of ``gpkg`` into ``png``; returns (valley, ridge) counts."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pyogrio
    from matplotlib.collections import LineCollection
    layers = set(pyogrio.list_layers(gpkg)[:, 0])
    if not {"valleys", "ridges"} <= layers:
        raise SystemExit(f"{gpkg}: no valleys and ridges layers (made with --no-structure-lines?)")
    crust, _ = read_lines(gpkg, "crust") if "crust" in layers else ([], {})
    pts = np.concatenate(crust) if crust else np.zeros((1, 2))
    (x0, y0), (x1, y1) = pts[:, :2].min(axis=0), pts[:, :2].max(axis=0)
    # the canvas shaped like the data (9 inches on its longer side, title room above)
    tall = (y1 - y0) / max(x1 - x0, 1e-9)
    fig, ax = plt.subplots(figsize=(9.0, min(max(9.0 * tall, 3.5), 9.0) + 1.0)
                           if tall <= 1 else (min(max(9.0 / tall, 3.5), 9.0), 10.0), dpi=110)
    if dem:
        crs = pyogrio.read_info(gpkg, layer="crust" if "crust" in layers else "valleys")["crs"]
        z, extent, (rx, ry) = _dem(dem, crs)
        if extent[1] < x0 or extent[0] > x1 or extent[3] < y0 or extent[2] > y1:
            raise SystemExit(f"{dem}: does not overlap the lines of {gpkg}")
        ax.imshow(hillshade(z, rx, ry), extent=extent, cmap="gray", vmin=0, vmax=1, alpha=0.75,
                  interpolation="bilinear")
    ax.add_collection(LineCollection(crust, colors="#8a8a8a", linewidths=0.25, alpha=0.6))
    counts = []
    for name in ("ridges", "valleys"):
        lines, fields = read_lines(gpkg, name)
        counts.append(len(lines))
        colour, base, step = STYLE[name]
        order = np.asarray(fields.get("order", np.ones(len(lines))), dtype=float)
        ranks = np.argsort(order, kind="stable")            # main lines drawn last, on top
        ax.add_collection(LineCollection([lines[k] for k in ranks], colors=colour,
                                         linewidths=base + step * (order[ranks] - 1), capstyle="round"))
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.ticklabel_format(useOffset=False, style="plain")
    ax.tick_params(axis="x", labelrotation=30)
    ax.set_title(f"structure lines: {counts[1]:,} valley lines (blue) and {counts[0]:,} ridge lines (brown),\n"
                 "wider with their Strahler order, over "
                 + (f"the hillshade of {os.path.basename(dem)}" if dem else "the contours"))
    fig.tight_layout()
    fig.savefig(png)
    plt.close(fig)
    return counts[1], counts[0]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="terrain-structure-picture", description=__doc__.splitlines()[0])
    p.add_argument("gpkg")
    p.add_argument("--dem", help="GeoTIFF of the same place for the hillshade")
    p.add_argument("-o", "--output", required=True)
    a = p.parse_args(argv)
    nv, nr = render(a.gpkg, a.output, a.dem)
    print(f"wrote {a.output} ({nv} valley and {nr} ridge lines)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
