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


#: the cells of the spills' segment index are this many median contour segments a side
INDEX_CELL = 8.0
#: a segment whose box touches more index cells than this is given to every query of its level
LONG_CELLS = 64


def band_crossings(xy: np.ndarray, levels: np.ndarray, segments: np.ndarray):
    """The crossing test of the spills (:func:`~.depressions.spill`): ``crosses(a, b)``, does
    the step from node a to its candidate b cross a contour segment of a's band's two levels
    (the rule of the flow's own steps, :mod:`.flow`)? A step between two nodes of a band that
    crossed another level's contour would cross one of the band's two first, so this is the
    test against every contour, at a cost that grows with the band's segments only, not with
    the number of levels. The band beyond the lowest level's valleys or the highest level's
    ridges has one level (its band vertices lie on its medial axis, also on the far side of
    its contour): its steps are tested against every contour.

    The segments stay node ids, indexed by level and by the cells (:data:`INDEX_CELL`
    median segments a side) their boxes touch: a few ids per segment. A call groups its
    queries by band and builds a :class:`~..geometry.SegmentGrid` of the band's segments in
    the cells the queries' boxes touch only, while its queries are asked: no grid of every
    segment is held (the bands' grids together cost several times the flow graph), and a
    round of a few queries costs a few cells, not a band.

    Parameters
    ----------
    xy : (n, 2) nodes; levels : (n, 2) the ordinals of each node's band's two levels (-1:
        none); segments : (s, 2) node ids of the contour segments, both ends on one level
    """
    if len(segments) == 0:
        return lambda a, b: np.zeros(len(a), dtype=bool)
    sa, sb = xy[segments[:, 0]], xy[segments[:, 1]]
    h = float(np.median(np.hypot(*(sb - sa).T)))
    # at most 2e6 cells a side, so that (level, cell) keys stay within int64
    cell = max(INDEX_CELL * h, float(np.ptp(xy, axis=0).max()) / 2e6, 1e-300)
    origin = xy.min(axis=0)
    lo = np.floor((np.minimum(sa, sb) - origin) / cell).astype(np.int64)
    hi = np.floor((np.maximum(sa, sb) - origin) / cell).astype(np.int64)
    del sa, sb
    nx, ny = (np.floor((xy.max(axis=0) - origin) / cell).astype(np.int64) + 3).tolist()
    n_levels = int(levels[:, 0].max()) + 1
    seg_level = levels[segments[:, 0], 0].astype(np.int64)
    # (level, cell) entries of every segment: one per cell its box touches; a segment over more
    # than LONG_CELLS cells (far longer than the median) is kept apart and given to every query
    # of its level instead
    span = (hi - lo + 1)
    count = span[:, 0].astype(float) * span[:, 1]
    long = count > LONG_CELLS
    long_ids, long_level = np.flatnonzero(long), seg_level[long]
    count = np.where(long, 0, count).astype(np.int64)
    seg = np.repeat(np.arange(len(segments), dtype=np.int64), count)
    k = np.arange(len(seg)) - np.repeat(np.cumsum(count) - count, count)
    cx = lo[seg, 0] + k // span[seg, 1]
    cy = lo[seg, 1] + k % span[seg, 1]
    del lo, hi, span, count, k
    ncell = nx * ny                   # (a query's cells, within a cell of the nodes, stay inside)
    key = seg_level[seg] * ncell + cx * ny + cy
    del cx, cy
    order = np.argsort(key, kind="stable")
    key, entry = key[order], seg[order].astype(np.int32 if len(segments) < 2 ** 31 else np.int64)
    del order, seg

    def near(levels_of_band, qa, qb):
        """Ids of the segments of these levels in the cells the queries' boxes touch."""
        margin = 0.5 * h + 1e-6 * np.hypot(*(qb - qa).T)[:, None]
        c0 = np.floor((np.minimum(qa, qb) - margin - origin) / cell).astype(np.int64)
        c1 = np.floor((np.maximum(qa, qb) + margin - origin) / cell).astype(np.int64)
        c0, c1 = np.maximum(c0, 0), np.maximum(c1, 0)
        levels_of_band = np.asarray(levels_of_band, dtype=np.int64)
        extra = long_ids[np.isin(long_level, levels_of_band)]
        n = (c1[:, 0] - c0[:, 0] + 1).astype(float) * (c1[:, 1] - c0[:, 1] + 1)
        if n.sum() > 4 * len(entry) + 65536:
            # boxes over more cells than the index holds entries (steps far longer than the
            # segments): every segment of these levels
            return np.union1d(entry[np.isin(key // ncell, levels_of_band)], extra)
        n = n.astype(np.int64)
        q = np.repeat(np.arange(len(qa)), n)
        k = np.arange(len(q)) - np.repeat(np.cumsum(n) - n, n)
        w = c1[q, 1] - c0[q, 1] + 1
        cells = np.unique((c0[q, 0] + k // w) * ny + c0[q, 1] + k % w)
        keys = (levels_of_band[:, None] * ncell + cells[None, :]).ravel()
        first, last = np.searchsorted(key, keys), np.searchsorted(key, keys, side="right")
        m = last - first
        at = np.repeat(first - (np.cumsum(m) - m), m) + np.arange(int(m.sum()))
        return np.union1d(entry[at], extra)

    def crosses(a, b):
        out = np.zeros(len(a), dtype=bool)
        if len(a) == 0:
            return out
        # a band by its two levels' ordinals (a band of one level: that level, and -1)
        lv = levels[a].astype(np.int64)
        band = lv.max(axis=1) * (n_levels + 1) + lv.min(axis=1) + 1
        order = np.argsort(band, kind="stable")
        for q in np.split(order, np.flatnonzero(np.diff(band[order])) + 1):
            pair = lv[q[0]]
            qa, qb = xy[a[q]], xy[b[q]]
            ids = near(pair if pair.min() >= 0 else np.arange(n_levels), qa, qb)
            if len(ids):
                grid = SegmentGrid(xy[segments[ids, 0]], xy[segments[ids, 1]], h,
                                   bounds=(np.minimum(qa, qb).min(axis=0), np.maximum(qa, qb).max(axis=0)))
                out[q] = grid.crosses(qa, qb)
        return out
    return crosses


def proper_crossings(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray, chunk: int = 1 << 15):
    """Pairs (i, j) of segments a0-a1 and b0-b1 (2D) that cross properly: each one's ends
    strictly on both sides of the other (segments that meet at a shared vertex do not).
    Candidate pairs: segments whose midpoints are nearer than their half lengths together,
    gathered per class of lengths (a factor 2 apart) of both sides and over chunks of
    ``chunk`` segments of a, so that a few long segments do not widen every search and the
    pairs near one another are never all held."""
    from scipy.spatial import cKDTree
    z = np.zeros(0, dtype=np.int64)
    if len(a0) == 0 or len(b0) == 0:
        return z, z
    ma, mb = 0.5 * (a0 + a1), 0.5 * (b0 + b1)
    ha, hb = 0.5 * np.hypot(*(a1 - a0).T), 0.5 * np.hypot(*(b1 - b0).T)

    def classes(half):
        c = np.floor(np.log2(np.maximum(half, 1e-300) / max(float(half.max()), 1e-300))).astype(np.int64)
        c = np.maximum(c, -40)                      # (the shortest together in one class)
        order = np.argsort(c, kind="stable")
        return np.split(order, np.flatnonzero(np.diff(c[order])) + 1)
    found_i, found_j = [z], [z]
    for jb in classes(hb):
        tree_b = cKDTree(mb[jb])
        for ia in classes(ha):
            radius = float(ha[ia].max() + hb[jb].max())
            for start in range(0, len(ia), chunk):
                sub = ia[start:start + chunk]
                pairs = cKDTree(ma[sub]).sparse_distance_matrix(tree_b, radius, output_type="ndarray")
                i, j = sub[pairs["i"]], jb[pairs["j"]]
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
                found_i.append(i[hit].astype(np.int64))
                found_j.append(j[hit].astype(np.int64))
    return np.concatenate(found_i), np.concatenate(found_j)
