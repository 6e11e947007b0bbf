"""Branches: chains of skeleton edges between nodes, with their node ids (SPEC §9, §15)."""
from __future__ import annotations

import dataclasses

import numpy as np

from ..chains import order_chains
from ..geometry import first_index
from ..model import BACKGROUND, Branches


def close_rings(coords: np.ndarray, offsets: np.ndarray, closed: np.ndarray):
    """Repeat the first vertex at the end of every closed chain; returns (coords, offsets)."""
    offsets = np.asarray(offsets, dtype=np.int64)
    closed = np.asarray(closed, dtype=bool)
    out = np.insert(coords, offsets[1:][closed], coords[offsets[:-1][closed]], axis=0)
    return out, offsets + np.concatenate([[0], np.cumsum(closed)]).astype(np.int64)


def build_branches(u, v, coords, residual, cls, part, part_contour_id, landform=None,
                   bounded=None, breaks=None, return_ends=False):
    """Merge skeleton edges into maximal chains between nodes of degree other than 2.

    A chain also ends where the class, the contour, the landform or the boundedness changes,
    so each branch has one of each, and at the vertices ``breaks`` (summit and pit nodes).
    Cycles (a background ring between nested contours) are closed branches.

    With ``return_ends`` also returns the first and last vertex of each branch (b,) and the
    branch of each vertex (n,) (-1: on no edge).
    """
    n_edges = len(u)
    n = len(coords)
    if n_edges == 0:
        empty = Branches.empty()
        if return_ends:
            return empty, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.full(n, -1, dtype=np.int64)
        return empty
    landform = np.zeros(n_edges, dtype=np.int8) if landform is None else np.asarray(landform, dtype=np.int8)
    bounded = np.ones(n_edges, dtype=bool) if bounded is None else np.asarray(bounded, dtype=bool)
    inc_v = np.concatenate([u, v])
    inc_e = np.concatenate([np.arange(n_edges), np.arange(n_edges)])
    deg = np.bincount(inc_v, minlength=n)
    key = cls.astype(np.int64) * (np.int64(len(part_contour_id)) + 2) + (part + 1)
    key = key * 8 + landform.astype(np.int64) * 2 + bounded
    through = deg == 2
    if breaks is not None and len(breaks):
        through[np.asarray(breaks, dtype=np.int64)] = False
    tv = np.flatnonzero(through)
    # the two edges at a vertex of degree 2, without sorting the incidences: one of them by a
    # fancy assignment, the other their sum less it (exact in float64)
    one = np.zeros(n, dtype=np.int64)
    one[inc_v] = inc_e
    other = np.bincount(inc_v, weights=inc_e, minlength=n)[tv].astype(np.int64) - one[tv]
    through[tv] = key[one[tv]] == key[other]
    eu = np.where(through[u], u, n + np.arange(n_edges))
    ev = np.where(through[v], v, n + n_edges + np.arange(n_edges))
    orig = np.concatenate([np.arange(n), u, v])
    # the chains' vertices numbered in their order among all (the chains and their order are
    # the same, the graph a fraction of the n + 2e ids)
    used = np.zeros(n + 2 * n_edges, dtype=bool)
    used[eu] = True
    used[ev] = True
    ids = np.flatnonzero(used)
    compact = np.cumsum(used) - 1
    eu, ev = compact[eu], compact[ev]
    vorder, offs, closed = order_chains(eu, ev, len(ids))
    nb = len(closed)
    chain_of = np.full(len(ids), -1, dtype=np.int64)
    chain_of[vorder] = np.repeat(np.arange(nb), np.diff(offs))
    ec = chain_of[eu]
    vorder = ids[vorder]
    elen = np.hypot(*(coords[u] - coords[v]).T)
    # the residuals' range per chain, from one sort of the edges by chain (each chain has one)
    by_chain = np.argsort(ec, kind="stable")
    starts_at = np.searchsorted(ec[by_chain], np.arange(nb))
    res_sorted = np.asarray(residual, dtype=float)[by_chain]
    rmin, rmax = np.minimum.reduceat(res_sorted, starts_at), np.maximum.reduceat(res_sorted, starts_at)
    length = np.bincount(ec, weights=elen, minlength=nb)
    first_edge = first_index(ec, nb, np.arange(n_edges), n_edges)
    bcls = cls[first_edge]
    bpart = part[first_edge]
    cid = np.where((bcls != BACKGROUND) & (bpart >= 0),
                   part_contour_id[np.maximum(bpart, 0)], -1).astype(np.int64)
    pts, new_offs = close_rings(coords[orig[vorder]], offs, closed)
    br = Branches(pts, new_offs, bcls, rmin, rmax, length, cid, landform[first_edge], bounded[first_edge])
    if not return_ends:
        return br
    starts = orig[vorder[offs[:-1]]]
    ends = np.where(closed, starts, orig[vorder[offs[1:] - 1]])
    vertex_branch = np.full(n, -1, dtype=np.int64)
    vertex_branch[u] = ec
    vertex_branch[v] = ec
    return br, starts, ends, vertex_branch


def node_of(node_vertex: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Local node id of each vertex, -1 where it is not a node (node_vertex ascending)."""
    vertices = np.asarray(vertices, dtype=np.int64)
    if len(node_vertex) == 0:
        return np.full(len(vertices), -1, dtype=np.int64)
    at = np.minimum(np.searchsorted(node_vertex, vertices), len(node_vertex) - 1)
    return np.where(node_vertex[at] == vertices, at, -1).astype(np.int64)


def with_nodes(br: Branches, from_node, to_node) -> Branches:
    return dataclasses.replace(br, from_node=np.asarray(from_node, dtype=np.int64),
                               to_node=np.asarray(to_node, dtype=np.int64))
