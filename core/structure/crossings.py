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


def band_crossings(xy: np.ndarray, levels: np.ndarray, segments: np.ndarray):
    """The crossing test of the spills (:func:`~.depressions.spill`): ``crosses(a, b)``, does
    the step from node a to its candidate b cross a contour segment of a's band's two levels
    (the rule of the flow's own steps, :mod:`.flow`)? A step between two nodes of a band that
    crossed another level's contour would cross one of the band's two first, so this is the
    test against every contour, at a cost that grows with the band's segments only, not with
    the number of levels. The band beyond the lowest level's valleys or the highest level's
    ridges has one level (its band vertices lie on its medial axis, also on the far side of
    its contour): its steps are tested against every contour.

    Each band's segments (its two levels') lie in a tile of their own, the tiles side by
    side, apart by more than the data's extent: one :class:`~..geometry.SegmentGrid` holds
    them all, a cell holds the pieces of one band only, and a query is asked once, in the
    tile of its band.

    Parameters
    ----------
    xy : (n, 2) nodes; levels : (n, 2) the ordinals of each node's band's two levels (-1:
        none); segments : (s, 2) node ids of the contour segments, both ends on one level
    """
    if len(segments) == 0:
        return lambda a, b: np.zeros(len(a), dtype=bool)
    h = float(np.median(np.hypot(*(xy[segments[:, 1]] - xy[segments[:, 0]]).T)))
    local = xy - xy.min(axis=0)
    width = float(np.max(local.max(axis=0))) + 4.0 * h + 1.0
    # band k lies between levels k - 1 and k (k = 1 .. n_levels - 1): tile k - 1
    n_bands = max(int(levels.max()), 1)
    cols = int(np.ceil(np.sqrt(n_bands)))
    tile = np.column_stack([np.arange(n_bands) % cols, np.arange(n_bands) // cols]) * width
    seg_level = levels[segments[:, 0], 0]              # a contour vertex's own level
    sa, sb, band = [], [], []
    for above in (0, 1):                               # level j in band j and in band j + 1
        k = seg_level + above
        keep = (k >= 1) & (k <= n_bands)
        sa.append(segments[keep, 0])
        sb.append(segments[keep, 1])
        band.append(k[keep])
    sa_, sb_, band_ = np.concatenate(sa), np.concatenate(sb), np.concatenate(band) - 1
    grid = SegmentGrid(local[sa_] + tile[band_], local[sb_] + tile[band_], h,
                       bounds=(np.zeros(2), np.full(2, cols * width)))
    every: list[SegmentGrid] = []                      # the grid of every contour, when needed

    def crosses(a, b):
        out = np.zeros(len(a), dtype=bool)
        two = levels[a, 1] >= 0
        q = np.flatnonzero(two)
        if len(q):
            t = tile[levels[a[q]].max(axis=1) - 1]
            out[q] = grid.crosses(local[a[q]] + t, local[b[q]] + t)
        q = np.flatnonzero(~two)
        if len(q):
            if not every:
                every.append(SegmentGrid(xy[segments[:, 0]], xy[segments[:, 1]], h,
                                         bounds=(xy.min(axis=0), xy.max(axis=0))))
            out[q] = every[0].crosses(xy[a[q]], xy[b[q]])
        return out
    return crosses


def proper_crossings(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray):
    """Pairs (i, j) of segments a0-a1 and b0-b1 (2D) that cross properly: each one's ends
    strictly on both sides of the other (segments that meet at a shared vertex do not)."""
    from scipy.spatial import cKDTree
    if len(a0) == 0 or len(b0) == 0:
        z = np.zeros(0, dtype=np.int64)
        return z, z
    # candidate pairs: segments whose midpoints are nearer than their half lengths together
    ma, mb = 0.5 * (a0 + a1), 0.5 * (b0 + b1)
    ha, hb = 0.5 * np.hypot(*(a1 - a0).T), 0.5 * np.hypot(*(b1 - b0).T)
    pairs = cKDTree(ma).sparse_distance_matrix(cKDTree(mb), float(ha.max() + hb.max()), output_type="ndarray")
    i, j = pairs["i"].astype(np.int64), pairs["j"].astype(np.int64)
    keep = pairs["v"] <= ha[i] + hb[j]
    i, j = i[keep], j[keep]
    d = a1[i] - a0[i]
    e = b1[j] - b0[j]
    o1 = d[:, 0] * (b0[j, 1] - a0[i, 1]) - d[:, 1] * (b0[j, 0] - a0[i, 0])
    o2 = d[:, 0] * (b1[j, 1] - a0[i, 1]) - d[:, 1] * (b1[j, 0] - a0[i, 0])
    o3 = e[:, 0] * (a0[i, 1] - b0[j, 1]) - e[:, 1] * (a0[i, 0] - b0[j, 0])
    o4 = e[:, 0] * (a1[i, 1] - b0[j, 1]) - e[:, 1] * (a1[i, 0] - b0[j, 0])
    hit = (o1 * o2 < 0) & (o3 * o4 < 0)
    return i[hit], j[hit]
