"""The command line ``terrain-dem INPUT -o DEM.tif`` (SPEC §13, §16)."""
from __future__ import annotations

import argparse
import math
import sys
import time

from ..runsafety import stop_signal
from .args import Parser, Progress, add_input_arguments, add_quiet_argument, non_negative, positive, run_door

PROG = "terrain-dem"

EPILOG = """\
The DEM interpolates a TIN of the contour vertices plus skeleton points: every skeleton
vertex of a level that lies in a flat triangle (three corners on that level: ridge crests,
hilltops, valley bottoms), or in a two-corner triangle where it lifts the TIN, gets the
height z + s*D*min(cap, r/d), the slope outside the contour continued inward (r its distance
to the contour, d the distance from there to the next level, D the interval, s +1 on a ridge,
-1 in a valley). Across each band between two adjacent
levels the rise is a monotone cubic whose slope at each contour follows the bands on both sides
(--profile linear: the TIN's straight line); it stays between the two levels.

The grid: --like RASTER copies an existing raster's grid, in the contours' CRS (however it is
written) or in degrees (the DEM is worked where the contours are, each cell gets the height at
its centre, and the file is in the raster's CRS); else cells of --resolution (default: a quarter
of the contours' spacing, rounded to 1, 2 or 5 times a power of ten, between 250 and 4000 cells
along the longer side) over --extent (default: the contours' bounding box), in the contours' CRS
(or the UTM zone geographic input goes to).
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
    add_input_arguments(p, "DEM.tif", "GeoTIFF to write (replaced if present)")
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
    p.add_argument("--profile", choices=("cubic", "linear"), default="cubic",
                   help="the rise across a band between two levels: a monotone cubic whose slope at each contour "
                        "follows the bands on both sides (default), or the TIN's straight line")
    add_quiet_argument(p)
    return p


def main(argv=None) -> int:
    return run_door(PROG, parser(), _run, argv)


def _run(args, log) -> int:
    from ..dem.run import DemParams, run_dem

    params = DemParams(cap=args.cap, profile=args.profile, resolution=args.resolution,
                       extent=tuple(args.extent) if args.extent else None, like=args.like)
    t0 = time.perf_counter()
    shown = []

    def progress(done, total, vertices):
        if done == 0:                         # the run's size, before its first level
            shown.append(Progress(total, int(vertices), quiet=args.quiet, log=log, prog=PROG))
        else:
            shown[0].update(done, total, None, vertices=vertices)

    try:
        report = run_dem(args.input, params, args.output, layer=args.layer, elevation_field=args.elevation_field,
                         crs=args.crs, domain=args.domain, progress=progress,
                         cancelled=lambda: stop_signal() is not None, log=log)
    finally:
        for show in shown:
            show.close()
    log(f"wrote {args.output} ({report.cells}) in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
