"""Valleys that flow on across a gap (SPEC §18).

Where :func:`~.separate.separate` cuts a valley where a ridge crosses it, the valley's part
above the gap ends nowhere: its flow stops in the middle of the terrain, and the valley
network falls apart into more pieces than the terrain has. :func:`flow_on` lets each such
part flow on by one straight step to the nearest vertex of another valley below its end
that it reaches without crossing or touching a contour or another structure line: it joins
that valley there, a confluence, and the valley is split at the point, its part above
flowing into its part below as before. :func:`ridges_flow_on` does the same for the ridges on
the terrain turned upside down: a ridge's part below a gap climbs on by one straight step to
the nearest higher vertex of another ridge it reaches.
"""
from __future__ import annotations

import numpy as np

from ..geometry import ON_LINE, crosses_segments, segments_meet
from .lines import StructureLines
from .separate import drop_steps, flow_ends, near_pairs, steps_of

#: the nearest vertices of other valleys tried for each gap end, per round
CANDIDATES = 16
#: rounds: the steps made in one round are obstacles to the next round's
ROUNDS = 3
#: :func:`_touching` searches the segments near this many points at a time
TOUCH_CHUNK = 1 << 14


def gap_ends(valleys: StructureLines, outlets: np.ndarray) -> np.ndarray:
    """The valleys that end at a gap: ``to_line`` -1 and an end (their last vertex, the
    flow's way as written) that is none of ``outlets`` (m, 2), the ends of the valleys
    that ended nowhere before the cuts (an outlet at the data's border, a pit)."""
    if len(valleys) == 0:
        return np.zeros(0, dtype=np.int64)
    roots = np.flatnonzero(valleys.to_line < 0)
    end = valleys.coords[valleys.offsets[roots + 1] - 1, :2]
    if len(outlets) == 0:
        return roots
    outlets = np.asarray(outlets, dtype=float)
    known = outlets[:, 0] + 1j * outlets[:, 1]
    return roots[~np.isin(end[:, 0] + 1j * end[:, 1], known)]


def root_ends(lines: StructureLines) -> np.ndarray:
    """(m, 2) the points where the flow leaves the features that flow into nothing
    (``to_line`` -1): the last vertex of one that flows the way it is written, else its first
    (:func:`~.separate.flow_ends`; a ridge rising to a summit, a summit's spill down to the
    border, written up from it)."""
    roots = np.flatnonzero(lines.to_line < 0)
    if len(roots) == 0:
        return np.zeros((0, 2))
    written = flow_ends(lines.coords, lines.offsets, lines.to_line)[2][roots]
    at = np.where(written, lines.offsets[roots + 1] - 1, lines.offsets[roots])
    return lines.coords[at, :2]


def ridges_flow_on(ridges: StructureLines, valleys: StructureLines, ends: np.ndarray,
                   contour_a: np.ndarray, contour_b: np.ndarray, reach: float) -> StructureLines:
    """``ridges`` with each part that the flow on the turned terrain leaves at a gap flowing
    on: :func:`flow_on` with heights negated and the valleys as the other network. A part
    below a gap (a ridge is written up toward its summit) climbs by a straight step to the
    nearest inside vertex of another ridge higher than its end, no farther than ``reach``,
    crossing and touching no contour segment, valley, ridge or other such step; it flows into
    that ridge's part above the vertex, and Z stays monotone (rising along every ridge).
    ``ends``: :func:`root_ends` of the ridges before the cuts. Only parts that flow the way
    they are written, up to their last vertex, and do not begin at one of ``ends`` flow on
    (:func:`~.separate.flow_ends`: a summit's spill, written up from its saddle, flows down,
    and its part above a gap ends at its first vertex; a part holding the end a spill ran down
    to flows there still), and only into ridges that flow the way they are written."""
    def turned(lines):
        c = lines.coords.copy()
        c[:, 2] = -c[:, 2]
        return StructureLines(c, lines.offsets, lines.to_line, lines.order, lines.area, lines.on_contour)
    if len(ridges) == 0:
        return ridges
    flowing = flow_ends(ridges.coords, ridges.offsets, ridges.to_line)[2]
    if len(ends):
        start = ridges.coords[ridges.offsets[:-1], :2]
        known = np.asarray(ends, dtype=float)
        begins_at_end = np.isin(start[:, 0] + 1j * start[:, 1], known[:, 0] + 1j * known[:, 1])
        roots = ridges.to_line < 0
        flowing = flowing & ~(roots & begins_at_end)
    return turned(flow_on(turned(ridges), valleys, ends, contour_a, contour_b, reach, flowing))


def flow_on(valleys: StructureLines, ridges: StructureLines, outlets: np.ndarray,
            contour_a: np.ndarray, contour_b: np.ndarray, reach: float,
            flowing: np.ndarray | None = None) -> StructureLines:
    """``valleys`` with each part that ends at a gap (:func:`gap_ends`) flowing on by a
    straight step to the nearest inside vertex of another valley lower than its end, no
    farther than ``reach``, that the step reaches crossing no contour segment
    ``contour_a``-``contour_b`` and no step of a valley, a ridge or another such step, and
    touching none of them but at its two ends (:func:`~..geometry.segments_meet`). The step
    is appended to the part (its end now that vertex), the other valley is split there (at
    an inside vertex) and the part flows into its piece below the vertex (:func:`~.separate.drop_steps`). Z stays
    monotone (the vertex is lower than the end) and ``to_line`` a tree (nothing lower than
    a valley's end is upstream of it). Steps are chosen nearest first, in :data:`ROUNDS`
    rounds of the :data:`CANDIDATES` nearest vertices each; of two chosen steps that meet,
    the longer waits for the next round (where the shorter is an obstacle). ``flowing``
    (n,) bool: the features that flow the way they are written (None: all), the only ones
    that flow on or are flowed into."""
    from scipy.spatial import cKDTree
    roots = gap_ends(valleys, outlets)
    c, off = valleys.coords, valleys.offsets
    if flowing is not None:
        roots = roots[flowing[roots]]
    if len(roots) == 0 or len(c) == 0:
        return valleys
    # the obstacles: every step of the valleys and the ridges, and the contour segments
    sv, _ = steps_of(c[:, :2], off)
    sr, _ = steps_of(ridges.coords[:, :2], ridges.offsets)
    # (the lines' steps apart too: views into the obstacles would hold them through every
    # round, when each round's steps make them anew)
    lines_a = np.concatenate([c[sv, :2], ridges.coords[sr, :2]])
    lines_b = np.concatenate([c[sv + 1, :2], ridges.coords[sr + 1, :2]])
    # (with room for a step on of every part: the rounds' steps are written after them, not
    # concatenated, which held the obstacles twice)
    n_contour, filled = len(contour_a), len(contour_a) + len(lines_a)
    ob_a, ob_b = np.empty((filled + len(roots), 2)), np.empty((filled + len(roots), 2))
    ob_a[:n_contour], ob_a[n_contour:filled] = contour_a, lines_a
    ob_b[:n_contour], ob_b[n_contour:filled] = contour_b, lines_b
    # the vertices flowed into: every vertex but a feature's last (a first one where no ridge
    # passes, there the part flows into the feature itself)
    last = np.zeros(len(c), dtype=bool)
    last[off[1:] - 1] = True
    first = np.flatnonzero(~last & np.isin(np.arange(len(c)), off[:-1]))
    on_ridge = _touching(c[first], np.searchsorted(off, first, side="right") - 1, ridges.coords[sr, :2],
                         ridges.coords[sr + 1, :2], np.full(len(sr), -1, dtype=np.int64), off)
    last[first[on_ridge]] = True
    if flowing is not None:
        last |= ~np.repeat(flowing, np.diff(off))
    cand = np.flatnonzero(~last)
    if len(cand) == 0:
        return valleys
    tree = cKDTree(c[cand, :2])
    end_v = off[roots + 1] - 1
    ends = c[end_v]
    # a part that ends on another line (where a line crossed it at a vertex of both) would
    # cross that line there by a step on: it flows on from its vertex before instead, its
    # last step replaced by the step on (where it has one to spare and that vertex is free)
    own = np.concatenate([sv, np.full(len(sr), -1, dtype=np.int64)])
    on_line = _touching(ends, roots, lines_a, lines_b, own, off)
    back = on_line & (end_v - off[roots] >= 2)
    start_v = np.where(back, end_v - 1, end_v)
    free = ~on_line
    free[back] = ~_touching(c[start_v[back]], roots[back], lines_a, lines_b, own, off)
    del lines_a, lines_b, own
    roots, end_v, start_v, back = roots[free], end_v[free], start_v[free], back[free]
    if len(roots) == 0:
        return valleys
    ends = c[start_v]
    target = np.full(len(roots), -1, dtype=np.int64)
    for _ in range(ROUNDS):
        todo = np.flatnonzero(target < 0)
        if len(todo) == 0:
            break
        k = min(CANDIDATES, len(cand))
        dist, idx = tree.query(ends[todo, :2], k=k, distance_upper_bound=reach)
        dist, idx = dist.reshape(len(todo), k), idx.reshape(len(todo), k)
        valid = np.isfinite(dist) & (dist > 0)
        v = cand[np.minimum(idx, len(cand) - 1)]
        valid &= c[v, 2] < ends[todo, 2][:, None]
        row, col = np.nonzero(valid)
        a, b = ends[todo[row], :2], c[v[row, col], :2]
        free = ~crosses_segments(a, b, ob_a[:filled], ob_b[:filled])
        # the nearest free candidate of each part (the rows are in order of distance)
        row, col, free_v = row[free], col[free], v[row[free], col[free]]
        first = np.ones(len(row), dtype=bool)
        first[1:] = row[1:] != row[:-1]
        pick, pick_v = todo[row[first]], free_v[first]
        if len(pick) == 0:
            break
        # chosen steps that meet one another: the shorter is made, the longer waits
        a, b = ends[pick, :2], c[pick_v, :2]
        length = np.hypot(*(b - a).T)
        made = np.ones(len(pick), dtype=bool)
        for i, j in near_pairs(a, b):
            meet = segments_meet(a[i], b[i], a[j], b[j]) | segments_meet(a[j], b[j], a[i], b[i])
            longer = np.where(length[i] > length[j], i, j)
            made[longer[meet]] = False
        target[pick[made]] = pick_v[made]
        m = int(made.sum())
        ob_a[filled:filled + m], ob_b[filled:filled + m] = a[made], b[made]
        filled += m
    joined = np.flatnonzero(target >= 0)
    if len(joined) == 0:
        return valleys
    # each joined part gains the target as its new last vertex, after its end (or in place
    # of its end, where it flows on from its vertex before)
    c, on = c.copy(), valleys.on_contour.copy()
    rep = joined[back[joined]]
    c[end_v[rep]], on[end_v[rep]] = c[target[rep]], on[target[rep]]
    grow = joined[~back[joined]]
    after, t = end_v[grow], target[grow]
    order = np.argsort(after, kind="stable")
    after, t = after[order], t[order]
    moved = np.arange(len(c)) + np.searchsorted(after, np.arange(len(c)), side="left")
    added = after + 1 + np.arange(len(after))
    new = np.empty((len(c) + len(after), 3))
    new[moved], new[added] = c, c[t]
    new_on = np.zeros(len(new), dtype=bool)
    new_on[moved], new_on[added] = on, on[t]
    offsets = np.append(moved[off[:-1]], len(new)).astype(np.int64)
    grown = StructureLines(new, offsets, valleys.to_line, valleys.order, valleys.area, new_on)
    ends_at = np.concatenate([added, moved[end_v[rep]]])
    into = moved[np.concatenate([t, target[rep]])]
    inner = ~np.isin(into, offsets[:-1])
    return drop_steps(grown, np.zeros(0, dtype=np.int64), np.unique(into[inner]), (ends_at, into))


def _touching(points, roots, sa, sb, step_first, offsets, chunk: int = TOUCH_CHUNK) -> np.ndarray:
    """(len(points),) bool: does each point, of the part ``roots``, lie on one of the
    segments sa-sb (within :data:`~..geometry.ON_LINE` of its length) that is not a step of
    that part (``step_first``: each segment's first vertex among the valleys' vertices, -1
    for a ridge's)?

    Candidate pairs: the segments whose midpoint is within the longest one's half length of
    the point, found per class of lengths (a factor 2 apart) with the class's own reach, and
    over chunks of ``chunk`` points, so that a few long segments do not widen every search
    (the pairs of every point and every segment that near were as many as the points times
    the segments' density, and grew as its square with finer contours). A point on a
    segment is within its half length and the tolerance of its midpoint, so the points found
    on a segment are those of one search with the longest half length."""
    from scipy.spatial import cKDTree
    out = np.zeros(len(points), dtype=bool)
    if len(sa) == 0 or len(points) == 0:
        return out
    mid, half = 0.5 * (sa + sb), 0.5 * np.hypot(*(sb - sa).T)
    top = float(half.max())
    reach = top * (1 + 1e-9) + 1e-9                  # (the one search's)
    c = np.maximum(np.floor(np.log2(np.maximum(half, 1e-300) / max(top, 1e-300))).astype(np.int64), -40)
    order = np.argsort(c, kind="stable")
    classes = np.split(order, np.flatnonzero(np.diff(c[order])) + 1)
    del c, order
    slack = 1e-9 * float(np.abs(mid).max() + top) + 1e-9
    xy = points[:, :2]
    for ib in classes:
        radius = min(reach, float(half[ib].max()) * (1 + 8 * ON_LINE) + slack)
        tree = cKDTree(mid[ib])
        for start in range(0, len(points), chunk):
            pairs = cKDTree(xy[start:start + chunk]).sparse_distance_matrix(tree, radius, output_type="ndarray")
            i, j = pairs["i"] + start, ib[pairs["j"]]
            del pairs
            own = (step_first[j] >= offsets[roots[i]]) & (step_first[j] < offsets[roots[i] + 1])
            i, j = i[~own], j[~own]
            d = sb[j] - sa[j]
            dd = (d * d).sum(axis=1)
            p = xy[i] - sa[j]
            t = np.clip((p * d).sum(axis=1) / np.maximum(dd, 1e-300), 0.0, 1.0)
            gap = p - t[:, None] * d
            out[i[(gap * gap).sum(axis=1) <= (ON_LINE ** 2) * np.maximum(dd, 1e-300)]] = True
    return out
