"""What the command lines share: argument types, the one-line errors and exit statuses of
SPEC §13 (:func:`run_door`), the progress display, and a lean pyogrio import."""
from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Any

from ..contours import as_number
from ..io.gdal import LEAN_PYOGRIO, lean_pyogrio  # noqa: F401  (lean_pyogrio: the scripts' and tests' name)
from ..model import Cancelled, ClusterError, InputError, OutputError, ParameterError
from ..progress import TimeLeft
from ..runsafety import Interrupted, signals_as_interrupt, stop_signal


def number_type(strict: bool):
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


positive, non_negative = number_type(True), number_type(False)


#: the input of every command
CONTOUR_INPUT = "contour file fiona reads (GeoPackage, Shapefile, GeoJSON, ...)"


def add_input_arguments(p: argparse.ArgumentParser, output: str, output_help: str,
                        input_help: str = CONTOUR_INPUT) -> None:
    """The arguments every command shares, in this order: INPUT, ``-o`` (metavar ``output``),
    ``--layer``, ``--crs``, ``--elevation-field``."""
    p.add_argument("input", metavar="INPUT", help=input_help)
    p.add_argument("-o", "--output", required=True, metavar=output, help=output_help)
    p.add_argument("--layer", metavar="NAME", help="layer of a multi-layer input file")
    p.add_argument("--crs", metavar="CRS",
                   help="CRS of the input's coordinates (EPSG:32633, WKT, PROJ), for a file without one "
                        "(replaces the file's own)")
    p.add_argument("--elevation-field", metavar="FIELD",
                   help="field with the elevation, numeric or text holding numbers (default: the geometry's Z, "
                        "else a numeric field named like an elevation)")


def add_scale_arguments(p: argparse.ArgumentParser) -> None:
    """``--source-scale``, ``--target-scale``, ``--svo-mm``: the smallest visible object (SPEC §8)."""
    p.add_argument("--source-scale", type=positive, default=10000.0, metavar="SS",
                   help="source scale denominator (default 10000)")
    p.add_argument("--target-scale", type=positive, default=50000.0, metavar="ST",
                   help="target scale denominator, at least the source's (default 50000)")
    p.add_argument("--svo-mm", type=positive, default=0.6, metavar="D",
                   help="smallest visible diameter on the target map, mm (default 0.6)")


def add_quiet_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quiet", action="store_true", help="no progress and no notes")


def worker_count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError("must be 0 (all cores) or more")
    return value


class Parser(argparse.ArgumentParser):
    """argparse with the one-line error of SPEC §13 (no usage block)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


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
                 sizes=None, prog: str = "terrain-skeleton"):
        self.levels, self.vertices, self.log, self.every = levels, vertices, log, every
        self.sizes = list(sizes) if sizes is not None else None
        self.stream = stream or sys.stderr
        self.quiet = quiet
        self.bar = None
        self.after_bar: Any = None              # the bar of the work after the last level (:meth:`after`)
        self.t_after: float | None = None       # when that work began
        self.seen = 0
        #: vertices counted by :meth:`stage` for levels not done yet, by level (the next level is
        #: computed before the one before it is reported done)
        self.partial: dict = {}
        self.t0 = self.last = time.perf_counter()
        self.last_done = 0
        self.left = TimeLeft(levels, vertices)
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
                self.bar = tqdm(total=vertices, unit=" vertices", unit_scale=True, desc=prog,
                                file=self.stream, dynamic_ncols=sized, ncols=None if sized else 100,
                                nrows=None if sized else 24, postfix=f"level 0/{levels}")

    def update(self, done: int, total: int, result, vertices: float | None = None) -> None:
        """Level ``done`` of ``total`` is done: it had ``vertices`` (else its entry in ``sizes``,
        else the samples of ``result``'s report)."""
        if vertices is not None:
            n = int(vertices)
        elif self.sizes is not None and 0 < done <= len(self.sizes):
            n = int(self.sizes[done - 1])
        else:
            n = int(getattr(getattr(result, "report", None), "input_samples", 0) or 0)
        self.seen += n
        partial = self.partial.pop(done - 1, 0)
        self.left.update(done, n)
        if self.quiet:
            return
        if self.bar is not None:
            self.bar.set_postfix_str(f"level {done}/{total}", refresh=False)
            self.bar.update(n - partial)
            return
        now = time.perf_counter()
        tenth = 10 * done // total > 10 * self.last_done // total
        if done == total or tenth or now - self.last >= self.every:
            self.log(self.left.line())
            self.last, self.last_done = now, done

    def stage(self, level: int, fraction: float, vertices: int | None = None) -> None:
        """Inside level ``level`` (0-based, of ``vertices``, else its entry in ``sizes``),
        ``fraction`` of its work is done: the bar moves on, and without a bar a line comes every
        ``every`` seconds (one level can take minutes)."""
        if vertices is None and self.sizes is not None and 0 <= level < len(self.sizes):
            vertices = self.sizes[level]
        if self.quiet or vertices is None:
            return
        part = int(vertices * min(max(fraction, 0.0), 1.0))
        counted = self.partial.get(level, 0)
        if part <= counted:
            return
        self.partial[level] = part
        if self.bar is not None:
            self.bar.update(part - counted)
            return
        now = time.perf_counter()
        if now - self.last >= self.every:
            seen = self.seen + sum(self.partial.values())
            rate = seen / max(now - self.t0, 1e-9)
            left = (self.vertices - seen) / rate if rate > 0 else 0.0
            self.log(f"levels {level}/{self.levels} and {fraction:.0%} of level {level + 1}, {seen:,} vertices, "
                     f"{rate:,.0f} vertices/s, about {left:.0f} s left")
            self.last = now

    def after(self, what: str, fraction: float) -> None:
        """The work after the last level (``what``: "structure lines"), ``fraction`` of it
        done: a bar of its own on a terminal (the levels' bar closed), else a line every
        ``every`` seconds with the time left at the rate so far."""
        if self.quiet:
            return
        now = time.perf_counter()
        if fraction <= 0.0 or self.t_after is None:
            self.t_after = now
        began = self.t_after
        if getattr(self.stream, "isatty", lambda: False)():
            try:
                from tqdm import tqdm
            except ImportError:
                tqdm = None
            if tqdm is not None:
                if self.after_bar is None:
                    cols, rows = _terminal_size(self.stream)
                    sized = cols > 0 and rows > 0
                    self.after_bar = tqdm(total=100, unit="%", desc=what, file=self.stream,
                                          dynamic_ncols=sized, ncols=None if sized else 100,
                                          nrows=None if sized else 24)
                self.after_bar.update(max(0, int(100 * min(fraction, 1.0)) - self.after_bar.n))
                if fraction >= 1.0:
                    self.after_bar.close()
                return
        if now - self.last >= self.every and 0.0 < fraction < 1.0:
            spent = now - began
            self.log(f"{what}: {fraction:.0%}, about {spent / fraction - spent:.0f} s left")
            self.last = now

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
        if self.after_bar is not None:
            self.after_bar.close()
            self.after_bar = None


def say(line: str) -> None:
    """One line on stderr; a file name with bytes that are not UTF-8 is shown with U+FFFD."""
    try:
        print(line, file=sys.stderr)
    except UnicodeEncodeError:
        print(line.encode("utf-8", "surrogateescape").decode("utf-8", "replace"), file=sys.stderr)


def run_door(prog: str, argparser: argparse.ArgumentParser, run, argv=None) -> int:
    """Parse ``argv`` and call ``run(args, log)`` with the exit statuses and one-line errors of
    SPEC §13 (shared by every console script of the project)."""
    if argv is None:                   # the console script's own process: pyogrio lean, when needed
        LEAN_PYOGRIO[0] = True
    try:
        args = argparser.parse_args(argv)
    except SystemExit as exc:          # --help (0) or a usage error (2, already said)
        return int(exc.code or 0)
    quiet = args.quiet

    def log(msg: str) -> None:
        if not quiet:
            say(f"{prog}: {msg}")

    def fail(msg: str, code: int = 2) -> int:
        say(f"{prog}: error: {msg}")
        return code

    try:
        with signals_as_interrupt():
            return run(args, log)
    except OutputError as exc:
        return fail(f"{str(exc).splitlines()[0]}; no output written")
    except ParameterError as exc:
        # the core's rule and words, the parameter named by its flag (the core's name is the dest)
        flag = "--" + exc.parameter.replace("_", "-") if exc.parameter in vars(args) else exc.parameter
        return fail(exc.worded(flag).splitlines()[0])
    except InputError as exc:
        return fail(str(exc).splitlines()[0] if str(exc) else "bad input")
    except Interrupted as exc:
        return fail(f"interrupted ({exc.name}); no output written", exc.exit_code)
    except (KeyboardInterrupt, Cancelled):
        signum = stop_signal()
        if signum is not None:          # a swallowed Interrupted, noticed by the run's polling
            stop = Interrupted(signum)
            return fail(f"interrupted ({stop.name}); no output written", stop.exit_code)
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
