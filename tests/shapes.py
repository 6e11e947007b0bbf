"""Synthetic shapes with known medial axes, and a helper that runs the engine on them."""
from __future__ import annotations

import numpy as np

from terrain_skeleton.core import Params, build_layers, compute_skeleton
from terrain_skeleton.core.source import ContoursSource


def ring_parts(parts):
    """[(xy, closed, z, contour_id)] -> arrays for build_layers."""
    xy = np.concatenate([np.asarray(p[0], dtype=float) for p in parts])
    offsets = np.concatenate([[0], np.cumsum([len(p[0]) for p in parts])])
    closed = np.array([p[1] for p in parts], dtype=bool)
    z = np.array([p[2] for p in parts], dtype=float)
    cid = np.array([p[3] if len(p) > 3 else k for k, p in enumerate(parts)], dtype=np.int64)
    return xy, offsets, closed, z, cid, np.zeros(len(parts), dtype=np.int64)


def skeleton(parts, domain=None, **params):
    xy, offsets, closed, z, cid, pidx = ring_parts(parts)
    layers, origin = build_layers(xy, offsets, closed, z, cid, pidx)
    return compute_skeleton(ContoursSource.from_layers(layers, origin), Params(**params), domain=domain)


def circle(n, r=100.0, centre=(0.0, 0.0), rng=None, noise=0.0):
    rng = rng or np.random.default_rng(0)
    t = np.sort(rng.uniform(0, 2 * np.pi, n))
    rr = r * (1 + noise * rng.standard_normal(n)) if noise else r
    return np.column_stack([centre[0] + rr * np.cos(t), centre[1] + rr * np.sin(t)])


def ellipse(n, a, b, angle=0.0, centre=(0.0, 0.0), rng=None, noise=0.0):
    rng = rng or np.random.default_rng(0)
    t = np.sort(rng.uniform(0, 2 * np.pi, n))
    x, y = a * np.cos(t), b * np.sin(t)
    if noise:
        # displace along the normal
        nx, ny = b * np.cos(t), a * np.sin(t)
        norm = np.hypot(nx, ny)
        d = noise * rng.standard_normal(n)
        x, y = x + d * nx / norm, y + d * ny / norm
    c, s = np.cos(angle), np.sin(angle)
    return np.column_stack([centre[0] + c * x - s * y, centre[1] + s * x + c * y])


def rectangle(w, h, step, centre=(0.0, 0.0)):
    """Corners and points every ``step`` along the sides, counter-clockwise, no repeat."""
    x0, y0 = centre[0] - w / 2, centre[1] - h / 2
    nx, ny = int(round(w / step)), int(round(h / step))
    bottom = np.column_stack([x0 + np.linspace(0, w, nx, endpoint=False), np.full(nx, y0)])
    right = np.column_stack([np.full(ny, x0 + w), y0 + np.linspace(0, h, ny, endpoint=False)])
    top = np.column_stack([x0 + w - np.linspace(0, w, nx, endpoint=False), np.full(nx, y0 + h)])
    left = np.column_stack([np.full(ny, x0), y0 + h - np.linspace(0, h, ny, endpoint=False)])
    return np.concatenate([bottom, right, top, left])


def dist_to_segments(pts, segs):
    """Distance of each point to the nearest of segments ((x0, y0), (x1, y1))."""
    pts = np.asarray(pts, dtype=float)
    best = np.full(len(pts), np.inf)
    for (a, b) in segs:
        a, b = np.asarray(a, float), np.asarray(b, float)
        d = b - a
        t = np.clip(((pts - a) @ d) / max(d @ d, 1e-300), 0, 1)
        best = np.minimum(best, np.hypot(*(pts - (a + t[:, None] * d)).T))
    return best


def points_on_segments(segs, step):
    out = []
    for (a, b) in segs:
        a, b = np.asarray(a, float), np.asarray(b, float)
        n = max(2, int(np.hypot(*(b - a)) / step) + 1)
        out.append(a + np.linspace(0, 1, n)[:, None] * (b - a))
    return np.concatenate(out)


def polyline_distance(pts, coords, offsets):
    """Distance of points to a set of polylines (coords[offsets[k]:offsets[k+1]])."""
    segs_a, segs_b = [], []
    for k in range(len(offsets) - 1):
        c = coords[offsets[k]:offsets[k + 1]]
        segs_a.append(c[:-1])
        segs_b.append(c[1:])
    if not segs_a:
        return np.full(len(pts), np.inf)
    seg_a, seg_b = np.concatenate(segs_a), np.concatenate(segs_b)
    pts = np.asarray(pts, float)
    d = seg_b - seg_a
    dd = np.maximum((d * d).sum(1), 1e-300)
    best = np.full(len(pts), np.inf)
    for i in range(0, len(pts), 256):
        p = pts[i:i + 256, None, :]
        t = np.clip(((p - seg_a) * d).sum(-1) / dd, 0, 1)
        proj = seg_a + t[..., None] * d
        best[i:i + 256] = np.hypot(*(p - proj).transpose(2, 0, 1)).min(axis=1)
    return best


def crossing_truth(a, b, sa, sb):
    """Brute force over all pairs: does each query a-b cross a segment sa-sb, properly or
    through a vertex of one (within 1e-7 of the query's length)?"""
    from terrain_skeleton.core.geometry import cross2
    p1, p2, p3, p4 = a[:, None], b[:, None], sa[None], sb[None]
    proper = (cross2(p2 - p1, p3 - p1) * cross2(p2 - p1, p4 - p1) < 0) \
        & (cross2(p4 - p3, p1 - p3) * cross2(p4 - p3, p2 - p3) < 0)
    through = np.zeros_like(proper)
    for v in (p3, p4):                             # a contour vertex inside the query segment
        t = ((v - p1) * (p2 - p1)).sum(axis=-1) / np.maximum(((p2 - p1) ** 2).sum(axis=-1), 1e-300)
        foot = p1 + t[..., None] * (p2 - p1)
        through |= (np.hypot(*(v - foot).transpose(2, 0, 1)) <= 1e-7 * np.hypot(*(p2 - p1).transpose(2, 0, 1))) \
            & (t > 0) & (t < 1)
    return (proper | through).any(axis=1)
