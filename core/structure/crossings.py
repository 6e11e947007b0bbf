"""The structure lines' geometric tests (SPEC §18): a point's distance to the data's border,
the spills' crossing test against a band's contours, and the proper crossings of two sets of
segments (a valley across a ridge)."""
from __future__ import annotations

import numpy as np

from ..geometry import SegmentGrid


def border_distance(xy: np.ndarray, hull: np.ndarray, chunk: int = 1 << 16) -> np.ndarray:
    """(k,) distance of each point inside the convex polygon ``hull`` (either orientation) to
    its border: the least distance to the lines of its edges (inside a convex polygon the
    nearest point of the border is the foot on one of them). A point outside gets the least
    signed distance, negative. Whole-array, in chunks of ``chunk`` points."""
    h = np.asarray(hull, dtype=float).reshape(-1, 2)
    e = np.roll(h, -1, axis=0) - h
    length = np.hypot(*e.T)
    keep = length > 0
    h, e, length = h[keep], e[keep], length[keep]
    area2 = float(np.sum(h[:, 0] * np.roll(h[:, 1], -1) - np.roll(h[:, 0], -1) * h[:, 1]))
    inward = np.column_stack([-e[:, 1], e[:, 0]]) / length[:, None] * (1.0 if area2 > 0 else -1.0)
    offset = np.einsum("ij,ij->i", h, inward)
    out = np.empty(len(xy))
    for k in range(0, len(xy), chunk):
        p = xy[k:k + chunk]
        out[k:k + chunk] = (p @ inward.T - offset).min(axis=1)
    return out


def band_crossings(xy: np.ndarray, levels: np.ndarray, segments: np.ndarray, chunk: int = 1 << 18):
    """The crossing test of the spills (:func:`~.depressions.spill`): ``crosses(a, b)``, does
    the step from node a to its candidate b cross a contour segment of a's band's two levels
    (the rule of the flow's own steps, :mod:`.flow`)? A step between two nodes of a band that
    crossed another level's contour would cross one of the band's two first, so this is the
    test against every contour, at a cost that grows with the band's segments only, not with
    the number of levels. The band beyond the lowest level's valleys or the highest level's
    ridges has one level (its band vertices lie on its medial axis, also on the far side of
    its contour): its steps are tested against every contour whose segments' boxes meet
    theirs.

    The segments stay node ids, grouped by level; a call groups its queries by band and
    builds a :class:`~..geometry.SegmentGrid` of each band's two levels only while their
    queries are asked (of every contour: grids of ``chunk`` segments at a time), so no more
    than one band's grid is held at once (all bands' grids held together cost several times
    the flow graph itself).

    Parameters
    ----------
    xy : (n, 2) nodes; levels : (n, 2) the ordinals of each node's band's two levels (-1:
        none); segments : (s, 2) node ids of the contour segments, both ends on one level
    """
    if len(segments) == 0:
        return lambda a, b: np.zeros(len(a), dtype=bool)
    h = float(np.median(np.hypot(*(xy[segments[:, 1]] - xy[segments[:, 0]]).T)))
    seg_level = levels[segments[:, 0], 0]              # a contour vertex's own level
    by_level = segments[np.argsort(seg_level, kind="stable")]
    first = np.searchsorted(np.sort(seg_level), np.arange(int(seg_level.max()) + 2))

    def level_segments(k):
        return by_level[first[k]:first[k + 1]] if 0 <= k < len(first) - 1 else by_level[:0]

    def crosses(a, b):
        out = np.zeros(len(a), dtype=bool)
        if len(a) == 0:
            return out
        # a band by its two levels' ordinals (a band of one level: that level, and -1)
        lv = levels[a].astype(np.int64)
        key = lv.max(axis=1) * (len(first) + 1) + lv.min(axis=1) + 1
        order = np.argsort(key, kind="stable")
        cuts = np.flatnonzero(np.diff(key[order])) + 1
        for q in np.split(order, cuts):
            pair = lv[q[0]]
            qa, qb = xy[a[q]], xy[b[q]]
            lo, hi = np.minimum(qa, qb).min(axis=0), np.maximum(qa, qb).max(axis=0)
            if pair.min() >= 0:
                parts = [np.concatenate([level_segments(int(k)) for k in pair])]
            else:
                # every contour, but only its segments whose boxes meet the queries' box, a
                # grid of at most ``chunk`` segments at a time
                sa, sb = xy[by_level[:, 0]], xy[by_level[:, 1]]
                near = np.flatnonzero(np.all((np.minimum(sa, sb) <= hi) & (np.maximum(sa, sb) >= lo), axis=1))
                del sa, sb
                parts = [by_level[near[k:k + chunk]] for k in range(0, len(near), chunk)]
            hit = np.zeros(len(q), dtype=bool)
            for seg in parts:
                if len(seg) and not hit.all():
                    open_ = np.flatnonzero(~hit)
                    grid = SegmentGrid(xy[seg[:, 0]], xy[seg[:, 1]], h, bounds=(lo, hi))
                    hit[open_] = grid.crosses(qa[open_], qb[open_])
            out[q] = hit
        return out
    return crosses


def proper_crossings(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray, chunk: int = 1 << 15):
    """Pairs (i, j) of segments a0-a1 and b0-b1 (2D) that cross properly: each one's ends
    strictly on both sides of the other (segments that meet at a shared vertex do not).
    Candidate pairs (midpoints nearer than their half lengths together) are gathered over
    chunks of ``chunk`` segments of a, so the pairs near one another are never all held."""
    from scipy.spatial import cKDTree
    if len(a0) == 0 or len(b0) == 0:
        z = np.zeros(0, dtype=np.int64)
        return z, z
    ma, mb = 0.5 * (a0 + a1), 0.5 * (b0 + b1)
    ha, hb = 0.5 * np.hypot(*(a1 - a0).T), 0.5 * np.hypot(*(b1 - b0).T)
    tree_b = cKDTree(mb)
    radius = float(ha.max() + hb.max())
    found_i, found_j = [np.zeros(0, dtype=np.int64)], [np.zeros(0, dtype=np.int64)]
    for start in range(0, len(a0), chunk):
        pairs = cKDTree(ma[start:start + chunk]).sparse_distance_matrix(tree_b, radius, output_type="ndarray")
        i, j = pairs["i"].astype(np.int64) + start, pairs["j"].astype(np.int64)
        keep = pairs["v"] <= ha[i] + hb[j]
        del pairs
        i, j = i[keep], j[keep]
        d = a1[i] - a0[i]
        e = b1[j] - b0[j]
        o1 = d[:, 0] * (b0[j, 1] - a0[i, 1]) - d[:, 1] * (b0[j, 0] - a0[i, 0])
        o2 = d[:, 0] * (b1[j, 1] - a0[i, 1]) - d[:, 1] * (b1[j, 0] - a0[i, 0])
        o3 = e[:, 0] * (a0[i, 1] - b0[j, 1]) - e[:, 1] * (a0[i, 0] - b0[j, 0])
        o4 = e[:, 0] * (a1[i, 1] - b0[j, 1]) - e[:, 1] * (a1[i, 0] - b0[j, 0])
        hit = (o1 * o2 < 0) & (o3 * o4 < 0)
        found_i.append(i[hit])
        found_j.append(j[hit])
    return np.concatenate(found_i), np.concatenate(found_j)
