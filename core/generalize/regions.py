"""The region test of SPEC §17: does a generalized segment stay in the region of its stretch?

Each generalized segment is also held to a narrower region: that of the stretch of its own part
it replaces (its two stretches, minus a quarter at each far end), which keeps a ring from
crossing itself between non-neighbouring segments.

Test of a segment (exact up to the bounds below, never optimistic): a piece x0-x1 of a
segment is proved inside when an upper bound of its distance to its own stretch (``d_own``) is
below a lower bound of its distance to everything else (``d_other``), over the whole piece;
pieces are halved until proved or one of their ends is found outside. The distance to one
segment is convex along a line, so ``max(d(x0, e), d(x1, e))`` for any own segment e (a piece
of the original, the whole original segment it was cut from, or the straight run of the
original between the two generalized points' stretches) bounds ``d_own``; ``d_other`` is the
exact segment-to-segment distance to the other pieces among the *k* nearest the piece's centre
(segments cut to at most the SVO), and a bound from the *k*-th for all the others. The halves of
a piece keep its candidate pieces (the bound for the rest loosens by the shift of the centre),
so the k-d tree is queried once per segment, again only where that bound decides.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..geometry import ranges
from .curves import Curves

#: contour segments are cut into pieces of at most this many SVO for the nearest-piece search
PIECE = 1.0


#: nearest segment pieces looked at per test point
K_NEAREST = 16


#: a test piece shorter than this fraction of the SVO that is still not proved inside fails
MIN_TEST = 1e-6


@dataclass(frozen=True)
class Pieces:
    """Segments of the window's curves cut to at most ``max_len``, with their part (-1 for the
    levels above and below) and arc lengths, indexed by midpoint; ``pa``/``pb`` and
    ``pw0``/``pw1`` are the whole original segment each piece was cut from."""

    a: np.ndarray
    b: np.ndarray
    part: np.ndarray
    w0: np.ndarray
    w1: np.ndarray
    pa: np.ndarray
    pb: np.ndarray
    pw0: np.ndarray
    pw1: np.ndarray
    half: float
    tree: cKDTree
    #: (10, n): ax, ay, dx, dy, 1/|d|² (0 for a point), part, w0, w1, pw0, pw1 of each piece,
    #: gathered at once for the k nearest of many test points
    table: np.ndarray


def level_pieces(c: Curves, max_len: float):
    """One lap of every curve as pieces of length <= max_len:
    (a, b, part, w0, w1, pa, pb, pw0, pw1), the last four of the segment cut."""
    n = c.n_vertices
    lap = np.where(c.closed, n + 1, n)          # one lap: first vertex again at the end of a ring
    idx = ranges(c.ext_off[:-1], lap)
    pid = np.repeat(np.arange(c.n_parts), lap)
    if len(idx) < 2:
        z = np.zeros((0, 2))
        return z, z, np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0), z, z, np.zeros(0), np.zeros(0)
    s = np.flatnonzero(pid[1:] == pid[:-1])
    i, j = idx[s], idx[s] + 1
    p, q = c.ext_xy[i], c.ext_xy[j]
    length = np.hypot(*(q - p).T)
    cuts = np.maximum(np.ceil(length / max_len), 1).astype(np.int64)
    rep = np.repeat(np.arange(len(s)), cuts)
    k = np.arange(int(cuts.sum())) - np.repeat(np.cumsum(cuts) - cuts, cuts)
    t0 = k / cuts[rep]
    t1 = (k + 1) / cuts[rep]
    d = q[rep] - p[rep]
    dw = c.ext_w[j][rep] - c.ext_w[i][rep]
    return (p[rep] + t0[:, None] * d, p[rep] + t1[:, None] * d, pid[s][rep],
            c.ext_w[i][rep] + t0 * dw, c.ext_w[i][rep] + t1 * dw,
            p[rep], q[rep], c.ext_w[i][rep], c.ext_w[j][rep])


def window_pieces(own, others, max_len) -> Pieces:
    """The pieces of a window: its own level's (with their parts) and the adjacent levels'."""
    others = [(o[0], o[1], np.full(len(o[0]), -1, dtype=np.int64)) + tuple(o[3:]) for o in others]
    a, b, part, w0, w1, pa, pb, pw0, pw1 = (np.concatenate(x) for x in zip(own, *others))
    half = 0.5 * float(np.hypot(*(b - a).T).max()) if len(a) else 0.0
    d = b - a
    table = np.vstack([a.T, d.T, _inverse((d * d).sum(axis=1)), part, w0, w1, pw0, pw1])
    return Pieces(a, b, part, w0, w1, pa, pb, pw0, pw1, half, cKDTree(0.5 * (a + b)) if len(a) else None,
                   table)


def _inverse(dd):
    """1 / dd, 0 where dd is 0 (a segment that is a point: its distance is to its start)."""
    return np.divide(1.0, dd, out=np.zeros(np.shape(dd)), where=dd > 0)


def _dist(px, py, ax, ay, dx, dy, inv):
    """Distance of points (px, py) to segments from (ax, ay) along (dx, dy), inv = 1/|d|² (0 for
    a point); components broadcast (a reduction over an axis of length 2 is slow in numpy)."""
    ux, uy = px - ax, py - ay
    t = np.minimum(np.maximum((ux * dx + uy * dy) * inv, 0.0), 1.0)
    ex, ey = ux - t * dx, uy - t * dy
    return np.sqrt(ex * ex + ey * ey)


@dataclass
class _Bound:
    """Bounds over a test piece x0-x1 (its own points) from the k pieces nearest its centre."""

    own: np.ndarray        # upper bound of d_own over the piece (inf: no in-span piece found)
    other: np.ndarray      # lower bound of d_other over the piece
    outside: np.ndarray    # an end of the piece is nearer another piece than its own stretch
    loose: np.ndarray      # pieces beyond the k nearest may change ``other`` or ``outside``


def _near(pieces: Pieces, x, k):
    """The k pieces nearest the points x (by midpoint), as (k, m) indices, and for each point
    the least midpoint distance of any piece not among them (inf: there is none)."""
    k = min(k, len(pieces.a))
    dmid, nb = pieces.tree.query(x, k=k)
    if k == 1:
        dmid, nb = dmid[:, None], nb[:, None]
    reach = dmid[:, -1] if k < len(pieces.a) else np.full(len(x), np.inf)
    return np.ascontiguousarray(nb.T, dtype=np.int32 if len(pieces.a) < 2 ** 31 else np.int64), reach


def _bound(pieces: Pieces, c: Curves, x0, x1, sp, lo, hi, nb, reach, own_cap=None) -> _Bound:
    """Bounds of d_own and d_other over the test pieces x0-x1 of parts sp with spans lo..hi.

    ``nb`` (k, m) are candidate pieces, ``reach`` (m,) a lower bound of the midpoint distance
    from each test piece's centre of every piece not among them (:func:`_near`).
    ``d_own`` (distance to the own stretch) is at most ``max(d(x0, e), d(x1, e))`` for any one
    own piece e, since the distance to a segment is convex along a line (and at most
    ``own_cap``); ``d_other`` is at least the exact segment-to-segment distance to each other
    candidate, and at least ``reach − half − w`` to every piece beyond them (half-lengths).
    """
    # arrays (k, m): the candidate pieces of each of the m test pieces, gathered column by
    # column (contiguous rows, reductions over the first axis); test pieces broadcast as (m,)
    ax, ay, dx, dy, inv, gpart, w0, w1, pw0, pw1 = pieces.table[:, nb]
    x0x, x0y, x1x, x1y = x0[:, 0], x0[:, 1], x1[:, 0], x1[:, 1]
    ex, ey = x1x - x0x, x1y - x0y
    ee = ex * ex + ey * ey
    d0 = _dist(x0x, x0y, ax, ay, dx, dy, inv)
    d1 = _dist(x1x, x1y, ax, ay, dx, dy, inv)
    same = gpart == sp
    ring = c.closed[sp]
    inspan = (w1 >= lo) & (w0 <= hi)
    # a ring's pieces (0 <= w0 < w1 <= P) also meet a span reaching past P one lap on, or
    # (at the seam) one starting at 0 one lap back: only those columns are looked at
    perimeter = c.length[sp]
    wrap = np.flatnonzero(ring & (hi >= perimeter))
    seam = np.flatnonzero(ring & (lo <= 0))
    if len(wrap):
        inspan[:, wrap] |= (w1[:, wrap] + perimeter[wrap] >= lo[wrap]) & (w0[:, wrap] + perimeter[wrap] <= hi[wrap])
    if len(seam):
        inspan[:, seam] |= (w1[:, seam] - perimeter[seam] >= lo[seam]) & (w0[:, seam] - perimeter[seam] <= hi[seam])
    inspan &= same
    own = np.where(inspan, np.maximum(d0, d1), np.inf).min(axis=0)
    if own_cap is not None:
        own = np.minimum(own, own_cap)
    # the same bound for the whole segment a piece was cut from, where all of it is in the span
    # (a straight run cut into pieces shorter than the test piece still bounds it in one)
    whole = (pw0 >= lo) & (pw1 <= hi)
    if len(wrap):
        whole[:, wrap] |= (pw0[:, wrap] + perimeter[wrap] >= lo[wrap]) & (pw1[:, wrap] + perimeter[wrap] <= hi[wrap])
    whole &= same
    if whole.any():
        rows, cols = np.nonzero(whole)
        q = nb[rows, cols]
        qa, qd = pieces.pa[q], pieces.pb[q] - pieces.pa[q]
        qinv = _inverse((qd * qd).sum(axis=1))
        e0 = _dist(x0x[cols], x0y[cols], qa[:, 0], qa[:, 1], qd[:, 0], qd[:, 1], qinv)
        e1 = _dist(x1x[cols], x1y[cols], qa[:, 0], qa[:, 1], qd[:, 0], qd[:, 1], qinv)
        best = np.full(len(x0), np.inf)
        np.minimum.at(best, cols, np.maximum(e0, e1))
        own = np.minimum(own, best)
    # distance from the test piece to the other candidates: at least (d0 + d1 − w) / 2 (convex
    # and 1-Lipschitz along it), exact where that does not already exceed ``own``: the least of
    # the four end-to-segment distances, 0 if they cross
    o0 = np.where(inspan, np.inf, d0)
    o1 = np.where(inspan, np.inf, d1)
    w_len = np.sqrt(ee)
    sd = 0.5 * (o0 + o1 - w_len)
    rows, cols = np.nonzero(sd <= own)
    cross_out = np.zeros(len(x0), dtype=bool)
    if len(rows):
        qx, qy, qdx, qdy = ax[rows, cols], ay[rows, cols], dx[rows, cols], dy[rows, cols]
        px, py, pex, pey = x0x[cols], x0y[cols], ex[cols], ey[cols]
        einv = _inverse(ee[cols])
        exact = np.minimum(np.minimum(o0[rows, cols], o1[rows, cols]),
                           np.minimum(_dist(qx, qy, px, py, pex, pey, einv),
                                      _dist(qx + qdx, qy + qdy, px, py, pex, pey, einv)))
        # crossing: the piece's ends on either side of the test piece and the other way round
        sa = pex * (qy - py) - pey * (qx - px)
        sb = pex * (qy + qdy - py) - pey * (qx + qdx - px)
        s0 = qdx * (py - qy) - qdy * (px - qx)
        s1 = qdx * (py + pey - qy) - qdy * (px + pex - qx)
        cross = ((sa > 0) != (sb > 0)) & ((s0 > 0) != (s1 > 0))
        exact[cross] = 0.0
        sd[rows, cols] = exact
        cross_out[cols[cross]] = True
    half_w = 0.5 * w_len
    beyond = reach - pieces.half - half_w
    near_out = sd.min(axis=0)
    other = np.minimum(near_out, beyond)
    # an end of the piece outside its region: nearer another piece than its own stretch, which
    # is exact where no piece beyond the k nearest can be nearer than the own one found
    # (or crosses a piece not its own: there d_other = 0)
    outside = cross_out
    loose = beyond < near_out
    for d, o in ((d0, o0), (d1, o1)):
        d_own_end = np.where(inspan, d, np.inf).min(axis=0)
        certain = d_own_end <= beyond
        outside |= certain & (o.min(axis=0) <= d_own_end)
        loose |= ~certain
    return _Bound(own, other, outside, loose)


def leaves_region(pieces: Pieces, c: Curves, p0, p1, part, lo, hi, min_test, link=None):
    """Which segments p0-p1 of ``part`` are not proved to stay in the region of their span
    (arc lengths lo..hi of their part, modulo a ring's perimeter)?

    A test piece is proved inside when the upper bound of its distance to its own stretch is
    below the lower bound of its distance to anything else (:func:`_bound`); a piece neither
    proved nor with an end outside is halved, and the halves tested again. ``link`` (ends,
    ends, valid) is a straight piece of each segment's own stretch (:func:`_link`): the
    distance to it bounds d_own too.
    """
    m = len(p0)
    bad = np.zeros(m, dtype=bool)
    if m == 0 or pieces.tree is None:
        return bad
    length = np.hypot(*(p1 - p0).T)
    # intervals under test: segment, start and end parameters; their candidate pieces (the
    # nearest to the segment's centre, kept for its halves: a half's centre is w/2 from its
    # parent's, so ``reach`` drops by that) and whether they need a new query
    seg = np.arange(m)
    t0 = np.zeros(m)
    t1 = np.ones(m)
    nb = np.zeros((0, m), dtype=np.int64)
    reach = np.zeros(m)
    fresh = np.ones(m, dtype=bool)
    for _ in range(64):
        if len(seg) == 0:
            break
        d = p1[seg] - p0[seg]
        x0 = p0[seg] + t0[:, None] * d
        x1 = p0[seg] + t1[:, None] * d
        sp, slo, shi = part[seg], lo[seg], hi[seg]
        cap = None
        if link is not None:
            la, lb, lok = link[0][seg], link[1][seg], link[2][seg]
            ld = lb - la
            linv = _inverse((ld * ld).sum(axis=1))
            via = np.maximum(_dist(x0[:, 0], x0[:, 1], la[:, 0], la[:, 1], ld[:, 0], ld[:, 1], linv),
                             _dist(x1[:, 0], x1[:, 1], la[:, 0], la[:, 1], ld[:, 0], ld[:, 1], linv))
            cap = np.where(lok, via, np.inf)
        if fresh.any():
            f = np.flatnonzero(fresh)
            nb_f, reach_f = _near(pieces, 0.5 * (x0[f] + x1[f]), K_NEAREST)
            if len(nb) != len(nb_f):
                nb = np.zeros((len(nb_f), len(seg)), dtype=nb_f.dtype)
            nb[:, f] = nb_f
            reach[f] = reach_f
        bound = _bound(pieces, c, x0, x1, sp, slo, shi, nb, reach, cap)
        # where the pieces beyond the candidates may decide, look at more of them (and query
        # afresh for the halves of those)
        k = K_NEAREST
        fresh = np.zeros(len(seg), dtype=bool)
        while k < len(pieces.a):
            loose = np.flatnonzero(bound.loose & ~bound.outside & ~(bound.own < bound.other))
            if len(loose) == 0:
                break
            k *= 4
            fresh[loose] = True
            nb_l, reach_l = _near(pieces, 0.5 * (x0[loose] + x1[loose]), k)
            again = _bound(pieces, c, x0[loose], x1[loose], sp[loose], slo[loose], shi[loose], nb_l, reach_l,
                           None if cap is None else cap[loose])
            for name in ("own", "other", "outside", "loose"):
                getattr(bound, name)[loose] = getattr(again, name)
        proved = bound.own < bound.other
        w_len = (t1 - t0) * length[seg]
        failed = ~proved & (bound.outside | (w_len < min_test) | ~np.isfinite(bound.own))
        bad[seg[failed]] = True
        # halve the undecided pieces of segments not found leaving (bad is up to date here)
        split = np.flatnonzero(~proved & ~failed & ~bad[seg])
        shift = 0.25 * w_len[split]
        tm = 0.5 * (t0[split] + t1[split])
        t0, t1 = np.column_stack([t0[split], tm]).ravel(), np.column_stack([tm, t1[split]]).ravel()
        reach = np.repeat(reach[split] - shift, 2)
        split = np.repeat(split, 2)
        seg, nb, fresh = seg[split], nb[:, split], fresh[split]
    bad[seg] = True                     # not decided within the rounds: refine
    return bad
