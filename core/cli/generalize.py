"""The command line ``terrain-generalize INPUT -o OUTPUT.gpkg`` (SPEC §12, §13, §17).

The same door as ``terrain-skeleton``: the same reading and input rules, CRS plan, report,
errors and exit statuses; levels are generalized one after the other (each with its two
neighbours) and written as they come to a temporary GeoPackage that replaces OUTPUT only when
complete.
"""
from __future__ import annotations

import argparse
import sys
import time

from ..generalize.params import METHODS, GeneralizeParams
from ..generalize.run import LAYER, run_generalize
from ..runsafety import stop_signal
from .args import Parser, add_input_arguments, add_quiet_argument, add_scale_arguments, positive, run_door

PROG = "terrain-generalize"

EPILOG = """\
Li-Openshaw generalization: the vector method walks each contour with a circle of radius SVO
and keeps the midpoint of each chord; the raster method keeps one point per traversal of an
SVO-sized grid cell. SVO = D * (St - Ss) on the ground (D = --svo-mm, St and Ss the target and
source scale denominators; 1:10 000 -> 1:50 000 with 0.6 mm gives 24 m), or --svo in the CRS's
unit. End points are kept, rings stay closed; a ring too small for three points is kept as a
minimal ring (--drop-small-rings drops it).

Topology safety (default): every contour stays in the region of points nearer to it than to
any other contour of its level and of the levels just above and below, so no two generalized
contours of one level or of adjacent levels cross (when the input had no crossings); stretches
that would leave it are generalized again more finely, down to the original vertices.
--no-topology gives plain Li-Openshaw.

OUTPUT gets the layer contours with the input's fields, one feature per input feature and level,
in the input's CRS (or the UTM zone geographic input was reprojected to). Exit status: 0 done,
2 bad input or unwritable output (one line on stderr), 1 internal error, 130 interrupted.
"""


def parser() -> argparse.ArgumentParser:
    p = Parser(prog=PROG, description="Generalize contour lines (Li-Openshaw) so that they never cross.",
                epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_input_arguments(p, "OUTPUT.gpkg", "GeoPackage to write (replaced if present)")
    p.add_argument("--method", choices=METHODS, default="vector",
                   help="vector: circle of radius SVO (default); raster: one point per SVO grid cell")
    add_scale_arguments(p)
    p.add_argument("--svo", type=positive, metavar="DISTANCE",
                   help="smallest visible object in ground units, the CRS's unit (replaces the scales)")
    p.add_argument("--no-topology", action="store_true", help="plain Li-Openshaw: contours may cross")
    p.add_argument("--drop-small-rings", action="store_true",
                   help="rings too small for three points vanish (counted) instead of staying as minimal rings")
    add_quiet_argument(p)
    return p


def main(argv=None) -> int:
    return run_door(PROG, parser(), _run, argv)


def _run(args, log) -> int:
    params = GeneralizeParams(method=args.method, source_scale=args.source_scale,
                              target_scale=args.target_scale, svo_mm=args.svo_mm, svo=args.svo,
                              topology=not args.no_topology, drop_small_rings=args.drop_small_rings)
    t0 = time.perf_counter()

    def progress(done, total, res):
        # about every tenth of the levels, as terrain-skeleton's plain progress lines
        if done == total or (10 * done) // total > (10 * (done - 1)) // total:
            log(f"levels {done}/{total}")

    report = run_generalize(args.input, params, args.output, layer=args.layer, elevation_field=args.elevation_field,
                            crs=args.crs, progress=progress, cancelled=lambda: stop_signal() is not None, log=log)
    log(f"wrote {report.features} features to {args.output} (layer {LAYER}) in "
        f"{time.perf_counter() - t0:.1f} s ({len(report.levels)} levels)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
