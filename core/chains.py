"""Chains of a graph whose vertices have degree two or less, walked in order (contour parts,
crust edges, branches): whole-array list ranking, no Python loop per vertex.
"""
from __future__ import annotations

import numpy as np

from .components import components
from .geometry import first_index


def order_chains(u: np.ndarray, v: np.ndarray, n: int):
    """Walk a graph whose vertices all have degree <= 2 as ordered chains.

    Parameters
    ----------
    u, v : (e,) int arrays, edges over vertices ``0..n-1``; no vertex may have degree > 2
    n : int

    Returns
    -------
    order : (k,) int array, the vertices of all chains with an edge, chain after chain (by
        their first vertex, ascending), each in walking order from its smallest end vertex (a
        cycle from its smallest vertex; a closed chain does not repeat its first vertex)
    offsets : (c + 1,) int array, chain j is ``order[offsets[j]:offsets[j+1]]``
    closed : (c,) bool array, the chain is a cycle

    Notes
    -----
    Each cycle is cut at its start (its smallest vertex), then every path is walked from its
    start by list ranking (:func:`_walk_paths`): O(e log L) for chains of at most L
    vertices, no graph search and no Python loop over chains or vertices.
    """
    u = np.asarray(u, dtype=np.int64)
    v = np.asarray(v, dtype=np.int64)
    if len(u) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(1, dtype=np.int64), np.zeros(0, dtype=bool)
    deg = np.bincount(u, minlength=n) + np.bincount(v, minlength=n)
    if deg.max() > 2:
        raise ValueError("order_chains needs vertices of degree <= 2")
    ncomp, labels = components(u, v, n)
    used = deg > 0
    # start of each component: its smallest degree-1 vertex, else (a cycle) its smallest vertex
    big = np.int64(n)
    ends = np.flatnonzero(deg == 1)
    end_start = first_index(labels[ends], ncomp, ends, big)
    idx = np.flatnonzero(used)
    any_start = first_index(labels[idx], ncomp, idx, big)
    has_edges = any_start < big
    is_cycle = has_edges & (end_start == big)
    start = np.where(is_cycle, any_start, end_start)
    # cut each cycle at its start: drop the first edge incident to the start vertex
    cut = np.zeros(len(u), dtype=bool)
    if is_cycle.any():
        cyc_start = start[is_cycle]
        mark = np.zeros(n, dtype=bool)
        mark[cyc_start] = True
        inc = np.flatnonzero(mark[u] | mark[v])
        at = np.where(mark[u[inc]], u[inc], v[inc])
        _, first = np.unique(at, return_index=True)
        cut[inc[first]] = True
    keep = ~cut
    order = _walk_paths(u[keep], v[keep], n, np.sort(start[has_edges]))
    lab = labels[order]
    brk = np.flatnonzero(np.diff(lab)) + 1
    offsets = np.concatenate([[0], brk, [len(order)]]).astype(np.int64)
    closed = is_cycle[lab[offsets[:-1]]]
    return order.astype(np.int64), offsets, closed


def _walk_paths(u: np.ndarray, v: np.ndarray, n: int, starts: np.ndarray) -> np.ndarray:
    """Vertices of a union of vertex-disjoint paths, path after path in the order of
    ``starts``, each walked from its start (an end of the path).

    List ranking by pointer doubling over half-edges: the successor of a→b is b→c, c the other
    neighbour of b; ``log2(longest path)`` rounds of whole-array jumps give every half-edge its
    distance to the end of its walk. O(e log L), no graph search.
    """
    e = len(u)
    tail = np.concatenate([u, v])
    head = np.concatenate([v, u])
    twin = np.concatenate([np.arange(e, 2 * e), np.arange(e)])
    # outgoing half-edges grouped by their tail vertex
    out = np.argsort(tail, kind="stable")
    deg = np.bincount(tail, minlength=n)
    first = np.concatenate([[0], np.cumsum(deg)])[:-1]
    b = head
    o1 = out[first[b]]
    o2 = out[np.minimum(first[b] + 1, 2 * e - 1)]
    succ = np.where(deg[b] == 2, np.where(o1 == twin, o2, o1), -1)
    h = np.arange(2 * e)
    nxt = np.where(succ >= 0, succ, h)
    dist = (succ >= 0).astype(np.int64)
    while True:
        far = nxt[nxt]
        if np.array_equal(far, nxt):
            break
        dist = dist + dist[nxt]
        nxt = far
    # the walk of each path: the half-edge leaving its start and those ending where it ends
    h0 = out[first[starts]]
    path_end = np.full(2 * e, -1, dtype=np.int64)
    path_end[nxt[h0]] = np.arange(len(starts))
    path_of = path_end[nxt]
    fwd = np.flatnonzero(path_of >= 0)
    pos = dist[h0][path_of[fwd]] - dist[fwd] + 1
    k = len(starts)
    lengths = np.bincount(path_of[fwd], minlength=k) + 1
    base = np.concatenate([[0], np.cumsum(lengths)])[:-1]
    order = np.empty(int(lengths.sum()), dtype=np.int64)
    order[base] = starts
    order[base[path_of[fwd]] + pos] = head[fwd]
    return order
