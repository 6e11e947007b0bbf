"""The flow nodes of a run, kept on disk until the lines are made (SPEC §18).

:class:`FlowNodes` takes each band's nodes as the levels pass and writes them, field by
field, to temporary files: a run's nodes are about as many as its contour vertices, and a
network's arrays held in memory until the last level added a fifth of the largest runs' peak
to every level after them. :meth:`FlowNodes.arrays` reads them back, once, when the network
is made. A store pickled for a process being started hands that process its files (their
descriptors, not their contents): the lines can be made in a fresh process.
"""
from __future__ import annotations

import os
import tempfile

import numpy as np

from ..io.atomic import write_reason
from ..model import OutputError
from .flow import CANDIDATES


def ids_dtype(a) -> type:
    """The dtype node ids are kept in: int32 while every id of ``a`` fits, else int64."""
    a = np.asarray(a) if a is not None else np.zeros(0, dtype=np.int32)
    return np.int32 if a.size == 0 or int(a.max()) < np.iinfo(np.int32).max else np.int64


class DiskColumn:
    """One array appended to chunk by chunk in an anonymous temporary file and read back
    once, whole: what a run gathers of every level and needs only after the last.

    Pickled for a process being started (``multiprocessing``'s spawn), the column goes there
    with its file's descriptor: the chunks are not copied, and the file lives until both
    processes closed it. Pickled otherwise it would lose its chunks: that is refused.
    """

    def __init__(self):
        self._file = None
        self._chunks: list[tuple[type | None, tuple[int, ...]]] = []
        self.n = 0

    def append(self, a: np.ndarray | None, shape: tuple[int, ...] = ()) -> None:
        """Append a chunk (None: ``shape`` zeros, stored as nothing)."""
        if a is None:
            self._chunks.append((None, shape))
            self.n += shape[0]
            return
        a = np.ascontiguousarray(a)
        self._chunks.append((a.dtype.type, a.shape))
        self.n += len(a)
        if a.size == 0:
            return
        try:
            if self._file is None:
                self._file = tempfile.TemporaryFile(prefix="terrain-skeleton-nodes-")
            self._file.write(a.data.cast("B"))
        except OSError as exc:      # a full disk or a file-size limit: one line naming where
            folder = tempfile.gettempdir()
            raise OutputError(f"cannot write temporary files in {folder}: {write_reason(exc, folder)}") from exc

    def read(self, dtype=None, shape: tuple[int, ...] = (), keep: bool = False) -> np.ndarray:
        """Every chunk as one array of ``dtype`` (None: the widest the chunks had) and, with
        no chunk, of ``shape`` beyond its first axis; the file is closed (``keep``: kept for
        another read)."""
        chunks = self._chunks
        types = [t for t, _ in chunks if t is not None]
        if dtype is None:
            dtype = np.result_type(*types) if types else np.float64
        shape = chunks[0][1][1:] if chunks else shape
        out = np.zeros((self.n,) + shape, dtype=dtype)
        f = self._file
        if f is not None:
            f.seek(0)
        at = 0
        for t, s in chunks:
            rows = s[0]
            if t is not None and rows and np.prod(s):
                assert f is not None, "a chunk with data and no file"
                part: np.ndarray = np.empty(s, dtype=t)
                f.readinto(part.data.cast("B"))
                out[at:at + rows] = part
            at += rows
        if not keep:
            self.close()
        return out

    def flush(self) -> None:
        """Write what the file's buffer holds (before another process reads the file)."""
        if self._file is not None:
            self._file.flush()

    def close(self) -> None:
        """Remove the file (the chunks not read back are lost); a process the column was
        handed to keeps its own descriptor of it."""
        if self._file is not None:
            self._file.close()
            self._file = None
        self._chunks = []
        self.n = 0

    def __getstate__(self):
        from multiprocessing import context, reduction
        state = self.__dict__.copy()
        f = state.pop("_file")
        state["_fd"] = None
        if f is not None:
            if context.get_spawning_popen() is None:
                raise TypeError("a DiskColumn goes only to a process being started (its file with it)")
            f.flush()
            state["_fd"] = reduction.DupFd(f.fileno())
        return state

    def __setstate__(self, state):
        fd = state.pop("_fd")
        self.__dict__.update(state)
        self._file = None if fd is None else os.fdopen(fd.detach(), "r+b")


class FlowNodes:
    """Flow nodes added in chunks: position, height (falling along the flow), own area,
    target (global id, -1: none), whether the node is a contour vertex, its candidates, and
    the two levels of its band (ordinals in the run, ascending; -1: none).

    A chunk stores per node only what differs per node (in one temporary file per field,
    :class:`DiskColumn`), node ids as int32 while they fit, and so the contour segments (two
    ids each); its kind, its band's two levels and a band's zero areas are kept once per
    chunk, in memory.
    """

    FIELDS = ("xy", "h", "area", "target", "cand")

    def __init__(self):
        self._columns = {f: DiskColumn() for f in self.FIELDS + ("segments",)}
        self.runs: list[tuple[int, bool, int, int]] = []    # per chunk: size, contour, levels
        self.n = 0

    def add(self, xy, h, area, target, contour: bool, cand=None, segments=None, levels=(-1, -1)) -> int:
        """Append a chunk of nodes (``area`` None: zeros); returns the id of its first node."""
        base = self.n
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        k = CANDIDATES[0]
        c = np.full((len(xy), k), -1, dtype=np.int32)
        if cand is not None and cand.size:
            c = c.astype(ids_dtype(cand), copy=False)
            c[:, :min(k, cand.shape[1])] = cand[:, :k]
        col = self._columns
        col["xy"].append(xy)
        col["h"].append(np.asarray(h, dtype=float))
        col["area"].append(None if area is None else np.asarray(area, dtype=float), (len(xy),))  # None: zeros
        col["target"].append(np.asarray(target).astype(ids_dtype(target), copy=False))
        col["cand"].append(c)
        self.runs.append((len(xy), bool(contour), int(levels[0]), int(levels[1])))
        if segments is not None and len(segments):
            col["segments"].append(np.asarray(segments).astype(ids_dtype(segments), copy=False))
        self.n += len(xy)
        return base

    def _joined(self, field: str) -> np.ndarray:
        """Every chunk of ``field`` read back into one array; its file closed."""
        return self._columns[field].read(np.float64 if field in ("xy", "h", "area") else None)

    def arrays(self):
        """xy, h, area, target, contour and band levels (n, 2) of every node, read back field
        by field; the store hands them over (it keeps none of them). The candidates, needed
        twice and between those not at all, are :meth:`candidates`."""
        if not self.runs:
            z = np.zeros(0)
            return (np.zeros((0, 2)), z, z, np.zeros(0, dtype=np.int32), np.zeros(0, dtype=bool),
                    np.zeros((0, 2), dtype=np.int32))
        xy, h, area, target = (self._joined(f) for f in self.FIELDS[:4])
        run, self.runs = np.array(self.runs, dtype=np.int64), []
        contour = np.repeat(run[:, 1].astype(bool), run[:, 0])
        levels = np.repeat(run[:, 2:].astype(np.int32), run[:, 0], axis=0)
        return xy, h, area, target, contour, levels

    def candidates(self, again: bool = False) -> np.ndarray:
        """(n, k) int the candidates of every node, read back (``again``: the file kept for
        another read)."""
        return self._columns["cand"].read(None, (CANDIDATES[0],), keep=again)

    def contour_segments(self) -> np.ndarray:
        """(s, 2) node ids of the contour segments of every level added, read back (once)."""
        segments = self._columns["segments"]
        return segments.read(None, (2,)) if segments.n else np.zeros((0, 2), dtype=np.int32)

    def flush(self) -> None:
        """Write what the files' buffers hold (before another process reads them)."""
        for column in self._columns.values():
            column.flush()

    def close(self) -> None:
        """Remove the temporary files (the nodes not read back are lost)."""
        for column in self._columns.values():
            column.close()
