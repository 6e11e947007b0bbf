"""The engine: stream levels through the per-level stage and write results as they come.

SPEC §1, §10, §11, §13. Level *i* is processed with the raw contour layers of *i − 1* and *i + 1*
at hand (a window of three); arcs (*i*, *i − 1*) and spheres (*i − 1*, *i*) are emitted as soon as
both level results exist, and every result is handed to the writer in level order, so the
output is the same (features, order, fids) whether the levels run in this process, in worker
processes or on a Dask cluster. Only the window of raw layers, the levels in flight and the
previous level's result are held: memory follows the largest level, not the dataset.

    report = run_skeleton(source, params, writer, workers=2)

``source`` is a :class:`LevelSource` (or anything with its attributes); ``writer`` has a
``write(table)`` method (:class:`~.output.GeoPackageWriter`, the QGIS sinks).
"""
from __future__ import annotations

import collections
import concurrent.futures as cf
import dataclasses
import os
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .graph import disc_inside, Domain, LayerContext
from ..model import Cancelled, ClusterError, ContourLayer, InputError, LayerResult, Params
from ..io.output import arc_table, branch_table, crust_table, node_table, sphere_table
from .pipeline import (REL_MIN_LENGTH, REL_TOL, build_layers, layer_arcs_counted,
                       layer_spheres_counted)
from ..runsafety import worker_init
from ..report import LevelReport, ReadReport, RunReport, threshold_line
from .skeleton import process_layer


# --------------------------------------------------------------------------------------------
# the source of levels

class ContoursSource:
    """A :class:`LevelSource` over contours held in memory (:class:`~.model.Contours`).

    Attributes
    ----------
    elevations : (L,) ascending distinct levels
    origin : (2,) world = local + origin
    extent : ((2,), (2,)) local lower and upper corners of all samples
    hull : (h, 2) local convex-hull vertices of all samples of all levels
    crs_wkt, metres_per_unit, report : from the contours
    """

    def __init__(self, contours, mode: str | None = None):
        layers, origin = build_layers(contours.xy, contours.offsets, contours.closed,
                                      contours.elevation, contours.contour_id, contours.part_index)
        self._layers = layers
        self.origin = origin
        self.elevations = np.array([lay.elevation for lay in layers])
        xy = np.asarray(contours.xy, dtype=float) - origin
        self.extent = (xy.min(axis=0), xy.max(axis=0))
        self.hull = _hull(xy)
        self.crs_wkt = contours.crs_wkt
        self.metres_per_unit = contours.metres_per_unit
        self.reprojected_to = getattr(contours, "reprojected_to", None)
        report = getattr(contours, "report", None) or ReadReport(source=contours.source, mode=mode or "lines")
        self.report = dataclasses.replace(report, levels=len(layers))

    @classmethod
    def from_layers(cls, layers, origin=(0.0, 0.0), crs_wkt=None, metres_per_unit=1.0):
        """A source over ready :class:`ContourLayer` s (local coordinates)."""
        self = cls.__new__(cls)
        self._layers = list(layers)
        if not self._layers:
            raise InputError("no contour layers in the input")
        self.origin = np.asarray(origin, dtype=float)
        self.elevations = np.array([lay.elevation for lay in self._layers])
        xy = np.concatenate([lay.xy for lay in self._layers])
        self.extent = (xy.min(axis=0), xy.max(axis=0))
        self.hull = _hull(xy)
        self.crs_wkt = crs_wkt
        self.metres_per_unit = metres_per_unit
        self.reprojected_to = None
        self.report = ReadReport(levels=len(self._layers))
        return self

    def __len__(self) -> int:
        return len(self._layers)

    @property
    def sizes(self) -> list:
        """Vertices of each level."""
        return [len(lay.xy) for lay in self._layers]

    def level(self, i: int) -> ContourLayer:
        return self._layers[i]


def _hull(xy: np.ndarray) -> np.ndarray:
    """The convex hull's vertices, counter-clockwise from the lowest (x, then y): the same
    array whichever superset of the hull's vertices ``xy`` is (a streaming source has only
    candidates)."""
    from scipy.spatial import ConvexHull, QhullError
    try:
        hull = xy[ConvexHull(xy).vertices]
    except (QhullError, ValueError):
        return np.unique(xy, axis=0)
    # qhull keeps or drops vertices all but on a line through their neighbours depending on
    # the other points: such vertices (turning by less than HULL_TURN) are dropped, so that
    # the hull of all samples and that of a superset of its vertices agree
    while len(hull) > 3:
        a, c = np.roll(hull, 1, axis=0), np.roll(hull, -1, axis=0)
        u, v = hull - a, c - hull
        turn = (u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]) / np.maximum(np.hypot(*u.T) * np.hypot(*v.T), 1e-300)
        k = int(np.argmin(turn))
        if turn[k] > HULL_TURN:
            break
        hull = np.delete(hull, k, axis=0)
    first = int(np.lexsort((hull[:, 1], hull[:, 0]))[0])
    return np.roll(hull, -first, axis=0)


#: sine of the turn below which a convex-hull vertex counts as on the line of its neighbours
HULL_TURN = 1e-7


def source_of(source):
    """A level source from a LevelSource, :class:`~.model.Contours` or a list of layers."""
    if hasattr(source, "level") and hasattr(source, "elevations"):
        return source
    if hasattr(source, "offsets") and hasattr(source, "xy"):
        return ContoursSource(source)
    return ContoursSource.from_layers(source)


# --------------------------------------------------------------------------------------------
# one level's task

@dataclass(frozen=True)
class Plan:
    """What every level shares: the data extent, the working tolerances and the domain."""

    extent: tuple
    tol: float
    min_length: float
    hull: np.ndarray
    #: the data domain of SPEC §15 in local coordinates (None: no domain test)
    domain: Domain | None = None


@dataclass(frozen=True)
class LevelTask:
    """One level with its neighbours below and above (None at the ends)."""

    layer: ContourLayer
    below: ContourLayer | None
    above: ContourLayer | None
    params: Params
    plan: Plan


def context_of(task: LevelTask) -> LayerContext:
    p = task.plan
    return LayerContext(p.extent, p.tol, p.min_length, p.domain, task.below, task.above)


def compute_level(task: LevelTask, check=None) -> LayerResult:
    """The per-level stage on one task (runs in this process, a worker process or on Dask)."""
    return process_layer(task.layer, task.params, context_of(task), check=check)


def plan_of(source, domain: Domain | None = None) -> Plan:
    """The shared plan; ``domain`` (world coordinates) replaces the convex hull of the samples
    as the data domain."""
    lo, hi = (np.asarray(c, dtype=float) for c in source.extent)
    diag = float(np.hypot(*(hi - lo)))
    if not diag > 0:
        raise InputError("the contours have no extent (all vertices coincide)")
    hull = np.asarray(source.hull, dtype=float)
    if domain is not None:
        local = domain.shifted(np.asarray(source.origin, dtype=float))
        # a domain that holds none of the data (another CRS, another place) would prune
        # everything: refuse it (the hull's vertices and a 128 x 128 grid over the data's
        # bounding box stand for the data)
        gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 128), np.linspace(lo[1], hi[1], 128))
        probe = np.vstack([hull.reshape(-1, 2), np.column_stack([gx.ravel(), gy.ravel()])])
        if not disc_inside(probe, np.zeros(len(probe)), local).any():
            raise InputError("the domain holds none of the contours (another place, or another CRS?)")
    else:
        local = Domain.from_rings([hull]) if len(hull) >= 3 else None
    return Plan((lo, hi), diag * REL_TOL, diag * REL_MIN_LENGTH, hull, local)


# --------------------------------------------------------------------------------------------
# executors: serial, processes, Dask

class _Serial:
    def __init__(self, check):
        self.check = check

    def submit(self, task):
        return _Done(compute_level(task, check=self.check))

    @staticmethod
    def result(future):
        return future.result()

    def close(self, abort=False):
        pass


class _Done:
    def __init__(self, value):
        self.value = value

    def result(self):
        return self.value


class _Processes:
    def __init__(self, workers):
        # workers leave Ctrl-C, SIGTERM and SIGHUP to this process and die with it
        self.pool = cf.ProcessPoolExecutor(max_workers=workers, initializer=worker_init,
                                           initargs=(os.getpid(),))

    def submit(self, task):
        return self.pool.submit(compute_level, task)

    @staticmethod
    def result(future):
        return future.result()

    def close(self, abort=False):
        if abort:
            self.pool.shutdown(wait=False, cancel_futures=True)
            for proc in list((getattr(self.pool, "_processes", None) or {}).values()):
                proc.kill()
        self.pool.shutdown(wait=True)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text.splitlines()[0]}" if text else type(exc).__name__


#: how long to wait for a Dask scheduler to answer
CONNECT_TIMEOUT = "20s"
#: how long to wait for the first worker to join a cluster that has none
WORKER_TIMEOUT = 120.0


class _Dask:
    """Levels as tasks on a Dask ``distributed`` cluster (``address`` or a Client)."""

    def __init__(self, scheduler, log=None):
        try:
            from distributed import Client
        except ImportError:
            raise InputError("--scheduler needs the Python package distributed (pip install distributed)") from None
        self.address = scheduler if isinstance(scheduler, str) else getattr(scheduler, "scheduler", None)
        self.address = getattr(self.address, "address", self.address)
        if isinstance(scheduler, str):
            try:
                self.client = Client(scheduler, timeout=CONNECT_TIMEOUT)
            except ValueError as exc:         # unknown scheme, malformed host:port
                raise InputError(f"--scheduler {scheduler}: not a Dask scheduler address ({exc}); "
                                 "give tcp://host:port") from None
            except (OSError, TimeoutError) as exc:
                raise InputError(f"cannot reach the Dask scheduler at {scheduler} ({exc})") from None
            self.own = True
        else:
            self.client, self.own = scheduler, False
        if not self.client.nthreads():
            if log is not None:
                log(f"the Dask scheduler at {self.address} has no worker yet; waiting up to "
                    f"{WORKER_TIMEOUT:.0f} s for one")
            try:
                self.client.wait_for_workers(1, timeout=WORKER_TIMEOUT)
            except TimeoutError:
                self.close()
                raise ClusterError(f"no worker joined the Dask cluster at {self.address} within "
                                   f"{WORKER_TIMEOUT:.0f} s") from None
            except OSError as exc:
                self.close()
                raise ClusterError(f"lost the Dask scheduler at {self.address} ({_first_line(exc)})") from None

    def submit(self, task):
        return self.client.submit(compute_level, task, pure=False)

    def result(self, future):
        """The level's result; a scheduler or connection lost on the way is a ClusterError."""
        import asyncio
        try:
            return future.result()
        except (cf.CancelledError, asyncio.CancelledError, OSError, TimeoutError) as exc:
            # distributed's FutureCancelledError (scheduler connection lost) derives from
            # concurrent.futures' CancelledError, CommClosedError from OSError
            raise ClusterError(f"lost the Dask cluster at {self.address} ({_first_line(exc)})") from None

    def close(self, abort=False):
        if self.own:
            try:
                self.client.close(timeout=5)
            except Exception:                 # a lost scheduler: nothing left to close
                pass


# --------------------------------------------------------------------------------------------
# the run

def run_skeleton(source, params: Params, writer, *, workers: int = 1, scheduler=None,
                 spheres: bool = False, progress: Callable[[int, int, LayerResult], None] | None = None,
                 cancelled: Callable[[], bool] | None = None, domain: Domain | None = None,
                 log: Callable[[str], None] | None = None) -> RunReport:
    """Compute the 3D terrain skeleton level by level and hand every table to ``writer``.

    Parameters
    ----------
    source : LevelSource (or Contours, or a list of ContourLayer)
    params : Params
    writer : object with ``write(table)``; receives, per level in ascending order, its
        ``skeleton``, ``pruned`` and ``crust`` tables, then the ``arcs`` to the level below and
        (``spheres``) the spheres of the level below
    workers : levels computed at once in worker processes (1: in this process)
    scheduler : address of a Dask ``distributed`` scheduler, or a ``distributed.Client``;
        the levels then run on its workers (``workers`` is ignored)
    spheres : also compute and write the spheres (SPEC §11)
    progress : called as ``progress(done, total, level_result)`` after each level, in order
    cancelled : polled between levels; when it returns True, :class:`Cancelled` is raised
    domain : Domain in world coordinates, the data domain (SPEC §15); default the convex hull
        of all samples of all levels
    log : called with a line to tell the user (a Dask cluster without workers yet)

    Returns
    -------
    RunReport
    """
    src = source_of(source)
    total = len(src.elevations)
    if total == 0:
        raise InputError("no contour layers in the input")
    plan = plan_of(src, domain)
    origin = np.asarray(src.origin, dtype=float)

    def check():
        if cancelled is not None and cancelled():
            raise Cancelled("cancelled")

    if scheduler is not None:
        ex = _Dask(scheduler, log)
        depth = 2 * max(1, sum(ex.client.nthreads().values()))
    elif workers > 1 and total > 1:
        ex = _Processes(workers)
        depth = 2 * workers
    else:
        ex = _Serial(check)
        depth = 1
    levels = []
    n_arcs = n_spheres = dropped = degenerate = 0
    branch_base = node_base = 0          # ids are unique over the run (SPEC §15)
    prev_bases = (0, 0)
    pending = collections.deque()        # futures of levels in flight, in level order
    window = {}                          # raw layers read and still needed
    prev = None
    done = 0
    ok = False
    try:
        def layer(i):
            if i not in window:
                window[i] = src.level(i)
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
            res = ex.result(pending.popleft())
            feed()
            bases = (branch_base, node_base)
            for name in ("skeleton", "pruned"):
                writer.write(branch_table(name, res, origin, *bases))
            writer.write(crust_table(res, origin))
            if prev is not None:
                arcs, lost = layer_arcs_counted(res, prev)
                n_arcs += len(arcs.upper)
                dropped += lost
                writer.write(arc_table(arcs, origin, bases, prev_bases))
                if spheres:
                    sph, flat = layer_spheres_counted(prev, res, params.sphere_factor)
                    n_spheres += len(sph.radius)
                    degenerate += flat
                    writer.write(sphere_table(sph, origin))
            writer.write(node_table(res, origin, node_base))
            prev_bases = bases
            branch_base += len(res.kept) + len(res.pruned)
            node_base += len(res.nodes)
            levels.append(_report_of(res))
            prev = _for_neighbours(res)
            done += 1
            if progress:
                progress(done, total, res)
        check()
        ok = True
    finally:
        ex.close(abort=not ok)
    return RunReport(src.report, tuple(levels), arcs=n_arcs, spheres=n_spheres,
                     dropped_arcs=dropped, degenerate_spheres=degenerate,
                     pruning=threshold_line(params), output_crs=getattr(src, "reprojected_to", None))


def _report_of(res: LayerResult) -> LevelReport:
    rep = getattr(res, "report", None)
    if isinstance(rep, LevelReport):
        return rep
    return LevelReport.of(res.elevation, res.index, **(getattr(res, "stats", None) or {}))


def _for_neighbours(res: LayerResult) -> LayerResult:
    """What arcs and spheres of the next level need of this one (kept vertices with their
    branch and node ids, samples, sphere triangles, the contours that arcs may not cross); the
    branches are released."""
    return dataclasses.replace(res, kept=res.kept.__class__.empty(), pruned=res.pruned.__class__.empty())
