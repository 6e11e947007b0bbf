"""The command line: ``terrain-skeleton INPUT -o OUTPUT.gpkg`` (SPEC §13)."""
from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import sys
import time


from ..contours import as_number
from ..model import Cancelled, ClusterError, InputError, OutputError, Params
from ..runsafety import Interrupted, check_output, signals_as_interrupt, stop_signal

PROG = "terrain-skeleton"

EPILOG = """\
The output GeoPackage gets the layers skeleton (kept branches), pruned, arcs, crust and nodes,
and spheres with --spheres. Levels are written as they are computed: memory follows the largest
level, not the whole data set. An existing OUTPUT is replaced, but only once the new file is complete: a failed or
interrupted run leaves it as it was. Exit status: 0 done, 2 bad input or unwritable output
(one line on stderr), 1 internal error (one line), 130 interrupted (Ctrl-C), 143 SIGTERM,
129 SIGHUP.

Pruning: a skeleton edge whose potential residual is below SVO*pi/2 is pruned, with
SVO = D * (St - Ss) the smallest visible object in ground units (D = --svo-mm, St and Ss the
target and source scale denominators; 1:10 000 -> 1:50 000 with 0.6 mm gives 24 m).
--threshold replaces SVO*pi/2 by a residual threshold in ground units.
"""


def _number(strict: bool):
    """argparse type: a finite number > 0 (strict) or >= 0."""
    def parse(text: str) -> float:
        try:
            value = as_number(text, "the value", strict)
        except InputError as exc:
            raise argparse.ArgumentTypeError(str(exc).replace("the value ", "")) from None
        if value is None:
            raise argparse.ArgumentTypeError("a number is needed")
        return value
    return parse


_positive, _non_negative = _number(True), _number(False)


def _workers(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError("must be 0 (all cores) or more")
    return value


class _Parser(argparse.ArgumentParser):
    """argparse with the one-line error of SPEC §13 (no usage block)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog=PROG, description="3D terrain skeleton from contour lines (or elevation points).",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("input", metavar="INPUT",
                   help="contour file fiona reads (GeoPackage, Shapefile, GeoJSON, ...) or an x y z text file (.xyz)")
    p.add_argument("-o", "--output", required=True, metavar="OUTPUT.gpkg", help="GeoPackage to write (replaced if present)")
    p.add_argument("--layer", metavar="NAME", help="layer of a multi-layer input file")
    p.add_argument("--crs", metavar="CRS",
                   help="CRS of the input's coordinates (EPSG:32633, WKT, PROJ), for a file without one "
                        "(replaces the file's own)")
    p.add_argument("--elevation-field", metavar="FIELD", help="numeric field with the elevation (default: the geometry's Z)")
    p.add_argument("--mode", choices=("lines", "points"),
                   help="lines: contour lines are the crust (default); points: reconstruct the crust from samples "
                        "(default for .xyz; on a line file its vertices are the samples)")
    p.add_argument("--outlier-sigma", type=_positive, default=6.0, metavar="N",
                   help="points mode: crust edges longer than mean + N*sigma are dropped (default 6)")
    p.add_argument("--source-scale", type=_positive, default=10000.0, metavar="SS", help="source scale denominator (default 10000)")
    p.add_argument("--target-scale", type=_positive, default=50000.0, metavar="ST", help="target scale denominator (default 50000)")
    p.add_argument("--svo-mm", type=_positive, default=0.6, metavar="D", help="smallest visible diameter on the target map, mm (default 0.6)")
    p.add_argument("--threshold", type=_non_negative, metavar="METRES",
                   help="residual threshold in ground units, the CRS's unit (replaces SVO*pi/2)")
    p.add_argument("--domain", metavar="FILE",
                   help="polygon file: the data domain (default: the convex hull of all contours); skeleton "
                        "edges whose empty disc leaves it are never kept")
    p.add_argument("--no-medial-sampling", action="store_true",
                   help="do not refine sparse contour segments for the medial axis (SPEC 14)")
    p.add_argument("--sphere-factor", type=_positive, default=3.0, metavar="F",
                   help="drop spheres whose radius exceeds F times their triangle's circumradius (default 3)")
    p.add_argument("--workers", type=_workers, default=1, metavar="N", help="layers processed in parallel (0: all cores; default 1)")
    p.add_argument("--spheres", action="store_true",
                   help="also compute the spheres layer (SPEC §11; millions of points on large sets)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the levels on a Dask distributed cluster (tcp://host:8786; --workers is then "
                        "not used); see the README")
    p.add_argument("--spatial-index", action="store_true",
                   help="give every output layer a GeoPackage spatial index (slower to write)")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no notes")
    return p


def _terminal_size(stream) -> tuple:
    """(columns, lines) of the terminal ``stream`` is; 0 where it tells none."""
    try:
        size = os.get_terminal_size(stream.fileno())
        return size.columns, size.lines
    except (AttributeError, ValueError, OSError):
        return 0, 0


class Progress:
    """Levels done on the command line: a tqdm bar on a terminal (levels, vertices per second,
    time left), an occasional plain line otherwise (about every 10 % or 30 s), nothing when quiet."""

    def __init__(self, levels: int, vertices: int, quiet: bool, log, stream=None, every: float = 30.0,
                 sizes=None):
        self.levels, self.vertices, self.log, self.every = levels, vertices, log, every
        self.sizes = list(sizes) if sizes is not None else None
        self.stream = stream or sys.stderr
        self.quiet = quiet
        self.bar = None
        self.seen = 0
        self.t0 = self.last = time.perf_counter()
        self.last_done = 0
        if not quiet and getattr(self.stream, "isatty", lambda: False)():
            try:
                from tqdm import tqdm
            except ImportError:
                tqdm = None
            if tqdm is not None:
                # a terminal that tells no size (0 x 0: a pseudo-terminal nobody sized, as under
                # `script`) gets 100 x 24; tqdm drew nothing on 0 lines
                cols, rows = _terminal_size(self.stream)
                sized = cols > 0 and rows > 0
                self.bar = tqdm(total=vertices, unit=" vertices", unit_scale=True, desc=PROG,
                                file=self.stream, dynamic_ncols=sized, ncols=None if sized else 100,
                                nrows=None if sized else 24, postfix=f"level 0/{levels}")

    def update(self, done: int, total: int, result) -> None:
        if self.sizes is not None and 0 < done <= len(self.sizes):
            n = int(self.sizes[done - 1])
        else:
            n = int(getattr(getattr(result, "report", None), "input_samples", 0) or 0)
        self.seen += n
        if self.quiet:
            return
        if self.bar is not None:
            self.bar.set_postfix_str(f"level {done}/{total}", refresh=False)
            self.bar.update(n)
            return
        now = time.perf_counter()
        tenth = 10 * done // total > 10 * self.last_done // total
        if done == total or tenth or now - self.last >= self.every:
            rate = self.seen / max(now - self.t0, 1e-9)
            left = (self.vertices - self.seen) / rate if rate > 0 and done < total else 0.0
            self.log(f"levels {done}/{total}, {self.seen:,} vertices, {rate:,.0f} vertices/s"
                     + (f", about {left:.0f} s left" if done < total else ""))
            self.last, self.last_done = now, done

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _say(line: str) -> None:
    """One line on stderr; a file name with bytes that are not UTF-8 is shown with U+FFFD."""
    try:
        print(line, file=sys.stderr)
    except UnicodeEncodeError:
        print(line.encode("utf-8", "surrogateescape").decode("utf-8", "replace"), file=sys.stderr)


def main(argv=None) -> int:
    return run_door(PROG, parser(), _run, argv)


def lean_pyogrio() -> None:
    """Import pyogrio without pandas and geopandas, for a console script's own process.

    pyogrio (0.10 and later) imports geopandas and pandas, when they are installed, to detect
    them; the project uses only ``pyogrio.raw`` and arrow, so in a console script they would
    cost about 110 MB of memory and half a second of start-up in every run. They are hidden
    while pyogrio is imported and importable again afterwards (only pyogrio's data-frame
    functions then think they are missing). Not used when the project is imported as a library.
    """
    if "pyogrio" in sys.modules:
        return
    hidden = [m for m in ("geopandas", "pandas") if m not in sys.modules]
    for m in hidden:
        sys.modules[m] = None          # makes ``import m`` raise ImportError
    try:
        import pyogrio  # noqa: F401
    except ImportError:
        pass                           # said where it is needed (reading or writing)
    finally:
        for m in hidden:
            if sys.modules.get(m, 0) is None:
                del sys.modules[m]


def run_door(prog: str, argparser: argparse.ArgumentParser, run, argv=None) -> int:
    """Parse ``argv`` and call ``run(args, log)`` with the exit statuses and one-line errors of
    SPEC §13 (shared by every console script of the project)."""
    if argv is None:                   # the console script's own process
        lean_pyogrio()
    try:
        args = argparser.parse_args(argv)
    except SystemExit as exc:          # --help (0) or a usage error (2, already said)
        return int(exc.code or 0)
    quiet = args.quiet

    def log(msg: str) -> None:
        if not quiet:
            _say(f"{prog}: {msg}")

    def fail(msg: str, code: int = 2) -> int:
        _say(f"{prog}: error: {msg}")
        return code

    try:
        with signals_as_interrupt():
            return run(args, log)
    except OutputError as exc:
        return fail(f"{str(exc).splitlines()[0]}; no output written")
    except InputError as exc:
        return fail(str(exc).splitlines()[0] if str(exc) else "bad input")
    except Interrupted as exc:
        return fail(f"interrupted ({exc.name}); no output written", exc.exit_code)
    except (KeyboardInterrupt, Cancelled):
        signum = stop_signal()
        if signum is not None:          # a swallowed Interrupted, noticed by the run's polling
            exc = Interrupted(signum)
            return fail(f"interrupted ({exc.name}); no output written", exc.exit_code)
        return fail("interrupted; no output written", 130)
    except ClusterError as exc:
        return fail(f"{str(exc).splitlines()[0]}; no output written", 1)
    except MemoryError:
        return fail("out of memory; no output written", 1)
    except OSError as exc:
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        return fail(f"{where}{exc.strerror or exc}; no output written", 2)
    except Exception as exc:  # a bug: still one line, unless asked for the traceback
        if os.environ.get("TERRAIN_SKELETON_DEBUG"):
            raise
        first = str(exc).splitlines()[0] if str(exc) else ""
        return fail(f"internal error ({type(exc).__name__}: {first}); no output written. "
                    "Set TERRAIN_SKELETON_DEBUG=1 for the traceback and please report it", 1)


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
    from ..io import vector as io
    from ..skeleton.run import run_skeleton
    from ..io.stream import open_source
    from ..io.output import LAYER_NAMES, GeoPackageWriter
    from ..report import threshold_line

    inp = args.input
    xyz = io.is_xyz(inp)
    mode = args.mode or ("points" if xyz else "lines")
    if xyz and mode == "lines":
        raise InputError(f"{inp}: an x y z text file holds points, not lines; use --mode points")
    out = args.output
    if not out.lower().endswith(".gpkg"):
        raise InputError(f"{out}: the output must be a GeoPackage (.gpkg)")
    check_output(out, [inp])
    params = Params(mode=mode, outlier_sigma=args.outlier_sigma, source_scale=args.source_scale,
                    target_scale=args.target_scale, svo_mm=args.svo_mm, threshold=args.threshold,
                    medial_sampling=not args.no_medial_sampling, sphere_factor=args.sphere_factor)
    t0 = time.perf_counter()
    # read by elevation ranges where the format allows (memory follows the largest level)
    source = open_source(inp, layer=args.layer, elevation_field=args.elevation_field, mode=mode, crs=args.crs)
    params = dataclasses.replace(params, metres_per_unit=source.metres_per_unit)
    domain = io.read_domain(args.domain, source.crs_wkt, log=log) if args.domain else None
    layers = LAYER_NAMES if args.spheres else tuple(n for n in LAYER_NAMES if n != "spheres")
    # made (and its libraries imported) before the run is announced, so that a stop signal
    # from then on meets the run, not an import
    writer = GeoPackageWriter(out, source.crs_wkt, layers, spatial_index=args.spatial_index)
    for line in source.report.lines() + [threshold_line(params)]:
        log(line)
    workers = args.workers if args.workers > 0 else (os.cpu_count() or 1)
    if args.scheduler:
        if args.workers != 1:
            log(f"--workers {args.workers} is not used with --scheduler: the cluster's workers compute the levels")
        if not os.environ.get("TERRAIN_SKELETON_DEBUG"):
            _quiet_distributed()
    # the bar counts each level's vertices as the engine gets them, so that it ends at its total
    sizes = list(source.sizes)
    show = Progress(len(source), sum(sizes), quiet=args.quiet, log=log, sizes=sizes)
    try:
        with writer:
            report = run_skeleton(source, params, writer, workers=workers, scheduler=args.scheduler,
                                  spheres=args.spheres, progress=show.update,
                                  cancelled=lambda: stop_signal() is not None, domain=domain, log=log)
            if stop_signal() is not None:   # stopped after the last poll: no output
                raise Interrupted(stop_signal())
            show.close()
            for line in report.lines(include_read=False):
                log(line)
    finally:
        show.close()
    log(f"wrote {out} in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
