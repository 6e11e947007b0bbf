"""Vectorized geometric kernels: triangulation, circumcentres, edges, labels, clipping, crossing
tests (:class:`SegmentGrid`); convex hulls are in :mod:`.hull`; the chains of a graph are in :mod:`.chains`.

Every function works on whole arrays; none loops in Python over vertices, edges or triangles.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import Delaunay, QhullError, cKDTree

from .components import components


def walk_triangles(vertices: np.ndarray, simplices: np.ndarray, neighbors: np.ndarray, pts: np.ndarray,
                   start: np.ndarray):
    """Visibility walk of points to their triangles, all points stepping at once: from triangle
    ``start`` (k,) across the edge opposite the most negative barycentric coordinate until none
    is negative or the hull stops the step (``neighbors`` as qhull gives them: neighbour j opposite
    vertex j). Returns the triangles (k,) and the barycentric coordinates (k, 3) there (a
    zero-area sliver gives 1/3 each; a point stopped at the hull has a negative one)."""
    cur = np.asarray(start, dtype=np.int64).copy()
    n = len(pts)
    lam = np.zeros((n, 3))
    active = np.arange(n)
    eps = 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):      # a zero-area sliver
        for _ in range(10_000):        # steps of the walk, each over all unfinished points
            t = simplices[cur[active]]
            pa = vertices[t[:, 0]]
            ab, ac, ap = vertices[t[:, 1]] - pa, vertices[t[:, 2]] - pa, pts[active] - pa
            den = ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0]
            la = np.empty((len(active), 3))
            la[:, 1] = (ap[:, 0] * ac[:, 1] - ap[:, 1] * ac[:, 0]) / den
            la[:, 2] = (ab[:, 0] * ap[:, 1] - ab[:, 1] * ap[:, 0]) / den
            la[:, 0] = 1.0 - la[:, 1] - la[:, 2]
            bad = np.flatnonzero(den == 0)                     # a zero-area sliver
            if len(bad):
                la[bad] = np.nan_to_num(la[bad], nan=1.0 / 3.0)
            lam[active] = la
            worst = la.argmin(axis=1)
            go = np.flatnonzero(la[np.arange(len(active)), worst] < -eps)
            nxt = neighbors[cur[active[go]], worst[go]]
            inside = nxt >= 0                    # else at the hull: on its edge up to rounding
            active = active[go[inside]]
            cur[active] = nxt[inside]
            if len(active) == 0:
                break
    return cur, lam


def triangulate(points: np.ndarray, keep: bool = False):
    """Delaunay triangulation of distinct 2D points.

    Parameters
    ----------
    points : (n, 2) float array, n >= 3, no duplicates, not all collinear

    Returns
    -------
    simplices : (m, 3) int array
    neighbors : (m, 3) int array, ``neighbors[t, k]`` is the triangle opposite vertex k (-1: hull)
    delaunay : scipy.spatial.Delaunay, only when ``keep`` (for point location)

    Raises
    ------
    ValueError
        When the points span no triangle (fewer than three, or all collinear).
    """
    points = np.asarray(points, dtype=float)
    if len(points) < 3:
        raise ValueError("fewer than three distinct samples")
    try:
        tri = Delaunay(points)
    except QhullError as exc:
        raise ValueError("the samples are collinear or degenerate") from exc
    if keep:
        return tri.simplices.astype(np.int64), tri.neighbors.astype(np.int64), tri
    return tri.simplices.astype(np.int64), tri.neighbors.astype(np.int64)


def circumcentres(points: np.ndarray, simplices: np.ndarray):
    """Circumcentres and circumradii of triangles.

    Computed relative to the first vertex of each triangle for precision. A flat triangle
    (zero area; qhull can emit them on exactly collinear input) gets its centroid and radius 0.

    Returns
    -------
    centres : (m, 2) float array
    radii : (m,) float array
    """
    a = points[simplices[:, 0]]
    b = points[simplices[:, 1]] - a
    c = points[simplices[:, 2]] - a
    d = 2.0 * (b[:, 0] * c[:, 1] - b[:, 1] * c[:, 0])
    b2 = (b * b).sum(axis=1)
    c2 = (c * c).sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ux = (c[:, 1] * b2 - b[:, 1] * c2) / d
        uy = (b[:, 0] * c2 - c[:, 0] * b2) / d
    flat = ~(np.isfinite(ux) & np.isfinite(uy))
    if flat.any():
        centroid = (b + c) / 3.0
        ux[flat] = centroid[flat, 0]
        uy[flat] = centroid[flat, 1]
    radii = np.hypot(ux, uy)
    radii[flat] = 0.0
    return a + np.column_stack([ux, uy]), radii


def delaunay_edges(simplices: np.ndarray, neighbors: np.ndarray):
    """Each Delaunay edge once, with the triangles on both sides.

    Returns
    -------
    p, q : (e,) int arrays, the edge's samples
    left : (e,) int array, a triangle containing the edge
    right : (e,) int array, the triangle across the edge, -1 for a convex-hull edge
    apex : (e,) int array, the vertex of ``left`` opposite the edge
    """
    m = len(simplices)
    t = np.repeat(np.arange(m), 3)
    k = np.tile(np.arange(3), m)
    opp = neighbors.ravel()
    keep = (opp == -1) | (t < opp)
    t, k, opp = t[keep], k[keep], opp[keep]
    p = simplices[t, (k + 1) % 3]
    q = simplices[t, (k + 2) % 3]
    return p, q, t, opp, simplices[t, k]


def edge_keys(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """Order-independent int64 key of the undirected edge (a, b) over n vertices."""
    lo = np.minimum(a, b).astype(np.int64)
    hi = np.maximum(a, b).astype(np.int64)
    return lo * np.int64(n) + hi


def cluster(points: np.ndarray, tol: float) -> np.ndarray:
    """Label of each point's cluster of points closer than ``tol`` (transitively).

    Returns
    -------
    rep : (n,) int array, the smallest index in each point's cluster
    """
    n = len(points)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    pairs = cKDTree(points).query_pairs(tol, output_type="ndarray")
    if len(pairs) == 0:
        return np.arange(n, dtype=np.int64)
    return union_labels(pairs[:, 0], pairs[:, 1], n)


def union_labels(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """Smallest vertex index of each vertex's connected component in the graph (a, b)."""
    _, labels = components(a, b, n)
    return first_index(labels, labels.max() + 1, np.arange(n), n)[labels]


def first_index(labels: np.ndarray, size: int, index: np.ndarray, fill) -> np.ndarray:
    """Smallest of ascending ``index`` per label (``fill`` for labels that do not occur).

    Fancy assignment keeps the last of repeated targets, so assigning in reverse keeps the
    smallest; O(n), unlike ``np.minimum.at`` (slow before numpy 1.25).
    """
    out = np.full(size, fill, dtype=np.int64)
    out[labels[::-1]] = index[::-1]
    return out


def group_reduce(ufunc, labels: np.ndarray, values: np.ndarray, size: int, fill) -> np.ndarray:
    """``ufunc.reduce`` of ``values`` per label (``fill`` for labels that do not occur): one
    stable sort and ``ufunc.reduceat`` instead of ``ufunc.at``."""
    out = np.full(size, fill, dtype=np.result_type(values, np.asarray(fill)))
    if len(labels) == 0:
        return out
    order = np.argsort(labels, kind="stable")
    lab = labels[order]
    starts = np.flatnonzero(np.concatenate([[True], lab[1:] != lab[:-1]]))
    out[lab[starts]] = ufunc.reduceat(values[order], starts)
    return out


def clip_segments(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """Clip segments a-b to the box [lo, hi] (Liang–Barsky, vectorized).

    Returns
    -------
    keep : (e,) bool, some part of the segment lies in the box
    a2, b2 : (e, 2) the clipped end points (meaningful where keep)
    """
    d = b - a
    t0 = np.zeros(len(a))
    t1 = np.ones(len(a))
    keep = np.ones(len(a), dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis in (0, 1):
            for pk, qk in ((-d[:, axis], a[:, axis] - lo[axis]), (d[:, axis], hi[axis] - a[:, axis])):
                par = pk == 0
                keep &= ~(par & (qk < 0))
                r = qk / pk
                neg = (pk < 0) & ~par
                pos = (pk > 0) & ~par
                t0 = np.where(neg, np.maximum(t0, r), t0)
                t1 = np.where(pos, np.minimum(t1, r), t1)
    keep &= t0 <= t1
    return keep, a + t0[:, None] * d, a + t1[:, None] * d


def cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z component of the cross product of 2D vectors (row-wise)."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Distance of points p to segments a-b (row-wise) and the projection parameter t in [0, 1]."""
    d = b - a
    dd = (d * d).sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(dd > 0, ((p - a) * d).sum(axis=1) / dd, 0.0)
    t = np.clip(t, 0.0, 1.0)
    proj = a + t[:, None] * d
    return np.hypot(*(p - proj).T), t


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
    """Segments sa-sb (s, 2) cut into pieces no longer than ``h`` and binned in every cell of a
    grid of cell ``h`` that their bounding boxes touch, for :meth:`crosses` queries.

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
        span = np.floor((np.asarray(hi, dtype=float) - self.origin) / h).astype(np.int64) + 4
        self.nx, self.ny = int(span[0]), int(span[1])
        # each piece in every cell its bounding box touches (at most 2 x 2: a piece is no longer
        # than a cell), with its box, to drop the pairs of pieces that cannot meet
        plo, phi = np.minimum(pa, pb), np.maximum(pa, pb)
        piece, cx, cy = self._touched(plo, phi)
        key = cx * self.ny + cy
        order = np.argsort(key, kind="stable")
        key, piece = key[order], piece[order]
        self.owner = owner[piece]
        self.lox, self.loy, self.hix, self.hiy = (np.ascontiguousarray(c[piece]) for c in
                                                  (plo[:, 0], plo[:, 1], phi[:, 0], phi[:, 1]))
        ncell = self.nx * self.ny
        self.dense = ncell <= max(DENSE_CELLS, 4 * len(key))
        if self.dense:
            self.start = np.concatenate([[0], np.cumsum(np.bincount(key, minlength=ncell))]).astype(np.int64)
        else:
            self.ukey, ustart, ucount = np.unique(key, return_index=True, return_counts=True)
            self.ustart, self.ucount = ustart.astype(np.int64), ucount.astype(np.int64)

    def _touched(self, lo: np.ndarray, hi: np.ndarray):
        """The cells (inside the grid) that boxes lo-hi (k, 2) touch: (box, cx, cy), each
        box's cells together, in the order of the boxes."""
        top = np.array([self.nx - 1, self.ny - 1])
        c0 = np.maximum(np.floor((lo - self.origin) / self.h), 0).astype(np.int64)
        c1 = np.minimum(np.floor((hi - self.origin) / self.h).astype(np.int64), top)
        wide = np.maximum(c1 - c0 + 1, 0)
        if len(wide) and int(wide.max()) <= 2:
            # (the usual box, a piece no longer than a cell: its at most 2 x 2 cells as the
            # four corners' cells that it touches, in the same order)
            wx, wy = wide[:, 0], wide[:, 1]
            box, corner = np.nonzero(np.column_stack([(wx >= 1) & (wy >= 1), (wx >= 1) & (wy >= 2),
                                                      (wx >= 2) & (wy >= 1), (wx >= 2) & (wy >= 2)]))
            return box, c0[box, 0] + (corner >> 1), c0[box, 1] + (corner & 1)
        per = wide[:, 0] * wide[:, 1]
        box = np.repeat(np.arange(len(lo)), per)
        rel = np.arange(len(box)) - np.repeat(np.cumsum(per) - per, per)
        tall = wide[box, 1]
        return box, c0[box, 0] + rel // tall, c0[box, 1] + rel % tall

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

    def crosses(self, a: np.ndarray, b: np.ndarray, blocker: np.ndarray | None = None) -> np.ndarray:
        """Does each segment a-b (k, 2) cross one of the segments, properly or through an end
        point of one (within :data:`ON_LINE` of its length)? Query segments are
        cut like the indexed ones; a query piece can meet only pieces binned in the cells its
        bounding box touches (at most 2 × 2 but for the on-line tolerance) whose bounding box
        overlaps its own; then the exact orientation test on the segments of those pairs.

        Notes
        -----
        The queries go in groups of about :data:`PIECES_PER_CHUNK` pieces and their pieces
        in chunks of about :data:`PAIRS_PER_CHUNK` candidate pairs, so memory is bounded
        whatever the lengths of the queries (kilometre-long arcs or Voronoi edges across dense
        contours are hundreds of pieces and meet thousands of pieces each).

        ``blocker`` (k,) int, if given: set, for each query that crosses, to the index of a
        segment it crosses (one of those found; the others left as they are)."""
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
                self._crosses(a, b, qlen, live[lo:hi], out, blocker)
        return out

    def _crosses(self, a, b, qlen, live, out, blocker=None):
        """:meth:`crosses` of the queries ``live`` (of non-zero length) into ``out``.

        The pieces (those :func:`_cut` makes) are made and tested in waves by their place
        from the nearer end of their query: its first and last pieces, then the next two from
        each end, the next four, ...; a query found crossing has no further wave. The exact
        test is on whole segments, so the answers are those of all pieces at once, and a query
        that crosses near an end (an arc leaving its ring) costs a few pieces, not all."""
        pieces = np.maximum(1, np.ceil(qlen[live] / self.h).astype(np.int64))
        ranks = (pieces + 1) // 2                # places 0 .. ranks - 1 from the nearer end
        todo = np.arange(len(live))
        first, width = 0, 1
        while len(todo):
            k = np.minimum(first + width, ranks[todo]) - first
            at = np.repeat(todo, k)
            front = first + np.arange(len(at)) - np.repeat(np.cumsum(k) - k, k)
            back = pieces[at] - 1 - front
            two = back != front
            rel = np.concatenate([front, back[two]])
            at = np.concatenate([at, at[two]])
            n, owner = pieces[at], live[at]
            pa = a[owner]
            d = b[owner] - pa
            if int(n.max()) == 1:            # (queries of one piece: a + 0 d and a + 1 d, exactly)
                pb = pa + d
            else:
                pa, pb = pa + (rel / n)[:, None] * d, pa + ((rel + 1) / n)[:, None] * d
            self._pieces_cross(a, b, qlen, owner, np.minimum(pa, pb), np.maximum(pa, pb), out, blocker)
            first, width = first + width, 2 * width
            todo = todo[(ranks[todo] > first) & ~out[live[todo]]]

    def _pieces_cross(self, a, b, qlen, q_owner, qlo, qhi, out, blocker=None):
        """Set ``out`` for the queries ``q_owner`` whose pieces (boxes ``qlo``-``qhi``) meet a
        segment."""
        # pieces whose boxes, widened by more than the on-line tolerance and the rounding of
        # the cuts, do not overlap cannot meet; two boxes that overlap share a cell
        margin = (ON_LINE * qlen[q_owner] + 1e-9 * self.h)[:, None]
        qlo, qhi = qlo - margin, qhi + margin
        box, cx, cy = self._touched(qlo, qhi)
        start, count = self._cells(cx, cy)
        total = int(count.sum())
        if total <= PAIRS_PER_CHUNK:
            self._hits(a, b, q_owner, qlo, qhi, box, start, count, out, blocker)
            return
        # about PAIRS_PER_CHUNK candidate pairs at a time
        bounds = np.searchsorted(np.cumsum(count), np.arange(1, total // PAIRS_PER_CHUNK + 1) * PAIRS_PER_CHUNK)
        for lo, hi in zip(np.concatenate([[0], bounds]), np.concatenate([bounds, [len(box)]])):
            at = np.arange(lo, hi)[~out[q_owner[box[lo:hi]]]]       # (queries found crossing are done)
            if len(at):
                self._hits(a, b, q_owner, qlo, qhi, box[at], start[at], count[at], out, blocker)

    def _hits(self, a, b, q_owner, qlo, qhi, box, start, count, out, blocker=None):
        """Set ``out`` for the queries that one of these query pieces makes cross: query piece
        ``box`` against the ``count`` pieces from ``start`` of one of the cells it touches."""
        total = int(count.sum())
        if total == 0:
            return
        qi = np.repeat(box, count)
        pj = np.repeat(start - (np.cumsum(count) - count), count) + np.arange(total)
        near = np.flatnonzero((self.lox[pj] <= qhi[qi, 0]) & (self.hix[pj] >= qlo[qi, 0])
                              & (self.loy[pj] <= qhi[qi, 1]) & (self.hiy[pj] >= qlo[qi, 1]))
        qi, sj = q_owner[qi[near]], self.owner[pj[near]]
        hit = segments_meet(a[qi], b[qi], self.sa[sj], self.sb[sj])
        out[qi[hit]] = True
        if blocker is not None:
            blocker[qi[hit]] = sj[hit]

    def crosses_segment(self, a: np.ndarray, b: np.ndarray, seg: np.ndarray) -> np.ndarray:
        """Does each segment a-b (k, 2) cross segment ``seg`` (k,) of the grid, by the test
        of :meth:`crosses` (so a pair crossing here is one :meth:`crosses` finds)?"""
        seg = np.asarray(seg, dtype=np.int64)
        return segments_meet(np.asarray(a, dtype=float), np.asarray(b, dtype=float), self.sa[seg], self.sb[seg])


def segments_meet(p1: np.ndarray, p2: np.ndarray, p3: np.ndarray, p4: np.ndarray) -> np.ndarray:
    """(k,) bool: does segment p1-p2 cross segment p3-p4, properly, through an end point of
    p3-p4 (within :data:`ON_LINE` of the length of p1-p2) or running along it (collinear and
    overlapping)? The exact test of :meth:`SegmentGrid.crosses`."""
    d = p2 - p1
    e = p4 - p3
    o1 = cross2(d, p3 - p1)
    o2 = cross2(d, p4 - p1)
    o3 = cross2(e, p1 - p3)
    o4 = cross2(e, p2 - p3)
    hit = (o1 * o2 < 0) & (o3 * o4 < 0)
    # a query through a contour vertex (on grid-derived contours, arcs along a grid line
    # pass exactly through vertices) crosses the contour there too: the few pairs with an end
    # of p3-p4 on the query's line are tested further
    dd = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]
    tol = ON_LINE * dd
    c3, c4 = np.abs(o1) <= tol, np.abs(o2) <= tol
    k = np.flatnonzero(c3 | c4)
    if len(k) == 0:
        return hit
    dk, ddk, c3, c4 = d[k], dd[k], c3[k], c4[k]
    t3 = ((p3[k] - p1[k]) * dk).sum(axis=1)
    t4 = ((p4[k] - p1[k]) * dk).sum(axis=1)
    on = (c3 & (t3 > 0) & (t3 < ddk)) | (c4 & (t4 > 0) & (t4 < ddk))
    # a query lying along a segment (collinear, overlapping) runs on the contour
    on |= c3 & c4 & (np.maximum(t3, t4) > 0) & (np.minimum(t3, t4) < ddk)
    hit[k] |= on
    return hit


def crosses_segments(a: np.ndarray, b: np.ndarray, sa: np.ndarray, sb: np.ndarray) -> np.ndarray:
    """Does each segment a-b (k, 2) cross one of the segments sa-sb (s, 2): properly, or
    through one of their end points (:class:`SegmentGrid` with pieces as long as the median
    query or contour segment)?"""
    if len(a) == 0 or len(sa) == 0:
        return np.zeros(len(a), dtype=bool)
    a, b, sa, sb = (np.asarray(v, dtype=float) for v in (a, b, sa, sb))
    lo = np.minimum(np.minimum(a.min(axis=0), b.min(axis=0)), np.minimum(sa.min(axis=0), sb.min(axis=0)))
    hi = np.maximum(np.maximum(a.max(axis=0), b.max(axis=0)), np.maximum(sa.max(axis=0), sb.max(axis=0)))
    h = max(float(np.median(np.hypot(*(b - a).T))), float(np.median(np.hypot(*(sb - sa).T))))
    # the grid holds only the segments whose boxes come near a query's (the others meet no
    # query); its cells and pieces are those of the grid of them all, so are the answers
    if len(a) <= QUERY_PART:
        near = _near_boxes(a, b, sa, sb, lo, hi, h)
        if not near.any():
            return np.zeros(len(a), dtype=bool)
        return SegmentGrid(sa[near], sb[near], h, bounds=(lo, hi)).crosses(a, b)
    # many queries: in strips of QUERY_PART of them by height, each with the grid of the
    # segments near its own (the cells and pieces still those of the whole grid, the answers too)
    out = np.zeros(len(a), dtype=bool)
    order = np.argsort(a[:, 1] + b[:, 1], kind="stable")
    for i in range(0, len(a), QUERY_PART):
        q = order[i:i + QUERY_PART]
        qa, qb = a[q], b[q]
        near = _near_boxes(qa, qb, sa, sb, lo, hi, h)
        if near.any():
            out[q] = SegmentGrid(sa[near], sb[near], h, bounds=(lo, hi)).crosses(qa, qb)
        del near
    return out


#: :func:`crosses_segments` answers this many queries on one grid (more: in strips of them)
QUERY_PART = 1 << 15


#: :func:`_near_boxes` takes this many segments at a time
NEAR_CHUNK = 1 << 18


def _near_boxes(a, b, sa, sb, lo, hi, h) -> np.ndarray:
    """(s,) bool: may segment sa-sb meet one of the queries a-b? False only where its box
    shares no cell of a coarse grid with any query's box widened by a hundredth of ``h`` and
    the on-line tolerance (cells as large as the largest widened box: each box touches at
    most 2 x 2 of them, its corners' cells); a segment larger than a cell is kept."""
    extent = float(np.max(hi - lo))
    widen = 0.01 * max(h, 1e-6 * extent, 1e-300) + 2 * ON_LINE * float(np.max(np.hypot(*(b - a).T)))
    qlo, qhi = np.minimum(a, b) - widen, np.maximum(a, b) + widen
    g = max(float(np.max(qhi - qlo)), 1e-6 * extent, 1e-300)
    ny = int(np.floor((hi[1] - lo[1]) / g)) + 4

    def keys(x, y):
        return (np.floor((x - lo[0]) / g).astype(np.int64) + 1) * ny + np.floor((y - lo[1]) / g).astype(np.int64) + 1
    wanted = np.unique(np.concatenate([keys(qlo[:, 0], qlo[:, 1]), keys(qlo[:, 0], qhi[:, 1]),
                                       keys(qhi[:, 0], qlo[:, 1]), keys(qhi[:, 0], qhi[:, 1])]))
    out = np.ones(len(sa), dtype=bool)
    for i in range(0, len(sa), NEAR_CHUNK):
        pa, pb = sa[i:i + NEAR_CHUNK], sb[i:i + NEAR_CHUNK]
        slo, shi = np.minimum(pa, pb), np.maximum(pa, pb)
        small = np.max(shi - slo, axis=1) <= g
        hit = np.zeros(len(pa), dtype=bool)
        for x, y in ((slo[:, 0], slo[:, 1]), (slo[:, 0], shi[:, 1]), (shi[:, 0], slo[:, 1]), (shi[:, 0], shi[:, 1])):
            k = keys(x, y)
            at = np.minimum(np.searchsorted(wanted, k), len(wanted) - 1)
            hit |= wanted[at] == k
        out[i:i + NEAR_CHUNK] = hit | ~small
    return out


def ranges(starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Concatenation of ``arange(s, s + c)`` for each pair (s, c), vectorized (int64)."""
    counts = np.asarray(counts, dtype=np.int64)
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    rel = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    return np.repeat(np.asarray(starts, dtype=np.int64), counts) + rel
