"""The structure lines' geometric tests (SPEC §18): a point's distance to the data's border,
the spills' crossing test against a band's contours, and the proper crossings of two sets of
segments (a valley across a ridge)."""
from __future__ import annotations

import numpy as np

from ..geometry import ON_LINE, SegmentGrid, ranges, segments_meet

#: :func:`border_distance` takes points in chunks of about this many (point, edge) pairs
BORDER_PAIRS = 1 << 18


def border_distance(xy: np.ndarray, hull: np.ndarray, chunk: int | None = None) -> np.ndarray:
    """(k,) distance of each point inside the convex polygon ``hull`` (either orientation) to
    its border: the least distance to the lines of its edges (inside a convex polygon the
    nearest point of the border is the foot on one of them). A point outside gets the least
    signed distance, negative. Whole-array, in chunks of ``chunk`` points (None: about
    :data:`BORDER_PAIRS` point-edge pairs a chunk)."""
    h = np.asarray(hull, dtype=float).reshape(-1, 2)
    e = np.roll(h, -1, axis=0) - h
    length = np.hypot(*e.T)
    keep = length > 0
    h, e, length = h[keep], e[keep], length[keep]
    area2 = float(np.sum(h[:, 0] * np.roll(h[:, 1], -1) - np.roll(h[:, 0], -1) * h[:, 1]))
    inward = np.column_stack([-e[:, 1], e[:, 0]]) / length[:, None] * (1.0 if area2 > 0 else -1.0)
    offset = np.einsum("ij,ij->i", h, inward)
    if chunk is None:
        chunk = max(256, BORDER_PAIRS // max(len(h), 1))
    out = np.empty(len(xy))
    for k in range(0, len(xy), chunk):
        p = xy[k:k + chunk]
        out[k:k + chunk] = (p @ inward.T - offset).min(axis=1)
    return out


#: the cells of the spills' segment index are this many median contour segments a side
INDEX_CELL = 8.0
#: a segment whose box touches more index cells than this is given to every query of its
#: level; a step longer than this many cells is tested on a grid of its band's segments
LONG_CELLS = 64
#: the spills' crossing test takes this many steps at a time ...
QUERIES = 1 << 15
#: ... and tests about this many candidate pairs of a step and a segment at a time
PAIRS = 1 << 16
#: the index of the segments is made for this many segments at a time
SEGMENTS = 1 << 16


def band_crossings(xy: np.ndarray, levels: np.ndarray, segments: np.ndarray):
    """The crossing test of the spills (:func:`~.depressions.spill`): ``crosses(a, b)``, does
    the step from node a to its candidate b cross a contour segment of a's band's two levels
    (the rule of the flow's own steps, :mod:`.flow`)? A step between two nodes of a band that
    crossed another level's contour would cross one of the band's two first, so this is the
    test against every contour, at a cost that grows with the band's segments only, not with
    the number of levels. The band beyond the lowest level's valleys or the highest level's
    ridges has one level (its band vertices lie on its medial axis, also on the far side of
    its contour): its steps are tested against every contour.

    The segments stay node ids, indexed by the cells (:data:`INDEX_CELL` median segments a
    side) their boxes touch and by level within a cell: a few ids per segment. A call cuts
    its steps into pieces no longer than a cell and looks up, for every piece, the entries
    of its band's two levels in the cells its box touches (one range of the index per cell
    and level); the segments whose box meets the piece's are given the exact test
    (:func:`~..geometry.segments_meet`, that of :meth:`~..geometry.SegmentGrid.crosses`)
    with the whole step, in waves from the step's ends, all steps of a call at once. No
    grid of the segments is held, and a round of a few steps costs a few look-ups. A step
    of the band of one level is tested so against its own level; those that cross nothing
    there, and the steps longer than :data:`LONG_CELLS` cells, on a
    :class:`~..geometry.SegmentGrid` of their band's segments (of the one-level band: of
    every level) in the cells their boxes touch.

    Parameters
    ----------
    xy : (n, 2) nodes; levels : (n, 2) the ordinals of each node's band's two levels (-1:
        none); segments : (s, 2) node ids of the contour segments, both ends on one level
    """
    if len(segments) == 0:
        return lambda a, b: np.zeros(len(a), dtype=bool)
    parts = range(0, len(segments), SEGMENTS)
    h = float(np.median(np.concatenate([np.hypot(*(xy[segments[s:s + SEGMENTS, 1]] - xy[segments[s:s + SEGMENTS, 0]]).T)
                                        for s in parts])))
    n_levels = int(levels.max()) + 1
    # cells at most 2e6 a side, and fewer when the levels are many, so that (cell, level)
    # keys stay within int64
    side = min(2e6, float(np.sqrt(4e18 / n_levels)))
    cell = max(INDEX_CELL * h, float(np.ptp(xy, axis=0).max()) / side, 1e-300)
    origin = xy.min(axis=0)
    nx, ny = (np.floor((xy.max(axis=0) - origin) / cell).astype(np.int64) + 3).tolist()
    seg_level = levels[segments[:, 0], 0].astype(np.int64)
    # (cell, level) entries of every segment: one per cell its box touches; a segment over more
    # than LONG_CELLS cells (far longer than the median) is kept apart and given to every query
    # of its level instead. Made for SEGMENTS segments at a time: only the entries are held
    long = np.zeros(len(segments), dtype=bool)
    keys, entries = [], []
    ids = np.int32 if len(segments) < 2 ** 31 else np.int64
    for s in parts:
        sa, sb = xy[segments[s:s + SEGMENTS, 0]], xy[segments[s:s + SEGMENTS, 1]]
        lo = np.floor((np.minimum(sa, sb) - origin) / cell).astype(np.int64)
        hi = np.floor((np.maximum(sa, sb) - origin) / cell).astype(np.int64)
        del sa, sb
        span = (hi - lo + 1)
        count = span[:, 0].astype(float) * span[:, 1]
        long[s:s + len(count)] = count > LONG_CELLS
        count = np.where(long[s:s + len(count)], 0, count).astype(np.int64)
        seg = np.repeat(np.arange(len(count), dtype=np.int64), count)
        k = np.arange(len(seg)) - np.repeat(np.cumsum(count) - count, count)
        cx = lo[seg, 0] + k // span[seg, 1]
        cy = lo[seg, 1] + k % span[seg, 1]
        del lo, hi, span, count, k
        seg += s
        keys.append((cx * ny + cy) * n_levels + seg_level[seg])
        entries.append(seg.astype(ids))
        del cx, cy, seg
    long_ids, long_level = np.flatnonzero(long), seg_level[long]
    del long, seg_level
    by_level = np.argsort(long_level, kind="stable")
    long_ids, long_level = long_ids[by_level], long_level[by_level]
    key, entry = np.concatenate(keys), np.concatenate(entries)
    del keys, entries
    order = np.argsort(key, kind="stable")
    key, entry = key[order], entry[order]
    del order
    # (boxes widened by more than the exact test's on-line tolerance and the pieces' rounding)
    tiny = 1e-9 * cell + 1e-12 * float(np.abs(xy).max())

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
            return np.union1d(entry[np.isin(key % n_levels, levels_of_band)], extra)
        n = n.astype(np.int64)
        q = np.repeat(np.arange(len(qa)), n)
        k = np.arange(len(q)) - np.repeat(np.cumsum(n) - n, n)
        w = c1[q, 1] - c0[q, 1] + 1
        cells = np.unique((c0[q, 0] + k // w) * ny + c0[q, 1] + k % w)
        keys = (cells[:, None] * n_levels + levels_of_band[None, :]).ravel()
        first, last = np.searchsorted(key, keys), np.searchsorted(key, keys, side="right")
        return np.union1d(entry[ranges(first, last - first)], extra)

    def pieces_cross(wave, owner, plo, phi, lv, qa, qb, out):
        """The pieces ``wave`` (boxes plo-phi) of the steps qa-qb of ``owner``, of bands of
        levels ``lv``: the index entries of either level in each cell a piece's box touches;
        the segments there whose box meets the piece's, by the exact test with the whole
        step, into ``out``."""
        c0 = np.maximum(np.floor((plo[wave] - origin) / cell).astype(np.int64), 0)
        c1 = np.minimum(np.floor((phi[wave] - origin) / cell).astype(np.int64), [nx - 1, ny - 1])
        w = c1[:, 1] - c0[:, 1] + 1
        count = (c1[:, 0] - c0[:, 0] + 1) * w
        at = np.repeat(np.arange(len(wave)), count)
        k = np.arange(len(at)) - np.repeat(np.cumsum(count) - count, count)
        cells = (c0[at, 0] + k // w[at]) * ny + c0[at, 1] + k % w[at]
        piece = np.repeat(wave[at], 2)
        del k, c0, c1, w, count, at
        keys = (cells[:, None] * n_levels + lv[owner[piece[::2]]]).ravel()
        del cells
        first = np.searchsorted(key, keys)
        m = np.searchsorted(key, keys, side="right") - first
        del keys
        keep = m > 0
        piece, first, m = piece[keep], first[keep], m[keep]
        cum = np.cumsum(m)
        cuts = np.searchsorted(cum, np.arange(1, int(cum[-1]) // PAIRS + 1) * PAIRS) if len(cum) \
            else np.zeros(0, dtype=np.int64)
        for lo, hi in zip(np.append(0, cuts), np.append(cuts, len(m))):
            p = np.repeat(piece[lo:hi], m[lo:hi])
            s = entry[ranges(first[lo:hi], m[lo:hi])]
            sa, sb = xy[segments[s, 0]], xy[segments[s, 1]]
            meet = ((np.minimum(sa[:, 0], sb[:, 0]) <= phi[p, 0]) & (np.maximum(sa[:, 0], sb[:, 0]) >= plo[p, 0])
                    & (np.minimum(sa[:, 1], sb[:, 1]) <= phi[p, 1]) & (np.maximum(sa[:, 1], sb[:, 1]) >= plo[p, 1]))
            q = owner[p[meet]]
            hit = segments_meet(qa[q], qb[q], sa[meet], sb[meet])
            out[q[hit]] = True

    def indexed(a, b, lv):
        """Do steps a-b, no longer than :data:`LONG_CELLS` cells, cross a segment of either
        of their levels ``lv`` (m, 2)?"""
        out = np.zeros(len(a), dtype=bool)
        qa, qb = xy[a], xy[b]
        qlen = np.hypot(*(qb - qa).T)
        # the steps' pieces, no longer than a cell, their boxes and their place from the
        # nearer end of their step
        pieces = np.maximum(1, np.ceil(qlen / cell)).astype(np.int64)
        owner = np.repeat(np.arange(len(a)), pieces)
        rel = np.arange(len(owner)) - np.repeat(np.cumsum(pieces) - pieces, pieces)
        n = pieces[owner]
        place = np.minimum(rel, n - 1 - rel)
        d = qb[owner] - qa[owner]
        pa, pb = qa[owner] + (rel / n)[:, None] * d, qa[owner] + ((rel + 1) / n)[:, None] * d
        margin = (2 * ON_LINE * qlen[owner] + tiny)[:, None]
        plo, phi = np.minimum(pa, pb) - margin, np.maximum(pa, pb) + margin
        del pa, pb, d, n, rel
        # in waves by that place: the first and last pieces, the next two from each end, the
        # next four, ...; a step found crossing has no further wave
        first_place, width = 0, 1
        while True:
            wave = np.flatnonzero((place >= first_place) & (place < first_place + width) & ~out[owner])
            if len(wave) == 0:
                break
            pieces_cross(wave, owner, plo, phi, lv, qa, qb, out)
            first_place, width = first_place + width, 2 * width
        if len(long_ids):                            # the long segments of the bands' levels
            for j in (0, 1):
                at = np.searchsorted(long_level, lv[:, j])
                nl = np.searchsorted(long_level, lv[:, j], side="right") - at
                q = np.repeat(np.arange(len(a)), nl)
                s = long_ids[ranges(at, nl)]
                hit = segments_meet(qa[q], qb[q], xy[segments[s, 0]], xy[segments[s, 1]])
                out[q[hit]] = True
        return out

    def crosses(a, b):
        out = np.zeros(len(a), dtype=bool)
        if len(a) == 0:
            return out
        # a band by its two levels' ordinals, ascending (a band of one level: -1 and that level)
        lv = np.sort(levels[a].astype(np.int64), axis=1)
        one = lv[:, 0] < 0
        # steps no longer than LONG_CELLS cells by the index, all at once: against their
        # band's two levels, a band of one level first against its own
        short = np.flatnonzero(np.hypot(*(xy[b] - xy[a]).T) <= LONG_CELLS * cell)
        pair = np.where(one[:, None], lv[:, 1:], lv)
        for lo in range(0, len(short), QUERIES):
            part = short[lo:lo + QUERIES]
            out[part] = indexed(a[part], b[part], pair[part])
        # the long steps, and those of a band of one level that do not cross its own (tested
        # against every level: many levels may share a cell), band by band on a grid of the
        # band's segments near them
        rest = np.ones(len(a), dtype=bool)
        rest[short] = one[short] & ~out[short]
        rest = np.flatnonzero(rest)
        band = lv[rest, 1] * (n_levels + 1) + lv[rest, 0] + 1
        order = np.argsort(band, kind="stable")
        for q in np.split(rest[order], np.flatnonzero(np.diff(band[order])) + 1):
            if len(q) == 0:
                continue
            of_band = lv[q[0]]
            qa, qb = xy[a[q]], xy[b[q]]
            ids = near(of_band if of_band.min() >= 0 else np.arange(n_levels), qa, qb)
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
