"""Where structure lines begin: the contributing area with the band's flow split (SPEC §18).

A line begins where the area draining into it reaches ``min_area``. Summed down the flow
forest of :mod:`.flow` (each node to its one steepest lower neighbour), that area depends on
choices among nearly equal slopes: inside a band the heights of the band vertices are
interpolated between two contours, and on a plain slope or a wide band many neighbours fall
about alike. The forest's chains then run side by side and never meet in a hollow, or meet by
chance on a plain slope, and its lines begin too late in the one and where the contours show
no valley in the other.

Here each band vertex passes its area on to all its lower neighbours among its candidates
(Gabriel steps, the flow's own rule) in proportion to the square of the slope toward each:
multiple flow directions (Quinn et al. 1991, Freeman 1991; the exponent as Holmgren 1994 lets
it vary, :data:`EXPONENT`). A contour vertex passes its area on along its one steepest step,
the direction across its contour. A contour vertex's own area is its strip, the ground below
it down to the next contour: that ground lies downstream of the vertex, so the strip enters
the flow at the node the vertex drains to, and the area at every node is the ground upslope
of it (a line begins where that ground reaches ``min_area``, not one band higher). The areas
are the solution of one sparse unit triangular system (heights fall along every step: ordered
by height, the system is triangular), solved by forward substitution over the steps. A node
is in the network when this area reaches ``min_area`` at it or anywhere upstream of it along
the forest; the lines themselves, their geometry and the areas they carry stay the forest's
(:mod:`.network`).

References
----------
Quinn P., Beven K., Chevallier P., Planchon O. (1991), The prediction of hillslope flow paths for
distributed hydrological modelling using digital terrain models, Hydrological Processes 5.
Freeman T. G. (1991), Calculating catchment area with divergent flow based on a regular grid,
Computers & Geosciences 17.
Holmgren P. (1994), Multiple flow direction algorithms for runoff modelling in grid based
elevation models: an empirical evaluation, Hydrological Processes 8.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .flow import gabriel
from .network import accumulate

#: a band vertex's shares go as the slope toward each lower neighbour to this power (1: Quinn's
#: and Freeman's spread; higher: nearer the single steepest step)
EXPONENT = 2.0
#: at most this many solves, each with the nodes found on a line by the one before made single
ROUNDS = 8
#: nodes per chunk of the Gabriel test of the candidates (its (chunk, k, k) arrays)
CHUNK = 1 << 13


def _ids(n: int) -> np.dtype:
    """The smallest integer type holding node ids 0 .. n − 1 and -1."""
    return np.dtype(np.int32 if n < 2 ** 31 else np.int64)


def split_steps(xy: np.ndarray, h: np.ndarray, cand: np.ndarray, target: np.ndarray,
                split: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The steps the area takes: (src, dst, weight), each node's weights summing to 1.

    Parameters
    ----------
    xy : (n, 2), h : (n,) nodes (heights falling along the flow)
    cand : (n, k) int, candidate neighbours of each node (-1: none)
    target : (n,) int, each node's steepest step (-1: a sink or an outlet)
    split : (n,) bool, the nodes whose area is split among their lower Gabriel candidates in
        proportion to the slope to the power :data:`EXPONENT`; the others (and those with no
        such candidate) pass it all to ``target``

    Returns
    -------
    src, dst : (s,) node ids (int32 while they fit), ordered by ``src``
    weight : (s,) float64

    Notes
    -----
    Whole-array over chunks of :data:`CHUNK` nodes: O(n k²) for the Gabriel test.
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    h = np.asarray(h, dtype=float)
    n, k = cand.shape if cand.ndim == 2 else (len(xy), 0)
    ids = _ids(n)
    target = np.asarray(target).astype(ids, copy=False)
    srcs, dsts, ws = [], [], []
    rows = np.flatnonzero(np.asarray(split, dtype=bool)).astype(ids) if k else np.zeros(0, dtype=ids)
    for start in range(0, len(rows), CHUNK):
        r = rows[start:start + CHUNK]
        c = cand[r]
        has = c >= 0
        cc = np.where(has, c, r[:, None]).astype(ids, copy=False)  # (a missing one: the node itself)
        drop = h[r, None] - h[cc]
        dist = np.hypot(xy[cc, 0] - xy[r, 0, None], xy[cc, 1] - xy[r, 1, None])
        ok = has & (drop > 0) & (dist > 0) & gabriel(xy[r], xy, cc)
        i, j = np.nonzero(ok)
        srcs.append(r[i])
        dsts.append(cc[i, j])
        ws.append(drop[i, j] / dist[i, j])                    # the slopes; weights below
    del rows
    # every other node with a step passes its area along it
    steps = np.zeros(n, dtype=ids)
    for s in srcs:
        steps[s] = 1
    single = np.flatnonzero((steps == 0) & (target >= 0)).astype(ids)
    srcs.append(single)
    dsts.append(target[single])
    ws.append(np.ones(len(single)))
    del steps, single
    # the steps ordered by their source: the split ones are, chunk after chunk, the single
    # ones come after them
    src = np.concatenate(srcs)
    del srcs
    order = np.argsort(src, kind="stable")
    src = src[order]
    dst = np.concatenate(dsts)[order]
    del dsts
    slope = np.concatenate(ws)[order]
    del ws, order
    return src, dst, _shares(src, slope, n)


def _shares(src: np.ndarray, slope: np.ndarray, n: int) -> np.ndarray:
    """Each step's share of its source's area: slope ** EXPONENT over the sum of its source's
    steps. Where that overflows (heights far beyond the distances, as in hostile input), the
    source's slopes are first divided by its steepest, which leaves the shares as they are."""
    with np.errstate(over="ignore"):
        w = slope ** EXPONENT
    total = np.bincount(src, weights=w, minlength=n)
    bad = ~np.isfinite(total[src])
    if bad.any():
        steepest = np.zeros(n)
        np.maximum.at(steepest, src[bad], slope[bad])
        top = steepest[src[bad]]
        with np.errstate(invalid="ignore", divide="ignore"):
            scaled = np.where(np.isinf(top), (slope[bad] == top).astype(float), slope[bad] / top)
        w[bad] = scaled ** EXPONENT
        total = np.bincount(src, weights=w, minlength=n)
    w /= total[src]
    return w


class _Steps:
    """Steps ordered by their source ``src`` as a compressed sparse row: node ``i``'s steps
    are ``dst[start[i]:start[i + 1]]`` with weights ``w`` (the falling ones only)."""

    def __init__(self, h: np.ndarray, src: np.ndarray, dst: np.ndarray, w: np.ndarray):
        n = len(h)
        falls = h[dst] < h[src]                       # (a step that does not fall is dropped)
        if falls.all():                               # (as they come: no copy)
            self.src, self.dst, self.w = src, dst, w
        else:
            self.src, self.dst, self.w = src[falls], dst[falls], w[falls]
        del falls
        if len(self.src) > 1 and (np.diff(self.src) < 0).any():
            order = np.argsort(self.src, kind="stable")
            self.src, self.dst, self.w = self.src[order], self.dst[order], self.w[order]
        self.start = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(self.src, minlength=n), out=self.start[1:])

    def out_of(self, nodes: np.ndarray) -> np.ndarray:
        """The positions of the steps leaving ``nodes``, node after node."""
        first, count = self.start[nodes], self.start[nodes + 1] - self.start[nodes]
        ends = np.cumsum(count)
        total = int(ends[-1]) if len(ends) else 0
        return np.arange(total) + np.repeat(first - (ends - count), count)


def _solve(h: np.ndarray, area: np.ndarray, steps: _Steps, single: np.ndarray | None = None,
           to: np.ndarray | None = None) -> np.ndarray:
    """(n,) the areas of (I − W) a = area down ``steps`` by forward substitution, the nodes
    marked ``single`` passing all of theirs to ``to`` (-1: nowhere) instead of along their
    steps.

    Kahn's order over the steps (a graph without cycles: heights fall along every step): the
    nodes with no undone upstream node push their shares, round after round; rounds = the
    longest chain of steps, each whole-array over its frontier (as :func:`.network.accumulate`).
    """
    n = len(area)
    a = np.array(area, dtype=float)
    split = np.ones(n, dtype=bool) if single is None else ~single
    # the single nodes' one step, where it falls
    lone = np.flatnonzero(~split)
    if to is not None and len(lone):
        t = to[lone]
        ok = t >= 0
        ok[ok] = h[t[ok]] < h[lone[ok]]
        lone_to = np.full(n, -1, dtype=steps.dst.dtype)
        lone_to[lone[ok]] = t[ok]
    else:
        lone_to = np.full(n, -1, dtype=steps.dst.dtype)
    del lone
    indeg = np.bincount(lone_to[lone_to >= 0], minlength=n)
    indeg += np.bincount(steps.dst[split[steps.src]], minlength=n)
    frontier = np.flatnonzero(indeg == 0)
    while len(frontier):
        fs = frontier[split[frontier]]
        at = steps.out_of(fs)
        fl = frontier[lone_to[frontier] >= 0]
        d = np.concatenate([steps.dst[at], lone_to[fl]])
        if len(d) == 0:
            break
        share = np.concatenate([a[steps.src[at]] * steps.w[at], a[fl]])
        u, inv = np.unique(d, return_inverse=True)
        a[u] += np.bincount(inv, weights=share, minlength=len(u))
        indeg[u] -= np.bincount(inv, minlength=len(u))
        frontier = u[indeg[u] == 0]
    return a


def split_area(h: np.ndarray, area: np.ndarray, src: np.ndarray, dst: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(n,) the area at each node: its own plus the shares ``w`` of its upstream nodes' that
    reach it along the steps ``src`` → ``dst`` (every step downhill in ``h``).

    Solves (I − W) a = area with W[dst, src] = w. Ordered by falling height the matrix is unit
    lower triangular; it is solved by forward substitution in Kahn's order over the steps,
    O(n + steps), holding the steps once (no factors). A step that does not fall (none of
    :func:`split_steps`'s) is left out.
    """
    h = np.asarray(h, dtype=float)
    area = np.asarray(area, dtype=float)
    if len(area) == 0 or len(src) == 0:
        return area.copy()
    ids = _ids(len(area))
    steps = _Steps(h, np.asarray(src).astype(ids, copy=False), np.asarray(dst).astype(ids, copy=False),
                   np.asarray(w, dtype=float))
    return _solve(h, area, steps)


def upslope_area(area: np.ndarray, steepest: np.ndarray) -> np.ndarray:
    """(n,) each node's own area moved to the node its steepest step reaches (-1: kept).

    A contour vertex's own area is the ground below it down to the next contour (its strip,
    :mod:`.builder`): the vertex's water runs across that ground, so it is upslope of the node
    the vertex drains to, not of the vertex. Summed down the flow, the area at a node is then
    the ground upslope of it, as a flow router's area at a cell is the cells above it.
    """
    area = np.asarray(area, dtype=float)
    steepest = np.asarray(steepest)
    moves = steepest >= 0
    out = np.where(moves, 0.0, area)
    out += np.bincount(steepest[moves], weights=area[moves], minlength=len(area))
    return out


def head_area(xy: np.ndarray, h: np.ndarray, area: np.ndarray, cand: np.ndarray | Callable[[], np.ndarray],
              steepest: np.ndarray, contour: np.ndarray, target: np.ndarray, min_area: float,
              rounds: int = ROUNDS) -> np.ndarray:
    """(n,) the largest split area (module docstring) at each node or upstream of it along
    ``target`` (the forest after the spills): a node is in the network when this reaches
    ``min_area``.

    ``area`` is each node's own (a contour vertex's strip, which enters the flow at the node
    below it: :func:`upslope_area`), ``steepest`` each node's own steepest step before the
    spills (-1 at sinks and outlets), ``contour`` marks the contour vertices (their areas go
    along ``steepest`` alone), band vertices split theirs; ``cand`` of outlets should be -1
    (no area leaves the data and comes back; a callable giving them: dropped once the steps
    are found). A node whose area reaches ``min_area`` is on a
    line: its flow is a channel's and no longer splits (else a line's neighbours would take
    shares of its area and begin short lines beside it); the areas are solved again with
    those nodes single until no node joins them (at most ``rounds`` times). The steps are
    found and ordered once for every solve.
    """
    h = np.asarray(h, dtype=float)
    n = len(h)
    ids = _ids(n)
    steepest = np.asarray(steepest).astype(ids, copy=False)
    area = upslope_area(area, steepest)
    src, dst, w = split_steps(xy, h, cand() if callable(cand) else cand, steepest, ~np.asarray(contour, dtype=bool))
    del cand
    steps = _Steps(h, src, dst, w)
    del src, dst, w
    channel = np.zeros(n, dtype=bool)
    a = area
    for _ in range(max(int(rounds), 1)):
        # a node on a line takes its own steepest step instead of its split steps
        a = _solve(h, area, steps, channel, steepest)
        grown = (a >= min_area) & ~channel
        if not grown.any():
            break
        # the steepest chain below a node on a line takes all of its area: on a line too
        channel |= accumulate(steepest, grown.astype(float), op=np.maximum) > 0
    del steps
    return accumulate(target, a, op=np.maximum)
