"""Structure lines that meet only at their ends (SPEC §18).

The valleys and the ridges are two flow networks routed apart, and within one network two
lines can be drawn over the same ground (two flows over a flat, a spill, a tributary whose
steps pass its receiver's before they join). :func:`separate` finds every place where two
features meet at a point inside both, of either network or of one: steps that cross properly,
a vertex of one on the other (a contour vertex both lines pass through, met exactly) and steps
that run along one another. Where they cross there (or run along one another), the feature
with the smaller contributing area loses a step and is cut with a gap; where they only touch,
the one with the point as a vertex is split there, its two parts one flowing into the other
(:func:`drop_steps`). Every pair of structure lines then meets only at shared ends, where one
flows into the other, or where one ends on the other; ``to_line`` stays a tree per network,
Z stays monotone along every feature and no step is added (so none crosses a contour that
did not before).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..geometry import ON_LINE, cross2
from .lines import StructureLines

#: the candidate pairs of steps are gathered for this many steps of one length class at a time
CHUNK = 1 << 15


def separate(valleys: StructureLines, ridges: StructureLines):
    """Valleys and ridges of which no two features meet at a point inside both (SPEC §18):
    where they cross (:func:`meeting_steps`), the feature with the smaller contributing area
    (on a tie: a ridge before a valley, then the later feature) is cut there. Where it crosses
    a line of its own network and the meeting is the first cut along its flow, it joins that
    line there (:func:`joins_kept`): its part above ends at the meeting point, at the
    receiver's height, and flows into the receiver's part below the point; else it leaves out
    its step there and is cut with a gap (:func:`drop_steps`). Where they only touch, one is
    split there, its two parts one flowing into the other. Returns (valleys, ridges)."""
    nv = len(valleys.coords)
    coords = np.concatenate([valleys.coords[:, :2], ridges.coords[:, :2]])
    offsets = np.concatenate([valleys.offsets, nv + ridges.offsets[1:]])
    area = np.concatenate([valleys.area, ridges.area])
    network = np.repeat([1, 0], [len(valleys), len(ridges)])         # ridges first on a tie
    rank = np.empty(len(area), dtype=np.int64)
    rank[np.lexsort((np.arange(len(area)), network, area))] = np.arange(len(area))
    split, cuts = meeting_cuts(coords, offsets, rank, network)
    out = []
    for lines, lo, hi, rising in ((valleys, 0, nv, -1.0), (ridges, nv, nv + len(ridges.coords), 1.0)):
        mine = cuts.select((cuts.gap_step >= lo) & (cuts.gap_step < hi), lo)
        out.append(join_lines(lines, split[(split >= lo) & (split < hi)] - lo, mine, rising))
    return out[0], out[1]


class Cuts(NamedTuple):
    """Where the features that lose a crossing are cut (:func:`meeting_cuts`), one row a
    meeting, vertices by their index in ``coords``: the step left out for a gap (by its first
    vertex) and the meeting's place along it (0 at that vertex, 1 at the next); for a join, the
    step cut and the place the part above ends at (0: at the step's first vertex, which is
    then the meeting point); the receiver's step there (-1: no join, the two of different
    networks or running along one another) and the place along it (0: its first vertex)."""

    gap_step: np.ndarray
    gap_place: np.ndarray
    step: np.ndarray
    place: np.ndarray
    receiver: np.ndarray
    along: np.ndarray

    def select(self, keep: np.ndarray, shift: int = 0) -> "Cuts":
        """The rows ``keep``, their vertex indices less ``shift``."""
        return Cuts(self.gap_step[keep] - shift, self.gap_place[keep], self.step[keep] - shift,
                    self.place[keep], np.where(self.receiver[keep] >= 0, self.receiver[keep] - shift, -1),
                    self.along[keep])


def join_lines(lines: StructureLines, splits: np.ndarray, cuts: Cuts, rising: float) -> StructureLines:
    """``lines`` cut at its crossings ``cuts`` (:func:`meeting_cuts`) and split at ``splits``,
    each loser of a crossing within the network joined into its receiver where it can be
    (SPEC §18): its part above ends at the meeting point and flows into the receiver's part
    below it, the point a vertex of both at the receiver's height there. A join is made where
    both features flow the way they are written, the loser's part above does not rise (a
    valley) or fall (a ridge) to the point, the meeting is the first cut along the loser's
    step and neither the loser's step before the point nor the receiver's step there is left
    out; else the loser is cut with a gap (:func:`drop_steps`). ``rising``: the way Z runs
    along the features as written, -1 (valleys, down) or +1 (ridges, up)."""
    c = lines.coords
    if len(cuts.gap_step) == 0:
        return drop_steps(lines, np.zeros(0, dtype=np.int64), splits)
    n = len(c)
    feature = np.repeat(np.arange(len(lines)), np.diff(lines.offsets))
    written = flow_ends(c, lines.offsets, lines.to_line)[2]
    r = np.maximum(cuts.receiver, 0)
    at = cuts.place == 0                                # at the loser's own vertex
    point = c[r] + cuts.along[:, None] * (c[np.minimum(r + 1, n - 1)] - c[r])
    point[at, :2] = c[cuts.step[at], :2]
    before = np.where(at, cuts.step - 1, cuts.step)     # the loser's last vertex above the point
    lf = feature[cuts.step]
    join = (cuts.receiver >= 0) & written[lf] & written[feature[r]] & (at | (cuts.place > ON_LINE))
    join &= rising * (point[:, 2] - c[before, 2]) >= 0
    while True:
        out_lines, join, looped = _joined(lines, splits, cuts, join, at, point, r)
        if not looped.any():
            return out_lines
        join[np.flatnonzero(join)[looped]] = False


def _joined(lines, splits, cuts, join, at, point, r):
    """:func:`join_lines` with the joins ``join`` where they stay valid: (lines, the joins
    made, of them the ones that would close a loop)."""
    c = lines.coords
    n = len(c)
    join = join.copy()
    while True:
        step = np.where(join, cuts.step, cuts.gap_step)
        place = np.where(join, cuts.place, cuts.gap_place)
        out = np.zeros(n, dtype=bool)
        out[step] = True
        order = np.lexsort((place, step))
        ss, pp = step[order], place[order]
        first = np.ones(len(order), dtype=bool)
        first[1:] = ss[1:] != ss[:-1]
        tie = np.zeros(len(order), dtype=bool)
        tie[:-1] = (ss[1:] == ss[:-1]) & (pp[1:] <= pp[:-1])
        lead = np.zeros(len(order), dtype=bool)
        lead[order] = first & ~tie
        ok = lead & ~(at & out[np.maximum(cuts.step - 1, 0)]) & ~out[r]
        ok &= ~((cuts.along == 0) & out[np.maximum(r - 1, 0)])
        if not (join & ~ok).any():
            break
        join &= ok
    gaps = np.unique(step[~join])
    gaps = gaps[~np.isin(gaps, cuts.step[join & (cuts.place > 0)])]     # (left out from the point on)
    j = np.flatnonzero(join)
    # the points inserted: into the loser's step inside it, into the receiver's inside its
    coords = c.copy()
    coords[cuts.step[j[at[j]]], 2] = point[j[at[j]], 2]
    lose_in, recv_in = j[~at[j]], j[cuts.along[j] > 0]
    after = np.concatenate([cuts.step[lose_in], r[recv_in]])
    key = np.concatenate([cuts.place[lose_in], cuts.along[recv_in]])
    xyz = np.concatenate([point[lose_in], point[recv_in]])
    uniq, first_row, inverse = np.unique(np.column_stack([after, key]), axis=0, return_index=True,
                                         return_inverse=True)
    inverse = inverse.reshape(-1)
    after_u = uniq[:, 0].astype(np.int64)
    moved = np.arange(n) + np.searchsorted(after_u, np.arange(n), side="left")
    added = after_u + 1 + np.arange(len(after_u))
    new = np.empty((n + len(after_u), 3))
    new[moved], new[added] = coords, xyz[first_row]
    on = np.zeros(len(new), dtype=bool)
    on[moved] = lines.on_contour
    offsets = np.append(moved[lines.offsets[:-1]], len(new)).astype(np.int64)
    lose_v = np.where(at[j], moved[cuts.step[j]], 0)
    lose_v[~at[j]] = added[inverse[:len(lose_in)]]
    recv_v = np.where(cuts.along[j] > 0, 0, moved[r[j]])
    recv_v[cuts.along[j] > 0] = added[inverse[len(lose_in):]]
    joined = StructureLines(new, offsets, lines.to_line, lines.order, lines.area, on)
    steps = np.concatenate([moved[gaps], lose_v])
    out, looped = _linked_parts(joined, np.unique(steps), np.unique(np.concatenate([moved[splits], recv_v])),
                                (lose_v, recv_v))
    return out, join, looped


def steps_of(coords: np.ndarray, offsets: np.ndarray):
    """The steps of features ``coords[offsets[k]:offsets[k+1]]``: (first vertex index in
    ``coords``, feature) of each, in order."""
    n = len(coords)
    if n < 2:
        z = np.zeros(0, dtype=np.int64)
        return z, z
    inner = np.ones(n - 1, dtype=bool)
    inner[offsets[1:-1] - 1] = False
    k = np.flatnonzero(inner)
    feature = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))[k]
    return k, feature


def meeting_steps(coords: np.ndarray, offsets: np.ndarray, rank: np.ndarray):
    """(steps to leave out, vertices to split at) of :func:`meeting_cuts`, each crossing cut
    with a gap."""
    splits, cuts = meeting_cuts(coords, offsets, rank)
    return np.unique(cuts.gap_step), splits


def meeting_cuts(coords: np.ndarray, offsets: np.ndarray, rank: np.ndarray,
                 network: np.ndarray | None = None):
    """Where to cut features so that no two of them meet at a point inside both: (steps to
    leave out, vertices to split at), each an index into ``coords`` (a step by its first
    vertex), unique.

    Two steps of different features meet inside both where they cross properly, where they
    run along one another (collinear, overlapping by a length), or where a vertex of one lies
    on the other within :data:`~..geometry.ON_LINE` of its length (a vertex of both met
    exactly, or a vertex on the other's step) and is not the first or last vertex of its
    feature. Of the two features, the one of lower ``rank`` loses its crossing or overlapping
    step. At a point both pass (a vertex of one at least), the two lines cross there when the
    other's two ways out of the point lie strictly on the two sides of the one's: then the
    loser leaves out the step the point lies inside, or, where the point is one of its
    vertices, the shorter of its two steps there. Where they only touch there, the feature
    that has the point as a vertex (of both: the loser) is split at it, no step left out: its
    two parts end there, one flowing into the other. So every meeting point becomes an end of
    one of the two (touching where one of them ends is allowed), the steps left out are all
    there is to leave out, and a line is cut with a gap only where it crosses another.
    Returns (vertices to split at, unique; :class:`Cuts`, a row per crossing, where the two
    features are of one ``network`` with the receiver's step and place there).

    Parameters
    ----------
    coords : (v, 2) vertices; offsets : (n + 1,) feature k is ``coords[offsets[k]:offsets[k+1]]``
    rank : (n,) distinct ranks of the features; the lower one loses
    network : (n,) or None, the network of each feature (None: no joins)
    """
    k, feature = steps_of(coords, offsets)
    z = np.zeros(0, dtype=np.int64)
    if len(k) < 2:
        return z, Cuts(z, np.zeros(0), z, np.zeros(0), z, np.zeros(0))
    p0, p1 = coords[k], coords[k + 1]
    # is each step's first (last) vertex inside its feature, not its first (last) vertex?
    inner0 = k != offsets[feature]
    inner1 = k + 1 != offsets[feature + 1] - 1
    # the length of the step beginning at each vertex (by index in coords; the step ending
    # at vertex v is v - 1, the one beginning there v)
    step_len = np.full(len(coords), np.inf)
    step_len[k] = np.hypot(*(p1 - p0).T)
    rows: list[tuple] = []
    splits = [z]
    for s, t in near_pairs(p0, p1):
        keep = feature[s] != feature[t]
        s, t = s[keep], t[keep]
        # s the step of the lower-ranked feature (the one that loses), t the other's
        swap = rank[feature[s]] > rank[feature[t]]
        s, t = np.where(swap, t, s), np.where(swap, s, t)
        a0, a1, b0, b1 = p0[s], p1[s], p0[t], p1[t]
        d, e = a1 - a0, b1 - b0
        o1, o2 = cross2(d, b0 - a0), cross2(d, b1 - a0)
        o3, o4 = cross2(e, a0 - b0), cross2(e, a1 - b0)
        # where each end of one lies along the other: on its line, and its place along it
        (on_b0, tb0), (on_b1, tb1) = _place(o1, b0, a0, d), _place(o2, b1, a0, d)
        (on_a0, ta0), (on_a1, ta1) = _place(o3, a0, b0, e), _place(o4, a1, b0, e)
        # the loser's step goes where the two cross properly or run along one another
        proper = (o1 * o2 < 0) & (o3 * o4 < 0)
        along = on_b0 & on_b1 & (np.maximum(np.minimum(tb0, tb1), 0) < np.minimum(np.maximum(tb0, tb1), 1) - ON_LINE)
        one = np.ones(len(s), dtype=bool) if network is None else network[feature[s]] == network[feature[t]]
        one &= network is not None
        i = np.flatnonzero(proper)
        ts, tt = o3[i] / (o3[i] - o4[i]), o1[i] / (o1[i] - o2[i])
        rows.append((k[s[i]], ts, k[s[i]], ts, np.where(one[i], k[t[i]], -1), tt))
        i = np.flatnonzero(along & ~proper)
        start = np.maximum(np.minimum(tb0[i], tb1[i]), 0.0)
        rows.append((k[s[i]], start, k[s[i]], start, np.full(len(i), -1), start))
        # points both pass, inside both: (pair, the loser's vertex there or -1 where the point
        # lies inside its step, the other's likewise; the point's place along the loser's
        # step and along the other's)
        pair, lose_v, other_v, s_place, t_place = [z], [z], [z], [np.zeros(0)], [np.zeros(0)]
        for end, on, tt, inner_t in ((0, on_b0, tb0, inner0[t]), (1, on_b1, tb1, inner1[t])):
            on = on & inner_t & (tt >= -ON_LINE) & (tt <= 1 + ON_LINE)   # an inside vertex of t on s
            first, last = tt <= ON_LINE, tt >= 1 - ON_LINE
            for hit, v in ((on & ~first & ~last, -1), (on & first & inner0[s], 0), (on & last & inner1[s], 1)):
                i = np.flatnonzero(hit)
                pair.append(i)
                lose_v.append(np.full(len(i), -1) if v < 0 else k[s[i]] + v)
                other_v.append(k[t[i]] + end)
                s_place.append(tt[i] if v < 0 else np.zeros(len(i)))
                t_place.append(np.zeros(len(i)))
        for end, on, tt, inner_s in ((0, on_a0, ta0, inner0[s]), (1, on_a1, ta1, inner1[s])):
            on = on & inner_s & (tt >= -ON_LINE) & (tt <= 1 + ON_LINE)   # an inside vertex of s on t
            i = np.flatnonzero(on & (tt > ON_LINE) & (tt < 1 - ON_LINE))
            pair.append(i)
            lose_v.append(k[s[i]] + end)
            other_v.append(np.full(len(i), -1))
            s_place.append(np.zeros(len(i)))
            t_place.append(tt[i])
        i, lv, ov = np.concatenate(pair), np.concatenate(lose_v), np.concatenate(other_v)
        sp, tp = np.concatenate(s_place), np.concatenate(t_place)
        # each one's two ways out of the point: its neighbours, or its step's ends
        lose_at, other_at = (lv >= 0)[:, None], (ov >= 0)[:, None]
        cross = _sides(coords[np.where(lv >= 0, lv, ov)],
                       np.where(lose_at, coords[lv - 1], p0[s[i]]), np.where(lose_at, coords[lv + 1], p1[s[i]]),
                       np.where(other_at, coords[ov - 1], p0[t[i]]), np.where(other_at, coords[ov + 1], p1[t[i]]))
        # the receiver there: the other's vertex, or its step and the place along it
        recv = np.where(one[i], np.where(ov >= 0, ov, k[t[i]]), -1)
        rp = np.where(ov >= 0, 0.0, tp)
        c = cross & (lv < 0)
        rows.append((k[s[i[c]]], sp[c], k[s[i[c]]], sp[c], recv[c], rp[c]))
        # at a vertex of the loser: a gap leaves out the shorter of its steps there, a join
        # the step after it (its part above ending at the vertex)
        c = cross & (lv >= 0)
        v = lv[c]
        before = step_len[v - 1] <= step_len[v]
        rows.append((np.where(before, v - 1, v), before.astype(float), v, np.zeros(len(v)), recv[c], rp[c]))
        splits.append(np.where(lv >= 0, lv, ov)[~cross])
    # (a meeting is found by each pair of steps it lies on: once a row)
    table = np.unique(np.column_stack([np.concatenate([np.asarray(r[j], dtype=float) for r in rows] + [np.zeros(0)])
                                       for j in range(6)]), axis=0)
    cuts = Cuts(*(table[:, j] if j in (1, 3, 5) else table[:, j].astype(np.int64) for j in range(6)))
    return np.unique(np.concatenate(splits)), cuts


def _sides(p, a, b, c, d):
    """(k,) bool: do the ways p→c and p→d leave the point p strictly on the two sides of
    the path a→p→b (by their angles about p; a way along one of the path's is on neither)?"""
    def angle(q):
        return np.arctan2(q[:, 1] - p[:, 1], q[:, 0] - p[:, 0])
    base = angle(a)
    turn = [np.mod(angle(q) - base, 2 * np.pi) for q in (b, c, d)]
    rb, rc, rd = turn
    inside_c, inside_d = (rc > 0) & (rc < rb), (rd > 0) & (rd < rb)
    outside_c, outside_d = rc > rb, rd > rb
    return (inside_c & outside_d) | (inside_d & outside_c)


def _place(o, v, a, d):
    """Is point v on the line of the segment from a along d (its orientation ``o`` against it
    within :data:`~..geometry.ON_LINE` of the segment's length, which is not 0), and its place along it
    (0 at a, 1 at a + d)?"""
    dd = (d * d).sum(axis=1)
    return (np.abs(o) <= ON_LINE * dd) & (dd > 0), ((v - a) * d).sum(axis=1) / np.maximum(dd, 1e-300)


def near_pairs(a0: np.ndarray, a1: np.ndarray, chunk: int = CHUNK):
    """Candidate pairs (i, j), i < j, of segments a0-a1 that may meet: their midpoints no
    farther apart than their half lengths together (and a rounding's worth), gathered per
    class of lengths (a factor 2 apart) and over chunks of ``chunk`` segments, so that a few
    long segments do not widen every search. Yields the pairs in parts."""
    from scipy.spatial import cKDTree
    mid = 0.5 * (a0 + a1)
    half = 0.5 * np.hypot(*(a1 - a0).T)
    top = max(float(half.max()), 1e-300)
    c = np.maximum(np.floor(np.log2(np.maximum(half, 1e-300) / top)).astype(np.int64), -40)
    order = np.argsort(c, kind="stable")
    classes = np.split(order, np.flatnonzero(np.diff(c[order])) + 1)
    slack = 1e-9 * float(np.abs(mid).max() + top) + 1e-300
    trees = [cKDTree(mid[ib]) for ib in classes]
    for nb, ib in enumerate(classes):
        for ia in classes[:nb + 1]:
            radius = float(half[ia].max() + half[ib].max()) * (1 + 1e-9) + slack
            for start in range(0, len(ia), chunk):
                sub = ia[start:start + chunk]
                pairs = cKDTree(mid[sub]).sparse_distance_matrix(trees[nb], radius, output_type="ndarray")
                i, j = sub[pairs["i"]], ib[pairs["j"]]
                keep = (pairs["v"] <= (half[i] + half[j]) * (1 + 1e-9) + slack) & (i != j)
                if ia is ib:
                    keep &= i < j
                yield i[keep], j[keep]


def drop_steps(lines: StructureLines, steps: np.ndarray, splits: np.ndarray | None = None,
               links: tuple[np.ndarray, np.ndarray] | None = None) -> StructureLines:
    """``lines`` without the steps (index of a step's first vertex in ``coords``) and split
    at the vertices ``splits`` (inside vertices of their features): a feature is cut in parts
    there. Across a step left out the part before the gap in the flow ends nowhere
    (``to_line`` -1); at a split the two parts share the vertex and the one before it in the
    flow flows into the other (a split next to a step left out is not made). Features that
    flowed into a cut one flow into the part the flow enters it by. Which end that is, is the
    end a feature shares with its ``to_line`` (:func:`~.network.next_piece`: a valley's end is
    its ``to_line``'s start; a ridge piece written up from a saddle, which the flow on the
    turned terrain runs down, links by its lower end); a feature with no ``to_line`` flows
    the way it is written. ``links`` (u, w): the part ending at vertex u (a step left out
    after it, or u its feature's last vertex) flows into the part that begins at vertex w
    (one of ``splits``, or a feature's first vertex), unless that closes a loop."""
    return _linked_parts(lines, steps, splits, links)[0]


def _linked_parts(lines: StructureLines, steps: np.ndarray, splits: np.ndarray | None = None,
                  links: tuple[np.ndarray, np.ndarray] | None = None):
    """(:func:`drop_steps`, and with ``links`` (u, w): vertices where a part ends, a step
    left out after u, and the split vertex w whose part after it the part ending at u flows
    into (:func:`join_lines`); (len(u),) bool: the links that would close a loop, not made)."""
    steps = np.asarray(steps, dtype=np.int64)
    splits = np.zeros(0, dtype=np.int64) if splits is None else np.asarray(splits, dtype=np.int64)
    splits = splits[~np.isin(splits, steps) & ~np.isin(splits - 1, steps)]
    looped = np.zeros(0 if links is None else len(links[0]), dtype=bool)
    if len(steps) == 0 and len(splits) == 0 and len(looped) == 0:
        return lines, looped
    c, off, on_contour = lines.coords, lines.offsets, lines.on_contour
    first_copy = last_copy = np.arange(len(c))
    if len(splits):
        # each split vertex twice, the step of length 0 between its copies a gap to link over
        copies = np.ones(len(c), dtype=np.int64)
        copies[splits] = 2
        first_copy = np.cumsum(copies) - copies
        last_copy = first_copy + copies - 1
        c, on_contour = np.repeat(c, copies, axis=0), np.repeat(on_contour, copies)
        off = np.append(first_copy[off[:-1]], len(c))
        steps = first_copy[steps] + copies[steps] - 1
        splits = first_copy[splits]
    n = len(c)
    feature = np.repeat(np.arange(len(lines)), np.diff(off))
    # a new part begins at each feature's first vertex and after each gap
    begins = np.zeros(n, dtype=bool)
    begins[off[:-1]] = True
    begins[steps + 1] = True
    begins[splits + 1] = True
    part = np.cumsum(begins) - 1
    n_parts = int(part[-1]) + 1
    counts = np.bincount(part, minlength=n_parts)
    keep_part = counts >= 2
    first_part = part[off[:-1]]                     # each feature's first part
    last_part = part[off[1:] - 1]                   # ... and its last
    part_feature = feature[np.flatnonzero(begins)]
    # the ends that link each feature and its to_line: its end (else its start), and the
    # to_line's start (else its end), the ones that are the same point
    to = lines.to_line
    t = np.maximum(to, 0)
    own_end, their_start, written = flow_ends(c, off, to)
    # to_line: the part at the feature's linking end keeps the feature's; the others end at a gap
    linking = np.where(own_end, last_part, first_part)
    to_feature = np.where(np.arange(n_parts) == linking[part_feature], to[part_feature], -1)
    renum = np.cumsum(keep_part) - 1
    entered = np.where(their_start, first_part[t], last_part[t])      # the part of the to_line entered
    new_entered = np.where(keep_part[entered], renum[entered], -1)
    to_part = np.where(to_feature >= 0, new_entered[part_feature], -1)
    # across a split, the part before it in the flow into the one after
    after = part[splits + 1]
    along = written[part_feature[after]]
    up, down = np.where(along, after - 1, after), np.where(along, after, after - 1)
    to_part[up] = renum[down]
    if links is not None and len(links[0]):
        # a joined part ends at its vertex u and flows into the part its receiver begins at w
        # (a split vertex: its second copy; else a feature's first vertex); a join that would
        # close a loop is not made
        u, w = first_copy[links[0]], last_copy[links[1]]
        src, dst = part[u], part[w]
        ok = keep_part[src] & keep_part[dst]
        to_part[src[ok]] = renum[dst[ok]]
        kept = np.flatnonzero(keep_part)
        looped = ok & _endless(to_part[kept], renum[src])
        to_part[src[looped]] = -1
    keep_v = keep_part[part]
    new_off = np.concatenate([[0], np.cumsum(counts[keep_part])]).astype(np.int64)
    area = lines.area[part_feature][keep_part]
    return StructureLines(c[keep_v], new_off, to_part[keep_part], lines.order[part_feature][keep_part],
                          area, on_contour[keep_v]), looped


def _endless(to: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """(len(nodes),) bool: does the chain from each node along ``to`` (-1: its end) run into a
    loop (pointer doubling)?"""
    jump = to.copy()
    for _ in range(max(int(len(to)).bit_length(), 1) + 1):
        jump = np.where(jump >= 0, jump[np.maximum(jump, 0)], -1)
    return jump[nodes] >= 0


def flow_ends(coords: np.ndarray, offsets: np.ndarray, to_line: np.ndarray):
    """How each feature links to its ``to_line`` (:func:`drop_steps`): (by its end, else its
    start; into the to_line's start, else its end; does the flow run the way it is written:
    where it leaves by its end, or, with no to_line, where nothing enters it by its end),
    each (n,) bool."""
    t = np.maximum(to_line, 0)
    start, end = coords[offsets[:-1]], coords[offsets[1:] - 1]

    def same(a, b):
        return (a == b).all(axis=1)
    end_start, end_end = same(end, start[t]), same(end, end[t])
    start_start, start_end = same(start, start[t]), same(start, end[t])
    own_end = end_start | end_end | ~(start_start | start_end)
    their_start = np.where(own_end, end_start | ~end_end, start_start)
    has = np.flatnonzero(to_line >= 0)
    entered_end = np.zeros(len(to_line), dtype=bool)
    entered_end[to_line[has][~their_start[has]]] = True
    written = np.where(to_line >= 0, own_end, ~entered_end)
    return own_end, their_start, written
