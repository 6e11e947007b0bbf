"""Flow over the nodes of a band: each node to its steepest lower neighbour (SPEC §18).

The nodes of a band are the contour vertices of its upper level, its band vertices
(:mod:`.band`) and the contour vertices of its lower level. Every upper contour vertex and
band vertex drains to the node, among its nearest lower ones, with the steepest descent
``(h − h') / distance`` whose segment crosses no contour segment of the two levels. So the
segment stays in the band, and a chain of such segments crosses each level once, at a
contour vertex. Ridges are the same flow on the terrain turned upside down (heights negated).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..geometry import SegmentGrid

#: candidates tried per node: the nearest few first, then more for the nodes still without one
CANDIDATES = (8, 32)


def segment_grid(seg_a: np.ndarray, seg_b: np.ndarray, *extra: np.ndarray) -> SegmentGrid | None:
    """A :class:`~..geometry.SegmentGrid` of contour segments (None when there are none), its
    cell the median segment length; ``extra`` points widen its bounds."""
    if len(seg_a) == 0:
        return None
    every = np.concatenate([seg_a, seg_b, *[e.reshape(-1, 2) for e in extra]])
    h = float(np.median(np.hypot(*(seg_b - seg_a).T)))
    return SegmentGrid(seg_a, seg_b, h, bounds=(every.min(axis=0), every.max(axis=0)))


def gabriel(src: np.ndarray, tgt_xy: np.ndarray, cand: np.ndarray) -> np.ndarray:
    """(n, k) bool: is the segment from each source to each of its candidates a Gabriel edge
    among them (no other candidate strictly inside the circle on it as diameter)? A step to a
    far node over a nearer one is no step of the terrain's surface: on a saddle the contour
    below the pass would otherwise drain straight to the contour above it beyond the crest,
    never onto the crest."""
    px, py = tgt_xy[cand, 0], tgt_xy[cand, 1]           # (n, k)
    mx, my = 0.5 * (src[:, 0, None] + px), 0.5 * (src[:, 1, None] + py)
    r2 = 0.25 * ((px - src[:, 0, None]) ** 2 + (py - src[:, 1, None]) ** 2) * (1.0 - 1e-9)
    # candidate m strictly inside the circle of candidate j, a column j at a time ((n, k)
    # arrays, not (n, k, k): the same arithmetic in a fraction of the memory traffic)
    out = np.ones(cand.shape, dtype=bool)
    for j in range(cand.shape[1]):
        inside = (px - mx[:, j, None]) ** 2 + (py - my[:, j, None]) ** 2 < r2[:, j, None]
        inside[:, j] = False
        out[:, j] = ~inside.any(axis=1)
    return out

def steepest_lower(src_xy: np.ndarray, src_h: np.ndarray, tgt_xy: np.ndarray, tgt_h: np.ndarray,
                   grid: SegmentGrid | None, candidates=CANDIDATES) -> tuple[np.ndarray, np.ndarray]:
    """The target of each source: the steepest lower target among its nearest whose segment
    crosses no segment of ``grid``.

    Parameters
    ----------
    src_xy : (n, 2), src_h : (n,) sources
    tgt_xy : (m, 2), tgt_h : (m,) targets (a source may also be a target: it is not its own)
    grid : the contour segments no flow segment may cross (None: none)
    candidates : increasing numbers of nearest targets tried, each for the sources the
        previous one left without a target

    Returns
    -------
    target : (n,) int64, index into the targets, -1 where no lower target is reachable (a sink)
    cand : (n, k) int64, the first round's candidates of each source (for :func:`breach`)

    Notes
    -----
    One k-d tree query per round and one crossing test per candidate rank over the sources
    still open: O(n k log m) plus the crossing tests, all whole-array.
    """
    src_xy = np.asarray(src_xy, dtype=float).reshape(-1, 2)
    n, m = len(src_xy), len(tgt_xy)
    out = np.full(n, -1, dtype=np.int64)
    first = np.zeros((n, 0), dtype=np.int64)
    if n == 0 or m == 0:
        return out, first
    tree = cKDTree(tgt_xy)
    todo = np.arange(n)
    tried = 0
    for k in candidates:
        k = min(int(k), m)
        if len(todo) == 0 or k <= tried:
            break
        dist, cand = tree.query(src_xy[todo], k=k)
        dist, cand = dist.reshape(len(todo), k)[:, tried:], cand.reshape(len(todo), k)[:, tried:]
        if tried == 0:
            first = cand
        drop = src_h[todo, None] - tgt_h[cand]
        with np.errstate(divide="ignore", invalid="ignore"):
            slope = np.where((drop > 0) & (dist > 0) & gabriel(src_xy[todo], tgt_xy, cand), drop / dist, -np.inf)
        order = np.argsort(-slope, axis=1, kind="stable")
        rows = np.arange(len(todo))
        open_ = np.ones(len(todo), dtype=bool)
        for rank in range(order.shape[1]):
            col = order[:, rank]
            live = np.flatnonzero(open_ & np.isfinite(slope[rows, col]))
            if len(live) == 0:
                break
            c = cand[live, col[live]]
            bad = grid.crosses(src_xy[todo[live]], tgt_xy[c]) if grid is not None else np.zeros(len(live), bool)
            good = live[~bad]
            out[todo[good]] = cand[good, col[good]]
            open_[good] = False
        todo = todo[open_]
        tried = k
    return out, first


def chain_roots(next_: np.ndarray) -> np.ndarray:
    """(n,) the node each node's chain ends at (``next_`` -1 at a chain's end), by pointer
    jumping."""
    root = np.where(next_ >= 0, next_, np.arange(len(next_)))
    for _ in range(64):
        again = root[root]
        if np.array_equal(again, root):
            break
        root = again
    return root
