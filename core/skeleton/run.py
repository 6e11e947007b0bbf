"""The engine: stream levels through the per-level stage and write results as they come.

SPEC §1, §10, §11, §13. Level *i* is processed with the raw contour layers of *i − 1* and *i + 1*
at hand (a window of three); arcs (*i*, *i − 1*) and spheres (*i − 1*, *i*) are made as soon as
both level results exist, where the levels are made (in this process, by the worker processes
or on the Dask cluster: the runner's own process only writes), and every layer gets its
features in level order, so the output is the same (features, order, fids) whether the levels
run in this process, in worker processes or on a Dask cluster. Only the window of raw layers,
the levels in flight and the previous level's result are held: memory follows the largest
level, not the dataset.

    report = run_skeleton(source, params, writer, workers=2)

``source`` is a :class:`LevelSource` (or anything with its attributes); ``writer`` has a
``write(table)`` method (:class:`~.output.GeoPackageWriter`, the QGIS sinks). Where a level is
computed is :mod:`.executors`' business; with workers (and a core to spare) the structure lines
are made in a process of their own (:class:`~..structure.StructureProcess`), and a large run's
lines routed here are handed to a fresh one after the last level (:func:`lines_apart`).
"""
from __future__ import annotations

import collections
import contextlib
import dataclasses
import functools
import os
from dataclasses import dataclass
from typing import Callable, Generator

import numpy as np

from ..domain import Domain
from ..io.tables import arc_table, branch_table, crust_table, node_table, sphere_table, structure_table
from ..levels import plan_of
from ..model import Arcs, Cancelled, InputError, LayerResult, Params, Result, Spheres
from ..report import LevelReport, RunReport, StageClock, add_seconds, threshold_line
from ..source import check_points_levels, source_of
from ..structure import StructureBuilder, StructureProcess, check_min_area, fresh_processes
from .arcs import NO_ARCS
from .executors import (
    DaskExecutor,
    LevelTask,
    ProcessExecutor,
    SerialExecutor,
    for_neighbours,
)
from .spheres import NO_SPHERES

# --------------------------------------------------------------------------------------------
# the run

@dataclass(frozen=True)
class LevelLinks:
    """The arcs from one level to the level below and the spheres of the level below.

    Attributes
    ----------
    bases : (branch, node) id bases of the upper level (ids are unique over the run, SPEC §15)
    below_bases : the same of the level below
    arcs : the arcs, ``lost_arcs`` the kept vertices of the upper level left without one
    spheres : the spheres of the level below (None when not asked for), ``degenerate`` those
        left out as flat
    seconds : ((stage, seconds), ...) of the arcs and spheres, wherever they were made
    """

    bases: tuple
    below_bases: tuple
    arcs: Arcs
    lost_arcs: int = 0
    spheres: Spheres | None = None
    degenerate: int = 0
    seconds: tuple = ()


@dataclass(frozen=True)
class LevelProducts:
    """What the run gives for one level, in level order (local coordinates).

    Attributes
    ----------
    result : the level's :class:`~..model.LayerResult`
    bases : (branch, node) id bases of this level (ids are unique over the run, SPEC §15)
    links : the :class:`LevelLinks` made since the previous level's products, in level order:
        with workers the arcs between a level and the one below are made by the workers too,
        and come with a later level's products (each pair once, in order; all by the last)
    seconds : ((stage, seconds), ...) the runner's own process spent since the previous level:
        reading levels, waiting for the workers; serially also the arcs and spheres (in the
        links' seconds)
    """

    result: LayerResult
    bases: tuple
    links: tuple = ()
    seconds: tuple = ()


#: the heap a level freed is given back to the system once the level went out (glibc's
#: ``malloc_trim``): the levels differ in size, and the pieces a large one left would otherwise
#: stay resident through every level after it (docs/performance.md)
TRIM_EACH_LEVEL = True

#: with workers, a level's links wait for at most this many later levels' results before the
#: runner waits for them (their futures hold no result in this process)
LINKS_AHEAD = 4


def skeleton_levels(source, params: Params, *, workers: int = 1, scheduler=None, spheres: bool = False,
                    cancelled: Callable[[], bool] | None = None, domain: Domain | None = None,
                    log: Callable[[str], None] | None = None,
                    stage: Callable[[int, float, int], None] | None = None) -> Generator[LevelProducts, None, None]:
    """The levels of the 3D terrain skeleton, one :class:`LevelProducts` after the other, in
    ascending order: the one runner that :func:`run_skeleton` (tables to a writer) and
    :func:`compute_skeleton` (a whole :class:`~..model.Result`) consume.

    Level *i* is computed with the raw layers of *i − 1* and *i + 1* at hand, in this process,
    in ``workers`` worker processes or on the Dask cluster ``scheduler``; only the window of raw
    layers, the levels in flight and the previous level's result are held. The parameters are
    those of :func:`run_skeleton` (``stage`` too). Close the generator (or exhaust it) to end the workers.
    """
    src = source_of(source)
    total = len(src.elevations)
    if total == 0:
        raise InputError("no contour layers in the input")
    plan = plan_of(src, domain)

    def check():
        if cancelled is not None and cancelled():
            raise Cancelled("cancelled")

    ex: SerialExecutor | ProcessExecutor | DaskExecutor
    if scheduler is not None:
        ex = DaskExecutor(scheduler, log)
        depth = 2 * max(1, sum(ex.client.nthreads().values()))
    elif workers > 1 and total > 1:
        ex = ProcessExecutor(workers)
        depth = 2 * workers
    else:
        ex = SerialExecutor(check, stage)
        depth = 1
    branch_base = node_base = 0          # ids are unique over the run (SPEC §15)
    prev_bases = (0, 0)
    pending: collections.deque = collections.deque()   # futures of levels in flight, in level order
    links: collections.deque = collections.deque()     # (future, bases, below bases), level order
    window: dict = {}                    # raw layers read and still needed
    prev = prev_future = None
    ok = False
    clock = StageClock()
    # with workers the time between the runner's stages is spent waiting for them; serially it
    # is the levels' own stages, which their reports hold
    serial = isinstance(ex, SerialExecutor)

    def idle():
        clock.skip() if serial else clock.lap("waiting for workers")

    try:
        def layer(i):
            if i not in window:
                idle()
                window[i] = src.level(i)
                clock.lap("read")
            return window[i]

        nxt = 0

        def feed():
            nonlocal nxt
            while nxt < total and len(pending) < depth:
                i = nxt
                task = LevelTask(layer(i), layer(i - 1) if i > 0 else None,
                                 layer(i + 1) if i + 1 < total else None, params, plan)
                pending.append(ex.submit(task))
                window.pop(i - 1, None)
                nxt += 1

        feed()
        while pending:
            check()
            future = pending.popleft()
            res = ex.result(future)
            if not serial:      # (the workers go on while this level is linked and handed out)
                feed()
            idle()
            bases = (branch_base, node_base)
            if prev is not None:
                links.append((ex.submit_links(res, future, prev, prev_future, spheres, params.sphere_factor),
                              bases, prev_bases))
                clock.skip()            # (serially: the links' own seconds)
            done = []
            while links and (links[0][0].done() or len(links) > LINKS_AHEAD or not pending):
                link, b, bb = links.popleft()
                done.append(LevelLinks(b, bb, *ex.result(link)))
                idle()
            seconds, clock.seconds = clock.items(), {}
            yield LevelProducts(res, bases, tuple(done), seconds)
            clock.skip()
            prev_bases = bases
            branch_base += len(res.kept) + len(res.pruned)
            node_base += len(res.nodes)
            prev, prev_future = for_neighbours(res), future
            if serial:          # the next level is made once this one went out: one level held
                del res, future
            if TRIM_EACH_LEVEL:
                _give_back_heap()
            if serial:
                feed()
        check()
        ok = True
    finally:
        ex.close(abort=not ok)


def run_skeleton(source, params: Params, output, *, layer: str | None = None, elevation_field: str | None = None,
                 crs: str | None = None, domain: Domain | str | None = None, workers: int = 1, scheduler=None,
                 spheres: bool = False, spatial_index: bool = False,
                 progress: Callable[[int, int, float], None] | None = None,
                 cancelled: Callable[[], bool] | None = None,
                 log: Callable[[str], None] | None = None, structure: bool = True,
                 min_area: float | None = None,
                 stage: Callable[[int, float, int], None] | None = None,
                 structure_stage: Callable[[float], None] | None = None) -> RunReport:
    """Compute the 3D terrain skeleton level by level and write every level's tables as they come;
    then, with ``structure``, the structure lines (SPEC §18).

    Parameters
    ----------
    source : path of a contour (or ``x y z``) file, read by elevation ranges where the format
        allows it; or a LevelSource, Contours or a list of ContourLayer
    params : Params (its ``metres_per_unit`` is taken from the source's CRS)
    output : path of the GeoPackage to write (replaced only once complete), or a writer with
        ``write(table)``, which receives per level in ascending order its ``skeleton``,
        ``pruned`` and ``crust`` tables, then the ``arcs`` to the level below and (``spheres``)
        the spheres of the level below, then its ``nodes``
    layer, elevation_field, crs : how to read a file ``source`` (see :func:`~..io.open_source`)
    domain : Domain in world coordinates, or the path of a polygon file: the data domain (SPEC
        §15); default the convex hull of all samples of all levels
    workers : levels computed at once in worker processes (1: in this process)
    scheduler : address of a Dask ``distributed`` scheduler, or a ``distributed.Client``;
        the levels then run on its workers (``workers`` is ignored)
    spheres : also compute and write the spheres (SPEC §11)
    spatial_index : give a GeoPackage ``output`` a spatial index per layer
    progress : called as ``progress(done, total, vertices)``: once with ``done = 0`` before the
        first level (``vertices``: all of them), then after each level, in order (its vertices)
    cancelled : polled between levels; when it returns True, :class:`Cancelled` is raised
    log : called with each line a user should read (what was read, the pruning rule, what the
        run made; a Dask cluster without workers yet), in order
    structure : also make the structure lines, the tables ``valleys`` and ``ridges`` written
        after the last level (:mod:`..structure`: each level's nodes are collected as it passes)
    min_area : contributing area (square ground units) at which a structure line begins;
        None: a square of 8 contour spacings a side
    stage : called as ``stage(level, fraction, vertices)`` inside a level computed in this
        process (``workers`` 1), with the share of that level's work done and its vertices: a
        level of millions of vertices takes minutes, and ``progress`` comes only at its end
    structure_stage : called as ``structure_stage(fraction)`` while the structure lines are
        made after the last level (0 at their start, 1 at their end); ``cancelled`` is polled
        as often there

    Returns
    -------
    RunReport
    """
    say = log or (lambda line: None)
    min_area = check_min_area(min_area)
    source = os.fspath(source) if isinstance(source, os.PathLike) else source
    output = os.fspath(output) if isinstance(output, os.PathLike) else output
    domain = os.fspath(domain) if isinstance(domain, os.PathLike) else domain
    if isinstance(source, str):
        _check_xyz(source, params)
    if isinstance(output, str):
        from ..runsafety import check_output
        if not output.lower().endswith(".gpkg"):
            raise InputError(f"{output}: the output must be a GeoPackage (.gpkg)")
        check_output(output, [source] if isinstance(source, str) else [])
    src, params = open_levels(source, params, layer=layer, elevation_field=elevation_field, crs=crs)
    if isinstance(domain, str):
        from .. import io
        domain = io.read_domain(domain, src.crs_wkt, log=say)
    writer = output
    if isinstance(output, str):
        from ..io.output import GeoPackageWriter
        from ..io.tables import LAYER_NAMES, STRUCTURE_LAYERS
        # made (and its libraries imported) before the run is announced, so that a stop signal
        # from then on meets the run, not an import
        left_out = (() if spheres else ("spheres",)) + (() if structure else STRUCTURE_LAYERS)
        writer = GeoPackageWriter(output, src.crs_wkt, tuple(n for n in LAYER_NAMES if n not in left_out),
                                  spatial_index=spatial_index)
    try:
        for line in src.report.lines() + [threshold_line(params, src.report.unit)]:
            say(line)
        report = _stream(src, params, writer, workers=workers, scheduler=scheduler, spheres=spheres,
                         progress=progress, cancelled=cancelled, domain=domain, log=log,
                         structure=structure, min_area=min_area, stage=stage, structure_stage=structure_stage)
        if cancelled is not None and cancelled():       # stopped after the last poll: no output
            raise Cancelled("cancelled")
        for line in report.lines(include_read=False):
            say(line)
        if writer is not output:
            clock = StageClock()
            writer.close()
            clock.lap("output")
            seconds = add_seconds(dict(report.seconds), clock.items())
            report = dataclasses.replace(report, seconds=tuple(seconds.items()))
    except BaseException:
        if writer is not output:
            writer.abort()
        raise
    return report


def structure_process_pays(workers: int, scheduler, levels: int) -> bool:
    """Do the structure lines get a process of their own? On a Dask cluster, and with worker
    processes when a core is left beside them: on two cores with two workers the split gained
    no time and cost memory (docs/performance.md), as the run's CPU, not the runner, bounds it."""
    if levels < 2:
        return False
    return scheduler is not None or 1 < workers < (os.cpu_count() or 1)


#: a run whose levels' bands were routed in the runner has its structure lines made in a fresh
#: process after the last level from this many flow nodes (valleys and ridges) on: the fresh
#: interpreter costs about 60 MB and half a second, the lines' arrays about 100 bytes a node,
#: which in the runner come on top of the heap the levels left (docs/performance.md)
LINES_APART_NODES = 1_000_000


def lines_apart(builder: StructureBuilder) -> bool:
    """Are the lines of ``builder`` (levels routed in this process) made in a fresh process
    (:meth:`~..structure.StructureProcess.taking`)? From :data:`LINES_APART_NODES` nodes on,
    where the process is spawned (a forked one would count this one's pages again)."""
    return builder.nodes >= LINES_APART_NODES and fresh_processes()


def _stream(src, params: Params, writer, *, workers, scheduler, spheres, progress, cancelled, domain,
            log, structure=False, min_area=None, stage=None, structure_stage=None) -> RunReport:
    """The levels of :func:`skeleton_levels` as tables to ``writer``, then (``structure``) the
    structure lines; the run's report. With workers and a core to spare (or a Dask cluster)
    the structure lines are made in a process of their own (:class:`~..structure.StructureProcess`), fed each level
    as it passes, so that this process only routes the levels and writes."""
    builder: StructureBuilder | StructureProcess | None = None
    if structure:
        own = structure_process_pays(workers, scheduler, len(src.elevations))
        builder = (StructureProcess if own else StructureBuilder)(min_area, getattr(src, "hull", None))
    ok = False
    try:
        report = _levels_and_lines(src, params, writer, builder, workers=workers, scheduler=scheduler,
                                   spheres=spheres, progress=progress, cancelled=cancelled, domain=domain,
                                   log=log, stage=stage, structure_stage=structure_stage)
        ok = True
        return report
    finally:
        if isinstance(builder, StructureProcess):
            builder.close(abort=not ok)


def _levels_and_lines(src, params: Params, writer, builder, *, workers, scheduler, spheres, progress, cancelled,
                      domain, log, stage, structure_stage) -> RunReport:
    total = len(src.elevations)
    sizes = list(getattr(src, "sizes", [0] * total))
    origin = np.asarray(src.origin, dtype=float)
    levels = []
    n_arcs = n_spheres = dropped = degenerate = 0
    seconds: dict = {}
    if progress:
        progress(0, total, float(sum(sizes)))
    with contextlib.closing(skeleton_levels(src, params, workers=workers, scheduler=scheduler, spheres=spheres,
                                            cancelled=cancelled, domain=domain, log=log, stage=stage)) as stream:
        done = 0
        for out in stream:      # (not enumerate: its reused tuple would hold the level through the next)
            done += 1
            clock = StageClock()
            add_seconds(seconds, out.seconds)
            res, bases = out.result, out.bases
            if isinstance(builder, StructureProcess):     # sent first: it works while this one writes
                builder.add(res)
                clock.lap("structure")
            for name in ("skeleton", "pruned"):
                writer.write(branch_table(name, res, origin, *bases))
            writer.write(crust_table(res, origin))
            for link in out.links:      # (each layer gets its features in level order)
                add_seconds(seconds, link.seconds)
                n_arcs += len(link.arcs.upper)
                dropped += link.lost_arcs
                writer.write(arc_table(link.arcs, origin, link.bases, link.below_bases))
                if link.spheres is not None:
                    n_spheres += len(link.spheres.radius)
                    degenerate += link.degenerate
                    writer.write(sphere_table(link.spheres, origin))
            writer.write(node_table(res, origin, bases[1]))
            clock.lap("output")
            if isinstance(builder, StructureBuilder):
                builder.add(res)
                clock.lap("structure")
            add_seconds(seconds, clock.items())
            levels.append(_report_of(res))
            del res, out
            if progress:
                progress(done, total, float(sizes[done - 1]) if done <= len(sizes) else 0.0)
    made = None
    if builder is not None:
        clock = StageClock()
        valleys, ridges, used = _lines_of(builder, structure_stage, cancelled)
        if isinstance(builder, StructureProcess):
            clock.skip()
            add_seconds(seconds, builder.seconds)
        else:
            clock.lap("structure")      # (made here or handed to a process of their own)
        writer.write(structure_table("valleys", valleys, origin))
        writer.write(structure_table("ridges", ridges, origin))
        clock.lap("output")
        add_seconds(seconds, clock.items())
        made = (len(valleys), len(ridges), used)
    return RunReport(src.report, tuple(levels), arcs=n_arcs, spheres=n_spheres,
                     dropped_arcs=dropped, degenerate_spheres=degenerate,
                     pruning=threshold_line(params, src.report.unit), output_crs=getattr(src, "reprojected_to", None),
                     structure=made, seconds=tuple(seconds.items()))


def _lines_of(builder, step, cancelled):
    """The structure lines of ``builder`` after the last level: in its own process, in a fresh
    process it is handed to (:func:`lines_apart`), or here."""
    if isinstance(builder, StructureBuilder) and lines_apart(builder):
        apart = StructureProcess.taking(builder)
        ok = False
        try:
            _give_back_heap()
            out = apart.finish(step=step, cancelled=cancelled)
            ok = True
            return out
        finally:
            apart.close(abort=not ok)
    if isinstance(builder, StructureProcess):
        # the levels' workers have ended and their results are freed: the lines have the memory
        _give_back_heap()
    return builder.finish(step=step, cancelled=cancelled)


def _check_xyz(source: str, params: Params) -> None:
    from .. import io
    if io.is_xyz(source) and params.mode == "lines":
        raise InputError(f"{source}: an x y z text file holds points, not lines; use --mode points")


def open_levels(source, params: Params, *, layer: str | None = None, elevation_field: str | None = None,
                crs: str | None = None):
    """The level source of ``source`` (a path is read by elevation ranges where the format
    allows it, so memory follows the largest level) and ``params`` with the source's
    ``metres_per_unit``; points mode's spot-height check done (SPEC §4).

    Returns
    -------
    (LevelSource, Params)
    """
    source = os.fspath(source) if isinstance(source, os.PathLike) else source
    if isinstance(source, str):
        from .. import io
        _check_xyz(source, params)
        src = io.open_source(source, layer=layer, elevation_field=elevation_field, mode=params.mode, crs=crs)
    else:
        src = source_of(source)
    params = dataclasses.replace(params, metres_per_unit=src.metres_per_unit)
    check_points_levels(src, params.mode)
    return src, params


def compute_skeleton(source, params: Params, *, layer: str | None = None, elevation_field: str | None = None,
                     crs: str | None = None, workers: int = 1, spheres: bool = True,
                     progress: Callable[[int, int, float], None] | None = None,
                     cancelled: Callable[[], bool] | None = None, domain: Domain | None = None) -> Result:
    """The whole 3D terrain skeleton in memory: every level's result, the arcs and the spheres.

    For scripts and tests on data that fits in memory; the parameters are those of
    :func:`run_skeleton` (the same levels, from the same runner; ``source`` a path, read as it
    reads one with ``layer``, ``elevation_field`` and ``crs`` and its CRS's unit taken, or the
    sources it takes, ``params`` then used as given). Coordinates stay local: add
    ``result.origin``.

    Returns
    -------
    Result
    """
    if isinstance(source, (str, os.PathLike)):
        src, params = open_levels(source, params, layer=layer, elevation_field=elevation_field, crs=crs)
    else:
        src = source_of(source)
    total = len(src.elevations)
    results, arcs, found = [], [], []
    dropped = degenerate = 0
    with contextlib.closing(skeleton_levels(src, params, workers=workers, spheres=spheres,
                                            cancelled=cancelled, domain=domain)) as stream:
        done = 0
        for out in stream:      # (not enumerate: its reused tuple would hold the level through the next)
            done += 1
            results.append(out.result)
            for link in out.links:
                arcs.append(link.arcs)
                dropped += link.lost_arcs
                if link.spheres is not None:
                    found.append(link.spheres)
                    degenerate += link.degenerate
            if progress:
                progress(done, total, float(len(out.result.samples)))
    return Result(results, _concat(arcs, Arcs, NO_ARCS), _concat(found, Spheres, NO_SPHERES),
                  np.asarray(src.origin, dtype=float), params, dropped, degenerate)


def _concat(items, cls, empty):
    """One Arcs or Spheres from per-level pieces (``empty`` when there are none)."""
    items = list(items)
    if not items:
        return empty
    return cls(*(np.concatenate([getattr(x, f.name) for x in items]) for f in dataclasses.fields(cls)))


def _report_of(res: LayerResult) -> LevelReport:
    rep = getattr(res, "report", None)
    if isinstance(rep, LevelReport):
        return rep
    return LevelReport.of(res.elevation, res.index, **(getattr(res, "stats", None) or {}))


def _give_back_heap() -> None:
    """Return this process's freed heap to the system (glibc's ``malloc_trim``; elsewhere
    nothing): what a level left free would stay resident through the levels after it, and
    while the structure lines' own process makes its lines it would still count against the
    run."""
    trim = _malloc_trim()
    if trim is not None:
        trim(0)


@functools.lru_cache(maxsize=1)
def _malloc_trim():
    """glibc's ``malloc_trim``, or None where there is none."""
    import ctypes
    try:
        return ctypes.CDLL("libc.so.6").malloc_trim
    except (OSError, AttributeError):
        return None
