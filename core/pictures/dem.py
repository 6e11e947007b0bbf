"""A picture of a DEM from contours: its hillshade beside the plain TIN's, and their difference.

``python -m terrain_skeleton.core.pictures.dem OURS.tif PLAIN.tif -o PICTURE.png [--contours FILE]``
"""
from __future__ import annotations

import argparse
import sys

import numpy as np


def hillshade(z: np.ndarray, res_x: float, res_y: float, azimuth: float = 315.0, altitude: float = 45.0):
    """Lambertian hillshade (0..1) of a north-up grid; NaN where ``z`` is NaN."""
    dzdy, dzdx = np.gradient(z, res_y, res_x)
    dzdy = -dzdy                                         # rows run southward
    az, alt = np.radians(360.0 - azimuth + 90.0), np.radians(altitude)
    slope = np.arctan(np.hypot(dzdx, dzdy))
    aspect = np.arctan2(dzdy, -dzdx)
    shade = np.sin(alt) * np.cos(slope) + np.cos(alt) * np.sin(slope) * np.cos(az - aspect)
    return np.clip(shade, 0.0, 1.0)


def _read(path):
    import rasterio
    with rasterio.open(path) as r:
        a = r.read(1).astype(float)
        if r.nodata is not None:
            a[a == r.nodata] = np.nan
        t = r.transform
        return a, (t.c, t.c + t.a * r.width, t.f + t.e * r.height, t.f), (t.a, -t.e)


def render(ours: str, plain: str, png: str, contours: str | None = None, field: str | None = None) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a, extent, (rx, ry) = _read(ours)
    b, extent_b, _ = _read(plain)
    if a.shape != b.shape or not np.allclose(extent, extent_b):
        raise SystemExit(f"{ours} and {plain} are not on the same grid")
    diff = a - b
    lim = float(np.nanpercentile(np.abs(diff), 99.5)) if np.isfinite(diff).any() else 1.0
    # three panels of one size (the colour bar in a slot of its own), the figure title above
    fig, slots = plt.subplots(1, 4, figsize=(18, 6.8), layout="constrained",
                              gridspec_kw=dict(width_ratios=[1, 1, 1, 0.04]))
    axes, cax = slots[:3], slots[3]
    for ax, z, title in ((axes[0], a, "skeleton-enhanced TIN (terrain-dem)"),
                         (axes[1], b, "plain TIN of the contour vertices (= QGIS TIN)")):
        ax.imshow(hillshade(z, rx, ry), extent=extent, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        ax.set_title(title)
    im = axes[2].imshow(diff, extent=extent, cmap="RdBu_r", vmin=-max(lim, 1e-6), vmax=max(lim, 1e-6),
                        interpolation="nearest")
    axes[2].set_title("difference enhanced − plain (m)")
    bar = fig.colorbar(im, cax=cax)
    bar.set_label("red: ridges and tops raised, blue: valleys lowered")
    if contours:
        import fiona
        with fiona.open(contours) as src:
            for feat in src:
                g = feat.geometry
                lines = [g.coordinates] if g.type == "LineString" else list(g.coordinates)
                for line in lines:
                    xy = np.asarray(line, dtype=float)
                    for ax in axes:
                        ax.plot(xy[:, 0], xy[:, 1], color="#8b5a2b", lw=0.25, alpha=0.6)
    for ax in axes:
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
        ax.set_aspect("equal")
        ax.tick_params(labelsize=7)
    fig.suptitle("Contours to DEM: hillshades (sun from the north-west) and the heights the skeleton adds")
    fig.savefig(png, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("ours")
    p.add_argument("plain")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--contours", help="contour file to draw over the hillshades")
    args = p.parse_args(argv)
    render(args.ours, args.plain, args.output, args.contours)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
