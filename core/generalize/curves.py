"""The parts of a level as walkable curves: cleaned, measured by arc length, every ring as two
laps so that any stretch of it is one slice (SPEC §12)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import ranges
from ..model import ContourLayer

#: break points and points on the curve closer than this (relative) in arc length are one
W_EPS = 1e-11


@dataclass(frozen=True)
class Curves:
    """The parts of a level as walkable curves.

    ``ext_xy[ext_off[k]:ext_off[k+1]]`` is part k: an open part's vertices, or two laps of a
    ring (its first vertex three times), so that any stretch of a ring is one slice; ``ext_w``
    is the arc length from the part's first vertex. ``key`` = ``ext_w + shift[part]`` is sorted
    over all parts, for vectorized searches.
    """

    ext_xy: np.ndarray
    ext_w: np.ndarray
    ext_off: np.ndarray
    key: np.ndarray
    shift: np.ndarray
    closed: np.ndarray
    length: np.ndarray        # (m,) perimeter of a ring, length of an open part
    n_vertices: np.ndarray    # (m,) distinct vertices (a ring without its closing vertex)
    source_part: np.ndarray   # (m,) index of the part in the layer
    contour_id: np.ndarray
    part_index: np.ndarray

    @property
    def n_parts(self) -> int:
        return len(self.closed)


def curves_of(layer: ContourLayer, tol: float) -> Curves:
    xy = np.asarray(layer.xy, dtype=float).reshape(-1, 2)
    offsets = np.asarray(layer.offsets, dtype=np.int64)
    closed = np.asarray(layer.closed, dtype=bool)
    m = len(closed)
    counts = np.diff(offsets)
    pid = np.repeat(np.arange(m), counts)
    # drop repeated consecutive vertices and a ring's repeated closing vertex
    keep = np.ones(len(xy), dtype=bool)
    if len(xy) > 1:
        same = np.flatnonzero((pid[1:] == pid[:-1]) & (np.hypot(*(xy[1:] - xy[:-1]).T) <= tol)) + 1
        # the later of two repeated vertices goes, but an open part keeps its very end point
        last = np.zeros(len(xy), dtype=bool)
        last[offsets[1:][counts > 0] - 1] = True
        at_end = last[same] & ~closed[pid[same]]
        keep[same[~at_end]] = False
        keep[same[at_end] - 1] = False
        keep[offsets[:-1][counts > 0]] = True
    xy, pid = xy[keep], pid[keep]
    counts = np.bincount(pid, minlength=m)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    last = starts + counts - 1
    has = counts > 1
    back = np.zeros(m, dtype=bool)
    back[has] = np.hypot(*(xy[last[has]] - xy[starts[has]]).T) <= tol
    drop = np.zeros(len(xy), dtype=bool)
    drop[last[back & closed]] = True
    xy, pid = xy[~drop], pid[~drop]
    counts = np.bincount(pid, minlength=m)
    closed = (closed | back) & (counts >= 3)
    good = np.flatnonzero(counts >= 2)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    # extended vertex lists: open part as is, ring as v0..v(n-1) v0 v1..v(n-1) v0
    n = counts[good]
    ring = closed[good]
    ext_n = np.where(ring, 2 * n + 1, n)
    local = np.arange(int(ext_n.sum())) - np.repeat(np.cumsum(ext_n) - ext_n, ext_n)
    nn = np.repeat(n, ext_n)
    src = np.repeat(starts[good], ext_n) + local % nn
    ext_xy = xy[src]
    ext_off = np.concatenate([[0], np.cumsum(ext_n)]).astype(np.int64)
    epid = np.repeat(np.arange(len(good)), ext_n)
    step = np.zeros(len(ext_xy))
    if len(ext_xy) > 1:
        step[1:] = np.hypot(*(ext_xy[1:] - ext_xy[:-1]).T)
    step[ext_off[:-1]] = 0.0
    w = np.cumsum(step)
    w -= w[ext_off[:-1]][epid]
    full = w[ext_off[1:] - 1] if len(good) else np.zeros(0)
    length = np.where(ring, full / 2.0, full)
    # exact perimeter: the arc length at the second occurrence of v0
    if ring.any():
        length[ring] = w[ext_off[:-1][ring] + n[ring]]
    shift = np.concatenate([[0.0], np.cumsum(full + 1.0)[:-1]]) if len(good) else np.zeros(0)
    key = w + shift[epid]
    return Curves(ext_xy, w, ext_off, key, shift, ring, length, n, good,
                   np.asarray(layer.contour_id, dtype=np.int64)[good],
                   np.asarray(layer.part_index, dtype=np.int64)[good])


def point_at(c: Curves, part: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(k, 2) points at arc length ``w`` along the extended curves of ``part``."""
    if len(part) == 0:
        return np.zeros((0, 2))
    key = w + c.shift[part]
    j = np.searchsorted(c.key, key, side="right")
    lo_lim = c.ext_off[part]
    hi_lim = c.ext_off[part + 1] - 1
    j = np.clip(j, lo_lim + 1, np.maximum(hi_lim, lo_lim + 1))
    j = np.minimum(j, hi_lim)
    i = np.maximum(j - 1, lo_lim)
    seg = c.ext_w[j] - c.ext_w[i]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(seg > 0, (w - c.ext_w[i]) / seg, 0.0)
    t = np.clip(t, 0.0, 1.0)[:, None]
    # exact at the vertices: (1 - t) a + t b
    return (1.0 - t) * c.ext_xy[i] + t * c.ext_xy[j]


def slices(c: Curves, part: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Sub-curves of ``part`` from arc length a to b (a < b, on the extended curve): the
    points at a and b and the vertices strictly between.

    Returns
    -------
    xy : (v, 2), w : (v,), offsets : (s + 1,)
    """
    ia = np.searchsorted(c.key, a + c.shift[part], side="right")
    ib = np.searchsorted(c.key, b + c.shift[part], side="left")
    inner = np.maximum(ib - ia, 0)
    counts = inner + 2
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    total = int(offsets[-1])
    xy = np.zeros((total, 2))
    w = np.zeros(total)
    xy[offsets[:-1]] = point_at(c, part, a)
    w[offsets[:-1]] = a
    xy[offsets[1:] - 1] = point_at(c, part, b)
    w[offsets[1:] - 1] = b
    src = ranges(ia, inner)
    dst = ranges(offsets[:-1] + 1, inner)
    xy[dst] = c.ext_xy[src]
    w[dst] = c.ext_w[src]
    return xy, w, offsets


def vertices_between(c: Curves, part, a, b) -> np.ndarray:
    """How many vertices of the extended curve lie strictly between arc lengths a < b."""
    ia = np.searchsorted(c.key, a + c.shift[part], side="right")
    ib = np.searchsorted(c.key, b + c.shift[part], side="left")
    return np.maximum(ib - ia, 0)


def arc_eps(c: Curves, part) -> np.ndarray:
    """Arc lengths of one part closer than this are one point."""
    return W_EPS * (1.0 + c.length[part])


def has_vertex(c: Curves, part, a, b, open_start=None) -> np.ndarray:
    """Does the stretch a..b hold a vertex of the original?

    Stretches are half-open, [a, b): a vertex at a break point (on a grid line, or where a
    circle meets the curve) belongs to the stretch that starts there, so that consecutive
    stretches share out every vertex and a corner at a break point is never cut. Where
    ``open_start`` is True the stretch's start point is itself a generalized point (a part's or a
    chunk's end point), which stands for a vertex there: (a, b).
    """
    eps = arc_eps(c, part)
    lo = a - eps
    if open_start is not None:
        lo = np.where(open_start, a + eps, lo)
    return vertices_between(c, part, lo, b - eps) > 0
