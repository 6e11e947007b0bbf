"""What keeps a run from harming files or leaving processes behind (no QGIS, no numpy).

- :func:`check_output`: OUTPUT may not be the input or one of its sidecar files, whatever
  links lead there (symbolic links are resolved, hard links are found by device and inode), and
  must be a writable file path.
- :func:`signals_as_interrupt`: SIGTERM and SIGHUP (``kill``, ``timeout``, a closed terminal, a
  batch scheduler) stop a run like Ctrl-C: an :class:`Interrupted` exception unwinds through the
  atomic writer, which removes its temporary file, and through the worker pool, which kills its
  processes.
- :func:`worker_init`: worker processes leave signals to the parent and die with it, even when
  the parent is killed outright (SIGKILL): Linux's parent-death signal, and a watchdog thread on
  the parent's pid elsewhere.
- :func:`end_pool`: a process pool ended with the run; on an abort its processes are killed at
  once, not left to finish their task.
"""
from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading

from .model import OutputError

#: files that belong to a vector file of the same stem (Shapefile, GeoPackage, .xyz + .prj, QGIS)
SIDECARS = (".shp", ".shx", ".dbf", ".prj", ".cpg", ".qix", ".sbn", ".sbx", ".fix", ".atx",
            ".ain", ".aih", ".ixs", ".mxs", ".shp.xml", ".qmd", ".qml", ".aux.xml", ".xyz", ".txt")
#: files SQLite keeps beside a database (GeoPackage) while it is open
SQLITE_COMPANIONS = ("-wal", "-shm", "-journal")


def input_files(path: str) -> list[str]:
    """Every existing file that reading ``path`` may use: the file, its SQLite companions and
    the files of the same stem with a sidecar extension (case-insensitive); for a folder (of
    shapefiles) the files in it."""
    if os.path.isdir(path):
        try:
            names = os.listdir(path)
        except OSError:
            return []
        return [os.path.join(path, n) for n in names if os.path.isfile(os.path.join(path, n))]
    files = [path] + [path + c for c in SQLITE_COMPANIONS]
    folder = os.path.dirname(os.path.abspath(path))
    base = os.path.basename(path)
    stem = base[:-len(_ext(base))] if _ext(base) else base
    try:
        names = os.listdir(folder)
    except OSError:
        names = []
    for name in names:
        low = name.lower()
        if low.startswith(stem.lower()) and low[len(stem):] in SIDECARS:
            files.append(os.path.join(folder, name))
    return [f for f in files if os.path.exists(f)]


def _ext(name: str) -> str:
    low = name.lower()
    for ext in (".shp.xml", ".aux.xml"):
        if low.endswith(ext):
            return name[-len(ext):]
    return os.path.splitext(name)[1]


def same_file(a: str, b: str) -> bool:
    """Do two paths name one file (links resolved, hard links by device and inode)?"""
    try:
        if os.path.exists(a) and os.path.exists(b):
            return os.path.samefile(a, b)
    except OSError:
        pass
    return os.path.realpath(a) == os.path.realpath(b)


def check_output(output: str, inputs=()) -> None:
    """Refuse an OUTPUT that would replace an input file or cannot be written.

    Parameters
    ----------
    output : the GeoPackage to write
    inputs : paths read by the run (a vector file, a folder of shapefiles, an .xyz file)

    Raises
    ------
    OutputError with one line naming OUTPUT.
    """
    for inp in inputs:
        for f in input_files(inp):
            if same_file(output, f):
                what = "the input" if same_file(f, inp) else f"the input's file {f}"
                raise OutputError(f"{output}: the output would overwrite {what}")
    folder = os.path.dirname(os.path.abspath(output))
    if not os.path.isdir(folder):
        raise OutputError(f"cannot write {output}: the folder {folder} does not exist")
    if os.path.isdir(output):
        raise OutputError(f"cannot write {output}: it is a folder")
    if os.path.exists(output) and not os.path.isfile(output):     # a device, a pipe (links followed)
        raise OutputError(f"cannot write {output}: it is not a regular file")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write {output}: the folder {folder} is not writable")


class Interrupted(KeyboardInterrupt):
    """The run was stopped by a signal (SIGINT, SIGTERM, SIGHUP); ``signum`` says which."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum

    @property
    def exit_code(self) -> int:
        return 128 + self.signum

    @property
    def name(self) -> str:
        try:
            return signal.Signals(self.signum).name
        except ValueError:  # pragma: no cover
            return f"signal {self.signum}"


STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))

#: the stop signal received inside :func:`signals_as_interrupt` (signals are process-wide)
_FIRED: list = []


def stop_signal() -> int | None:
    """The stop signal received during the current run, or None.

    The handler raises :class:`Interrupted` at once, but an exception raised while a compiled
    module is importing or finalizing can be swallowed ("Exception ignored in ...") and the run
    would go on; long work therefore also polls this (``cancelled=lambda: stop_signal() is not
    None``), so a signal always stops the run."""
    return _FIRED[0] if _FIRED else None


@contextlib.contextmanager
def signals_as_interrupt(signals=STOP_SIGNALS):
    """Within the block, the first of ``signals`` (Ctrl-C, SIGTERM, SIGHUP) raises
    :class:`Interrupted` in the main thread and is remembered (:func:`stop_signal`); later ones
    are ignored so that the clean-up it triggers runs to its end. An :class:`Interrupted` that
    Python could only report as unraisable is not printed (no traceback on a clean stop).
    Earlier handlers are restored on exit. Outside the main thread this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _FIRED.clear()

    def handler(signum, frame):
        if _FIRED:
            return
        _FIRED.append(signum)
        raise Interrupted(signum)

    hook = sys.unraisablehook

    def quiet_hook(unraisable):
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            return
        hook(unraisable)

    previous = {}
    try:
        sys.unraisablehook = quiet_hook
        for s in signals:
            previous[s] = signal.signal(s, handler)
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
        sys.unraisablehook = hook


def _parent_death_signal(sig: int) -> bool:
    """Linux: have the kernel send ``sig`` to this process when its parent ends."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes
        libc = ctypes.CDLL(None, use_errno=True)
        pr_set_pdeathsig = 1
        return libc.prctl(pr_set_pdeathsig, sig, 0, 0, 0) == 0
    except (OSError, AttributeError):  # pragma: no cover
        return False


def _watch_parent(parent: int, period: float = 0.5) -> None:
    def watch():
        import time
        while True:
            time.sleep(period)
            if os.getppid() != parent:
                os._exit(1)
    threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()


def worker_init(parent: int | None = None) -> None:
    """Initializer of worker processes: stop signals are the parent's business (it kills the
    workers when it stops), and a worker ends as soon as its parent is gone."""
    for name in ("SIGINT", "SIGTERM", "SIGHUP"):
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), signal.SIG_IGN)
    parent = parent if parent is not None else os.getppid()
    _parent_death_signal(signal.SIGKILL)
    if os.getppid() != parent:      # the parent died before the kernel was told
        os._exit(1)
    _watch_parent(parent)


def end_pool(pool, abort: bool = False) -> None:
    """Shut a ``concurrent.futures.ProcessPoolExecutor`` down; ``abort``: its queued work
    dropped and its processes killed and reaped before this returns.

    The pool forgets its processes as it shuts down, so they are taken first. A process killed
    while a task was being sent to it, or while it sent its result, would leave the pool's
    threads waiting for ever on a pipe whose other end this process holds too (the queue's
    feeder blocked in its send, the pool's own thread in reading a partial result): those ends
    are closed, the send and the read fail, and the pool's thread ends."""
    if abort:
        processes = list((getattr(pool, "_processes", None) or {}).values())
        ends = [getattr(getattr(pool, "_call_queue", None), "_reader", None),
                getattr(getattr(pool, "_result_queue", None), "_writer", None)]
        manager = getattr(pool, "_executor_manager_thread", None)
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in processes:
            proc.kill()
        for proc in processes:
            proc.join()
        for end in ends:
            if end is not None:
                end.close()
        if manager is not None:
            manager.join()
    pool.shutdown(wait=True)
