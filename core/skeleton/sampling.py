"""Samples of one layer and their densification until every contour segment is Gabriel (SPEC §2).

A segment is Gabriel when no other sample lies inside or on its diametral circle. Then every
contour segment is a Delaunay edge and no Voronoi edge crosses a contour, which makes the
vector-labelled skeleton topologically correct however sparse the input.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..chains import order_chains
from ..geometry import cluster, cross2, edge_keys, point_segment_distance, union_labels
from ..model import ContourLayer

#: a sample on (not just inside) the diametral circle counts as encroaching
_ON_CIRCLE = 1.0 + 1e-9


@dataclass(frozen=True)
class Samples:
    """Samples of one layer with their contour structure.

    Attributes
    ----------
    xy : (n, 2) float array, distinct samples (no two closer than the merge tolerance)
    part : (n,) int array, the part each sample belongs to (a sample shared by touching
        parts keeps the first of them)
    W : (n,) float array, boundary potential: arc length from the part's first vertex
    seg : (s, 2) int array, contour segments in their part's walking order
    seg_part : (s,) int array
    prev, next : (n,) int arrays, neighbours along the sample's own closed part, -1 if none
    closed, perimeter, ccw : (m,) per part
    parts_xy, parts_offsets : the parts as cleaned before merging and densifying (no repeated
        vertices, a closed part without its closing vertex), for the crust output
    stats : counts of what the densification did
    seg_w : (s, 2) float array or None, the boundary potential at both ends of each segment
        along its own part (a sample merged with a twin, or shared by touching parts, has one
        potential in ``W``, which is another part's or another pass's along the same part)
    """

    xy: np.ndarray
    part: np.ndarray
    W: np.ndarray
    seg: np.ndarray
    seg_part: np.ndarray
    prev: np.ndarray
    next: np.ndarray
    closed: np.ndarray
    perimeter: np.ndarray
    ccw: np.ndarray
    parts_xy: np.ndarray
    parts_offsets: np.ndarray
    stats: dict
    seg_w: np.ndarray | None = None


def ring_orientation(xy, sa, sb, sp, first, m) -> np.ndarray:
    """Is each part counter-clockwise? Shoelace over its segments sa->sb, relative to its
    first vertex ``first[part]`` (precision far from the origin); (m,) bool."""
    if len(sa) == 0:
        return np.zeros(m, dtype=bool)
    rel_a, rel_b = xy[sa] - first[sp], xy[sb] - first[sp]
    return np.bincount(sp, weights=cross2(rel_a, rel_b), minlength=m) > 0


def ring_links(n, sa, sb, sp, part, closed):
    """Previous and next sample along each sample's own closed part (-1: none), from the
    part's segments sa->sb in walking order; a sample shared with another part keeps the
    links of its own part only."""
    prev = np.full(n, -1, dtype=np.int64)
    nxt = np.full(n, -1, dtype=np.int64)
    ring = closed[sp]
    own_a = ring & (part[sa] == sp)
    own_b = ring & (part[sb] == sp)
    nxt[sa[own_a]] = sb[own_a]
    prev[sb[own_b]] = sa[own_b]
    return prev, nxt


def _part_ids(offsets: np.ndarray) -> np.ndarray:
    return np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))


def contour_samples(layer: ContourLayer, tol: float):
    """Raw samples and segments of a layer: duplicates within ``tol`` merged, zero-length
    segments dropped, arc-length potential per vertex.

    Returns
    -------
    xy, part, W : per sample
    sa, sb, sp, wa, wb : per segment, its end samples, its part and the potential at both ends
        (a closing segment of a ring has ``wb`` = perimeter)
    closed, perimeter, ccw : per part
    merged : int, samples merged
    parts_xy, parts_offsets : the parts as cleaned, before merging
    tree : cKDTree of the samples before merging (of ``xy`` when nothing was merged), None
        when there are none
    """
    xy = np.asarray(layer.xy, dtype=float)
    offsets = np.asarray(layer.offsets, dtype=np.int64)
    closed = np.asarray(layer.closed, dtype=bool).copy()
    m = len(closed)
    pid = _part_ids(offsets)
    # drop consecutive repeated vertices within a part (and a ring's repeated closing vertex)
    first = np.zeros(len(xy), dtype=bool)
    first[offsets[:-1][np.diff(offsets) > 0]] = True
    step = np.zeros(len(xy))
    if len(xy) > 1:
        step[1:] = np.hypot(*(xy[1:] - xy[:-1]).T)
    keep = first | (step > tol)
    xy, pid = xy[keep], pid[keep]
    counts = np.bincount(pid, minlength=m)
    offsets = np.concatenate([[0], np.cumsum(counts)])
    last = offsets[1:] - 1
    has = counts > 1
    back = np.zeros(m, dtype=bool)
    back[has] = np.hypot(*(xy[last[has]] - xy[offsets[:-1][has]]).T) <= tol
    drop_last = np.zeros(len(xy), dtype=bool)
    drop_last[last[back]] = True
    xy, pid = xy[~drop_last], pid[~drop_last]
    counts = np.bincount(pid, minlength=m)
    offsets = np.concatenate([[0], np.cumsum(counts)])
    # a part whose ends coincide (within tol) is closed (SPEC §1), whatever it was flagged
    closed = (closed | back) & (counts >= 3)
    parts_xy, parts_offsets = xy.copy(), offsets.copy()
    # segments within parts and closing segments of rings
    n = len(xy)
    idx = np.arange(n)
    same = np.zeros(n, dtype=bool)
    if n > 1:
        same[:-1] = pid[:-1] == pid[1:]
    sa = idx[same]
    sb = sa + 1
    ring = np.flatnonzero(closed)
    sa = np.concatenate([sa, offsets[1:][ring] - 1])
    sb = np.concatenate([sb, offsets[:-1][ring]])
    sp = pid[sa]
    seglen = np.hypot(*(xy[sb] - xy[sa]).T)
    # potential: cumulative length along the open chain of each part
    chain = np.zeros(n)
    inner = len(idx[same])
    chain[sb[:inner]] = seglen[:inner]
    arc_w = np.cumsum(chain)
    arc_w -= arc_w[offsets[:-1][pid]] if n else 0.0
    perimeter = np.bincount(sp, weights=seglen, minlength=m)
    wa = arc_w[sa]
    wb = np.where(np.arange(len(sa)) >= inner, perimeter[sp], arc_w[sb])
    first = xy[np.minimum(offsets[:-1], n - 1)] if n else np.zeros((m, 2))
    ccw = ring_orientation(xy, sa, sb, sp, first, m)
    # merge samples closer than tol (touching lines, duplicate features), as
    # geometry.cluster does, keeping the k-d tree for the densification
    tree = cKDTree(xy) if n else None
    pairs = tree.query_pairs(tol, output_type="ndarray") if tree is not None else np.zeros((0, 2), dtype=np.int64)
    rep = union_labels(pairs[:, 0], pairs[:, 1], n) if len(pairs) else np.arange(n, dtype=np.int64)
    uniq, new_index = np.unique(rep, return_inverse=True)
    sa, sb = new_index[sa], new_index[sb]
    xy, part, arc_w = xy[uniq], pid[uniq], arc_w[uniq]
    good = sa != sb
    _, firstseg = np.unique(edge_keys(sa, sb, len(xy)), return_index=True)
    once = np.zeros(len(sa), dtype=bool)
    once[firstseg] = True
    good &= once
    merged = n - len(uniq)
    return (xy, part, arc_w, sa[good], sb[good], sp[good], wa[good], wb[good],
            closed, perimeter, ccw, merged, parts_xy, parts_offsets, tree)


def join_pieces(layer: ContourLayer, tol: float):
    """Join open parts of a level that continue one another end to end (a contour split into
    several features, by map tiles for example) into one part; a chain of pieces that comes
    back to its start becomes a ring.

    Two ends are joined where exactly two ends meet (within ``tol``); where three or more meet
    (lines of one level touching at a saddle) nothing is joined. The joined part keeps the
    contour id of its first piece.

    Returns
    -------
    layer : ContourLayer (the same object when nothing was joined)
    joined : int, how many pieces were absorbed into others
    """
    offsets = np.asarray(layer.offsets, dtype=np.int64)
    closed = np.asarray(layer.closed, dtype=bool)
    counts = np.diff(offsets)
    open_parts = np.flatnonzero(~closed & (counts >= 2))
    if len(open_parts) < 2:
        return layer, 0
    xy = np.asarray(layer.xy, dtype=float)
    ends = np.concatenate([xy[offsets[open_parts]], xy[offsets[open_parts + 1] - 1]])
    _, node = np.unique(cluster(ends, tol), return_inverse=True)
    k = len(open_parts)
    node_a, node_b = node[:k], node[k:]
    degree = np.bincount(node, minlength=node.max() + 1)
    # a node where exactly two ends of two different pieces meet joins them
    at = np.flatnonzero(degree[node] == 2)
    order = np.argsort(node[at], kind="stable")
    pairs = at[order].reshape(-1, 2) % k
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    if len(pairs) == 0:
        return layer, 0
    chains, chain_offsets, chain_closed = order_chains(pairs[:, 0], pairs[:, 1], k)
    new_xy, new_count, new_closed, new_cid, new_pidx = [], [], [], [], []
    in_chain = np.zeros(layer.n_parts, dtype=bool)
    for c in range(len(chain_closed)):          # one iteration per joined contour, not per vertex
        members = chains[chain_offsets[c]:chain_offsets[c + 1]]
        pieces = []
        nxt = node_b[members[0]]
        if len(members) > 1 and nxt not in (node_a[members[1]], node_b[members[1]]):
            nxt = node_a[members[0]]
        for i, m in enumerate(members):
            p = open_parts[m]
            seg = xy[offsets[p]:offsets[p + 1]]
            if i == 0:
                forward = node_b[m] == nxt
            else:
                forward = node_a[m] == nxt
                seg = seg[1:] if forward else seg[:-1]
                nxt = node_b[m] if forward else node_a[m]
            pieces.append(seg if forward else seg[::-1])
        joined = np.concatenate(pieces)
        ring = bool(chain_closed[c])
        if ring:
            joined = joined[:-1]
        first = open_parts[members[0]]
        in_chain[open_parts[members]] = True
        new_xy.append(joined)
        new_count.append(len(joined))
        new_closed.append(ring)
        new_cid.append(layer.contour_id[first])
        new_pidx.append(layer.part_index[first])
    keep = np.flatnonzero(~in_chain)
    starts = offsets[keep]
    kept_xy = [xy[s:s + n] for s, n in zip(starts, counts[keep])]
    all_xy = kept_xy + new_xy
    all_counts = np.concatenate([counts[keep], new_count]).astype(np.int64)
    out = ContourLayer(layer.elevation, layer.index,
                       np.concatenate(all_xy) if all_xy else np.zeros((0, 2)),
                       np.concatenate([[0], np.cumsum(all_counts)]).astype(np.int64),
                       np.concatenate([closed[keep], np.asarray(new_closed, dtype=bool)]),
                       np.concatenate([np.asarray(layer.contour_id)[keep], new_cid]).astype(np.int64),
                       np.concatenate([np.asarray(layer.part_index)[keep], new_pidx]).astype(np.int64))
    return out, int(in_chain.sum() - len(new_xy))


def drop_repeats(layer: ContourLayer, tol: float):
    """Draw each stretch of a level once: drop parts that repeat other parts of the level (a
    feature written twice, reversed or from another start) and trim the ends of open parts that
    overlap the parts they continue (a contour cut into pieces whose ends overlap), so that the
    level's skeleton is the one of its contours drawn once (SPEC §1).

    A contour segment is two consecutive vertices (merged within ``tol``), either way round. It
    belongs to one part: the first that has it, rings before open lines, then parts with more
    segments, then the layer's order. A part with no segment of its own is dropped; an open
    part loses the runs of segments it does not own at its ends, keeping the vertex where the
    overlap ends, so that :func:`join_pieces` joins it to the part it continues. A repeated
    stretch inside a part (two contours touching along a stretch) stays, as before: its
    samples are merged.

    Returns
    -------
    layer : ContourLayer (the same object when nothing repeats)
    dropped : int, parts dropped
    trimmed : int, open parts whose overlapping ends were cut

    Notes
    -----
    One clustering of the vertices (k-d tree pairs within ``tol``) and one sort of the
    segments: O(n log n).
    """
    xy = np.asarray(layer.xy, dtype=float)
    offsets = np.asarray(layer.offsets, dtype=np.int64)
    closed = np.asarray(layer.closed, dtype=bool)
    m, n = len(closed), len(xy)
    if m < 1 or n < 2:
        return layer, 0, 0
    counts = np.diff(offsets)
    pid = _part_ids(offsets)
    label = cluster(xy, tol)
    same = np.zeros(n, dtype=bool)
    same[:-1] = pid[:-1] == pid[1:]
    ring = np.flatnonzero(closed & (counts >= 2))
    sa = np.concatenate([np.flatnonzero(same), offsets[1:][ring] - 1])
    sb = np.concatenate([np.flatnonzero(same) + 1, offsets[:-1][ring]])
    real = label[sa] != label[sb]
    sa, sb = sa[real], sb[real]
    sp = pid[sa]
    n_seg = np.bincount(sp, minlength=m)
    rank = np.empty(m, dtype=np.int64)
    rank[np.lexsort((np.arange(m), -n_seg, ~closed))] = np.arange(m)
    keys = edge_keys(label[sa], label[sb], n)
    order = np.lexsort((sa, rank[sp]))
    _, first = np.unique(keys[order], return_index=True)
    owned = np.zeros(len(sa), dtype=bool)
    owned[order[first]] = True
    if owned.all():
        return layer, 0, 0
    covered = (n_seg > 0) & (np.bincount(sp[owned], minlength=m) == 0)
    start, stop = offsets[:-1].copy(), offsets[1:].copy()
    # open parts: the segments are in walking order (ascending sa); cut the unowned runs at
    # both ends
    line = ~closed[sp]
    la, lb, lp, lo = sa[line], sb[line], sp[line], owned[line]
    if len(la):
        pos = np.arange(len(la))
        first_seg = np.full(m, -1, dtype=np.int64)
        first_seg[lp[::-1]] = pos[::-1]
        last_seg = np.full(m, -1, dtype=np.int64)
        last_seg[lp] = pos
        own_start = np.full(m, -1, dtype=np.int64)
        own_start[lp[lo][::-1]] = la[lo][::-1]
        own_stop = np.full(m, -1, dtype=np.int64)
        own_stop[lp[lo]] = lb[lo] + 1
        has = (first_seg >= 0) & (own_start >= 0)
        lead = has & ~lo[np.maximum(first_seg, 0)]
        trail = has & ~lo[np.maximum(last_seg, 0)]
        start[lead] = own_start[lead]
        stop[trail] = own_stop[trail]
        trimmed = int((lead | trail).sum())
    else:
        trimmed = 0
    if trimmed == 0 and not covered.any():
        return layer, 0, 0
    keep = np.flatnonzero(~covered)
    new_counts = stop[keep] - start[keep]
    total = int(new_counts.sum())
    take = np.repeat(start[keep], new_counts) + (np.arange(total) - np.repeat(np.cumsum(new_counts) - new_counts,
                                                                                new_counts))
    out = ContourLayer(layer.elevation, layer.index, xy[take],
                       np.concatenate([[0], np.cumsum(new_counts)]).astype(np.int64), closed[keep],
                       np.asarray(layer.contour_id)[keep], np.asarray(layer.part_index)[keep])
    return out, int(covered.sum()), trimmed


def densify(layer: ContourLayer, tol: float, min_length: float, max_rounds: int = 64,
            check=None, max_samples: int | None = None, return_tree: bool = False):
    """Gabriel densification of a layer's contours (SPEC §2).

    Parameters
    ----------
    layer : ContourLayer
    tol : float
        Samples closer than this are one sample.
    min_length : float
        Segments are never split below this length; a foreign sample closer than this (or
        ``tol``, the larger) to a segment is inserted into it (the lines touch there).
    max_rounds : int
        Cap on splitting rounds; segments still encroached then are counted in
        ``stats["non_gabriel"]``.
    max_samples : int, optional
        Stop splitting once there are more samples than this (``stats["over_budget"]`` is then
        True): a caller that only refines (SPEC §14) uses it to give up a round that would
        ping-pong at lines that cross or touch.
    return_tree : bool
        Return ``(samples, tree)``: also the k-d tree built for the samples' ``xy`` (the last
        one a round built), or None when none was (SPEC §14's r(pq) asks the same tree).

    Returns
    -------
    Samples, or (Samples, cKDTree of its ``xy`` or None) with ``return_tree``

    Notes
    -----
    Each round tests the segments made in the previous round against all samples (k = 3
    nearest neighbours of the midpoint: an encroaching sample is nearer than both end points)
    and the older segments against the samples added in the previous round only, so a round
    costs O(s log n) and later rounds touch only what changed.
    """
    (xy, part, arc_w, sa, sb, sp, wa, wb, closed, perimeter, ccw, merged,
     parts_xy, parts_offsets, tree) = contour_samples(layer, tol)
    if merged:
        tree = None                      # the tree of xy, built when a round first needs it
    n_input = len(xy)
    touch_tol = max(tol, min_length)
    inserted = twins_merged = 0
    fresh = np.ones(len(sa), dtype=bool)
    new_pts = np.zeros(0, dtype=np.int64)
    rounds = 0
    enc = np.zeros(len(sa), dtype=bool)
    over_budget = False
    while len(sa) and rounds < max_rounds:
        if check is not None:
            check()
        if max_samples is not None and len(xy) > max_samples:
            over_budget = True
            break
        rounds += 1
        n = len(xy)
        a, b = xy[sa], xy[sb]
        mid = 0.5 * (a + b)
        half = 0.5 * np.hypot(*(b - a).T)
        enc = np.zeros(len(sa), dtype=bool)
        enc_q = np.full(len(sa), -1, dtype=np.int64)
        f = np.flatnonzero(fresh)
        if len(f) and n >= 3:
            tree = cKDTree(xy) if tree is None else tree
            d, nb = tree.query(mid[f], k=3)
            ok = (nb != sa[f, None]) & (nb != sb[f, None]) & (nb < n)
            j = np.argmax(ok, axis=1)
            r = np.arange(len(f))
            hit = ok[r, j] & (d[r, j] <= half[f] * _ON_CIRCLE)
            enc[f[hit]] = True
            enc_q[f[hit]] = nb[r, j][hit]
        o = np.flatnonzero(~fresh)
        if len(o) and len(new_pts):
            d1, i1 = cKDTree(xy[new_pts]).query(mid[o], k=1)
            hit = d1 <= half[o] * _ON_CIRCLE
            enc[o[hit]] = True
            enc_q[o[hit]] = new_pts[i1[hit]]
        e = np.flatnonzero(enc)
        if len(e) == 0:
            break
        q = enc_q[e]
        dist, t = point_segment_distance(xy[q], xy[sa[e]], xy[sb[e]])
        # a foreign sample nearer to the segment than min_length can never be cleared by
        # splitting (no piece gets shorter than that): the lines touch there, and it becomes a
        # vertex of this segment too. Nearly coincident lines (two features sharing a stretch
        # with coordinates 0.1 mm apart) would otherwise ping-pong down to min_length all along.
        # A sample that near to an end point is a twin of it (merging is only within tol): it
        # is merged with that end point at the end of the round. Inserting it would let two
        # segments swap it for ever, and splitting never clears it.
        to_a = np.hypot(*(xy[q] - xy[sa[e]]).T)
        to_b = np.hypot(*(xy[q] - xy[sb[e]]).T)
        twin = np.minimum(to_a, to_b) <= touch_tol
        twin_pairs = (q[twin], np.where(to_a <= to_b, sa[e], sb[e])[twin])
        touch = (dist <= touch_tol) & (t > 0) & (t < 1) & ~twin
        # where the encroaching sample is a contour neighbour of an end point (a sharp corner),
        # split at its distance from that corner, so that both arms get equal pieces which do
        # not encroach each other (Ruppert's concentric shells); elsewhere at the midpoint
        length = 2.0 * half[e]
        keys = edge_keys(sa, sb, n)
        corner_a = np.isin(edge_keys(sa[e], q, n), keys)
        corner_b = np.isin(edge_keys(sb[e], q, n), keys) & ~corner_a
        ts = np.full(len(e), 0.5)
        with np.errstate(divide="ignore", invalid="ignore"):
            ts[corner_a] = np.hypot(*(xy[q[corner_a]] - xy[sa[e[corner_a]]]).T) / length[corner_a]
            ts[corner_b] = 1.0 - np.hypot(*(xy[q[corner_b]] - xy[sb[e[corner_b]]]).T) / length[corner_b]
        short = (np.minimum(ts, 1.0 - ts) * length < min_length) | ~np.isfinite(ts)
        ts[short] = 0.5
        splittable = (half[e] >= min_length) & ~touch & ~twin
        # touching: the foreign sample becomes a vertex of this segment too
        et, qt = e[touch], q[touch]
        wt = wa[et] + t[touch] * (wb[et] - wa[et])
        inserted += len(et)
        # encroached: split
        es = e[splittable]
        tsp = ts[splittable]
        m_xy = xy[sa[es]] + tsp[:, None] * (xy[sb[es]] - xy[sa[es]])
        m_idx = n + np.arange(len(es))
        wm = wa[es] + tsp * (wb[es] - wa[es])
        xy = np.concatenate([xy, m_xy])
        part = np.concatenate([part, sp[es]])
        arc_w = np.concatenate([arc_w, wm])
        split = np.concatenate([et, es])
        via = np.concatenate([qt, m_idx])
        wv = np.concatenate([wt, wm])
        keep = np.ones(len(sa), dtype=bool)
        keep[split] = False
        # segments still encroached but too short to split stay under test against all samples
        stuck = enc & keep
        fresh = np.concatenate([stuck[keep], np.ones(2 * len(split), dtype=bool)])
        sa, sb, sp, wa, wb = (
            np.concatenate([sa[keep], sa[split], via]),
            np.concatenate([sb[keep], via, sb[split]]),
            np.concatenate([sp[keep], sp[split], sp[split]]),
            np.concatenate([wa[keep], wa[split], wv]),
            np.concatenate([wb[keep], wv, wb[split]]),
        )
        new_pts = m_idx
        if len(es) or len(twin_pairs[0]):
            tree = None
        if len(twin_pairs[0]):
            rep = union_labels(*twin_pairs, len(xy))
            uniq, new_index = np.unique(rep, return_inverse=True)
            twins_merged += len(xy) - len(uniq)
            # the segments at merged samples are tested again against all samples
            moved = np.bincount(rep, minlength=len(xy))[rep] > 1
            fresh = fresh | moved[sa] | moved[sb]
            xy, part, arc_w = xy[uniq], part[uniq], arc_w[uniq]
            sa, sb = new_index[sa], new_index[sb]
            new_pts = np.unique(new_index[new_pts])
        if len(et) or len(twin_pairs[0]):
            # a touching or merged sample can make a segment the same pair of samples as a
            # segment of another part (two lines sharing a stretch): keep one, or both would be
            # split at the same midpoint into coincident samples, which encroach each other for
            # ever; a segment whose ends were merged is gone
            _, once = np.unique(edge_keys(sa, sb, len(xy)), return_index=True)
            once = once[sa[once] != sb[once]]
            if len(once) < len(sa):
                once.sort()
                sa, sb, sp, wa, wb, fresh = sa[once], sb[once], sp[once], wa[once], wb[once], fresh[once]
        if len(split) == 0 and len(twin_pairs[0]) == 0:
            break
    non_gabriel = int(enc.sum()) if rounds else 0
    n = len(xy)
    # neighbours along the sample's own part (for the inside/outside test of SPEC §7)
    prev, nxt = ring_links(n, sa, sb, sp, part, closed)
    stats = dict(input_samples=n_input + merged, merged_samples=merged + twins_merged, samples=n,
                 added_samples=n - n_input + twins_merged, touch_insertions=inserted, rounds=rounds,
                 non_gabriel=non_gabriel, over_budget=over_budget)
    s = Samples(xy, part, arc_w, np.column_stack([sa, sb]).astype(np.int64), sp, prev, nxt,
                closed, perimeter, ccw, parts_xy, parts_offsets, stats, np.column_stack([wa, wb]))
    return (s, tree) if return_tree else s


def insert_samples(layer: ContourLayer, part: np.ndarray, w: np.ndarray, xy: np.ndarray) -> ContourLayer:
    """The layer with points inserted into its parts at boundary potentials ``w`` (they lie on
    the parts' segments, so the geometry is unchanged)."""
    lxy = np.asarray(layer.xy, dtype=float)
    offsets = np.asarray(layer.offsets, dtype=np.int64)
    pid = _part_ids(offsets)
    step = np.zeros(len(lxy))
    if len(lxy) > 1:
        step[1:] = np.hypot(*(lxy[1:] - lxy[:-1]).T)
    step[offsets[:-1][np.diff(offsets) > 0]] = 0.0
    arc_w = np.cumsum(step)
    arc_w -= arc_w[offsets[:-1]][pid] if len(lxy) else 0.0
    all_part = np.concatenate([pid, part])
    all_w = np.concatenate([arc_w, w])
    # original vertices first among equal potentials (a repeated vertex keeps its place)
    rank = np.concatenate([np.zeros(len(arc_w), dtype=np.int8), np.ones(len(w), dtype=np.int8)])
    order = np.lexsort((rank, all_w, all_part))
    new_xy = np.concatenate([lxy, xy])[order]
    counts = np.bincount(all_part, minlength=layer.n_parts)
    return ContourLayer(layer.elevation, layer.index, new_xy,
                        np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
                        layer.closed, layer.contour_id, layer.part_index)
