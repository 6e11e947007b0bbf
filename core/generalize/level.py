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

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable, Iterator, Sequence

import numpy as np
from scipy.spatial import cKDTree

from ..model import Cancelled, ContourLayer, InputError, _is_real

METHODS = ("vector", "raster")

#: refinement halves the radius (or cell) at most this many times, then uses the original
MAX_DEPTH = 6
#: the plain walk handles a long part in pieces of this many vertices, joined at kept vertices
CHUNK = 256
#: contour segments are cut into pieces of at most this many SVO for the nearest-piece search
PIECE = 1.0
#: nearest segment pieces looked at per test point
K_NEAREST = 16
#: break points and points on the curve closer than this (relative) in arc length are one
_W_EPS = 1e-11
#: a test piece shorter than this fraction of the SVO that is still not proved inside fails
MIN_TEST = 1e-6


@dataclass(frozen=True)
class GeneralizeParams:
    """Parameters of Li–Openshaw generalization (SPEC §8, §12, §13).

    Parameters
    ----------
    method : {"vector", "raster"}
    source_scale, target_scale : float
        Scale denominators Ss and St.
    svo_mm : float
        Smallest drawable diameter D on the target map, millimetres.
    svo : float or None
        The SVO given directly in ground units (the CRS's unit); replaces ``D · (St − Ss)``.
    topology : bool
        Keep every part inside its region (SPEC §17); off: plain Li–Openshaw.
    drop_small_rings : bool
        A ring too small to give three points vanishes instead of becoming a minimal ring.
    metres_per_unit : float
        Length of the CRS's unit in metres.
    """

    method: str = "vector"
    source_scale: float = 10_000.0
    target_scale: float = 50_000.0
    svo_mm: float = 0.6
    svo: float | None = None
    topology: bool = True
    drop_small_rings: bool = False
    metres_per_unit: float = 1.0

    def __post_init__(self):
        if self.method not in METHODS:
            raise InputError(f"method must be one of {', '.join(METHODS)}, not {self.method!r}")
        for name in ("source_scale", "target_scale", "svo_mm", "metres_per_unit"):
            value = getattr(self, name)
            if not (_is_real(value) and math.isfinite(value) and value > 0):
                raise InputError(f"{name.replace('_', '-')} must be a positive number, not {value!r}")
        if self.svo is None and self.target_scale <= self.source_scale:
            raise InputError(
                f"target scale 1:{self.target_scale:g} is not smaller than source scale "
                f"1:{self.source_scale:g}; generalization goes to a smaller scale (larger denominator)")
        if self.svo is not None and not (math.isfinite(self.svo) and self.svo > 0):
            raise InputError(f"svo must be a positive distance in ground units, not {self.svo!r}")

    @property
    def svo_metres(self) -> float:
        """``D · (St − Ss)`` in metres (SPEC §8)."""
        return self.svo_mm / 1000.0 * (self.target_scale - self.source_scale)

    @property
    def radius(self) -> float:
        """The SVO in the coordinates' unit: circle radius (vector) or cell size (raster)."""
        if self.svo is not None:
            return float(self.svo)
        return self.svo_metres / self.metres_per_unit


def svo_line(params: GeneralizeParams) -> str:
    """The SVO of ``params`` in words, for the report."""
    what = "circle radius" if params.method == "vector" else "grid cell"
    if params.svo is not None:
        return f"SVO {params.radius:g} ground units (given): Li-Openshaw {params.method} mode, {what} {params.radius:g}"
    return (f"SVO = {params.svo_metres:g} m (1:{params.source_scale:g} -> 1:{params.target_scale:g}, "
            f"{params.svo_mm:g} mm): Li-Openshaw {params.method} mode, {what} {params.radius:g} ground units")


@dataclass(frozen=True)
class LevelGeneralization:
    """Counts of one level's generalization."""

    elevation: float
    index: int
    parts: int
    vertices_in: int
    vertices_out: int
    #: stretches of the plain generalization that left their region and were refined
    refined_stretches: int = 0
    #: refinement steps in all (a stretch may be refined several times)
    refinements: int = 0
    minimal_rings: int = 0
    vanished_rings: int = 0


@dataclass(frozen=True)
class GeneralizedLevel:
    """Generalized parts of one level, local coordinates, in the order of the input layer.

    ``xy[offsets[k]:offsets[k+1]]`` is part k (a closed part does not repeat its first vertex);
    a vanished ring has no part here. ``source_part`` is the part's index in the input layer.
    """

    elevation: float
    index: int
    xy: np.ndarray
    offsets: np.ndarray
    closed: np.ndarray
    contour_id: np.ndarray
    part_index: np.ndarray
    source_part: np.ndarray
    report: LevelGeneralization
    #: (k, 2) where the plain generalization left its region: the stretches refined first
    refined_xy: np.ndarray = None


@dataclass(frozen=True)
class GeneralizeReport:
    """Totals of a run, with the lines both doors print."""

    levels: tuple
    radius: float
    params: GeneralizeParams

    def total(self, name: str) -> int:
        return int(sum(getattr(lev, name) for lev in self.levels))

    def lines(self) -> list:
        vin, vout = self.total("vertices_in"), self.total("vertices_out")
        out = [f"{self.total('parts')} contour parts on {len(self.levels)} levels: "
               f"{vin} vertices -> {vout} ({100.0 * (1 - vout / vin) if vin else 0:.1f} % fewer)"]
        if self.params.topology:
            out.append(f"topology safety: {self.total('refined_stretches')} stretches left their "
                       f"region and were refined ({self.total('refinements')} refinement steps)")
        else:
            out.append("topology safety off: generalized contours may cross")
        if self.total("minimal_rings"):
            out.append(f"{self.total('minimal_rings')} rings smaller than the SVO kept as minimal rings")
        if self.total("vanished_rings"):
            out.append(f"{self.total('vanished_rings')} rings smaller than the SVO dropped")
        return out


# --------------------------------------------------------------------------------------------
# curves of one level: cleaned parts, arc length, two laps of every ring


@dataclass(frozen=True)
class _Curves:
    """The parts of a level as walkable curves.

    ``ext_xy[ext_off[k]:ext_off[k+1]]`` is part k: an open part's vertices, or two laps of a
    ring (its first vertex three times), so that any stretch of a ring is one slice; ``ext_w``
    is the arc length from the part's first vertex. ``key`` = ``ext_w + shift[part]`` is sorted
    over all parts, for vectorized searches.
    """

    ext_xy: np.ndarray
    ext_w: np.ndarray
    ext_off: np.ndarray
    key: np.ndarray
    shift: np.ndarray
    closed: np.ndarray
    length: np.ndarray        # (m,) perimeter of a ring, length of an open part
    n_vertices: np.ndarray    # (m,) distinct vertices (a ring without its closing vertex)
    source_part: np.ndarray   # (m,) index of the part in the layer
    contour_id: np.ndarray
    part_index: np.ndarray

    @property
    def n_parts(self) -> int:
        return len(self.closed)


def _ranges(starts, counts):
    counts = np.asarray(counts, dtype=np.int64)
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    rel = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    return np.repeat(np.asarray(starts, dtype=np.int64), counts) + rel


def _curves(layer: ContourLayer, tol: float) -> _Curves:
    xy = np.asarray(layer.xy, dtype=float).reshape(-1, 2)
    offsets = np.asarray(layer.offsets, dtype=np.int64)
    closed = np.asarray(layer.closed, dtype=bool)
    m = len(closed)
    counts = np.diff(offsets)
    pid = np.repeat(np.arange(m), counts)
    # drop repeated consecutive vertices and a ring's repeated closing vertex
    keep = np.ones(len(xy), dtype=bool)
    if len(xy) > 1:
        same = np.flatnonzero((pid[1:] == pid[:-1]) & (np.hypot(*(xy[1:] - xy[:-1]).T) <= tol)) + 1
        # the later of two repeated vertices goes, but an open part keeps its very end point
        last = np.zeros(len(xy), dtype=bool)
        last[offsets[1:][counts > 0] - 1] = True
        at_end = last[same] & ~closed[pid[same]]
        keep[same[~at_end]] = False
        keep[same[at_end] - 1] = False
        keep[offsets[:-1][counts > 0]] = True
    xy, pid = xy[keep], pid[keep]
    counts = np.bincount(pid, minlength=m)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    last = starts + counts - 1
    has = counts > 1
    back = np.zeros(m, dtype=bool)
    back[has] = np.hypot(*(xy[last[has]] - xy[starts[has]]).T) <= tol
    drop = np.zeros(len(xy), dtype=bool)
    drop[last[back & closed]] = True
    xy, pid = xy[~drop], pid[~drop]
    counts = np.bincount(pid, minlength=m)
    closed = (closed | back) & (counts >= 3)
    good = np.flatnonzero(counts >= 2)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    # extended vertex lists: open part as is, ring as v0..v(n-1) v0 v1..v(n-1) v0
    n = counts[good]
    ring = closed[good]
    ext_n = np.where(ring, 2 * n + 1, n)
    local = np.arange(int(ext_n.sum())) - np.repeat(np.cumsum(ext_n) - ext_n, ext_n)
    nn = np.repeat(n, ext_n)
    src = np.repeat(starts[good], ext_n) + local % nn
    ext_xy = xy[src]
    ext_off = np.concatenate([[0], np.cumsum(ext_n)]).astype(np.int64)
    epid = np.repeat(np.arange(len(good)), ext_n)
    step = np.zeros(len(ext_xy))
    if len(ext_xy) > 1:
        step[1:] = np.hypot(*(ext_xy[1:] - ext_xy[:-1]).T)
    step[ext_off[:-1]] = 0.0
    w = np.cumsum(step)
    w -= w[ext_off[:-1]][epid]
    full = w[ext_off[1:] - 1] if len(good) else np.zeros(0)
    length = np.where(ring, full / 2.0, full)
    # exact perimeter: the arc length at the second occurrence of v0
    if ring.any():
        length[ring] = w[ext_off[:-1][ring] + n[ring]]
    shift = np.concatenate([[0.0], np.cumsum(full + 1.0)[:-1]]) if len(good) else np.zeros(0)
    key = w + shift[epid]
    return _Curves(ext_xy, w, ext_off, key, shift, ring, length, n, good,
                   np.asarray(layer.contour_id, dtype=np.int64)[good],
                   np.asarray(layer.part_index, dtype=np.int64)[good])


def _point_at(c: _Curves, part: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(k, 2) points at arc length ``w`` along the extended curves of ``part``."""
    if len(part) == 0:
        return np.zeros((0, 2))
    key = w + c.shift[part]
    j = np.searchsorted(c.key, key, side="right")
    lo_lim = c.ext_off[part]
    hi_lim = c.ext_off[part + 1] - 1
    j = np.clip(j, lo_lim + 1, np.maximum(hi_lim, lo_lim + 1))
    j = np.minimum(j, hi_lim)
    i = np.maximum(j - 1, lo_lim)
    seg = c.ext_w[j] - c.ext_w[i]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(seg > 0, (w - c.ext_w[i]) / seg, 0.0)
    t = np.clip(t, 0.0, 1.0)[:, None]
    # exact at the vertices: (1 - t) a + t b
    return (1.0 - t) * c.ext_xy[i] + t * c.ext_xy[j]


def _slices(c: _Curves, part: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Sub-curves of ``part`` from arc length a to b (a < b, on the extended curve): the
    points at a and b and the vertices strictly between.

    Returns
    -------
    xy : (v, 2), w : (v,), offsets : (s + 1,)
    """
    ia = np.searchsorted(c.key, a + c.shift[part], side="right")
    ib = np.searchsorted(c.key, b + c.shift[part], side="left")
    inner = np.maximum(ib - ia, 0)
    counts = inner + 2
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    total = int(offsets[-1])
    xy = np.zeros((total, 2))
    w = np.zeros(total)
    xy[offsets[:-1]] = _point_at(c, part, a)
    w[offsets[:-1]] = a
    xy[offsets[1:] - 1] = _point_at(c, part, b)
    w[offsets[1:] - 1] = b
    src = _ranges(ia, inner)
    dst = _ranges(offsets[:-1] + 1, inner)
    xy[dst] = c.ext_xy[src]
    w[dst] = c.ext_w[src]
    return xy, w, offsets


def _vertices_between(c: _Curves, part, a, b) -> np.ndarray:
    """How many vertices of the extended curve lie strictly between arc lengths a < b."""
    ia = np.searchsorted(c.key, a + c.shift[part], side="right")
    ib = np.searchsorted(c.key, b + c.shift[part], side="left")
    return np.maximum(ib - ia, 0)


def _eps(c: _Curves, part) -> np.ndarray:
    """Arc lengths of one part closer than this are one point."""
    return _W_EPS * (1.0 + c.length[part])


def _has_vertex(c: _Curves, part, a, b, open_start=None) -> np.ndarray:
    """Does the stretch a..b hold a vertex of the original?

    Stretches are half-open, [a, b): a vertex at a break point (on a grid line, or where a
    circle meets the curve) belongs to the stretch that starts there, so that consecutive
    stretches share out every vertex and a corner at a break point is never cut. Where
    ``open_start`` is True the stretch's start point is itself a generalized point (a part's or a
    chunk's end point), which stands for a vertex there: (a, b).
    """
    eps = _eps(c, part)
    lo = a - eps
    if open_start is not None:
        lo = np.where(open_start, a + eps, lo)
    return _vertices_between(c, part, lo, b - eps) > 0


# --------------------------------------------------------------------------------------------
# the two walks: break points of stretches along many curves at once


def _walk_vector(xy, w, offsets, radius):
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
    dup[1:] = (curve[1:] == curve[:-1]) & (bw[1:] - bw[:-1] <= _W_EPS * (1.0 + np.abs(bw[1:])))
    curve, bxy, bw = curve[~dup], bxy[~dup], bw[~dup]
    off = np.concatenate([[0], np.cumsum(np.bincount(curve, minlength=s))]).astype(np.int64)
    return bxy, bw, off


def _walk_raster(xy, w, offsets, cell, origin):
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


# --------------------------------------------------------------------------------------------
# generalized points with what they stand for


@dataclass(frozen=True)
class _Points:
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

    def take(self, idx) -> "_Points":
        return _Points(*(getattr(self, f)[idx] for f in self.__dataclass_fields__))

    @staticmethod
    def concat(items) -> "_Points":
        return _Points(*(np.concatenate([getattr(p, f) for p in items])
                         for f in _Points.__dataclass_fields__))


def _on_curve(part, xy, w, depth=None) -> _Points:
    k = len(part)
    return _Points(part, xy, w.copy(), w.copy(), w.copy(), w.copy(), w.copy(),
                   np.zeros(k, dtype=bool), np.zeros(k, dtype=np.int64) if depth is None else depth,
                   np.ones(k, dtype=bool))


def _representatives(part, bxy, bw, off, which, depth) -> _Points:
    """Midpoints of the stretches ``(k, k+1)`` for break point indices ``which``."""
    a, b = bw[which], bw[which + 1]
    quarter = 0.25 * (b - a)
    k = len(which)
    return _Points(part, 0.5 * (bxy[which] + bxy[which + 1]), 0.5 * (a + b), a, b,
                   a + quarter, b - quarter, np.ones(k, dtype=bool), depth, np.ones(k, dtype=bool))


def _walk(method, xy, w, off, radius, origin):
    if method == "vector":
        bxy, bw, boff = _walk_vector(xy, w, off, radius)
        return bxy, bw, boff, None
    return _walk_raster(xy, w, off, radius, origin)


def _stretch_points(method, c: _Curves, part, xy, w, off, radius, depth, origin, keep_ends=True):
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
    which = which[_has_vertex(c, part[cid[which]], bw[which], bw[which + 1],
                              open_start=keep_ends & (local[which] == 0))]
    reps = _representatives(part[cid[which]], bxy, bw, boff, which, depth[cid[which]])
    if not keep_ends:
        return reps
    firsts, lasts = boff[:-1], boff[1:] - 1
    return _Points.concat([reps, _on_curve(part, bxy[firsts], bw[firsts], depth.copy()),
                           _on_curve(part, bxy[lasts], bw[lasts], depth.copy())])


def _ring_points(method, c: _Curves, rings, radius, origin):
    """Generalized points of whole rings: one representative per stretch, the last (partial)
    stretch included; raster mode joins a first and last stretch in the same cell."""
    a = np.zeros(len(rings))
    xy, w, off = _slices(c, rings, a, c.length[rings])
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
    return pts.take(np.flatnonzero(_has_vertex(c, pts.part, pts.stretch_a, pts.stretch_b)))


def _order(pts: _Points, c: _Curves) -> _Points:
    """Sort points along their parts (rings by anchor modulo the perimeter) and drop
    repeated ones."""
    ring = c.closed[pts.part]
    per = c.length[pts.part]
    anchor = np.where(ring, np.mod(pts.anchor, np.where(per > 0, per, 1.0)), pts.anchor)
    pts = _Points(pts.part, pts.xy, anchor, pts.stretch_a, pts.stretch_b, pts.span_lo, pts.span_hi,
                  pts.refinable, pts.depth, pts.new)
    order = np.lexsort((~pts.refinable, anchor, pts.part))
    pts = pts.take(order)
    n = len(pts.part)
    dup = np.zeros(n, dtype=bool)
    if n > 1:
        same = pts.part[1:] == pts.part[:-1]
        on = ~pts.refinable[1:] & ~pts.refinable[:-1]
        near = np.abs(anchor[order][1:] - anchor[order][:-1]) <= _W_EPS * (1.0 + np.abs(anchor[order][1:]))
        dup[1:] = same & ((pts.xy[1:] == pts.xy[:-1]).all(axis=1) | (on & near))
    return pts.take(np.flatnonzero(~dup))


# --------------------------------------------------------------------------------------------
# the region test (SPEC §17)


@dataclass(frozen=True)
class _Pieces:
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
    table: np.ndarray = None


def _level_pieces(c: _Curves, max_len: float):
    """One lap of every curve as pieces of length <= max_len:
    (a, b, part, w0, w1, pa, pb, pw0, pw1), the last four of the segment cut."""
    n = c.n_vertices
    lap = np.where(c.closed, n + 1, n)          # one lap: first vertex again at the end of a ring
    idx = _ranges(c.ext_off[:-1], lap)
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


def _pieces(own, others, max_len) -> _Pieces:
    """The pieces of a window: its own level's (with their parts) and the adjacent levels'."""
    others = [(o[0], o[1], np.full(len(o[0]), -1, dtype=np.int64)) + tuple(o[3:]) for o in others]
    a, b, part, w0, w1, pa, pb, pw0, pw1 = (np.concatenate(x) for x in zip(own, *others))
    half = 0.5 * float(np.hypot(*(b - a).T).max()) if len(a) else 0.0
    d = b - a
    table = np.vstack([a.T, d.T, _inverse((d * d).sum(axis=1)), part, w0, w1, pw0, pw1])
    return _Pieces(a, b, part, w0, w1, pa, pb, pw0, pw1, half, cKDTree(0.5 * (a + b)) if len(a) else None,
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


def _near(pieces: _Pieces, x, k):
    """The k pieces nearest the points x (by midpoint), as (k, m) indices, and for each point
    the least midpoint distance of any piece not among them (inf: there is none)."""
    k = min(k, len(pieces.a))
    dmid, nb = pieces.tree.query(x, k=k)
    if k == 1:
        dmid, nb = dmid[:, None], nb[:, None]
    reach = dmid[:, -1] if k < len(pieces.a) else np.full(len(x), np.inf)
    return np.ascontiguousarray(nb.T, dtype=np.int32 if len(pieces.a) < 2 ** 31 else np.int64), reach


def _bound(pieces: _Pieces, c: _Curves, x0, x1, sp, lo, hi, nb, reach, own_cap=None) -> _Bound:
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
    P = c.length[sp]
    wrap = np.flatnonzero(ring & (hi >= P))
    seam = np.flatnonzero(ring & (lo <= 0))
    if len(wrap):
        inspan[:, wrap] |= (w1[:, wrap] + P[wrap] >= lo[wrap]) & (w0[:, wrap] + P[wrap] <= hi[wrap])
    if len(seam):
        inspan[:, seam] |= (w1[:, seam] - P[seam] >= lo[seam]) & (w0[:, seam] - P[seam] <= hi[seam])
    inspan &= same
    own = np.where(inspan, np.maximum(d0, d1), np.inf).min(axis=0)
    if own_cap is not None:
        own = np.minimum(own, own_cap)
    # the same bound for the whole segment a piece was cut from, where all of it is in the span
    # (a straight run cut into pieces shorter than the test piece still bounds it in one)
    whole = (pw0 >= lo) & (pw1 <= hi)
    if len(wrap):
        whole[:, wrap] |= (pw0[:, wrap] + P[wrap] >= lo[wrap]) & (pw1[:, wrap] + P[wrap] <= hi[wrap])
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


def _leaves_region(pieces: _Pieces, c: _Curves, p0, p1, part, lo, hi, min_test, link=None):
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


# --------------------------------------------------------------------------------------------
# one level


def _segments(pts: _Points, c: _Curves):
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


def _spans(pts: _Points, c: _Curves, i, j):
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


def _link(pts: _Points, c: _Curves, i, j):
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
    eps = _eps(c, part)
    ok = (w1 >= w0) & (_vertices_between(c, part, w0 + eps, w1 - eps) == 0)
    return _point_at(c, part, w0), _point_at(c, part, w1), ok


def _exact(pts: _Points, c: _Curves, i, j):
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
        out[k] = _vertices_between(c, pts.part[i][k], a[k], b[k]) == 0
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
        xy, w, off = _slices(c, cp, a, b)
        pieces.append(_stretch_points(method, c, cp, xy, w, off, np.full(len(cp), r),
                                      np.zeros(len(cp), dtype=np.int64), origin))
    minimal = vanished = 0
    gone = np.zeros(c.n_parts, dtype=bool)
    if len(rings):
        rp = _ring_points(method, c, rings, r, origin)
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
                pieces.append(_on_curve(sp, _point_at(c, sp, thirds), thirds))
        pieces.append(rp)
    pts = _order(_Points.concat(pieces), c) if pieces else None
    refined_roots = 0
    steps = 0
    refined_at = []
    if params.topology and pts is not None and len(pts.part):
        own = _level_pieces_cached(cache, layer, tol, r)
        others = [_level_pieces_cached(cache, lay, tol, r) for lay in (below, above) if lay is not None]
        win = _pieces(own, others, r * PIECE)
        rounds = MAX_DEPTH + 3
        for rnd in range(rounds):
            check()
            i, j = _segments(pts, c)
            test = (pts.new[i] | pts.new[j]) & ~_exact(pts, c, i, j)
            t = np.flatnonzero(test)
            lo, hi = _spans(pts, c, i[t], j[t])
            bad = _leaves_region(win, c, pts.xy[i[t]], pts.xy[j[t]], pts.part[i[t]], lo, hi,
                                 MIN_TEST * r, _link(pts, c, i[t], j[t]))
            if not bad.any():
                break
            if rnd == rounds - 1:
                # not settled within the rounds (never seen): those parts become their originals
                left = np.unique(pts.part[i[t][bad]])
                steps += len(left)
                pts = _order(_Points.concat([pts.take(np.flatnonzero(~np.isin(pts.part, left))),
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
                xy, w, off = _slices(c, pts.part[finer], pts.stretch_a[finer], pts.stretch_b[finer])
                new.append(_stretch_points(method, c, pts.part[finer], xy, w, off, r / 2.0 ** d, d, origin,
                                           keep_ends=False))
            keep = np.ones(len(pts.part), dtype=bool)
            keep[refine] = False
            # the neighbours of a refined point are new too: whatever the refinement gives
            # (even nothing), every segment it leaves between old points is tested again
            touched = np.zeros(len(pts.part), dtype=bool)
            touched[i[~keep[j]]] = True
            touched[j[~keep[i]]] = True
            old = pts.take(np.flatnonzero(keep))
            old = _Points(old.part, old.xy, old.anchor, old.stretch_a, old.stretch_b, old.span_lo,
                          old.span_hi, old.refinable, old.depth, touched[keep])
            pts = _order(_Points.concat([old] + new), c)
    if pts is not None and len(pts.part):
        # a part left with too few points (a ring whose stretches all refined away): its original
        count = np.bincount(pts.part, minlength=c.n_parts)
        short = np.flatnonzero(~gone & ((c.closed & (count < 3)) | (~c.closed & (count < 2))))
        if len(short):
            steps += len(short)
            pts = _order(_Points.concat([pts.take(np.flatnonzero(~np.isin(pts.part, short))),
                                         _whole(c, short)]), c)
    res = _level_result(layer, c, pts, gone, refined_roots, steps, minimal, vanished)
    return dataclasses.replace(res, refined_xy=np.concatenate(refined_at) if refined_at else np.zeros((0, 2)))


def _whole(c: _Curves, parts) -> _Points:
    """Every original vertex of ``parts`` (a ring once round)."""
    n_lap = np.where(c.closed[parts], c.n_vertices[parts] + 1, c.n_vertices[parts])
    end = c.ext_w[c.ext_off[parts] + n_lap - 1]
    whole = _originals(c, parts, np.full(len(parts), -0.5), end + 0.5)
    return whole.take(np.flatnonzero(~(c.closed[whole.part] & (whole.anchor >= c.length[whole.part]))))


def _originals(c: _Curves, part, a, b, stretch=False) -> _Points:
    """The original vertices strictly between arc lengths a and b of each part; with
    ``stretch``, those of the half-open stretch [a, b) (a vertex at a belongs to it, one at b
    to the next stretch: see :func:`_has_vertex`)."""
    if stretch:
        eps = _eps(c, part)
        a, b = a - eps, b - eps
    xy, w, off = _slices(c, part, a, b)
    sid = np.repeat(np.arange(len(part)), np.diff(off))
    inner = np.ones(len(w), dtype=bool)
    inner[off[:-1]] = False
    inner[off[1:] - 1] = False
    return _on_curve(part[sid][inner], xy[inner], w[inner],
                     np.full(int(inner.sum()), MAX_DEPTH + 1, dtype=np.int64))


def _curve_cache(cache, layer, tol):
    key = ("curves", id(layer))
    if key not in cache:
        cache[key] = (layer, _curves(layer, tol))
    return cache[key][1]


def _level_pieces_cached(cache, layer, tol, r):
    key = ("pieces", id(layer))
    if key not in cache:
        cache[key] = (layer, _level_pieces(_curve_cache(cache, layer, tol), r * PIECE))
    return cache[key][1]


def _level_result(layer, c: _Curves, pts, gone, refined, steps, minimal, vanished) -> GeneralizedLevel:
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
    take = _ranges(starts[keep_o], counts[keep_o])
    out_counts = counts[keep_o]
    rep = LevelGeneralization(float(layer.elevation), int(layer.index), int(c.n_parts), vin,
                              int(out_counts.sum()), int(refined), int(steps), int(minimal), int(vanished))
    return GeneralizedLevel(float(layer.elevation), int(layer.index), xy[take],
                            np.concatenate([[0], np.cumsum(out_counts)]).astype(np.int64),
                            c.closed[keep_o], c.contour_id[keep_o], c.part_index[keep_o],
                            c.source_part[keep_o], rep)


def generalize_levels(layers: Sequence[ContourLayer], params: GeneralizeParams, tol: float,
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
    get = layers.level if hasattr(layers, "level") else layers.__getitem__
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
