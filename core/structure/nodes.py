"""The flow nodes of a run, kept on disk until the lines are made (SPEC §18).

:class:`FlowNodes` takes each band's nodes as the levels pass and writes them, field by
field, to temporary files: a run's nodes are about as many as its contour vertices, and a
network's arrays held in memory until the last level added a fifth of the largest runs' peak
to every level after them. :meth:`FlowNodes.arrays` reads them back, once, when the network
is made.
"""
from __future__ import annotations

import tempfile

import numpy as np

from ..io.atomic import write_reason
from ..model import OutputError
from .flow import CANDIDATES


def ids_dtype(a) -> type:
    """The dtype node ids are kept in: int32 while every id of ``a`` fits, else int64."""
    a = np.asarray(a) if a is not None else np.zeros(0, dtype=np.int32)
    return np.int32 if a.size == 0 or int(a.max()) < np.iinfo(np.int32).max else np.int64


class FlowNodes:
    """Flow nodes added in chunks: position, height (falling along the flow), own area,
    target (global id, -1: none), whether the node is a contour vertex, its candidates, and
    the two levels of its band (ordinals in the run, ascending; -1: none).

    A chunk stores per node only what differs per node (in one temporary file per field),
    node ids as int32 while they fit; its kind, its band's two levels and a band's zero
    areas are kept once per chunk, in memory, as are the contour segments (two ids each).
    """

    FIELDS = ("xy", "h", "area", "target", "cand")

    def __init__(self):
        self._files: dict = {}
        self._chunks: dict[str, list[tuple[type | None, tuple[int, ...]]]] = {f: [] for f in self.FIELDS}
        self.runs: list[tuple[int, bool, int, int]] = []    # per chunk: size, contour, levels
        self.segments: list[np.ndarray] = []
        self.n = 0

    def _store(self, field: str, a: np.ndarray) -> None:
        """Append a chunk of ``field`` to its file."""
        a = np.ascontiguousarray(a)
        self._chunks[field].append((a.dtype.type, a.shape))
        if a.size == 0:
            return
        try:
            f = self._files.get(field)
            if f is None:
                f = self._files[field] = tempfile.TemporaryFile(prefix="terrain-skeleton-nodes-")
            f.write(a.data.cast("B"))
        except OSError as exc:      # a full disk or a file-size limit: one line naming where
            folder = tempfile.gettempdir()
            raise OutputError(f"cannot write temporary files in {folder}: {write_reason(exc, folder)}") from exc

    def add(self, xy, h, area, target, contour: bool, cand=None, segments=None, levels=(-1, -1)) -> int:
        """Append a chunk of nodes (``area`` None: zeros); returns the id of its first node."""
        base = self.n
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        k = CANDIDATES[0]
        c = np.full((len(xy), k), -1, dtype=np.int32)
        if cand is not None and cand.size:
            c = c.astype(ids_dtype(cand), copy=False)
            c[:, :min(k, cand.shape[1])] = cand[:, :k]
        self._store("xy", xy)
        self._store("h", np.asarray(h, dtype=float))
        if area is None:
            self._chunks["area"].append((None, (len(xy),)))     # zeros (band vertices)
        else:
            self._store("area", np.asarray(area, dtype=float))
        self._store("target", np.asarray(target).astype(ids_dtype(target), copy=False))
        self._store("cand", c)
        self.runs.append((len(xy), bool(contour), int(levels[0]), int(levels[1])))
        if segments is not None and len(segments):
            self.segments.append(np.asarray(segments).astype(ids_dtype(segments), copy=False))
        self.n += len(xy)
        return base

    def _joined(self, field: str) -> np.ndarray:
        """Every chunk of ``field`` read back into one array; its file closed."""
        chunks = self._chunks[field]
        types = {t for t, _ in chunks if t is not None}
        dtype = np.float64 if field in ("xy", "h", "area") else \
            (np.int64 if np.int64 in types else np.int32)
        shape = (self.n,) + (chunks[0][1][1:] if chunks else ())
        out = np.zeros(shape, dtype=dtype)
        f = self._files.pop(field, None)
        if f is not None:
            f.seek(0)
        at = 0
        for t, s in chunks:
            rows = s[0]
            if t is not None and rows and np.prod(s):
                part: np.ndarray = np.empty(s, dtype=t)
                f.readinto(part.data.cast("B"))
                out[at:at + rows] = part
            at += rows
        if f is not None:
            f.close()
        chunks.clear()
        return out

    def arrays(self):
        """xy, h, area, target, contour, candidates and band levels (n, 2) of every node, read
        back field by field; the store hands them over (it keeps none of them)."""
        if not self.runs:
            z = np.zeros(0)
            return (np.zeros((0, 2)), z, z, np.zeros(0, dtype=np.int32), np.zeros(0, dtype=bool),
                    np.zeros((0, CANDIDATES[0]), dtype=np.int32), np.zeros((0, 2), dtype=np.int32))
        xy, h, area, target, cand = (self._joined(f) for f in self.FIELDS)
        run, self.runs = np.array(self.runs, dtype=np.int64), []
        contour = np.repeat(run[:, 1].astype(bool), run[:, 0])
        levels = np.repeat(run[:, 2:].astype(np.int32), run[:, 0], axis=0)
        return xy, h, area, target, contour, cand, levels

    def contour_segments(self) -> np.ndarray:
        """(s, 2) node ids of the contour segments of every level added."""
        if len(self.segments) > 1:
            self.segments = [np.concatenate(self.segments)]
        return self.segments[0] if self.segments else np.zeros((0, 2), dtype=np.int32)

    def close(self) -> None:
        """Remove the temporary files (the nodes not read back are lost)."""
        for f in self._files.values():
            f.close()
        self._files.clear()
