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


def _start(parent: int, min_area, hull, steps) -> None:
    """Initializer of the process: signals to the runner, die with it, a builder."""
    global _builder, _steps, _seconds
    worker_init(parent)
    _builder, _steps, _seconds = StructureBuilder(min_area, hull), steps, 0.0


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


class StructureProcess:
    """A :class:`~.builder.StructureBuilder` in a process of its own (SPEC §18).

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
        self.seconds: tuple = ()

    def _started(self) -> cf.ProcessPoolExecutor:
        if self._pool is None:
            ctx = _context()
            self._steps = ctx.SimpleQueue()
            self._pool = cf.ProcessPoolExecutor(1, mp_context=ctx, initializer=_start,
                                                initargs=(os.getpid(), self.min_area, self.hull, self._steps))
        return self._pool

    def add(self, level: LayerResult) -> None:
        """Send the next level up (results in ascending order); an error the process met with
        an earlier level is raised here."""
        # (the process keeps of a level its contours and triangulation, not its branches)
        level = dataclasses.replace(level, kept=level.kept.__class__.empty(), pruned=level.pruned.__class__.empty())
        self._added.append(self._call(lambda: self._started().submit(_add, level)))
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
        pool = self._started()
        future = self._call(lambda: pool.submit(_finish))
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
        pool, self._pool = self._pool, None
        if pool is None:
            return
        end_pool(pool, abort)
        if self._steps is not None:
            self._steps.close()
            self._steps = None
