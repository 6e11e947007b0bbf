"""The command line ``terrain-dem INPUT -o DEM.tif`` (SPEC §13, §16)."""
from __future__ import annotations

import argparse
import math
import os
import sys
import time

from .args import Parser, non_negative, positive, run_door
from ..model import InputError
from ..runsafety import check_output, stop_signal

PROG = "terrain-dem"

EPILOG = """\
The DEM is the linear interpolation of a TIN of the contour vertices plus skeleton points: every
skeleton vertex of a level (kept or unbounded branches) that lies in a flat triangle (three corners on that level: ridge
crests, hilltops, valley bottoms) gets the height z + s*D*min(cap, r/d), the slope outside the
contour continued inward (r its distance to the contour, d the distance from there to the next
level, D the interval, s +1 on a ridge, -1 in a valley).

The grid: --like RASTER copies an existing raster's grid; else cells of --resolution (default:
a round size giving about 1000 cells along the longer side) over --extent (default: the
contours' bounding box), in the contours' CRS (or the UTM zone geographic input goes to).
Cells outside the contours' convex hull (or the --domain polygons) are nodata (-9999). The GeoTIFF is Float32, deflate-
compressed, and replaces an existing DEM.tif only once complete. Exit status: 0 done, 2 bad
input or unwritable output (one line on stderr), 1 internal error, 130 interrupted.
"""


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return value


def parser() -> argparse.ArgumentParser:
    p = Parser(prog=PROG, description="DEM from contour lines through the terrain skeleton (skeleton-enhanced TIN).",
                epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("input", metavar="INPUT", help="contour file fiona reads (GeoPackage, Shapefile, GeoJSON, ...)")
    p.add_argument("-o", "--output", required=True, metavar="DEM.tif", help="GeoTIFF to write (replaced if present)")
    p.add_argument("--layer", metavar="NAME", help="layer of a multi-layer input file")
    p.add_argument("--crs", metavar="CRS",
                   help="CRS of the input's coordinates (EPSG:32633, WKT, PROJ), for a file without one "
                        "(replaces the file's own)")
    p.add_argument("--elevation-field", metavar="FIELD", help="numeric field with the elevation (default: the geometry's Z)")
    grid = p.add_mutually_exclusive_group()
    grid.add_argument("--resolution", type=positive, metavar="R", help="cell size in the CRS's unit")
    grid.add_argument("--like", metavar="RASTER", help="copy the grid (extent, cells) of this raster")
    p.add_argument("--extent", nargs=4, type=_finite, metavar=("XMIN", "YMIN", "XMAX", "YMAX"),
                   help="area of the grid in the output CRS (default: the contours' bounding box)")
    p.add_argument("--domain", metavar="FILE",
                   help="polygon file: the data domain (default: the convex hull of the contours); cells "
                        "outside it are nodata and skeleton branches stay inside it")
    p.add_argument("--cap", type=non_negative, default=0.6, metavar="C",
                   help="largest r/d: a skeleton point rises at most C times the interval (default 0.6; 0: plain TIN)")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no notes")
    return p


def main(argv=None) -> int:
    return run_door(PROG, parser(), _run, argv)


def _run(args, log) -> int:
    import dataclasses

    from .. import io
    from ..io import raster
    from ..dem.grid import plan_grid, rasterize
    from ..dem.surface import build_surface
    from ..levels import build_layers
    from ..report import ReadReport

    inp, out = args.input, args.output
    if not out.lower().endswith((".tif", ".tiff")):
        raise InputError(f"{out}: the output must be a GeoTIFF (.tif)")
    check_output(out, [inp] + ([args.like] if args.like else []) + ([args.domain] if args.domain else []))
    if io.is_xyz(inp):
        raise InputError(f"{inp}: terrain-dem needs contour lines, not an x y z points file")
    t0 = time.perf_counter()
    contours = io.read_contours(inp, layer=args.layer, elevation_field=args.elevation_field, mode="lines",
                                crs=args.crs, log=log)
    domain = io.read_domain(args.domain, contours.crs_wkt, log=log) if args.domain else None
    grid, crs = plan_grid(contours, args.resolution, args.like, args.extent, log)
    layers, origin = build_layers(contours.xy, contours.offsets, contours.closed,
                                  contours.elevation, contours.contour_id, contours.part_index)
    read = dataclasses.replace(contours.report or ReadReport(source=inp), levels=len(layers))
    for line in read.lines():
        log(line)
    stopped = lambda: stop_signal() is not None  # noqa: E731 (a signal always stops the run)
    from .args import Progress
    from ..dem.surface import BAND_VERTICES
    # a large input is worked in bands, each level in each band a step (the vertices: a share)
    n_bands = max(1, math.ceil(len(contours.xy) / BAND_VERTICES))
    sizes = [len(lay.xy) / n_bands for lay in layers] * n_bands
    steps = len(sizes)
    show = Progress(steps, int(sum(sizes)), quiet=args.quiet, log=log, sizes=sizes, prog=PROG)
    done = [0]

    def tick(fraction, _message):
        step = min(steps, max(1, round(fraction * steps)))
        while done[0] < step:                 # each step once, in order
            done[0] += 1
            show.update(done[0], steps, None)

    try:
        surface = build_surface(layers, None, origin, cap=args.cap, cancelled=stopped, domain=domain, progress=tick)
    finally:
        show.close()
    for line in surface.report.lines():
        log(line)
    if contours.reprojected_to:
        log(f"output CRS: {contours.reprojected_to}")
    rows = max(256, (1 << 20) // grid.width // 256 * 256)
    raster.write_geotiff(out, grid, rasterize(surface, grid, rows, cancelled=stopped), crs)
    log(f"wrote {out} ({grid.width} x {grid.height} cells of {grid.res_x:g} x {grid.res_y:g}) "
        f"in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
