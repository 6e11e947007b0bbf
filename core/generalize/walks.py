"""Li–Openshaw's two walks along many curves at once (SPEC §12): the break points of the
stretches, and the generalized points with the stretch of the original each stands for."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .curves import W_EPS, Curves, has_vertex, slices


def walk_vector(xy, w, offsets, radius):
    """Li–Openshaw vector mode on many polylines at once.

    Parameters
    ----------
    xy : (v, 2), w : (v,) arc length, offsets : (s + 1,), radius : (s,) float

    Returns
    -------
    bp_xy : (p, 2), bp_w : (p,), bp_off : (s + 1,)
        Break points of each curve: its start, then every *C* (the first point where the rest
        of the curve leaves the circle of the radius around the previous break point), then
        its end. The last stretch (from the last *C* to the end) is shorter than the radius.

    Notes
    -----
    All curves advance in lockstep, one break point per round, each round looking at the next
    ``window`` vertices of every active curve with whole-array operations: O(v) work in
    O(max break points per curve + scans) rounds, no Python loop per vertex.
    """
    s = len(offsets) - 1
    end = offsets[1:] - 1
    ax = xy[offsets[:-1]].copy()
    aw = w[offsets[:-1]].copy()
    seg = offsets[:-1].copy()          # A lies on segment (seg, seg + 1)
    scan = offsets[:-1] + 1            # next vertex to look at
    active = np.flatnonzero(end > offsets[:-1])
    out_curve, out_xy, out_w = [np.arange(s)], [ax.copy()], [aw.copy()]
    window = 16
    r2 = np.asarray(radius, dtype=float) ** 2
    while len(active):
        idx = scan[active, None] + np.arange(window)
        valid = idx <= end[active, None]
        idc = np.minimum(idx, end[active, None])
        d2 = ((xy[idc] - ax[active, None, :]) ** 2).sum(axis=2)
        hit = valid & (d2 >= r2[active, None])
        found = hit.any(axis=1)
        first = np.argmax(hit, axis=1)
        # not found: the whole window is inside the circle
        nf = active[~found]
        exhausted = scan[nf] + window > end[nf]
        scan[nf] += window
        f = active[found]
        j = idc[found, first[found]]
        from_a = j - 1 == seg[f]
        p = np.where(from_a[:, None], ax[f], xy[j - 1])
        pw = np.where(from_a, aw[f], w[j - 1])
        q = xy[j]
        d = q - p
        e = p - ax[f]
        qa = (d * d).sum(axis=1)
        qb = 2.0 * (d * e).sum(axis=1)
        qc = (e * e).sum(axis=1) - r2[f]
        with np.errstate(invalid="ignore", divide="ignore"):
            t = (-qb + np.sqrt(np.maximum(qb * qb - 4.0 * qa * qc, 0.0))) / (2.0 * qa)
        t = np.where(qa > 0, np.minimum(np.maximum(t, 0.0), 1.0), 1.0)
        # where C lies on A's own segment, the next ones do too, r apart: jump to the last of
        # them at once (the stretches in between hold no vertex and give no point)
        # (not from a curve's start: a ring's first vertex belongs to the stretch from there)
        jump = from_a & (aw[f] > w[offsets[:-1]][f])
        if jump.any():
            seg_len = np.sqrt(qa[jump])
            steps = np.floor(seg_len / np.sqrt(r2[f][jump]) * (1.0 + 1e-12))
            t[jump] = np.minimum(steps * np.sqrt(r2[f][jump]) / seg_len, 1.0)
        cxy = p + t[:, None] * d
        cw = pw + t * (w[j] - pw)
        out_curve.append(f)
        out_xy.append(cxy)
        out_w.append(cw)
        ax[f] = cxy
        aw[f] = cw
        seg[f] = j - 1
        scan[f] = j
        # a C exactly at the last vertex ends the curve there
        at_end = (j == end[f]) & (t >= 1.0)
        active = np.concatenate([f[~at_end], nf[~exhausted]])
        active.sort()
    out_curve.append(np.arange(s))
    out_xy.append(xy[end])
    out_w.append(w[end])
    return _gather(out_curve, out_xy, out_w, s)


def _gather(curves, xys, ws, s):
    curve = np.concatenate(curves)
    bxy = np.concatenate(xys)
    bw = np.concatenate(ws)
    order = np.lexsort((bw, curve))
    curve, bxy, bw = curve[order], bxy[order], bw[order]
    # drop a break point repeated at the same arc length (C at the end vertex, then the end)
    dup = np.zeros(len(curve), dtype=bool)
    dup[1:] = (curve[1:] == curve[:-1]) & (bw[1:] - bw[:-1] <= W_EPS * (1.0 + np.abs(bw[1:])))
    curve, bxy, bw = curve[~dup], bxy[~dup], bw[~dup]
    off = np.concatenate([[0], np.cumsum(np.bincount(curve, minlength=s))]).astype(np.int64)
    return bxy, bw, off


def walk_raster(xy, w, offsets, cell, origin):
    """Li–Openshaw raster-vector mode: break points where the curves pass from one grid cell
    to another (cells of side ``cell`` (s,) anchored at ``origin``), plus start and end.

    One point per traversal of a cell follows as the midpoint of consecutive break points.
    Whole-array: every grid line crossing of every segment at once.
    """
    s = len(offsets) - 1
    sid = np.repeat(np.arange(s), np.diff(offsets))
    g = np.asarray(cell, dtype=float)
    rel = (xy - origin) / g[sid, None]
    # segments within each curve
    segs = np.flatnonzero(np.diff(sid) == 0) if len(sid) > 1 else np.zeros(0, dtype=np.int64)
    p, q = rel[segs], rel[segs + 1]
    ts, owner = [], []
    for axis in (0, 1):
        lo = np.minimum(p[:, axis], q[:, axis])
        hi = np.maximum(p[:, axis], q[:, axis])
        k0 = np.floor(lo) + 1.0
        k1 = np.ceil(hi) - 1.0
        cnt = np.maximum(k1 - k0 + 1.0, 0.0).astype(np.int64)
        # a line through an end point is met there: that is a vertex, not a crossing inside
        rep = np.repeat(np.arange(len(segs)), cnt)
        k = np.repeat(k0, cnt) + (np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt))
        den = q[rep, axis] - p[rep, axis]
        t = (k - p[rep, axis]) / den
        ts.append(t)
        owner.append(rep)
    # the pieces of each segment between its crossings (and its vertices)
    t = np.concatenate(ts + [np.zeros(len(segs)), np.ones(len(segs))])
    o = np.concatenate(owner + [np.arange(len(segs)), np.arange(len(segs))])
    order = np.lexsort((t, o))
    t, o = t[order], o[order]
    same = o[1:] == o[:-1]
    t0, t1, oo = t[:-1][same], t[1:][same], o[:-1][same]
    nonempty = t1 > t0
    t0, t1, oo = t0[nonempty], t1[nonempty], oo[nonempty]
    a, b = segs[oo], segs[oo] + 1
    mid = rel[a] + (0.5 * (t0 + t1))[:, None] * (rel[b] - rel[a])
    cx = np.floor(mid[:, 0]).astype(np.int64)
    cy = np.floor(mid[:, 1]).astype(np.int64)
    curve = sid[a]
    change = np.zeros(len(curve), dtype=bool)
    change[1:] = (curve[1:] == curve[:-1]) & ((cx[1:] != cx[:-1]) | (cy[1:] != cy[:-1]))
    c = np.flatnonzero(change)
    bxy = xy[a[c]] + t0[c, None] * (xy[b[c]] - xy[a[c]])
    bw = w[a[c]] + t0[c] * (w[b[c]] - w[a[c]])
    starts, ends = offsets[:-1], offsets[1:] - 1
    bxy, bw, off = _gather([np.arange(s), curve[c], np.arange(s)], [xy[starts], bxy, xy[ends]],
                           [w[starts], bw, w[ends]], s)
    # the cell of each stretch (for joining a ring's first and last stretch)
    first_cell = np.full((s, 2), np.iinfo(np.int64).min)
    last_cell = np.full((s, 2), np.iinfo(np.int64).max)
    if len(curve):
        firsts = np.concatenate([[True], curve[1:] != curve[:-1]])
        lasts = np.concatenate([curve[1:] != curve[:-1], [True]])
        first_cell[curve[firsts]] = np.column_stack([cx[firsts], cy[firsts]])
        last_cell[curve[lasts]] = np.column_stack([cx[lasts], cy[lasts]])
    return bxy, bw, off, (first_cell == last_cell).all(axis=1)


@dataclass(frozen=True)
class Points:
    """Points of the generalized parts, each with the stretch of the original it stands for.

    A representative (the midpoint of a stretch) has ``stretch_a < stretch_b`` and can be
    refined; a point on the curve (an end point, a break point, an original vertex) has
    ``refinable`` False and ``anchor`` its arc length. ``span_lo``/``span_hi`` bound the arc
    lengths a segment from or to this point may be near (SPEC §17 at the stretch's scale).
    """

    part: np.ndarray
    xy: np.ndarray
    anchor: np.ndarray
    stretch_a: np.ndarray
    stretch_b: np.ndarray
    span_lo: np.ndarray
    span_hi: np.ndarray
    refinable: np.ndarray
    depth: np.ndarray
    new: np.ndarray

    def take(self, idx) -> "Points":
        return Points(*(getattr(self, f)[idx] for f in self.__dataclass_fields__))

    @staticmethod
    def concat(items) -> "Points":
        return Points(*(np.concatenate([getattr(p, f) for p in items])
                         for f in Points.__dataclass_fields__))


def on_curve(part, xy, w, depth=None) -> Points:
    k = len(part)
    return Points(part, xy, w.copy(), w.copy(), w.copy(), w.copy(), w.copy(),
                   np.zeros(k, dtype=bool), np.zeros(k, dtype=np.int64) if depth is None else depth,
                   np.ones(k, dtype=bool))


def _representatives(part, bxy, bw, off, which, depth) -> Points:
    """Midpoints of the stretches ``(k, k+1)`` for break point indices ``which``."""
    a, b = bw[which], bw[which + 1]
    quarter = 0.25 * (b - a)
    k = len(which)
    return Points(part, 0.5 * (bxy[which] + bxy[which + 1]), 0.5 * (a + b), a, b,
                   a + quarter, b - quarter, np.ones(k, dtype=bool), depth, np.ones(k, dtype=bool))


def _walk(method, xy, w, off, radius, origin):
    if method == "vector":
        bxy, bw, boff = walk_vector(xy, w, off, radius)
        return bxy, bw, boff, None
    return walk_raster(xy, w, off, radius, origin)


def stretch_points(method, c: Curves, part, xy, w, off, radius, depth, origin, keep_ends=True):
    """Generalized points of open curves ``xy[off[k]:off[k+1]]`` of ``part[k]`` (SPEC §12):
    the start, one representative per stretch, the end; ``radius`` and ``depth`` per curve.

    In vector mode the last stretch (shorter than the radius) is stood for by the end point;
    without ``keep_ends`` (a stretch refined between its neighbours) it has its own point.
    A stretch with no vertex of the original inside lies on one straight segment: it is no
    bend and gives no point (so a line sparser than the SVO never gains vertices).
    """
    bxy, bw, boff, _ = _walk(method, xy, w, off, radius, origin)
    nb = np.diff(boff)
    cid = np.repeat(np.arange(len(nb)), nb)
    local = np.arange(len(cid)) - boff[:-1][cid]
    which = np.flatnonzero(local < nb[cid] - (2 if method == "vector" and keep_ends else 1))
    which = which[has_vertex(c, part[cid[which]], bw[which], bw[which + 1],
                              open_start=keep_ends & (local[which] == 0))]
    reps = _representatives(part[cid[which]], bxy, bw, boff, which, depth[cid[which]])
    if not keep_ends:
        return reps
    firsts, lasts = boff[:-1], boff[1:] - 1
    return Points.concat([reps, on_curve(part, bxy[firsts], bw[firsts], depth.copy()),
                           on_curve(part, bxy[lasts], bw[lasts], depth.copy())])


def ring_points(method, c: Curves, rings, radius, origin):
    """Generalized points of whole rings: one representative per stretch, the last (partial)
    stretch included; raster mode joins a first and last stretch in the same cell."""
    a = np.zeros(len(rings))
    xy, w, off = slices(c, rings, a, c.length[rings])
    bxy, bw, boff, same_cell = _walk(method, xy, w, off, np.full(len(rings), radius), origin)
    s = len(rings)
    nb = np.diff(boff)
    cid = np.repeat(np.arange(s), nb)
    local = np.arange(len(cid)) - boff[:-1][cid]
    rep = local < nb[cid] - 1
    if method == "raster":
        join = same_cell & (nb >= 3)
        # the first stretch of a joined ring is left out and its last stretch extended
        rep &= ~(join[cid] & (local == 0))
    which = np.flatnonzero(rep)
    pts = _representatives(rings[cid[which]], bxy, bw, boff, which, np.zeros(len(which), dtype=np.int64))
    if method == "raster" and join.any():
        jr = np.flatnonzero(join)
        lastrep = boff[1:][jr] - 2          # index of the last stretch's first break point
        sel = np.searchsorted(which, lastrep)
        end_w = bw[boff[:-1][jr] + 1] + c.length[rings[jr]]
        a0 = bw[lastrep]
        quarter = 0.25 * (end_w - a0)
        xyj = 0.5 * (bxy[lastrep] + bxy[boff[:-1][jr] + 1])
        pts.xy[sel] = xyj
        pts.stretch_b[sel] = end_w
        pts.span_lo[sel] = a0 + quarter
        pts.span_hi[sel] = end_w - quarter
        pts.anchor[sel] = 0.5 * (a0 + end_w)
    return pts.take(np.flatnonzero(has_vertex(c, pts.part, pts.stretch_a, pts.stretch_b)))


def order_points(pts: Points, c: Curves) -> Points:
    """Sort points along their parts (rings by anchor modulo the perimeter) and drop
    repeated ones."""
    ring = c.closed[pts.part]
    per = c.length[pts.part]
    anchor = np.where(ring, np.mod(pts.anchor, np.where(per > 0, per, 1.0)), pts.anchor)
    pts = Points(pts.part, pts.xy, anchor, pts.stretch_a, pts.stretch_b, pts.span_lo, pts.span_hi,
                  pts.refinable, pts.depth, pts.new)
    order = np.lexsort((~pts.refinable, anchor, pts.part))
    pts = pts.take(order)
    n = len(pts.part)
    dup = np.zeros(n, dtype=bool)
    if n > 1:
        same = pts.part[1:] == pts.part[:-1]
        on = ~pts.refinable[1:] & ~pts.refinable[:-1]
        near = np.abs(anchor[order][1:] - anchor[order][:-1]) <= W_EPS * (1.0 + np.abs(anchor[order][1:]))
        dup[1:] = same & ((pts.xy[1:] == pts.xy[:-1]).all(axis=1) | (on & near))
    return pts.take(np.flatnonzero(~dup))
