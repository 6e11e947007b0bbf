"""The structure lines in a process of their own, fed the levels as they come (SPEC §18).

With worker processes computing the levels, the runner's own process only routes: it reads the
levels, hands them out, writes the results. The structure lines' work per level (routing each
band, :meth:`~.builder.StructureBuilder.add`) and their lines after the last level
(:meth:`~.builder.StructureBuilder.finish`) would otherwise run there, between the writes,
and make it the run's bottleneck. :class:`StructureProcess` runs a
:class:`~.builder.StructureBuilder` in a process started for the run, with the same two calls:

    lines = StructureProcess(min_area, hull)
    try:
        for level in levels:            # LayerResult, ascending
            lines.add(level)            # sent; at most AHEAD levels wait in the runner
        valleys, ridges, min_area = lines.finish(step, cancelled)
    finally:
        lines.close()

A run that routed its levels' bands in the runner can still have the lines made apart, after
the last level: ``StructureProcess.taking(builder).finish(step, cancelled)`` hands the builder
over (its nodes wait on disk, :mod:`.nodes`), so the lines' arrays do not come on top of the heap
the levels left in the runner.

The process is spawned (a fresh interpreter, none of the runner's memory; forked inside an
application that embeds Python), leaves stop signals to the runner and dies with it
(:func:`~..runsafety.worker_init`). Its errors come back as they were raised (an
:class:`~..model.OutputError` stays one), with the first level that raised one; a process
that ends without a word (killed) is a :class:`StructureProcessError`. Its flow nodes are in
anonymous temporary files it alone holds (:mod:`.nodes`): they go with it, whatever ends it.
"""
from __future__ import annotations

import collections
import concurrent.futures as cf
import dataclasses
import multiprocessing
import os
import sys
import time
from typing import Any

from ..model import Cancelled, ClusterError, LayerResult
from ..runsafety import end_pool, worker_init
from .builder import StructureBuilder

#: levels sent to the process and not yet added, at most: each is held in the runner until
#: the process took it, so this bounds what a slow process costs the runner's memory
AHEAD = 4
#: seconds between the runner's looks at ``cancelled`` and the progress while it waits
POLL = 0.1


class StructureProcessError(ClusterError):
    """The structure lines' process ended without finishing (killed, out of memory): one line,
    as for a lost Dask cluster (a part of the run computed elsewhere was lost)."""


# --------------------------------------------------------------------------------------------
# in the structure lines' process

_builder: StructureBuilder | None = None
_steps = None                   # the queue the finish's progress goes back by
_seconds = 0.0                  # the builder's own seconds, in this process


def _start(parent: int, min_area, hull, steps, builder: StructureBuilder | None = None) -> None:
    """Initializer of the process: signals to the runner, die with it, a builder (``builder``:
    the one the runner handed over, its levels all in)."""
    global _builder, _steps, _seconds
    worker_init(parent)
    _builder = builder if builder is not None else StructureBuilder(min_area, hull)
    _steps, _seconds = steps, 0.0


def _add(level: LayerResult) -> None:
    global _seconds
    assert _builder is not None, "the structure lines' process without its builder"
    t = time.perf_counter()
    _builder.add(level)
    _seconds += time.perf_counter() - t


def _finish():
    """(valleys, ridges, min_area, seconds of the builder in this process)."""
    global _builder, _seconds
    assert _builder is not None, "the structure lines' process without its builder"
    t = time.perf_counter()
    builder, _builder = _builder, None
    steps = _steps
    valleys, ridges, used = builder.finish(step=None if steps is None else steps.put)
    return valleys, ridges, used, _seconds + time.perf_counter() - t


# --------------------------------------------------------------------------------------------
# in the runner


def _context():
    """How the process starts: spawned (a fresh interpreter, none of the runner's memory) where
    this process runs a Python interpreter; forked inside an application that embeds Python
    (QGIS), whose executable would start the application."""
    python = os.path.basename(sys.executable or "").lower().startswith("python")
    return multiprocessing.get_context("spawn" if python else "fork")


def fresh_processes() -> bool:
    """Is the process started fresh (spawned: a new interpreter, none of this process's pages)
    with the descriptors of the nodes' files handed to it (POSIX)? A forked process would count
    this one's pages again."""
    return os.name == "posix" and _context().get_start_method() == "spawn"


class StructureProcess:
    """A :class:`~.builder.StructureBuilder` in a process of its own (SPEC §18): fed the levels
    as they come, or (:meth:`taking`) handed a builder whose levels are all in, for its lines.

    Parameters
    ----------
    min_area, hull : those of :class:`~.builder.StructureBuilder`

    Attributes
    ----------
    seconds : ((stage, seconds), ...) once :meth:`finish` returned: ``structure process`` the
        builder's own time in its process (its levels and its lines), ``waiting for structure
        lines`` the runner's time waiting for it (a level held back beyond :data:`AHEAD`, the
        lines)

    Notes
    -----
    The process starts with the first level (by then the levels' worker processes, forked from
    the runner, have started: no fork meets this one's threads).
    """

    def __init__(self, min_area: float | None = None, hull=None):
        self.min_area = min_area
        self.hull = hull
        self._pool: cf.ProcessPoolExecutor | None = None
        self._steps: Any = None
        self._added: collections.deque = collections.deque()    # futures of the levels sent, in order
        self._waited = 0.0
        self._handed: StructureBuilder | None = None     # a builder for the process to take
        self.seconds: tuple = ()

    @classmethod
    def taking(cls, builder: StructureBuilder) -> StructureProcess:
        """The process that makes the lines of ``builder``, whose levels are all in
        (:meth:`~.builder.StructureBuilder.end_levels` is called here). The builder goes to
        the process as it starts, its nodes' files by their descriptors (:mod:`.nodes`), and is
        closed here: the lines are made in a fresh interpreter (where :func:`fresh_processes`),
        beside the heap the levels left in this one rather than on top of it. Only
        :meth:`finish` is called then."""
        builder.end_levels()
        lines = cls(builder.min_area, builder.hull)
        lines._handed = builder
        return lines

    def _started(self) -> cf.ProcessPoolExecutor:
        if self._pool is None:
            ctx = _context()
            self._steps = ctx.SimpleQueue()
            self._pool = cf.ProcessPoolExecutor(1, mp_context=ctx, initializer=_start,
                                                initargs=(os.getpid(), self.min_area, self.hull, self._steps,
                                                          self._handed))
        return self._pool

    def _submit(self, fn, *args):
        """``fn(*args)`` sent to the process (started with the first); a builder handed over
        went with its start and is closed here."""
        future = self._call(lambda: self._started().submit(fn, *args))
        handed, self._handed = self._handed, None
        if handed is not None:
            handed.close()
        return future

    def add(self, level: LayerResult) -> None:
        """Send the next level up (results in ascending order); an error the process met with
        an earlier level is raised here."""
        # (the process keeps of a level its contours and triangulation, not its branches)
        level = dataclasses.replace(level, kept=level.kept.__class__.empty(), pruned=level.pruned.__class__.empty())
        if self._handed is not None:
            raise RuntimeError("a level added to the process of a builder whose levels are all in")
        self._added.append(self._submit(_add, level))
        t = time.perf_counter()
        while self._added and (self._added[0].done() or len(self._added) > AHEAD):
            self._result(self._added.popleft())
        self._waited += time.perf_counter() - t

    def finish(self, step=None, cancelled=None):
        """(valleys, ridges) as :class:`~.builder.StructureLines`, and the min_area used: those
        of :meth:`StructureBuilder.finish <.builder.StructureBuilder.finish>`, made in the
        process while this one waits, calling ``step(fraction)`` as they come and polling
        ``cancelled`` every :data:`POLL` seconds (True: the process is ended and
        :class:`~..model.Cancelled` raised)."""
        t = time.perf_counter()
        future = self._submit(_finish)
        pending = collections.deque([*self._added, future])
        self._added.clear()
        out: Any = None
        while True:
            while pending and pending[0].done():     # (an earlier level's error first)
                out = self._result(pending.popleft())
            if not pending:
                break
            self._steps_to(step, cancelled)
            cf.wait([pending[0]], timeout=POLL)
        valleys, ridges, used, own = out
        self._steps_to(step, cancelled)
        waited = self._waited + time.perf_counter() - t
        self.seconds = (("structure process", own), ("waiting for structure lines", waited))
        return valleys, ridges, used

    def _steps_to(self, step, cancelled) -> None:
        """Hand the fractions the process sent on to ``step``, polling ``cancelled`` before
        each (and once when none came), as the builder does in this process."""
        q = self._steps
        while True:
            if cancelled is not None and cancelled():
                self.close(abort=True)
                raise Cancelled("cancelled")
            if q is None or q.empty():
                return
            fraction = q.get()
            if step is not None:
                step(fraction)

    def _call(self, submit):
        try:
            return submit()
        except cf.BrokenExecutor:
            raise self._lost() from None

    def _result(self, future):
        try:
            return future.result()
        except cf.BrokenExecutor:
            raise self._lost() from None

    def _lost(self) -> StructureProcessError:
        self.close(abort=True)
        return StructureProcessError("the structure lines' process ended before its lines were made "
                                     "(killed, or out of memory)")

    def close(self, abort: bool = False) -> None:
        """End the process (``abort``: at once, its work dropped); its temporary files go with it."""
        handed, self._handed = self._handed, None
        if handed is not None:          # (never sent)
            handed.close()
        pool, self._pool = self._pool, None
        if pool is None:
            return
        end_pool(pool, abort)
        if self._steps is not None:
            self._steps.close()
            self._steps = None
