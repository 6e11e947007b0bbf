"""Closed depressions fill and spill: the flow network continues where its chains end inside.

SPEC §18. Steepest descent over the nodes ends wherever a node has no lower neighbour: a pit
of the contours (a ring with the terrain below it and no lower level inside), a widening of a
valley between two contours, a flat; on the terrain turned upside down, every summit. A flow
router on a DEM fills such depressions and lets them spill over their lowest pass; the
valleys of a system that is one on the ground then form one network. This does the same on
the flow graph, for all depressions of a run at once:

1. every chain's end is a sink; a sink near the data's border is an outlet (water leaves the
   data there);
2. the basin of a sink is every node draining to it; two basins touch where a node of one
   has a node of the other among its candidates (the nearest nodes its flow step was chosen
   from), at the height of the higher of the two, and the step between them crosses no
   contour (``crosses``: the builder tests the contours of the step's band, as the flow's
   own steps, :func:`~.builder.band_crossings`);
3. the minimum spanning tree of the basins under those heights, with every outlet joined to
   one root at no cost and every other sink joined to it at a cost above every pass (the
   lowest such sink of a group of basins with no outlet is where their water stays), is
   priority flooding's order of spills: each basin but the root's children spills over the
   pass to its parent;
4. the chain from the pass down to the basin's sink is turned round and joined to the pass's
   other node, so the basin's water runs out over the pass.

Heights then rise along the turned chains (from the sink to the pass); the lines take the
filled heights, the pass's along them (:func:`~.network.filled_heights`).
"""
from __future__ import annotations

from typing import Callable

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, minimum_spanning_tree

from .flow import chain_roots


def spill(target: np.ndarray, h: np.ndarray, cand: np.ndarray | Callable[[], np.ndarray], outlet: np.ndarray,
          crosses) -> np.ndarray:
    """New targets with every depression spilled over its lowest pass (module docstring).

    Parameters
    ----------
    target : (n,) int64, each node's target, -1 at a chain's end
    h : (n,) heights, falling along the flow
    cand : (n, k) int, candidate neighbours of each node (-1: none); or a callable that gives
        them, called once and the array dropped once the basins' pairs are found (the
        spills' rounds need the pairs only)
    outlet : (n,) bool, sinks where the water leaves the data
    crosses : callable ``crosses(a_xy_ids, b_xy_ids) -> (m,) bool``: does the step between
        nodes a and b cross a contour

    Returns
    -------
    (n,) int64 targets; a forest again, chains ending only at outlets and at the lowest sink
    of each group of basins that no outlet drains.
    """
    target = np.asarray(target, dtype=np.int64)
    n = len(target)
    sinks = np.flatnonzero(target < 0)
    if len(sinks) == 0:
        return target
    if callable(cand):
        cand = cand()
    if cand.size == 0:
        return target
    nbas = len(sinks) + 1
    ids = np.int32 if max(n, nbas) < np.iinfo(np.int32).max else np.int64
    basin = np.zeros(n, dtype=ids)
    basin[sinks] = np.arange(1, nbas)                   # basin 0 is the root
    basin = basin[chain_roots(target)]
    a, b = basin_pairs(basin, cand, ids)
    del cand
    if len(a) == 0:
        return target
    key = np.minimum(basin[a], basin[b]).astype(np.int64) * nbas + np.maximum(basin[a], basin[b])  # the pair of basins
    w = np.maximum(h[a], h[b])
    order = np.lexsort((w, key))
    a = a[order]                                        # (one at a time: a pair's arrays are many)
    b = b[order]
    w = w[order]
    key = key[order]
    del order
    # the lowest pass between each two basins whose step crosses no contour: test the lowest
    # of each pair, drop those that cross, and again; a pair whose lowest crossed has its next
    # 2, 4, 8, ... tested at once (as many rounds as the log of the most that cross)
    alive = np.ones(len(a), dtype=bool)
    checked = np.zeros(len(a), dtype=bool)
    group: np.ndarray = (np.cumsum(np.append(True, key[1:] != key[:-1])) - 1).astype(ids) if len(key) else \
        np.zeros(0, dtype=ids)
    rank: np.ndarray = (np.arange(len(a)) - np.searchsorted(key, key)).astype(ids) if len(key) else group
    width = np.zeros(int(group[-1]) + 1 if len(group) else 0, dtype=np.int64)
    while True:
        idx = np.flatnonzero(alive)
        first = idx[np.append(True, key[idx][1:] != key[idx][:-1])] if len(idx) else idx
        open_ = first[~checked[first]]
        if len(open_) == 0:
            break
        g = group[open_]
        upto = np.full(len(width), -1, dtype=np.int64)
        upto[g] = rank[open_] + width[g]
        test = np.flatnonzero(alive & ~checked & (rank <= upto[group]))
        bad = crosses(a[test], b[test])
        checked[test] = True
        alive[test[bad]] = False
        width[g] = 2 * width[g] + 1
    del alive, checked, group, rank, width
    a, b, w, key = a[first], b[first], w[first], key[first]
    lo, hi = key // nbas, key % nbas
    # the root: outlets join at the lowest cost, other sinks above every pass (their own
    # height decides which of a closed group keeps the water)
    span = float(max(np.ptp(h), 1.0))
    low = float(h.min())
    w_pass = w - low + 1.0
    top = (span + 2.0) * 2.0
    sink_ids = np.arange(1, nbas)
    w_root = np.where(outlet[sinks], 0.5, top + (h[sinks] - low + 1.0))
    rows = np.concatenate([lo, np.zeros(len(sinks), dtype=np.int64)])
    cols = np.concatenate([hi, sink_ids])
    weights = tie_free(np.concatenate([w_pass, w_root]), rows, cols)
    mst = minimum_spanning_tree(coo_matrix((weights, (rows, cols)), shape=(nbas, nbas)).tocsr())
    _, pred = breadth_first_order(mst, 0, directed=False, return_predecessors=True)
    child = np.flatnonzero(pred > 0)                 # basins spilling into another basin
    if len(child) == 0:
        return target
    parent = pred[child]
    pair = np.minimum(child, parent) * nbas + np.maximum(child, parent)
    at = np.searchsorted(lo * nbas + hi, pair)
    pa, pb = a[at], b[at]
    inside = np.where(basin[pa] == child, pa, pb)    # the pass node in the spilling basin
    outside = np.where(basin[pa] == child, pb, pa)
    new = target.copy()
    cur = inside.copy()
    while len(cur):                                   # turn each chain from its pass down
        down = target[cur]
        go = down >= 0
        new[down[go]] = cur[go]
        cur = down[go]
    new[inside] = outside
    return new


def tie_free(weights: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """(m,) float: each edge's rank (1 ... m) in the order of its weight, then its row, then
    its column: a minimum spanning tree under these is one under ``weights``, and the only one.

    Passes tie often (a pass at a contour vertex is at the level's height; every outlet joins
    the root at one cost). Which of the tied trees a library's Kruskal or Prim returns depends
    on its sort, which is not stable and changed between numpy releases: the spills, and the
    ridges, changed with them. Ranked, the tree is the lowest under the rule above, whatever
    library sorts them."""
    order = np.lexsort((cols, rows, weights))
    rank = np.empty(len(order))
    rank[order] = np.arange(1, len(order) + 1, dtype=float)
    return rank


def basin_pairs(basin: np.ndarray, cand: np.ndarray, ids=np.int64,
                chunk: int = 1 << 16) -> tuple[np.ndarray, np.ndarray]:
    """Node pairs (a, b), b a candidate of a, in two different basins: (m,) of dtype ``ids``
    each, in the order of a and then of a's candidates. Whole-array over chunks of ``chunk``
    nodes, so the pairs of every node and candidate are never held at once (most lie in one
    basin)."""
    k = cand.shape[1]
    pa, pb = [np.zeros(0, dtype=ids)], [np.zeros(0, dtype=ids)]
    for start in range(0, len(cand), chunk):
        b = cand[start:start + chunk].ravel()
        a = np.repeat(np.arange(start, start + len(b) // k, dtype=ids), k)
        ok = b >= 0
        a, b = a[ok], b[ok]
        ok = basin[a] != basin[b]
        pa.append(a[ok])
        pb.append(b[ok].astype(ids))
    return np.concatenate(pa), np.concatenate(pb)
