"""Li–Openshaw line generalization that never makes contours cross (SPEC §12, §17).

Two modes of Li & Openshaw's natural principle, both with the smallest visible object (SVO)
of SPEC §8 as the radius or cell size:

- **vector**: from the start point *A*, *C* is the first point where the rest of the curve
  leaves the circle of radius SVO around *A*; emit the midpoint of *A* and *C*, move *A* to *C*,
  repeat to the end.
- **raster** (raster-vector): lay a grid of SVO-sized cells and emit one point per traversal of a
  cell, the midpoint of where the curve enters and leaves it.

Open parts keep both end points; closed parts stay closed (a ring too small to give three
points is kept as a minimal ring of three of its own points, or dropped when allowed).

**Topology safety by construction (SPEC §17).** Every part of level *i* owns a region: the
points nearer to it than to any other contour of levels *i − 1*, *i*, *i + 1*. Two parts of one
level, or of adjacent levels, own disjoint regions (each region is defined against the other
part's own curve), so when each generalized part stays inside its own region no two of them can
cross. A generalized segment that leaves its region has its stretch of the original replaced by
a finer generalization (half the radius or cell, repeatedly), down to the original vertices,
which lie in the region by definition.

The regions are those of the Voronoi diagram of the contour *segments* (the limit of the
sample-Voronoi diagram of SPEC §17 as the Gabriel densification of §2 gets dense). With
samples, a part's region depends on how the samples of the neighbouring levels were densified,
which differs between the windows (*i − 1*, *i*, *i + 1*) and (*i*, *i + 1*, *i + 2*), and then two
regions of adjacent levels need not be disjoint; with segments both windows see the same curves.
"""
from __future__ import annotations

import dataclasses
from typing import Callable, Iterator, Sequence

import numpy as np

from ..geometry import ranges
from ..model import Cancelled, ContourLayer
from ..source import LevelSource
from .curves import Curves, arc_eps, curves_of, point_at, slices, vertices_between
from .params import GeneralizedLevel, GeneralizeParams, LevelGeneralization
from .regions import MIN_TEST, PIECE, leaves_region, level_pieces, window_pieces
from .walks import Points, on_curve, order_points, ring_points, stretch_points

#: refinement halves the radius (or cell) at most this many times, then uses the original
MAX_DEPTH = 6
#: the plain walk handles a long part in pieces of this many vertices, joined at kept vertices
CHUNK = 256


# --------------------------------------------------------------------------------------------
# one level


def _segments(pts: Points, c: Curves):
    """Consecutive point pairs of each part (closing pair of rings): (i, j) indices."""
    n = len(pts.part)
    if n == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    idx = np.arange(n)
    starts = np.flatnonzero(np.concatenate([[True], pts.part[1:] != pts.part[:-1]]))
    ends = np.concatenate([starts[1:], [n]]) - 1
    nxt = idx + 1
    inner = np.ones(n, dtype=bool)
    inner[ends] = False
    i = idx[inner]
    j = nxt[inner]
    ring = c.closed[pts.part[ends]] & (ends > starts)
    return np.concatenate([i, ends[ring]]), np.concatenate([j, starts[ring]])


def _spans(pts: Points, c: Curves, i, j):
    """Arc lengths lo..hi a segment i -> j may be near; on a ring lo in [0, P) and
    lo <= hi < lo + P (the span runs forward from lo)."""
    lo = pts.span_lo[i].copy()
    hi = pts.span_hi[j].copy()
    # a point on the curve ends the span of both its segments there, where the curve goes on
    # right beside it: reach past it by the segment's length
    length = np.hypot(*(pts.xy[j] - pts.xy[i]).T)
    lo = np.where(pts.refinable[i], lo, lo - length)
    hi = np.where(pts.refinable[j], hi, hi + length)
    ring = c.closed[pts.part[i]]
    per = np.where(ring, c.length[pts.part[i]], 0.0)
    r = ring & (per > 0)
    if r.any():
        p = per[r]
        lo_r = np.mod(lo[r], p)
        hi[r] = lo_r + np.mod(hi[r] - lo[r], p)
        lo[r] = lo_r
    return lo, hi


def _link(pts: Points, c: Curves, i, j):
    """The straight piece of the original between the stretches of points i and j.

    From where the stretch of i ends (its anchor if it is on the curve) to where that of j
    begins, when the original has no vertex strictly between: (k, 2) ends, and whether there is
    one. A point on the segment i-j is then near that piece: a representative lies within half
    a chord of its stretch's ends, so ``(1 − t) p_i + t p_j`` is within that of
    ``(1 − t) X_i + t E_j``; the piece lies in the segment's span.
    """
    part = pts.part[i]
    w0 = np.where(pts.refinable[i], pts.stretch_b[i], pts.anchor[i])
    w1 = np.where(pts.refinable[j], pts.stretch_a[j], pts.anchor[j])
    ring = c.closed[part]
    per = c.length[part]
    if ring.any():
        w0 = np.where(ring, np.mod(w0, np.where(per > 0, per, 1.0)), w0)
        w1 = np.where(ring, w0 + np.mod(w1 - w0, np.where(per > 0, per, 1.0)), w1)
    eps = arc_eps(c, part)
    ok = (w1 >= w0) & (vertices_between(c, part, w0 + eps, w1 - eps) == 0)
    return point_at(c, part, w0), point_at(c, part, w1), ok


def _exact(pts: Points, c: Curves, i, j):
    """Segments between two points on the curve with no vertex between: pieces of the original."""
    both = ~pts.refinable[i] & ~pts.refinable[j]
    a, b = pts.anchor[i], pts.anchor[j]
    ring = c.closed[pts.part[i]]
    per = c.length[pts.part[i]]
    b = np.where(ring & (b <= a), b + per, b)
    ok = both & (b > a)
    out = np.zeros(len(i), dtype=bool)
    if ok.any():
        k = np.flatnonzero(ok)
        out[k] = vertices_between(c, pts.part[i][k], a[k], b[k]) == 0
    return out


def generalize_layer(layer: ContourLayer, params: GeneralizeParams, tol: float,
                     below: ContourLayer | None = None, above: ContourLayer | None = None,
                     origin=(0.0, 0.0), check: Callable[[], None] | None = None,
                     _cache: dict | None = None) -> GeneralizedLevel:
    """Li–Openshaw generalization of one level, kept inside its regions (SPEC §12, §17).

    Parameters
    ----------
    layer : ContourLayer, local coordinates
    params : GeneralizeParams
    tol : float, vertices of a part closer than this are one vertex
    below, above : ContourLayer or None, the adjacent levels (their curves bound the regions)
    origin : (2,) anchor of the raster grid, the same for every level
    check : callable raising to cancel, called between refinement rounds

    Returns
    -------
    GeneralizedLevel

    Notes
    -----
    Each refinement round tests the segments it made new, O(s log n) with s segments and n
    pieces of curve in the window; a stretch is refined at most ``MAX_DEPTH`` times before it
    becomes its original vertices, so there are at most ``MAX_DEPTH + 2`` rounds.
    """
    check = check or (lambda: None)
    cache = _cache if _cache is not None else {}
    r = float(params.radius)
    method = params.method
    origin = np.asarray(origin, dtype=float)
    c = _curve_cache(cache, layer, tol)
    # long parts are walked in pieces of at most CHUNK vertices (kept at the joints), so that
    # the lockstep walk takes O(CHUNK) rounds however long the longest contour is
    n_lap = np.where(c.closed, c.n_vertices + 1, c.n_vertices)
    pieces_of = np.maximum(np.ceil((n_lap - 1) / CHUNK), 1).astype(np.int64)
    big_ring = c.closed & (c.n_vertices > CHUNK)
    pieces_of[big_ring] = np.maximum(pieces_of[big_ring], 3)
    rings = np.flatnonzero(c.closed & ~big_ring)
    walked = np.flatnonzero(~c.closed | big_ring)
    pieces = []
    if len(walked):
        k = pieces_of[walked]
        cp = np.repeat(walked, k)
        j = np.arange(int(k.sum())) - np.repeat(np.cumsum(k) - k, k)
        segs = (n_lap[cp] - 1).astype(float)
        v0 = np.floor(j * segs / k.repeat(k)).astype(np.int64)
        v1 = np.floor((j + 1) * segs / k.repeat(k)).astype(np.int64)
        a = c.ext_w[c.ext_off[cp] + v0]
        b = c.ext_w[c.ext_off[cp] + v1]
        xy, w, off = slices(c, cp, a, b)
        pieces.append(stretch_points(method, c, cp, xy, w, off, np.full(len(cp), r),
                                      np.zeros(len(cp), dtype=np.int64), origin))
    minimal = vanished = 0
    gone = np.zeros(c.n_parts, dtype=bool)
    if len(rings):
        rp = ring_points(method, c, rings, r, origin)
        count = np.bincount(rp.part, minlength=c.n_parts)[rings]
        small = rings[count < 3]
        if len(small):
            rp = rp.take(np.flatnonzero(~np.isin(rp.part, small)))
            if params.drop_small_rings:
                vanished = len(small)
                gone[small] = True
            else:
                minimal = len(small)
                thirds = np.repeat(c.length[small], 3) * np.tile([0.0, 1.0 / 3.0, 2.0 / 3.0], len(small))
                sp = np.repeat(small, 3)
                pieces.append(on_curve(sp, point_at(c, sp, thirds), thirds))
        pieces.append(rp)
    pts = order_points(Points.concat(pieces), c) if pieces else None
    refined_roots = 0
    steps = 0
    refined_at = []
    if params.topology and pts is not None and len(pts.part):
        own = _level_pieces_cached(cache, layer, tol, r)
        others = [_level_pieces_cached(cache, lay, tol, r) for lay in (below, above) if lay is not None]
        win = window_pieces(own, others, r * PIECE)
        rounds = MAX_DEPTH + 3
        for rnd in range(rounds):
            check()
            i, j = _segments(pts, c)
            test = (pts.new[i] | pts.new[j]) & ~_exact(pts, c, i, j)
            t = np.flatnonzero(test)
            lo, hi = _spans(pts, c, i[t], j[t])
            bad = leaves_region(win, c, pts.xy[i[t]], pts.xy[j[t]], pts.part[i[t]], lo, hi,
                                 MIN_TEST * r, _link(pts, c, i[t], j[t]))
            if not bad.any():
                break
            if rnd == rounds - 1:
                # not settled within the rounds (never seen): those parts become their originals
                left = np.unique(pts.part[i[t][bad]])
                steps += len(left)
                pts = order_points(Points.concat([pts.take(np.flatnonzero(~np.isin(pts.part, left))),
                                             _whole(c, left)]), c)
                break
            bi, bj = i[t][bad], j[t][bad]
            ends = np.unique(np.concatenate([bi, bj]))
            refine = ends[pts.refinable[ends]]
            gaps = ~pts.refinable[bi] & ~pts.refinable[bj]
            top = refine[pts.depth[refine] == 0]
            top_gaps = (pts.depth[bi] == 0) & (pts.depth[bj] == 0) & gaps
            refined_roots += len(top) + int(top_gaps.sum())
            refined_at += [pts.xy[top], 0.5 * (pts.xy[bi[top_gaps]] + pts.xy[bj[top_gaps]])]
            steps += len(refine) + int(gaps.sum())
            new = []
            # a failing segment between two points on the curve: the original between them
            if gaps.any():
                gi, gj = bi[gaps], bj[gaps]
                a, b = pts.anchor[gi], pts.anchor[gj]
                ring = c.closed[pts.part[gi]]
                b = np.where(ring & (b <= a), b + c.length[pts.part[gi]], b)
                new.append(_originals(c, pts.part[gi], a, b))
            deep = refine[pts.depth[refine] + 1 > MAX_DEPTH]
            if len(deep):
                new.append(_originals(c, pts.part[deep], pts.stretch_a[deep], pts.stretch_b[deep], stretch=True))
            finer = refine[pts.depth[refine] + 1 <= MAX_DEPTH]
            if len(finer):
                d = pts.depth[finer] + 1
                xy, w, off = slices(c, pts.part[finer], pts.stretch_a[finer], pts.stretch_b[finer])
                new.append(stretch_points(method, c, pts.part[finer], xy, w, off, r / 2.0 ** d, d, origin,
                                           keep_ends=False))
            keep = np.ones(len(pts.part), dtype=bool)
            keep[refine] = False
            # the neighbours of a refined point are new too: whatever the refinement gives
            # (even nothing), every segment it leaves between old points is tested again
            touched = np.zeros(len(pts.part), dtype=bool)
            touched[i[~keep[j]]] = True
            touched[j[~keep[i]]] = True
            old = pts.take(np.flatnonzero(keep))
            old = Points(old.part, old.xy, old.anchor, old.stretch_a, old.stretch_b, old.span_lo,
                          old.span_hi, old.refinable, old.depth, touched[keep])
            pts = order_points(Points.concat([old] + new), c)
    if pts is not None and len(pts.part):
        # a part left with too few points (a ring whose stretches all refined away): its original
        count = np.bincount(pts.part, minlength=c.n_parts)
        short = np.flatnonzero(~gone & ((c.closed & (count < 3)) | (~c.closed & (count < 2))))
        if len(short):
            steps += len(short)
            pts = order_points(Points.concat([pts.take(np.flatnonzero(~np.isin(pts.part, short))),
                                         _whole(c, short)]), c)
    res = _level_result(layer, c, pts, gone, refined_roots, steps, minimal, vanished)
    return dataclasses.replace(res, refined_xy=np.concatenate(refined_at) if refined_at else np.zeros((0, 2)))


def _whole(c: Curves, parts) -> Points:
    """Every original vertex of ``parts`` (a ring once round)."""
    n_lap = np.where(c.closed[parts], c.n_vertices[parts] + 1, c.n_vertices[parts])
    end = c.ext_w[c.ext_off[parts] + n_lap - 1]
    whole = _originals(c, parts, np.full(len(parts), -0.5), end + 0.5)
    return whole.take(np.flatnonzero(~(c.closed[whole.part] & (whole.anchor >= c.length[whole.part]))))


def _originals(c: Curves, part, a, b, stretch=False) -> Points:
    """The original vertices strictly between arc lengths a and b of each part; with
    ``stretch``, those of the half-open stretch [a, b) (a vertex at a belongs to it, one at b
    to the next stretch: see :func:`has_vertex`)."""
    if stretch:
        eps = arc_eps(c, part)
        a, b = a - eps, b - eps
    xy, w, off = slices(c, part, a, b)
    sid = np.repeat(np.arange(len(part)), np.diff(off))
    inner = np.ones(len(w), dtype=bool)
    inner[off[:-1]] = False
    inner[off[1:] - 1] = False
    return on_curve(part[sid][inner], xy[inner], w[inner],
                     np.full(int(inner.sum()), MAX_DEPTH + 1, dtype=np.int64))


def _curve_cache(cache, layer, tol):
    key = ("curves", id(layer))
    if key not in cache:
        cache[key] = (layer, curves_of(layer, tol))
    return cache[key][1]


def _level_pieces_cached(cache, layer, tol, r):
    key = ("pieces", id(layer))
    if key not in cache:
        cache[key] = (layer, level_pieces(_curve_cache(cache, layer, tol), r * PIECE))
    return cache[key][1]


def _level_result(layer, c: Curves, pts, gone, refined, steps, minimal, vanished) -> GeneralizedLevel:
    vin = int(c.n_vertices.sum())
    if pts is None or len(pts.part) == 0:
        xy = np.zeros((0, 2))
        counts = np.zeros(c.n_parts, dtype=np.int64)
    else:
        xy = pts.xy
        counts = np.bincount(pts.part, minlength=c.n_parts)
    keep = ~gone & (counts > 0)
    order = np.argsort(c.source_part, kind="stable")
    keep_o = order[keep[order]]
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    take = ranges(starts[keep_o], counts[keep_o])
    out_counts = counts[keep_o]
    rep = LevelGeneralization(float(layer.elevation), int(layer.index), int(c.n_parts), vin,
                              int(out_counts.sum()), int(refined), int(steps), int(minimal), int(vanished))
    return GeneralizedLevel(float(layer.elevation), int(layer.index), xy[take],
                            np.concatenate([[0], np.cumsum(out_counts)]).astype(np.int64),
                            c.closed[keep_o], c.contour_id[keep_o], c.part_index[keep_o],
                            c.source_part[keep_o], rep)


def generalize_levels(layers: Sequence[ContourLayer] | LevelSource, params: GeneralizeParams, tol: float,
                      origin=(0.0, 0.0), progress: Callable | None = None,
                      cancelled: Callable[[], bool] | None = None) -> Iterator[GeneralizedLevel]:
    """Generalize level after level, each with its two neighbours (SPEC §17).

    A generator: level *i* is yielded as soon as it is done, and only levels *i − 1* .. *i + 1*
    are held, so memory follows three levels. ``layers`` is a list of :class:`ContourLayer` or
    a level source (``len`` and ``level(i)``, e.g. :class:`~.engine.ContoursSource`), which may
    read the levels on demand.
    """
    def check():
        if cancelled is not None and cancelled():
            raise Cancelled("cancelled")

    n = len(layers)
    get: Callable[[int], ContourLayer] = layers.__getitem__ if isinstance(layers, Sequence) else layers.level
    window = {}
    cache: dict = {}
    for i in range(n):
        check()
        for k in (i - 1, i, i + 1):
            if 0 <= k < n and k not in window:
                window[k] = get(k)
        for k in list(window):
            if k < i - 1:
                lay = window.pop(k)
                for key in [key for key in cache if key[1] == id(lay)]:
                    del cache[key]
        res = generalize_layer(window[i], params, tol, window.get(i - 1), window.get(i + 1),
                               origin, check, cache)
        if progress is not None:
            progress(i + 1, n, res)
        yield res
