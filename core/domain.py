"""The data domain (SPEC §15): polygons as boundary segments, which discs and points lie inside.

A :class:`Domain` is the convex hull of all contours or the polygons a user gives; a skeleton
edge whose empty disc reaches beyond it depends on what the data do not show, and a DEM cell
outside it is nodata. The distance kernels to its boundary segments are here too.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

#: an empty disc may stick out of the domain by this fraction of its radius and still count
#: as inside: a disc through three samples of a ring on the domain's border bulges beyond the
#: chords between them (by r·(1 − cos(π/n)), under 2 % once §14 has sampled the ring)
DOMAIN_SLACK = 0.05


#: up to this many segments, the distance to the nearest is found by brute force
BRUTE_SEGMENTS = 64


#: point-segment pairs the brute force takes at once (a few arrays of 8 bytes each: ~16 MB)
BRUTE_PAIRS = 250_000


def _segment_distance(pts, a, b, seg):
    """Distance of each point to its segment ``seg`` (the brute force's own arithmetic)."""
    d = b[seg] - a[seg]
    dd = np.maximum((d * d).sum(axis=-1), 1e-300)
    rel = pts - a[seg]
    t = np.clip((rel * d).sum(axis=-1) / dd, 0.0, 1.0)
    return np.hypot(*np.moveaxis(rel - t[..., None] * d, -1, 0))


def nearest_segment(pts: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Distance of each point to the nearest segment a-b and that segment's index (the lowest
    of equally near ones).

    Few segments: brute force in chunks. Many (the convex hull of rings has as many edges as
    the rings have vertices): the segments are cut into pieces no longer than ℓ and a k-d tree
    of the pieces' midpoints gives candidates. A piece whose midpoint is m away holds no point
    nearer than m − ℓ/2, so once the k-th nearest midpoint is farther than the best exact
    distance found plus ℓ/2, no other segment can be nearer; k doubles until that holds for
    every point (the points still open when k reaches an eighth of the pieces, as the centre
    of a round domain, get the brute force). The exact distances are the brute force's, to
    the bit.
    """
    pts = np.asarray(pts, dtype=float).reshape(-1, 2)
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    k, h = len(pts), len(a)
    if h <= BRUTE_SEGMENTS or k == 0:
        return _nearest_brute(pts, a, b)
    tree, owner, half = _pieces(a, b)
    mid = tree.data
    dist = np.full(k, np.inf)
    idx = np.zeros(k, dtype=np.int64)
    todo = np.arange(k)
    kk = 8
    while len(todo):
        if kk > len(mid) // 8:          # near as many candidates as segments: brute force
            dist[todo], idx[todo] = _nearest_brute(pts[todo], a, b)
            break
        md, cand = tree.query(pts[todo], k=kk)
        md, cand = md.reshape(len(todo), kk), cand.reshape(len(todo), kk)
        seg = owner[cand]
        r = _segment_distance(pts[todo, None, :], a, b, seg)
        # the nearest, the lowest index among equally near ones
        best = _lowest_argmin(r, seg)
        dist[todo] = r[np.arange(len(todo)), best]
        idx[todo] = seg[np.arange(len(todo)), best]
        if kk == len(mid):
            break
        done = md[:, -1] - half * (1.0 + 1e-6) > dist[todo] * (1.0 + 1e-9)   # (rounding)
        todo = todo[~done]
        kk = min(2 * kk, len(mid))
    return dist, idx


def _pieces(a, b):
    """The segments cut into pieces of at most ℓ (about the median segment length, no more
    than twice as many pieces as segments): a k-d tree of the pieces' midpoints, each piece's
    segment, and the largest half length of a piece."""
    h = len(a)
    length = np.hypot(*(b - a).T)
    ell = max(float(length.sum()) / (2 * h), float(np.median(length)), 1e-300)
    n_piece = np.maximum(np.ceil(length / ell), 1).astype(np.int64)
    owner = np.repeat(np.arange(h), n_piece)
    at = (np.arange(len(owner)) - np.repeat(np.cumsum(n_piece) - n_piece, n_piece) + 0.5) / n_piece[owner]
    mid = a[owner] + at[:, None] * (b[owner] - a[owner])
    return cKDTree(mid), owner, 0.5 * float((length / n_piece).max())


def clear_of_segments(pts: np.ndarray, need: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(k,) bool: is every segment a-b at least ``need`` away from each point? The same answer
    as ``nearest_segment(pts, a, b)[0] >= need``, found without the distance: a point whose
    nearest piece midpoints (:func:`_pieces`) are all farther than need plus half a piece is
    clear at once; else the candidates' exact distances decide, k doubling as needed."""
    pts = np.asarray(pts, dtype=float).reshape(-1, 2)
    need = np.broadcast_to(np.asarray(need, dtype=float), (len(pts),))
    if len(pts) > CLEAR_CELLS ** 2:
        # most discs lie far inside: a cell's clearance bounds that of every point in it
        sure = _clear_by_cells(pts, need, a, b)
        ok = np.ones(len(pts), dtype=bool)
        rest = np.flatnonzero(~sure)
        if len(rest):
            ok[rest] = _clear_exact(pts[rest], need[rest], a, b)
        return ok
    return _clear_exact(pts, need, a, b)


def _clear_exact(pts: np.ndarray, need: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`clear_of_segments` by the distances themselves."""
    if len(a) <= BRUTE_SEGMENTS or len(pts) == 0:
        return _nearest_brute(pts, a, b)[0] >= need
    tree, owner, half = _pieces(a, b)
    n = len(tree.data)
    ok = np.zeros(len(pts), dtype=bool)
    todo = np.arange(len(pts))
    kk = 4
    while len(todo):
        if kk > n // 8:                 # near as many candidates as segments: brute force
            ok[todo] = _nearest_brute(pts[todo], a, b)[0] >= need[todo]
            break
        md, cand = tree.query(pts[todo], k=kk)
        md, cand = md.reshape(len(todo), kk), cand.reshape(len(todo), kk)
        r = _segment_distance(pts[todo, None, :], a, b, owner[cand])
        bad = (r < need[todo, None]).any(axis=1)
        # every piece not seen is at least md[:, -1] - half away (with a margin for rounding)
        beyond = md[:, -1] - half * (1.0 + 1e-6) >= need[todo] * (1.0 + 1e-9)
        seen_all = beyond | (kk == n)
        ok[todo[~bad & seen_all]] = True
        todo = todo[~bad & ~seen_all]
        kk = min(2 * kk, n)
    return ok


#: clear_of_segments first bounds the clearance on a grid of this many cells a side
CLEAR_CELLS = 64


def _clear_by_cells(pts: np.ndarray, need: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(k,) bool: points surely at least ``need`` from every segment, by the cell they lie in:
    a point is no nearer to a segment than its cell's centre less half the cell's diagonal
    (less a margin far above the rounding of the distances), so each one passed here passes
    the exact test too; the others are left to it."""
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    size = np.maximum((hi - lo) / CLEAR_CELLS, 1e-300)
    cell = np.minimum(((pts - lo) / size).astype(np.int64), CLEAR_CELLS - 1)
    gx, gy = np.meshgrid(np.arange(CLEAR_CELLS), np.arange(CLEAR_CELLS), indexing="ij")
    centres = lo + (np.column_stack([gx.ravel(), gy.ravel()]) + 0.5) * size
    span = float(np.hypot(*(np.maximum(hi, a.max(axis=0)) - np.minimum(lo, a.min(axis=0)))))
    margin = 0.5 * float(np.hypot(*size)) * (1.0 + 1e-9) + 1e-9 * span
    bound = nearest_segment(centres, a, b)[0] - margin
    return bound[cell[:, 0] * CLEAR_CELLS + cell[:, 1]] >= need


def _lowest_argmin(r, seg):
    """Per row the column of the smallest ``r``, the smallest ``seg`` among ties."""
    low = r.min(axis=1, keepdims=True)
    masked = np.where(r == low, seg, np.iinfo(np.int64).max)
    return masked.argmin(axis=1)


def _nearest_brute(pts, a, b):
    d = b - a
    dd = np.maximum((d * d).sum(axis=1), 1e-300)
    dist = np.empty(len(pts))
    idx = np.empty(len(pts), dtype=np.int64)
    step = max(1, BRUTE_PAIRS // max(len(a), 1))
    for i in range(0, len(pts), step):            # chunks of points, each against all segments
        rel = pts[i:i + step, None, :] - a
        t = np.clip((rel * d).sum(axis=-1) / dd, 0.0, 1.0)
        r = np.hypot(*(rel - t[..., None] * d).transpose(2, 0, 1))
        idx[i:i + step] = r.argmin(axis=1)
        dist[i:i + step] = r[np.arange(len(r)), idx[i:i + step]]
    return dist, idx


@dataclass(frozen=True)
class Domain:
    """A polygonal data domain as its boundary segments (all rings of all polygons; inside is
    by the even-odd rule, so holes and several polygons work), local coordinates.

    a, b : (h, 2) float, segment ends
    """

    a: np.ndarray
    b: np.ndarray

    @staticmethod
    def from_rings(rings) -> "Domain | None":
        """From a list of (k, 2) closed rings (the last vertex may repeat the first)."""
        a, b = [], []
        for ring in rings:
            ring = np.asarray(ring, dtype=float).reshape(-1, 2)
            if len(ring) >= 2 and np.array_equal(ring[0], ring[-1]):
                ring = ring[:-1]
            if len(ring) < 3:
                continue
            a.append(ring)
            b.append(np.roll(ring, -1, axis=0))
        if not a:
            return None
        return Domain(np.concatenate(a), np.concatenate(b))

    def shifted(self, offset) -> "Domain":
        offset = np.asarray(offset, dtype=float)
        return Domain(self.a - offset, self.b - offset)


def disc_inside(centres: np.ndarray, radii: np.ndarray, domain: Domain | None,
                slack: float = DOMAIN_SLACK, allowance: float | np.ndarray = 0.0) -> np.ndarray:
    """Is each disc (centre, radius) inside the domain (SPEC §15, "Data domain")?

    Parameters
    ----------
    centres : (k, 2) float, radii : (k,) float
    domain : Domain or None (None: every disc is inside)
    slack : a disc may cross the border by this fraction of its radius ...
    allowance : ... plus this length, a scalar or one per disc (the sampling scale: a disc
        through samples spaced c apart on the border bulges beyond their chord by
        r − √(r² − c²/4), about c²/(8r))

    Returns
    -------
    (k,) bool

    Notes
    -----
    Inside by the crossing number of a ray towards +x, against only the boundary segments that
    span the point's horizontal slab (between two consecutive vertex ordinates: two for a
    convex hull), O(k log h) on hull-like domains; then the distance to every boundary segment
    for the discs inside, in chunks: O(k·h) time for h boundary segments (a convex hull has a
    few dozen to a few hundred), O(chunk·h) memory.
    """
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    k = len(centres)
    if domain is None or k == 0:
        return np.ones(k, dtype=bool)
    need = (1.0 - slack) * np.asarray(radii, dtype=float) - np.broadcast_to(np.asarray(allowance, dtype=float), (k,))
    out = _crossings_odd(centres, domain.a, domain.b)
    # a disc needing no clearance passes (a distance is never negative)
    idx = np.flatnonzero(out & (need > 0))
    if len(idx):
        out[idx] = clear_of_segments(centres[idx], need[idx], domain.a, domain.b)
    return out


def _crossings_odd(xy: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Odd number of boundary segments a-b crossed by the ray from each point towards +x
    (a segment counts when ``(a_y <= y) != (b_y <= y)`` and it meets the ray beyond x)."""
    k = len(xy)
    lo = np.minimum(a[:, 1], b[:, 1])
    hi = np.maximum(a[:, 1], b[:, 1])
    ys = np.unique(np.concatenate([lo, hi]))
    # slab j = [ys[j], ys[j+1]): the segments with lo <= ys[j] and hi >= ys[j+1] span it
    first = np.searchsorted(ys, lo)
    last = np.searchsorted(ys, hi)                 # spans slabs first .. last - 1
    span = last - first
    seg = np.repeat(np.arange(len(a)), span)
    slab = np.repeat(first, span) + np.arange(len(seg)) - np.repeat(np.cumsum(span) - span, span)
    order = np.argsort(slab, kind="stable")
    seg = seg[order]
    start = np.concatenate([[0], np.cumsum(np.bincount(slab, minlength=len(ys)))])
    y = xy[:, 1]
    j = np.searchsorted(ys, y, side="right") - 1    # the point's slab (-1: below every vertex)
    inside = (j >= 0) & (j < len(ys) - 1)
    jj = np.where(inside, j, 0)
    count = np.where(inside, start[jj + 1] - start[jj], 0)
    pt = np.repeat(np.arange(k), count)
    sj = seg[np.repeat(start[jj] - (np.cumsum(count) - count), count) + np.arange(len(pt))]
    d = b - a
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = a[sj, 0] + (y[pt] - a[sj, 1]) * d[sj, 0] / d[sj, 1]
    crossings = np.bincount(pt[x_at > xy[pt, 0]], minlength=k)
    return crossings % 2 == 1


def in_domain(xy: np.ndarray, domain) -> np.ndarray:
    """(k,) bool: points inside a :class:`Domain` (even-odd rule over all its rings)."""
    a, b = domain.a, domain.b
    out = np.zeros(len(xy), dtype=bool)
    step = max(1, 2_000_000 // max(len(a), 1))
    d = b - a
    for i in range(0, len(xy), step):
        x, y = xy[i:i + step, 0:1], xy[i:i + step, 1:2]
        up = (a[:, 1] <= y) != (b[:, 1] <= y)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = a[:, 0] + (y - a[:, 1]) * d[:, 0] / d[:, 1]
        out[i:i + step] = (up & (x_at > x)).sum(axis=1) % 2 == 1
    return out


def domain_rows(domain, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(len(y), len(x)) bool: the cells of a grid (centre columns ``x``, rows ``y``, local
    coordinates) inside the domain, one scan line per row: O(rows · (edges + columns))."""
    a, b = domain.a, domain.b
    d = b - a
    up = (a[:, 1] <= y[:, None]) != (b[:, 1] <= y[:, None])             # (rows, edges)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = a[:, 0] + (y[:, None] - a[:, 1]) * d[:, 0] / d[:, 1]
    out = np.zeros((len(y), len(x)), dtype=bool)
    for r in range(len(y)):                                             # one scan line per row
        xs = np.sort(x_at[r, up[r]])
        out[r] = (len(xs) - np.searchsorted(xs, x, side="right")) % 2 == 1
    return out
