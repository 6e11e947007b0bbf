"""Rays and lines of sight over the TIN (SPEC §16): how far the terrain goes from a contour to
the next level along a ray, and how many contours a line between two points crosses."""
from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from .tin import Tin

#: ray samples: from RAY_START·r to RAY_END·r from p, geometric with ratio RAY_RATIO
RAY_START, RAY_END, RAY_RATIO = 0.02, 50.0, 1.3
#: bisection steps that refine the crossing found between two ray samples
RAY_REFINE = 10
#: :func:`crossing_counts` cuts segments longer than this many times their median (or twice
#: their 99th percentile, if less) into pieces: a level of 4,000 segments whose walls to the hull
#: made the 99th percentile 6.9 km paired every query with every segment (1.4 GB at once, Big
#: Tujunga contoured every 5 m)
LONG_SEGMENT = 8.0
#: :func:`crossing_counts` pairs the queries' pieces with the segments about this many pieces at
#: a time: the pairs' memory follows a chunk, not the call
CROSSING_PIECES = 1 << 16


def open_end_walls(xy: np.ndarray, seg: np.ndarray, hull: np.ndarray):
    """Contour segments ``seg`` (m, 2) of one level, each open line prolonged from both ends
    along its end segment to the convex ``hull`` (h, 2, counter-clockwise): (s, 2) starts and
    ends of walls the terrain crosses the level along.

    A line ends where the data end (the edge of the surveyed or gridded area), which is
    rarely exactly on the hull of all vertices; beyond its end nothing is known, and a line of
    sight that passes there has not shown that the terrain stays on one side.
    """
    sa, sb = xy[seg[:, 0]], xy[seg[:, 1]]
    if len(seg) == 0 or len(hull) < 3:
        return sa, sb
    deg = np.bincount(seg.ravel(), minlength=len(xy))
    end_a = deg[seg[:, 0]] == 1
    end_b = deg[seg[:, 1]] == 1
    tip = np.concatenate([seg[end_a, 0], seg[end_b, 1]])
    back = np.concatenate([seg[end_a, 1], seg[end_b, 0]])
    if len(tip) == 0:
        return sa, sb
    p = xy[tip]
    u = p - xy[back]
    u /= np.maximum(np.hypot(*u.T), 1e-300)[:, None]
    a, b = hull, np.roll(hull, -1, axis=0)
    normal = np.column_stack([(b - a)[:, 1], -(b - a)[:, 0]])         # outward (counter-clockwise hull)
    nu = u @ normal.T                                                   # (t, h)
    gap = ((a[None, :, :] - p[:, None, :]) * normal[None, :, :]).sum(axis=2)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(nu > 0, gap / nu, np.inf)
    reach = np.clip(np.min(t, axis=1), 0.0, None)
    span = float(np.max(hull.max(axis=0) - hull.min(axis=0)))
    reach = np.where(np.isfinite(reach), reach, 0.0) * 1.01 + 1e-6 * span
    return np.concatenate([sa, p]), np.concatenate([sb, p + reach[:, None] * u])


def crossing_counts(a: np.ndarray, b: np.ndarray, sa: np.ndarray, sb: np.ndarray) -> np.ndarray:
    """How many of the segments sa-sb (s, 2) each segment a-b (k, 2) crosses.

    Queries are cut into pieces no longer than the longest indexed segment L; a piece can
    cross only segments whose midpoint is within L of its own (k-d tree pairs), which get the
    exact orientation test; a segment crossed by several pieces of one query counts once. The
    queries are paired in chunks of about :data:`CROSSING_PIECES` pieces.
    """
    k = len(a)
    if k == 0 or len(sa) == 0:
        return np.zeros(k, dtype=np.int64)
    slen = np.hypot(*(sb - sa).T)
    # a few long segments (open lines prolonged to the hull) would make every query piece
    # long and pair it with everything: those beyond twice the 99th percentile, or 8 times the
    # median where more than 1 % are long (a level of few contours, many of them open), are
    # cut into pieces of that length (a query crosses one piece where it crosses the segment;
    # the ends are half-open)
    h = max(min(2.0 * float(np.percentile(slen, 99)), LONG_SEGMENT * float(np.median(slen))), 1e-12)
    if slen.max() > h:
        cut = np.maximum(1, np.ceil(slen / h).astype(np.int64))
        seg_of = np.repeat(np.arange(len(sa)), cut)
        rel = np.arange(len(seg_of)) - np.repeat(np.cumsum(cut) - cut, cut)
        t0, t1 = rel / cut[seg_of], (rel + 1) / cut[seg_of]
        d = (sb - sa)[seg_of]
        sa, sb = sa[seg_of] + t0[:, None] * d, sa[seg_of] + t1[:, None] * d
        # a piece's end is exactly the next piece's start (the same arithmetic)
        sb[:-1] = np.where((seg_of[1:] == seg_of[:-1])[:, None], sa[1:], sb[:-1])
        slen = np.hypot(*(sb - sa).T)
    else:
        seg_of = None
    h = max(float(slen.max()), 1e-12)
    qlen = np.hypot(*(b - a).T)
    pieces = np.maximum(1, np.ceil(qlen / h).astype(np.int64))
    n_seg = int(seg_of[-1]) + 1 if seg_of is not None else len(sa)
    segments = cKDTree(0.5 * (sa + sb))
    ends = np.searchsorted(np.cumsum(pieces), np.arange(CROSSING_PIECES, int(pieces.sum()), CROSSING_PIECES))
    bounds = np.unique(np.concatenate([[0], ends, [k]]))
    counts = np.zeros(k, dtype=np.int64)
    for q0, q1 in zip(bounds[:-1], bounds[1:]):
        counts[q0:q1] = _crossings(a[q0:q1], b[q0:q1], pieces[q0:q1], sa, sb, segments, h, seg_of, n_seg)
    return counts


def _crossings(a, b, pieces, sa, sb, segments: cKDTree, h: float, seg_of, n_seg: int) -> np.ndarray:
    """:func:`crossing_counts` of queries a-b cut into ``pieces`` each, against the segments
    sa-sb (their midpoints in ``segments``, no longer than ``h``; ``seg_of``: the segment each
    piece of a cut one is, None: none cut)."""
    k = len(a)
    owner = np.repeat(np.arange(k), pieces)
    rel = np.arange(len(owner)) - np.repeat(np.cumsum(pieces) - pieces, pieces)
    mid = a[owner] + ((rel + 0.5) / pieces[owner])[:, None] * (b - a)[owner]
    dm = cKDTree(mid).sparse_distance_matrix(segments, h, output_type="ndarray")
    qi, sj = owner[dm["i"]], dm["j"]
    p1, p2, p3, p4 = a[qi], b[qi], sa[sj], sb[sj]
    d12, d34 = p2 - p1, p4 - p3

    def cross(u, v):
        return u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]

    # half-open at the segment ends (an end on the query line counts as on its right side), so
    # a query through a contour vertex crosses the contour once there, or not at all (a touch)
    hit = (((cross(d12, p3 - p1) > 0) != (cross(d12, p4 - p1) > 0))
           & (cross(d34, p1 - p3) * cross(d34, p2 - p3) < 0))
    if seg_of is not None:
        sj = seg_of[sj]
    key = np.unique(qi[hit] * n_seg + sj[hit])
    return np.bincount(key // n_seg, minlength=k)


def _reached(z_below: np.ndarray, z_above: np.ndarray):
    """The heights (k,) at which a ray has reached the level above and below (a relative 1e-9
    short of them; ±inf where there is no such level)."""
    with np.errstate(invalid="ignore"):
        hi = np.where(np.isfinite(z_above), z_above - 1e-9 * np.maximum(1.0, np.abs(z_above)), np.inf)
        lo = np.where(np.isfinite(z_below), z_below + 1e-9 * np.maximum(1.0, np.abs(z_below)), -np.inf)
    return hi, lo


def _near_fraction(h: np.ndarray, z: np.ndarray, z_next: np.ndarray) -> np.ndarray:
    """How far (k,) heights ``h`` have gone from level ``z`` toward ``z_next`` (a share of the
    interval; 0 where there is no such level)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(np.isfinite(z_next), (h - z) / (z_next - z), 0.0)


def _levels(k: int, z, z_below, z_above):
    """The level and its neighbours as (k,) float arrays (a scalar: the same for every ray)."""
    return tuple(np.broadcast_to(np.asarray(v, dtype=float), (k,)) for v in (z, z_below, z_above))


def ray_crossings(tin: Tin, start: np.ndarray, direction: np.ndarray, scale: np.ndarray,
                  z, z_below, z_above, near: np.ndarray | None = None):
    """Distance along rays to where the TIN's height first reaches the next level.

    Each ray walks across the TIN's triangles, edge to edge (all rays a step at once, the rays
    of every level in one walk); in each triangle the height is linear along the ray, so where
    it reaches the level above or below is solved exactly.

    Parameters
    ----------
    tin : the TIN of contour vertices (its height between levels is linear in each triangle)
    start : (k, 2) ray origins (points on the contour of level z)
    direction : (k, 2) unit directions
    scale : (k,) lengths; a ray ends at RAY_END·scale
    z, z_below, z_above : each ray's level and its neighbours (±inf where there is none):
        (k,) arrays, or one level for all
    near : (k,) a TIN triangle near each start (of its contour vertex), where locating it
        begins (-1 or None: from the nearest TIN vertex)

    Returns
    -------
    reach : (k,) distance to the crossing (inf: none within RAY_END·scale; a ray that leaves
        the TIN crosses the next level where it got there up to 2^-7 of the interval: the last
        contour of a slope is the hull)
    up : (k,) bool, the crossing is with the level above
    """
    k = len(start)
    reach = np.full(k, np.inf)
    up = np.zeros(k, dtype=bool)
    if k == 0:
        return reach, up
    vxy, simplices, neighbours, heights = tin.xy, tin.delaunay.simplices, tin.delaunay.neighbors, tin.z
    z, z_below, z_above = _levels(k, z, z_below, z_above)
    hi_t, lo_t = _reached(z_below, z_above)
    limit = RAY_END * scale
    eps = 1e-7 * scale
    cur = tin.locate(start + eps[:, None] * direction, near)[0]
    alive = np.flatnonzero(cur >= 0)
    s_in = np.zeros(k)
    got_there = 1.0 - 2.0 ** -(RAY_REFINE - 3)
    stuck = np.zeros(k, dtype=bool)
    # a ray along an edge (a zero rate) or in a zero-area sliver divides by zero: its step is inf
    with np.errstate(divide="ignore", invalid="ignore"):
        for _ in range(100_000):          # steps of the walk, each over all unfinished rays
            if len(alive) == 0:
                break
            t = cur[alive]
            tri = simplices[t]
            a, b, c = vxy[tri[:, 0]], vxy[tri[:, 1]], vxy[tri[:, 2]]
            o, u = start[alive], direction[alive]
            # barycentric coordinates of o and their rates along u
            ab, ac = b - a, c - a
            den = ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0]
            ao = o - a
            l1 = (ao[:, 0] * ac[:, 1] - ao[:, 1] * ac[:, 0]) / den
            l2 = (ab[:, 0] * ao[:, 1] - ab[:, 1] * ao[:, 0]) / den
            d1 = (u[:, 0] * ac[:, 1] - u[:, 1] * ac[:, 0]) / den
            d2 = (ab[:, 0] * u[:, 1] - ab[:, 1] * u[:, 0]) / den
            lam = np.column_stack([1.0 - l1 - l2, l1, l2])
            dl = np.column_stack([-d1 - d2, d1, d2])
            s_edge = np.where(dl < 0, -lam / dl, np.inf)
            s_edge = np.where(s_edge >= s_in[alive][:, None] - 1e-12 * limit[alive][:, None], s_edge, np.inf)
            j = s_edge.argmin(axis=1)
            s_out = s_edge[np.arange(len(alive)), j]
            zc = heights[tri]
            h0 = (lam * zc).sum(axis=1)
            g = (dl * zc).sum(axis=1)
            s_a = s_in[alive]
            s_end = np.minimum(s_out, limit[alive])
            s_hi = np.where(g > 0, (hi_t[alive] - h0) / g, np.inf)
            s_lo = np.where(g < 0, (lo_t[alive] - h0) / g, np.inf)
            s_hi = np.maximum(s_hi, s_a)
            s_lo = np.maximum(s_lo, s_a)
            hit_hi = s_hi <= s_end
            hit_lo = s_lo <= s_end
            hit = hit_hi | hit_lo
            s_hit = np.where(hit_hi, s_hi, s_lo)
            rows = alive[hit]
            reach[rows] = np.maximum(s_hit[hit], 0.0)
            up[rows] = hit_hi[hit]
            done = hit | (s_out >= limit[alive]) | ~np.isfinite(s_out)
            stuck[alive[~hit & ~np.isfinite(s_out)]] = True
            nxt = neighbours[t, j]
            leave = ~done & (nxt < 0)
            if leave.any():
                # the ray leaves the TIN: the next level if it got (almost) there (the hull is the
                # last contour of a slope)
                he = h0[leave] + g[leave] * s_out[leave]
                r_l = alive[leave]
                f_up = _near_fraction(he, z[r_l], z_above[r_l])
                f_dn = _near_fraction(he, z[r_l], z_below[r_l])
                got = (f_up >= got_there) | (f_dn >= got_there)
                reach[r_l[got]] = s_out[leave][got]
                up[r_l[got]] = f_up[got] >= got_there
            go = ~done & (nxt >= 0)
            cur[alive[go]] = nxt[go]
            s_in[alive[go]] = s_out[go]
            alive = alive[go]
    if stuck.any():                  # through a vertex into a sliver: march those
        idx = np.flatnonzero(stuck)
        reach[idx], up[idx] = _ray_march(tin, start[idx], direction[idx], scale[idx], z[idx], z_below[idx],
                                         z_above[idx])
    return reach, up


def _ray_march(tin: Tin, start: np.ndarray, direction: np.ndarray, scale: np.ndarray,
               z: np.ndarray, z_below: np.ndarray, z_above: np.ndarray):
    """:func:`ray_crossings` by marching: samples along each ray, geometric from RAY_START·scale
    to RAY_END·scale, and a bisection between the last two (for the few rays the edge-to-edge
    walk cannot follow: through a vertex into a sliver).

    Parameters
    ----------
    tin : the TIN of contour vertices (its height between levels is linear in each triangle)
    start : (k, 2) ray origins (points on the contour of level z)
    direction : (k, 2) unit directions
    scale : (k,) lengths; the ray is sampled from RAY_START·scale to RAY_END·scale
    z, z_below, z_above : (k,) each ray's level and its neighbours (±inf where there is none)

    Returns
    -------
    reach : (k,) distance to the crossing (inf: no crossing within RAY_END·scale, or the ray
        left the TIN first)
    up : (k,) bool, the crossing is with the level above
    """
    k = len(start)
    reach = np.full(k, np.inf)
    up = np.zeros(k, dtype=bool)
    if k == 0:
        return reach, up
    n_steps = int(math.ceil(math.log(RAY_END / RAY_START) / math.log(RAY_RATIO))) + 1
    frac = RAY_START * RAY_RATIO ** np.arange(n_steps)
    hi_t, lo_t = _reached(z_below, z_above)

    # march outward; each step's walk starts in the triangle of the step before
    cur = tin.locate(start)[0]
    alive = np.flatnonzero(cur >= 0)
    rows_hit, t_hit, dir_up, exits = [], [], [], []
    for f in frac:
        if len(alive) == 0:
            break
        t = scale[alive] * f
        s, h = tin.walk_from(start[alive] + t[:, None] * direction[alive], cur[alive])
        inside = s >= 0
        hi = inside & (h >= hi_t[alive])
        lo = inside & (h <= lo_t[alive])
        done = hi | lo | ~inside
        rows_hit.append(alive[done])
        t_hit.append(t[done])
        dir_up.append(hi[done])
        exits.append(~inside[done])
        cur[alive[inside]] = s[inside]
        alive = alive[~done]
    rows = np.concatenate(rows_hit) if rows_hit else np.zeros(0, dtype=np.int64)
    b = np.concatenate(t_hit) if t_hit else np.zeros(0)
    going_up = np.concatenate(dir_up) if dir_up else np.zeros(0, dtype=bool)
    exit_ = np.concatenate(exits) if exits else np.zeros(0, dtype=bool)
    a = np.where(b > scale[rows] * frac[0] * (1 + 1e-9), b / RAY_RATIO, 0.0)
    s0, d0, tri0 = start[rows], direction[rows], cur[rows]
    hi_r, lo_r = hi_t[rows], lo_t[rows]
    # bisection between the last sample before the event and the first after it
    for _ in range(RAY_REFINE):
        m = 0.5 * (a + b)
        s, h = tin.walk_from(s0 + m[:, None] * d0, tri0)
        inside = s >= 0
        reached = ~inside | np.where(going_up, h >= hi_r, h <= lo_r)
        reached |= exit_ & inside & ((h >= hi_r) | (h <= lo_r))
        b = np.where(reached, m, b)
        a = np.where(reached, a, m)
        tri0 = np.where(inside & ~reached, s, tri0)
    # a ray that leaves the TIN crosses the next level if it got (almost) there: the last
    # contour of a slope is the hull
    if exit_.any():
        _, h = tin.walk_from(s0 + a[:, None] * d0, tri0)
        h = np.where(np.isfinite(h), h, z[rows])
        frac_up = _near_fraction(h, z[rows], z_above[rows])
        frac_dn = _near_fraction(h, z[rows], z_below[rows])
        near = 1.0 - 2.0 ** -(RAY_REFINE - 3)
        going_up = np.where(exit_, frac_up >= near, going_up)
        keep = ~exit_ | (frac_up >= near) | (frac_dn >= near)
        rows, b, going_up = rows[keep], b[keep], going_up[keep]
    reach[rows] = b
    up[rows] = going_up
    return reach, up


def slope_side(up: np.ndarray) -> np.ndarray:
    """The side s of a skeleton point from the slope at its contour: the terrain going down
    outward (the crossing is with the level below) makes the inside a ridge (+1); going up,
    a valley (-1)."""
    return np.where(up, -1, 1).astype(np.int8)
