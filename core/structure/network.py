"""A flow network as arrays: contributing areas, lines between meeting points, Strahler order.

SPEC §18, STYLE.md ("a network is two index arrays"). Nodes drain along ``target`` (-1: an
outlet, a pit or a flat where the chain ends); heights fall strictly along every edge, so the
graph is a forest. Every operation here is on whole arrays: accumulation by rounds over the
nodes whose upstream is done, lines by pointer jumping, orders by rounds over lines.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: :func:`accumulate` pushes a round's first this many values into each target one rank at
#: a time, the rest (a target many nodes of one round drain into) by ``ufunc.at``
ROUND_PUSHES = 16


def accumulate(target: np.ndarray, area: np.ndarray, op=np.add) -> np.ndarray:
    """(n,) contributing area: each node's own area plus everything that drains into it
    (``op`` np.minimum: the lowest value upstream of each node, for carved heights).

    Kahn's order over the forest: the nodes with no undone upstream push their total to their
    target, round after round; rounds = the longest chain, each whole-array over its frontier.
    A round pushes in the order of its nodes, as ``op.at`` would (so the sums are the same to
    the last bit whatever the round's size), the targets met once at a time: one sort a round,
    no ``ufunc.at``.
    """
    target = np.asarray(target, dtype=np.int64)
    acc = np.asarray(area, dtype=float).copy()
    n = len(target)
    if n == 0:
        return acc
    has = target >= 0
    indeg = np.bincount(target[has], minlength=n)
    frontier = np.flatnonzero(indeg == 0)
    while len(frontier):
        frontier = frontier[target[frontier] >= 0]
        if len(frontier) == 0:
            break
        t = target[frontier]
        order = np.argsort(t, kind="stable")          # each target's pushes in the round's order
        t, pushed = t[order], acc[frontier[order]]
        first = np.ones(len(t), dtype=bool)
        first[1:] = t[1:] != t[:-1]
        start = np.flatnonzero(first)
        count = np.diff(np.append(start, len(t)))
        groups, left = start, count
        for r in range(min(int(count.max()), ROUND_PUSHES)):   # the r-th push to each target
            if r:
                keep = left > r
                groups, left = groups[keep], left[keep]
            at = groups + r
            acc[t[at]] = op(acc[t[at]], pushed[at])
        if int(count.max()) > ROUND_PUSHES:             # (a target many nodes of the round drain into)
            late = np.arange(len(t)) - np.repeat(start, count) >= ROUND_PUSHES
            op.at(acc, t[late], pushed[late])
        u = t[start]
        indeg[u] -= count
        frontier = u[indeg[u] == 0]
    return acc


@dataclass(frozen=True)
class Lines:
    """Structure lines of one network (SPEC §18).

    ``nodes[offsets[k]:offsets[k+1]]`` are the nodes of line k from its upstream end to its
    downstream end (a valley: downhill; a ridge on the turned terrain: uphill to the summit).

    to_line : (n_lines,) the line it flows into (-1: an outlet, a pit or a summit that does not spill)
    order : (n_lines,) Strahler order
    area : (n_lines,) contributing area at the downstream end
    """

    nodes: np.ndarray
    offsets: np.ndarray
    to_line: np.ndarray
    order: np.ndarray
    area: np.ndarray

    def __len__(self) -> int:
        return len(self.to_line)


def downstream_steps(target: np.ndarray) -> np.ndarray:
    """(n,) number of edges from each node down to the end of its chain (pointer doubling)."""
    target = np.asarray(target, dtype=np.int64)
    n = len(target)
    jump = np.where(target >= 0, target, np.arange(n))
    steps = (target >= 0).astype(np.int64)
    for _ in range(64):
        live = steps[jump] > 0
        if not live.any():
            break
        steps = steps + steps[jump]
        jump = jump[jump]
    return steps


def filled_heights(target: np.ndarray, h: np.ndarray, keep: np.ndarray | None = None) -> np.ndarray:
    """(n,) each node's height raised to the highest on its way down its chain: the level its
    depression fills to (SPEC §18), so heights never rise along the flow.

    The spills' chains are priority flooding's routes (:mod:`.depressions`: each basin spills
    over its lowest pass), so the highest node below a node is the pass its water leaves by:
    a flow router's filled DEM. Nodes on no depression keep their height. ``keep``: (n,)
    nodes whose height must not change (ridges: the contour vertices, so that a summit above
    a contour is not cut down to its saddle); a depression whose fill would change one of
    them keeps the heights of all the nodes that fill to its pass. Pointer doubling, rounds
    = log2 of the longest chain.
    """
    target = np.asarray(target, dtype=np.int64)
    h = np.asarray(h, dtype=float)
    top = h.copy()
    n = len(target)
    if n == 0:
        return top
    at = np.arange(n)                                 # the node the highest height is at
    jump = np.where(target >= 0, target, at)
    for _ in range(64):
        higher = top[jump] > top
        top = np.where(higher, top[jump], top)
        at = np.where(higher, at[jump], at)
        if np.array_equal(jump[jump], jump):
            break
        jump = jump[jump]
    if keep is not None:
        raised = top > h
        held = np.zeros(n, dtype=bool)
        held[at[raised & np.asarray(keep, dtype=bool)]] = True     # passes that would move one
        back = raised & held[at]
        top[back] = h[back]
    return top


def network_lines(target: np.ndarray, acc: np.ndarray, min_area: float) -> Lines:
    """The lines of the network of nodes whose contributing area reaches ``min_area``.

    A line runs from a head (no upstream node in the network) or from a confluence (two or
    more) down to the next confluence or outlet; the confluence ends the lines above it and
    begins the line below. Every node of the network is on exactly one line but the meeting
    points, which end one line and begin the next.
    """
    target = np.asarray(target, dtype=np.int64)
    n = len(target)
    inn = (acc >= min_area) & (target >= 0)           # network edges: node -> target
    src = np.flatnonzero(inn)
    if len(src) == 0:
        z = np.zeros(0, dtype=np.int64)
        return Lines(z, np.zeros(1, dtype=np.int64), z, z, np.zeros(0))
    tgt = target[src]
    net = np.zeros(n, dtype=bool)
    net[src] = True
    net[tgt] = True
    up = np.bincount(tgt, minlength=n)               # network edges arriving at each node
    # a line starts at a node with an edge leaving it that is a head or a confluence (up != 1);
    # pointer jumping: each edge's source climbs to its line's start
    parent = np.arange(n)
    single = inn[np.arange(n)] & (up == 1)
    # the one upstream node of each node with exactly one
    one_up = np.full(n, -1, dtype=np.int64)
    one_up[tgt] = src                                # (for up == 1 the only writer)
    climb = np.flatnonzero(single)
    parent[climb] = one_up[climb]
    # a node whose one upstream node is itself not a line's start nor through: stop there
    root = parent.copy()
    for _ in range(64):                               # doubling: chains up to 2**64 long
        nxt = root[root]
        if np.array_equal(nxt, root):
            break
        root = nxt
    line_of_edge = root[src]                          # the start node of each edge's line
    starts, line_id = np.unique(line_of_edge, return_inverse=True)
    n_lines = len(starts)
    # each line's edges downstream: the steps left to the chain's end fall along it
    order = np.lexsort((-downstream_steps(target)[src], line_id))
    e_src, e_line = src[order], line_id[order]
    counts = np.bincount(e_line, minlength=n_lines)
    last_edge = np.cumsum(counts) - 1
    end_node = target[e_src[last_edge]]
    # nodes: each edge's source, then the line's end node
    nodes = np.empty(len(src) + n_lines, dtype=np.int64)
    pos = np.arange(len(src)) + e_line                # room for one end node per earlier line
    nodes[pos] = e_src
    nodes[last_edge + np.arange(n_lines) + 1] = end_node
    offsets = np.concatenate([[0], np.cumsum(counts + 1)]).astype(np.int64)
    # the line each end node begins (-1: it drains nowhere in the network)
    line_at = np.full(n, -1, dtype=np.int64)
    line_at[starts] = np.arange(n_lines)
    to_line = np.where(inn[end_node], line_at[np.where(inn[end_node], end_node, 0)], -1)
    # the end node of a line is a confluence or an outlet; a node with one upstream edge that
    # is in the network starts no line (it continues the line above), so to_line = the line of
    # that node's own edge, found by its root
    cont = (to_line < 0) & inn[end_node]
    if cont.any():
        to_line[cont] = np.searchsorted(starts, root[end_node[cont]])
    area = acc[e_src[last_edge]]
    return Lines(nodes, offsets, to_line.astype(np.int64), strahler(to_line, n_lines), area)


def next_piece(piece_line: np.ndarray, to_line: np.ndarray) -> np.ndarray:
    """(n_pieces,) the piece each piece of a line flows into (-1: none), SPEC §18.

    ``piece_line``: (n_pieces,) the line of each piece, the pieces of a line consecutive and
    in the order of its flow (a line cut where its height turns, :func:`~.builder.monotone_pieces`);
    ``to_line``: (n_lines,) the line each line flows into. A piece flows into the next piece of
    its line, the last piece of a line into the first piece of its ``to_line``: the flow's own
    tree, whichever way each piece is written. On the ridges, the flow on the turned terrain
    climbs to a summit and spills over its saddle: a ridge that rises to the summit, or to a
    point of its spill, flows into the spill's piece there, written up from the saddle (it
    shares that piece's upper end), and the spill's piece at the saddle flows into the ridge
    that rises from the saddle to the next summit (they share their lower end); so the pieces
    of a divide system are one tree, as the valleys' are. A valley is one piece a line
    (heights filled to the passes): its last step is the first of its ``to_line``.
    """
    piece_line = np.asarray(piece_line, dtype=np.int64)
    to_line = np.asarray(to_line, dtype=np.int64)
    n = len(piece_line)
    out = np.full(n, -1, dtype=np.int64)
    if n == 0:
        return out
    same = np.zeros(n, dtype=bool)                   # the next piece is of the same line
    same[:-1] = piece_line[1:] == piece_line[:-1]
    first = np.flatnonzero(np.concatenate([[True], ~same[:-1]]))
    first_of_line = np.full(len(to_line), -1, dtype=np.int64)
    first_of_line[piece_line[first]] = first
    out[same] = np.flatnonzero(same) + 1
    last = np.flatnonzero(~same)
    down = to_line[piece_line[last]]
    ok = down >= 0
    out[last[ok]] = first_of_line[down[ok]]
    return out


def strahler(to_line: np.ndarray, n_lines: int) -> np.ndarray:
    """(n_lines,) Strahler order of lines draining into ``to_line`` (-1: none): 1 at the heads;
    below a confluence the largest order above, plus one where two or more share it. Rounds
    over the lines whose tributaries are all done (as many as the network's depth)."""
    to_line = np.asarray(to_line, dtype=np.int64)
    order = np.zeros(n_lines, dtype=np.int64)
    if n_lines == 0:
        return order
    has = to_line >= 0
    waiting = np.bincount(to_line[has], minlength=n_lines)
    best = np.zeros(n_lines, dtype=np.int64)
    ties = np.zeros(n_lines, dtype=np.int64)
    ready = np.flatnonzero(waiting == 0)
    while len(ready):
        order[ready] = np.where(best[ready] == 0, 1, best[ready] + (ties[ready] >= 2))
        down = ready[to_line[ready] >= 0]
        t, o = to_line[down], order[down]
        # the largest order arriving at each line and how many bring it
        new_best = best.copy()
        np.maximum.at(new_best, t, o)
        raised = new_best > best
        ties[raised] = 0
        best = new_best
        np.add.at(ties, t[o == best[t]], 1)
        np.subtract.at(waiting, t, 1)
        t = np.unique(t)
        ready = t[waiting[t] == 0]
    return order
