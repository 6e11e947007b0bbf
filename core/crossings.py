"""Crossing tests of many segments against many contour segments: :class:`SegmentGrid`, the
contour segments cut into short pieces and binned on a grid, and :func:`crosses_segments` for
one query. The arcs (SPEC §10, §15) and the structure lines (SPEC §18) cross no contour by them.

Whole-array work: the candidate pairs of pieces are tested in chunks, none in a Python loop.
"""
from __future__ import annotations

import numpy as np

from .geometry import cross2


def _cut(a: np.ndarray, b: np.ndarray, length: np.ndarray, h: float):
    """Segments a-b cut into pieces no longer than ``h``: (owner, piece start, piece end)."""
    pieces = np.maximum(1, np.ceil(length / h).astype(np.int64))
    owner = np.repeat(np.arange(len(a)), pieces)
    rel = np.arange(len(owner)) - np.repeat(np.cumsum(pieces) - pieces, pieces)
    t0 = (rel / pieces[owner])[:, None]
    t1 = ((rel + 1) / pieces[owner])[:, None]
    d = b - a
    return owner, a[owner] + t0 * d[owner], a[owner] + t1 * d[owner]


#: a point this close to a segment, in units of its length, lies on it (SegmentGrid.crosses)
ON_LINE = 1e-7
#: a SegmentGrid with at most this many cells keeps a dense table of them
DENSE_CELLS = 4_000_000
#: SegmentGrid.crosses tests about this many candidate pairs of pieces at a time
PAIRS_PER_CHUNK = 1 << 19
#: ... and cuts about this many query pieces at a time
PIECES_PER_CHUNK = 1 << 17


class SegmentGrid:
    """Segments sa-sb (s, 2) cut into pieces no longer than ``h`` and binned by their midpoints
    on a grid of cell ``h``, for :meth:`crosses` queries.

    The cells are a dense table (start of each cell's pieces) when the grid has at most
    :data:`DENSE_CELLS` cells or four per piece, else the occupied cells' sorted keys."""

    def __init__(self, sa: np.ndarray, sb: np.ndarray, h: float, bounds=None):
        self.sa, self.sb = np.asarray(sa, dtype=float), np.asarray(sb, dtype=float)
        slen = np.hypot(*(self.sb - self.sa).T)
        lo, hi = (np.minimum(self.sa, self.sb).min(axis=0), np.maximum(self.sa, self.sb).max(axis=0)) \
            if len(self.sa) else (np.zeros(2), np.zeros(2))
        if bounds is not None:                       # (the segments stay inside the grid)
            lo, hi = np.minimum(lo, bounds[0]), np.maximum(hi, bounds[1])
        # cells at most 10^6 to a side, so cell keys stay far inside int64
        self.h = h = max(float(h), 1e-6 * float(np.max(hi - lo)), 1e-300)
        self.origin = np.asarray(lo, dtype=float)
        owner, pa, pb = _cut(self.sa, self.sb, slen, h)
        cell = np.floor((0.5 * (pa + pb) - self.origin) / h).astype(np.int64)
        span = np.floor((np.asarray(hi, dtype=float) - self.origin) / h).astype(np.int64) + 4
        self.nx, self.ny = int(span[0]), int(span[1])
        key = cell[:, 0] * self.ny + cell[:, 1]
        order = np.argsort(key, kind="stable")
        key, self.owner = key[order], owner[order]
        # each piece's bounding box, to drop the pairs of pieces that cannot meet
        plo, phi = np.minimum(pa, pb)[order], np.maximum(pa, pb)[order]
        self.lox, self.loy, self.hix, self.hiy = (np.ascontiguousarray(c) for c in
                                                  (plo[:, 0], plo[:, 1], phi[:, 0], phi[:, 1]))
        ncell = self.nx * self.ny
        self.dense = ncell <= max(DENSE_CELLS, 4 * len(key))
        if self.dense:
            self.start = np.concatenate([[0], np.cumsum(np.bincount(key, minlength=ncell))]).astype(np.int64)
        else:
            self.ukey, ustart, ucount = np.unique(key, return_index=True, return_counts=True)
            self.ustart, self.ucount = ustart.astype(np.int64), ucount.astype(np.int64)

    def _cells(self, cx: np.ndarray, cy: np.ndarray):
        """First piece and number of pieces of each cell (cx, cy), inside the grid."""
        ck = cx * self.ny + cy
        if self.dense:
            start = self.start[ck]
            return start, self.start[ck + 1] - start
        if len(self.ukey) == 0:
            return np.zeros(len(ck), dtype=np.int64), np.zeros(len(ck), dtype=np.int64)
        at = np.minimum(np.searchsorted(self.ukey, ck), len(self.ukey) - 1)
        return self.ustart[at], np.where(self.ukey[at] == ck, self.ucount[at], 0)

    def crosses(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Does each segment a-b (k, 2) cross one of the segments, properly or through an end
        point of one (within :data:`ON_LINE` of its length)? Query segments are
        cut like the indexed ones; a query piece can meet only pieces binned in the (at most
        3 × 3) cells its bounding box, widened by half a piece, touches, and whose bounding box
        overlaps its own; then the exact orientation test on the segments of those pairs.

        Notes
        -----
        The queries go in groups of about :data:`PIECES_PER_CHUNK` pieces and their pieces
        in chunks of about :data:`PAIRS_PER_CHUNK` candidate pairs, so memory is bounded
        whatever the lengths of the queries (kilometre-long arcs or Voronoi edges across dense
        contours are hundreds of pieces and meet thousands of pieces each)."""
        k = len(a)
        out = np.zeros(k, dtype=bool)
        if k == 0 or len(self.sa) == 0:
            return out
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        qlen = np.hypot(*(b - a).T)
        live = np.flatnonzero(qlen > 0)              # zero-length queries cross nothing
        if len(live) == 0:
            return out
        # queries in groups of about PIECES_PER_CHUNK pieces (a long query has many)
        pieces = np.maximum(1, np.ceil(qlen[live] / self.h).astype(np.int64))
        cum = np.cumsum(pieces)
        cuts = np.searchsorted(cum, np.arange(1, int(cum[-1]) // PIECES_PER_CHUNK + 1) * PIECES_PER_CHUNK,
                               side="right")
        for lo, hi in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [len(live)]])):
            if hi > lo:
                self._crosses(a, b, qlen, live[lo:hi], out)
        return out

    def _crosses(self, a, b, qlen, live, out):
        """:meth:`crosses` of the queries ``live`` (of non-zero length) into ``out``."""
        h = self.h
        q_owner, qa, qb = _cut(a[live], b[live], qlen[live], h)
        q_owner = live[q_owner]
        qlo, qhi = np.minimum(qa, qb), np.maximum(qa, qb)
        del qa, qb
        # pieces whose boxes, widened by more than the on-line tolerance and the rounding of
        # the cuts, do not overlap cannot meet
        margin = (ON_LINE * qlen[q_owner] + 1e-9 * h)[:, None]
        cell_lo = np.floor((qlo - 0.5 * h - self.origin) / h).astype(np.int64)
        cell_hi = np.floor((qhi + 0.5 * h - self.origin) / h).astype(np.int64)
        qlo -= margin
        qhi += margin
        # pieces in cell order: the cell look-ups then search ascending keys
        order = np.argsort(cell_lo[:, 0] * self.ny + cell_lo[:, 1], kind="stable")
        q_owner, qlo, qhi, cell_lo, cell_hi = q_owner[order], qlo[order], qhi[order], cell_lo[order], cell_hi[order]
        # candidate pairs per query piece, to cut the pieces into chunks
        around = list(self._around(cell_lo, cell_hi))
        per_piece = np.zeros(len(q_owner), dtype=np.int64)
        for ok, _, count in around:
            per_piece[ok] += count
        total = int(per_piece.sum())
        if total <= PAIRS_PER_CHUNK:
            self._hits(a, b, q_owner, qlo, qhi, around, out)
            return
        del around
        bounds = np.searchsorted(np.cumsum(per_piece), np.arange(1, total // PAIRS_PER_CHUNK + 1) * PAIRS_PER_CHUNK)
        for lo, hi in zip(np.concatenate([[0], bounds]), np.concatenate([bounds, [len(q_owner)]])):
            if hi > lo:
                self._hits(a, b, q_owner[lo:hi], qlo[lo:hi], qhi[lo:hi],
                           self._around(cell_lo[lo:hi], cell_hi[lo:hi]), out)

    def _around(self, cell_lo, cell_hi):
        """For each of the 3 × 3 cell offsets: the pieces whose widened box touches that cell
        and the first index and count of the cell's pieces."""
        for dx in range(3):
            for dy in range(3):
                cx, cy = cell_lo[:, 0] + dx, cell_lo[:, 1] + dy
                ok = np.flatnonzero((cx <= cell_hi[:, 0]) & (cy <= cell_hi[:, 1]) & (cx >= 0) & (cx < self.nx)
                                    & (cy >= 0) & (cy < self.ny))
                start, count = self._cells(cx[ok], cy[ok])
                yield ok, start, count

    def _hits(self, a, b, q_owner, qlo, qhi, around, out):
        """Set ``out`` for the queries that one of these query pieces makes cross, given the
        cells ``around`` them (:meth:`_around`)."""
        pairs_q, pairs_s = [], []
        for ok, start, count in around:
            total = int(count.sum())
            if total == 0:
                continue
            qi = np.repeat(ok, count)
            pj = np.repeat(start - (np.cumsum(count) - count), count) + np.arange(total)
            near = ((self.lox[pj] <= qhi[qi, 0]) & (self.hix[pj] >= qlo[qi, 0])
                    & (self.loy[pj] <= qhi[qi, 1]) & (self.hiy[pj] >= qlo[qi, 1]))
            pairs_q.append(q_owner[qi[near]])
            pairs_s.append(self.owner[pj[near]])
        if not pairs_q:
            return
        qi, sj = np.concatenate(pairs_q), np.concatenate(pairs_s)
        p1, p2, p3, p4 = a[qi], b[qi], self.sa[sj], self.sb[sj]
        d = p2 - p1
        o1 = cross2(d, p3 - p1)
        o2 = cross2(d, p4 - p1)
        o3 = cross2(p4 - p3, p1 - p3)
        o4 = cross2(p4 - p3, p2 - p3)
        hit = (o1 * o2 < 0) & (o3 * o4 < 0)
        # a query through a contour vertex (on grid-derived contours, arcs along a grid line
        # pass exactly through vertices) crosses the contour there too
        dd = (d * d).sum(axis=1)
        on = []
        for o, v in ((o1, p3), (o2, p4)):
            t = ((v - p1) * d).sum(axis=1)
            on.append((np.abs(o) <= ON_LINE * dd, t))
            hit |= on[-1][0] & (t > 0) & (t < dd)
        # a query lying along a segment (collinear, overlapping) runs on the contour
        (c3, t3), (c4, t4) = on
        hit |= c3 & c4 & (np.maximum(t3, t4) > 0) & (np.minimum(t3, t4) < dd)
        out[qi[hit]] = True


def crosses_segments(a: np.ndarray, b: np.ndarray, sa: np.ndarray, sb: np.ndarray) -> np.ndarray:
    """Does each segment a-b (k, 2) cross one of the segments sa-sb (s, 2): properly, or
    through one of their end points (:class:`SegmentGrid` with pieces as long as the median
    query or contour segment)?"""
    if len(a) == 0 or len(sa) == 0:
        return np.zeros(len(a), dtype=bool)
    allxy = np.concatenate([a, b, sa, sb])
    h = max(float(np.median(np.hypot(*(b - a).T))), float(np.median(np.hypot(*(sb - sa).T))))
    return SegmentGrid(sa, sb, h, bounds=(allxy.min(axis=0), allxy.max(axis=0))).crosses(a, b)
