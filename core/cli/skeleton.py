"""The command line: ``terrain-skeleton INPUT -o OUTPUT.gpkg`` (SPEC §13)."""
from __future__ import annotations

import argparse
import logging
import os
import sys
import time

from ..model import Params
from ..runsafety import stop_signal
from .args import (
    CONTOUR_INPUT,
    Parser,
    Progress,
    add_input_arguments,
    add_quiet_argument,
    add_scale_arguments,
    non_negative,
    positive,
    run_door,
    worker_count,
)

PROG = "terrain-skeleton"

EPILOG = """\
The output GeoPackage gets the layers skeleton (kept branches), pruned, arcs, crust and nodes,
the structure lines valleys and ridges (not with --no-structure-lines), and spheres with
--spheres. Levels are written as they are computed: memory follows the largest
level, not the whole data set. An existing OUTPUT is replaced, but only once the new file is complete: a failed or
interrupted run leaves it as it was. Exit status: 0 done, 2 bad input or unwritable output
(one line on stderr), 1 internal error (one line), 130 interrupted (Ctrl-C), 143 SIGTERM,
129 SIGHUP.

Pruning: a skeleton edge whose potential residual is below SVO*pi/2 is pruned, with
SVO = D * (St - Ss) the smallest visible object in ground units (D = --svo-mm, St and Ss the
target and source scale denominators; 1:10 000 -> 1:50 000 with 0.6 mm gives 24 m).
--threshold replaces SVO*pi/2 by a residual threshold in ground units.
"""


def parser() -> argparse.ArgumentParser:
    p = Parser(
        prog=PROG, description="3D terrain skeleton from contour lines (or elevation points).",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_input_arguments(p, "OUTPUT.gpkg", "GeoPackage to write (replaced if present)",
                        CONTOUR_INPUT + " or an x y z text file (.xyz)")
    p.add_argument("--mode", choices=("lines", "points"),
                   help="lines: contour lines are the crust (default); points: reconstruct the crust from samples "
                        "(default for .xyz and point layers; on a line file its vertices are the samples)")
    p.add_argument("--outlier-sigma", type=positive, default=6.0, metavar="N",
                   help="points mode: crust edges longer than mean + N*sigma are dropped (default 6)")
    add_scale_arguments(p)
    p.add_argument("--threshold", type=non_negative, metavar="METRES",
                   help="residual threshold in ground units, the CRS's unit (replaces SVO*pi/2)")
    p.add_argument("--domain", metavar="FILE",
                   help="polygon file: the data domain (default: the convex hull of all contours); skeleton "
                        "edges whose empty disc leaves it are never kept")
    p.add_argument("--no-medial-sampling", action="store_true",
                   help="do not refine sparse contour segments for the medial axis (SPEC 14)")
    p.add_argument("--sphere-factor", type=positive, default=3.0, metavar="F",
                   help="drop spheres whose radius exceeds F times their triangle's circumradius (default 3)")
    p.add_argument("--workers", type=worker_count, default=1, metavar="N",
                   help="layers processed in parallel (0: all cores; default 1)")
    p.add_argument("--spheres", action="store_true",
                   help="also compute the spheres layer (SPEC §11; millions of points on large sets)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the levels on a Dask distributed cluster (tcp://host:8786; --workers is then "
                        "not used); see docs/large-data.md")
    p.add_argument("--no-structure-lines", action="store_true",
                   help="leave out the layers valleys and ridges (the structure lines, SPEC 18)")
    p.add_argument("--min-area", type=positive, metavar="M2",
                   help="contributing area, in the CRS's unit squared (m2 for a metric CRS), at which a valley "
                        "or ridge line begins (default: a square of 8 contour spacings a side)")
    p.add_argument("--spatial-index", action="store_true",
                   help="give every output layer a GeoPackage spatial index (slower to write)")
    add_quiet_argument(p)
    return p


def main(argv=None) -> int:
    return run_door(PROG, parser(), _run, argv)


def _quiet_distributed() -> None:
    """distributed logs a lost scheduler as tracebacks on stderr; the run says it in one line."""
    try:
        import distributed  # noqa: F401  (its loggers exist once it is imported)
    except ImportError:
        return                          # said by the engine
    for name in list(logging.root.manager.loggerDict):
        if name == "distributed" or name.startswith("distributed."):
            logging.getLogger(name).setLevel(logging.CRITICAL + 1)


def _run(args, log) -> int:
    from .. import io
    from ..skeleton.run import run_skeleton

    mode = args.mode
    if mode is None:
        # a point layer is read in points mode, as the QGIS algorithm reads it
        mode = "points" if io.is_xyz(args.input) or io.holds_points(args.input, args.layer) else "lines"
        if mode == "points" and not io.is_xyz(args.input):
            log(f"{args.input} is a point layer: read in points mode (the contours are reconstructed "
                "from the points; --mode lines to refuse it)")
    params = Params(mode=mode, outlier_sigma=args.outlier_sigma, source_scale=args.source_scale,
                    target_scale=args.target_scale, svo_mm=args.svo_mm, threshold=args.threshold,
                    medial_sampling=not args.no_medial_sampling, sphere_factor=args.sphere_factor)
    t0 = time.perf_counter()
    workers = args.workers if args.workers > 0 else (os.cpu_count() or 1)
    if args.scheduler:
        if args.workers != 1:
            log(f"--workers {args.workers} is not used with --scheduler: the cluster's workers compute the levels")
        if not os.environ.get("TERRAIN_SKELETON_DEBUG"):
            _quiet_distributed()
    shown = []

    def progress(done, total, vertices):
        # the bar counts each level's vertices as the engine gets them, so that it ends at its total
        if done == 0:
            shown.append(Progress(total, int(vertices), quiet=args.quiet, log=log, prog=PROG))
        else:
            shown[0].update(done, total, None, vertices=vertices)
            if done == total:
                shown[0].close()             # before the run's last lines

    try:
        run_skeleton(args.input, params, args.output, layer=args.layer, elevation_field=args.elevation_field,
                     crs=args.crs, domain=args.domain, workers=workers, scheduler=args.scheduler,
                     spheres=args.spheres, spatial_index=args.spatial_index, progress=progress,
                     stage=lambda level, fraction, n: shown[0].stage(level, fraction, n) if shown else None,
                     structure_stage=lambda fraction: shown[0].after("structure lines", fraction) if shown else None,
                     cancelled=lambda: stop_signal() is not None, log=log,
                     structure=not args.no_structure_lines, min_area=args.min_area)
    finally:
        for show in shown:
            show.close()
    log(f"wrote {args.output} in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
