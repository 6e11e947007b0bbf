"""Where structure lines begin: the contributing area with the band's flow split (SPEC §18).

A line begins where the area draining into it reaches ``min_area``. Summed down the flow
forest of :mod:`.flow` (each node to its one steepest lower neighbour), that area depends on
choices among nearly equal slopes: inside a band the heights of the band vertices are
interpolated between two contours, and on a plain slope or a wide band many neighbours fall
about alike. The forest's chains then run side by side and never meet in a hollow, or meet by
chance on a plain slope, and its lines begin too late in the one and where the contours show
no valley in the other.

Here each band vertex passes its area on to all its lower neighbours among its candidates
(Gabriel steps, the flow's own rule) in proportion to the slope toward each: multiple flow
directions (Quinn et al. 1991, Freeman 1991, with exponent 1). A contour vertex passes its strip
on along its one steepest step, the direction across its contour. The areas are the solution of
one sparse unit triangular system (heights fall along every step: ordered by height, the
system is triangular and its LU factors are the matrix itself). A node is in the network when
this area reaches ``min_area`` at it or anywhere upstream of it along the forest; the lines
themselves, their geometry and the areas they carry stay the forest's (:mod:`.network`).

References
----------
Quinn P., Beven K., Chevallier P., Planchon O. (1991), The prediction of hillslope flow paths for
distributed hydrological modelling using digital terrain models, Hydrological Processes 5.
Freeman T. G. (1991), Calculating catchment area with divergent flow based on a regular grid,
Computers & Geosciences 17.
"""
from __future__ import annotations

import numpy as np

from .flow import gabriel
from .network import accumulate

#: at most this many solves, each with the nodes found on a line by the one before made single
ROUNDS = 8
#: nodes per chunk of the Gabriel test of the candidates (its (chunk, k, k) arrays)
CHUNK = 1 << 15


def split_steps(xy: np.ndarray, h: np.ndarray, cand: np.ndarray, target: np.ndarray,
                split: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The steps the area takes: (src, dst, weight), each node's weights summing to 1.

    Parameters
    ----------
    xy : (n, 2), h : (n,) nodes (heights falling along the flow)
    cand : (n, k) int, candidate neighbours of each node (-1: none)
    target : (n,) int, each node's steepest step (-1: a sink or an outlet)
    split : (n,) bool, the nodes whose area is split among their lower Gabriel candidates in
        proportion to the slope; the others (and those with no such candidate) pass it all to
        ``target``

    Notes
    -----
    Whole-array over chunks of :data:`CHUNK` nodes: O(n k²) for the Gabriel test.
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    h = np.asarray(h, dtype=float)
    target = np.asarray(target, dtype=np.int64)
    n, k = cand.shape if cand.ndim == 2 else (len(xy), 0)
    srcs, dsts, ws = [], [], []
    rows = np.flatnonzero(np.asarray(split, dtype=bool)) if k else np.zeros(0, dtype=np.int64)
    for start in range(0, len(rows), CHUNK):
        r = rows[start:start + CHUNK]
        c = cand[r].astype(np.int64)
        has = c >= 0
        cc = np.where(has, c, r[:, None])         # (a missing candidate: the node itself, no step)
        drop = h[r, None] - h[cc]
        dist = np.hypot(xy[cc, 0] - xy[r, 0, None], xy[cc, 1] - xy[r, 1, None])
        ok = has & (drop > 0) & (dist > 0) & gabriel(xy[r], xy, cc)
        i, j = np.nonzero(ok)
        srcs.append(r[i])
        dsts.append(cc[i, j])
        ws.append(drop[i, j] / dist[i, j])
    src = np.concatenate(srcs) if srcs else np.zeros(0, dtype=np.int64)
    dst = np.concatenate(dsts) if dsts else np.zeros(0, dtype=np.int64)
    w = np.concatenate(ws) if ws else np.zeros(0)
    # every other node with a step passes its area along it
    single = np.flatnonzero((np.bincount(src, minlength=n) == 0) & (target >= 0))
    src = np.concatenate([src, single])
    dst = np.concatenate([dst, target[single]])
    w = np.concatenate([w, np.ones(len(single))])
    total = np.bincount(src, weights=w, minlength=n)
    return src, dst, w / total[src] if len(src) else w


def split_area(h: np.ndarray, area: np.ndarray, src: np.ndarray, dst: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(n,) the area at each node: its own plus the shares ``w`` of its upstream nodes' that
    reach it along the steps ``src`` → ``dst`` (every step downhill in ``h``).

    Solves (I − W) a = area with W[dst, src] = w; ordered by falling height the matrix is unit
    lower triangular, so SuperLU in that order without pivoting factors it with no fill-in
    (L is the matrix, U the identity): O(n + steps). A step that does not fall (none of
    :func:`split_steps`'s) is left out.
    """
    from scipy.sparse import csc_matrix, identity
    from scipy.sparse.linalg import splu
    area = np.asarray(area, dtype=float)
    n = len(area)
    if n == 0 or len(src) == 0:
        return area.copy()
    falls = h[dst] < h[src]                           # (a step that does not fall is dropped)
    src, dst, w = src[falls], dst[falls], w[falls]
    order = np.argsort(-np.asarray(h, dtype=float), kind="stable")
    pos = np.empty(n, dtype=np.int64)
    pos[order] = np.arange(n)
    m = identity(n, format="csc") - csc_matrix((w, (pos[dst], pos[src])), shape=(n, n))
    lu = splu(m.tocsc(), permc_spec="NATURAL", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
    out = np.empty(n)
    out[order] = lu.solve(area[order])
    return out


def head_area(xy: np.ndarray, h: np.ndarray, area: np.ndarray, cand: np.ndarray, steepest: np.ndarray,
              contour: np.ndarray, target: np.ndarray, min_area: float, rounds: int = ROUNDS) -> np.ndarray:
    """(n,) the largest split area (module docstring) at each node or upstream of it along
    ``target`` (the forest after the spills): a node is in the network when this reaches
    ``min_area``.

    ``steepest`` is each node's own steepest step before the spills (-1 at sinks and outlets),
    ``contour`` marks the contour vertices (their strips go along ``steepest`` alone), band
    vertices split theirs; ``cand`` of outlets should be -1 (no area leaves the data and comes
    back). A node whose area reaches ``min_area`` is on a line: its flow is a channel's and
    no longer splits (else a line's neighbours would take shares of its area and begin short
    lines beside it); the areas are solved again with those nodes single until no node joins
    them (at most ``rounds`` times).
    """
    steepest = np.asarray(steepest, dtype=np.int64)
    n = len(steepest)
    src, dst, w = split_steps(xy, h, cand, steepest, ~np.asarray(contour, dtype=bool))
    # each node's own steepest step, taken instead of its split steps once it is a channel's
    has = np.flatnonzero(steepest >= 0)
    channel = np.zeros(n, dtype=bool)
    a = np.asarray(area, dtype=float)
    for _ in range(max(int(rounds), 1)):
        keep = ~channel[src]
        single = has[channel[has]]
        a = split_area(h, area, np.concatenate([src[keep], single]), np.concatenate([dst[keep], steepest[single]]),
                       np.concatenate([w[keep], np.ones(len(single))]))
        grown = (a >= min_area) & ~channel
        if not grown.any():
            break
        # the steepest chain below a node on a line takes all of its area: on a line too
        channel |= accumulate(steepest, grown.astype(float), op=np.maximum) > 0
    return accumulate(target, a, op=np.maximum)
