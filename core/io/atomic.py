"""Output files that replace their target only when complete (SPEC §13).

A product is written to a hidden temporary file beside its target (:func:`partial_file`) and
moved into place once complete (:meth:`AtomicFile.commit`); a failed or interrupted run removes
it with what its writer left beside it (:meth:`AtomicFile.discard`), so an earlier output stays
as it was. Every file writer of the project (GeoPackage, GeoTIFF, QGIS's GeoTIFF) goes
through :class:`AtomicFile`.
"""
from __future__ import annotations

import os

from ..model import OutputError
from ..runsafety import SQLITE_COMPANIONS

#: what GDAL may leave beside a raster being written
RASTER_COMPANIONS = (".aux.xml",)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:            # another user's process
        return True
    return True


def partial_file(folder: str, prog: str, suffix: str) -> str:
    """A new hidden temporary path in ``folder`` for ``prog``'s output being written.

    The name carries the host and the process id (``.PROG-HOST-PID-XXXX.SUFFIX``). A run killed
    by SIGKILL (or a power cut) cannot remove its file; the next run of the project in that
    folder removes such leftovers of processes of this host that no longer exist. The path does
    not exist when returned (the writer creates it).
    """
    import glob
    import socket
    import tempfile
    host = socket.gethostname().replace("-", "_") or "host"
    for old in glob.glob(os.path.join(glob.escape(folder), f".terrain-*-{glob.escape(host)}-*-*")):
        parts = os.path.basename(old).split("-")
        try:
            pid = int(parts[3])
        except (IndexError, ValueError):
            continue
        if pid == os.getpid() or _alive(pid):
            continue
        try:
            os.unlink(old)
        except OSError:
            pass
    fd, path = tempfile.mkstemp(prefix=f".{prog}-{host}-{os.getpid()}-", suffix=suffix, dir=folder)
    os.close(fd)
    os.unlink(path)
    return path


def write_reason(exc: BaseException, folder: str) -> str:
    """One line for why a write failed, naming a full disk or a file-size limit when it is one
    (GDAL often reports only "Failed to commit transaction")."""
    import errno
    if isinstance(exc, OSError) and exc.strerror:
        if exc.errno in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT):
            return exc.strerror
        reason = exc.strerror
    else:
        text = str(exc).strip().splitlines()
        reason = text[0] if text else type(exc).__name__
    hints = []
    try:
        import resource
        soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
        if soft != resource.RLIM_INFINITY:
            hints.append(f"file-size limit {soft} bytes")
    except (ImportError, ValueError, OSError):  # pragma: no cover - not POSIX
        pass
    try:
        st = os.statvfs(folder)
        if st.f_bavail * st.f_frsize < 16 * 2 ** 20:
            hints.append(f"{st.f_bavail * st.f_frsize // 1024} KiB free on the disk")
    except (AttributeError, OSError):  # pragma: no cover
        pass
    return reason + (f" ({', '.join(hints)})" if hints else "")


class AtomicFile:
    """A file written under a hidden name beside ``path`` and moved into place only when complete.

    Parameters
    ----------
    path : the file to write (an existing one is replaced by :meth:`commit`)
    prog : the command writing, in the temporary file's name
    suffix : the temporary file's extension (``.gpkg``, ``.tif``: what its driver expects)

    Raises
    ------
    OutputError when the folder is missing or not writable, or the temporary file cannot be made.

    Used as a context manager, it commits on a clean exit and discards on an exception.
    """

    def __init__(self, path: str, prog: str, suffix: str):
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder):
            raise OutputError(f"cannot write {path}: the folder {folder} does not exist")
        if not os.access(folder, os.W_OK):
            raise OutputError(f"cannot write {path}: the folder {folder} is not writable")
        self.path, self.folder = path, folder
        try:
            self.tmp = partial_file(folder, prog, suffix)
        except OSError as exc:
            raise OutputError(f"cannot write {path}: {write_reason(exc, folder)}") from exc

    def __enter__(self) -> "AtomicFile":
        return self

    def __exit__(self, kind, value, tb) -> None:
        if kind is None:
            self.commit()
        else:
            self.discard()

    def commit(self) -> None:
        """Move the complete file into place."""
        os.replace(self.tmp, self.path)

    def discard(self) -> None:
        """Remove the temporary file and its companions (an earlier ``path`` stays as it was)."""
        for leftover in [self.tmp] + [self.tmp + c for c in SQLITE_COMPANIONS + RASTER_COMPANIONS]:
            try:
                os.unlink(leftover)
            except FileNotFoundError:
                pass

    def failure(self, exc: BaseException) -> OutputError:
        """The one line for a write that failed with ``exc``."""
        return OutputError(f"cannot write {self.path}: {write_reason(exc, self.folder)}")
