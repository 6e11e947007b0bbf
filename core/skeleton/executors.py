"""Where the levels are computed: one level's task and the executors that run it (SPEC §1, §13).

:func:`compute_level` is the per-level stage on a :class:`LevelTask` (a level with its raw
neighbours), :func:`link_levels` the arcs and spheres between two level results; both run
where the executor puts them: :class:`SerialExecutor` in this process,
:class:`ProcessExecutor` in worker processes, :class:`DaskExecutor` on a Dask
``distributed`` cluster. The runner (:func:`~.run.skeleton_levels`) submits to one of them.
"""
from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import os
from dataclasses import dataclass

from ..levels import Plan
from ..model import ClusterError, ContourLayer, InputError, LayerResult, Params
from ..report import StageClock
from ..runsafety import end_pool, worker_init
from .arcs import layer_arcs_counted
from .graph import LayerContext
from .skeleton import process_layer
from .spheres import layer_spheres_counted

# --------------------------------------------------------------------------------------------
# one level's task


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


def compute_level(task: LevelTask, check=None, progress=None) -> LayerResult:
    """The per-level stage on one task (runs in this process, a worker process or on Dask);
    ``progress(fraction)`` follows its stages (this process only)."""
    return process_layer(task.layer, task.params, context_of(task), check=check, progress=progress)


def link_levels(upper: LayerResult, lower: LayerResult, spheres: bool, sphere_factor: float):
    """The arcs from level ``upper`` to the level below it and (``spheres``) the spheres of the
    level below (SPEC §10, §11, §15), where the levels were computed: in this process, a
    worker process or on Dask.

    Returns
    -------
    (arcs, kept vertices without an arc, spheres or None, degenerate spheres left out,
    ((stage, seconds), ...))
    """
    clock = StageClock()
    arcs, lost = layer_arcs_counted(upper, lower)
    clock.lap("arcs")
    sph, flat = None, 0
    if spheres:
        sph, flat = layer_spheres_counted(lower, upper, sphere_factor)
        clock.lap("spheres")
    return arcs, lost, sph, flat, clock.items()


# --------------------------------------------------------------------------------------------
# executors: serial, processes, Dask

class SerialExecutor:
    def __init__(self, check, stage=None):
        self.check = check
        self.stage = stage

    def submit(self, task):
        stage = self.stage
        progress = None if stage is None else (
            lambda fraction: stage(task.layer.index, fraction, len(task.layer.xy)))
        return _Done(compute_level(task, check=self.check, progress=progress))

    @staticmethod
    def submit_links(upper, upper_future, lower, lower_future, *args):
        return _Done(link_levels(upper, lower, *args))

    @staticmethod
    def result(future):
        return future.take()

    def close(self, abort=False):
        pass


class _Done:
    """A result made at once; taken once (the runner then holds it alone, not its future)."""

    def __init__(self, value):
        self.value = value

    def result(self):
        return self.value

    def take(self):
        value, self.value = self.value, None
        return value

    @staticmethod
    def done():
        return True


class ProcessExecutor:
    def __init__(self, workers):
        # workers leave Ctrl-C, SIGTERM and SIGHUP to this process and die with it
        self.pool = cf.ProcessPoolExecutor(max_workers=workers, initializer=worker_init,
                                           initargs=(os.getpid(),))

    def submit(self, task):
        return self.pool.submit(compute_level, task)

    def submit_links(self, upper, upper_future, lower, lower_future, *args):
        # (what the arcs and spheres need of the upper level; the lower one is such already)
        return self.pool.submit(link_levels, for_neighbours(upper), lower, *args)

    @staticmethod
    def result(future):
        return future.result()

    def close(self, abort=False):
        end_pool(self.pool, abort)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text.splitlines()[0]}" if text else type(exc).__name__


#: how long to wait for a Dask scheduler to answer
CONNECT_TIMEOUT = "20s"
#: how long to wait for the first worker to join a cluster that has none
WORKER_TIMEOUT = 120.0


class DaskExecutor:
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

    def submit_links(self, upper, upper_future, lower, lower_future, *args):
        # the levels' results stay on the cluster: the task takes their futures
        return self.client.submit(link_levels, upper_future, lower_future, *args, pure=False)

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


def for_neighbours(res: LayerResult) -> LayerResult:
    """What arcs and spheres of the next level need of this one (kept vertices with their
    branch and node ids, samples, sphere triangles, the contours that arcs may not cross); the
    branches are released."""
    return dataclasses.replace(res, kept=res.kept.__class__.empty(), pruned=res.pruned.__class__.empty())
