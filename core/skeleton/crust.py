"""The crust of a level (SPEC §3–§5): its Delaunay triangulation with the Voronoi vertices,
Gold & Snoeyink's one-step crust test, and the cleaning and chaining of a points-mode crust.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from ..chains import order_chains
from ..geometry import circumcentres, cluster, cross2, delaunay_edges, triangulate
from ..hull import hull_vertices, in_convex_polygon
from ..levels import extent_of
from ..model import Cancelled, ContourLayer, InputError, Params
from .branches import close_rings
from .sampling import Samples, ring_links, ring_orientation


@dataclass(frozen=True)
class Triangulation:
    """Delaunay triangulation of a layer's samples with its Voronoi vertices and edges."""

    simplices: np.ndarray   # (t, 3)
    centres: np.ndarray     # (t, 2) circumcentres = Voronoi vertices
    radii: np.ndarray       # (t,)
    p: np.ndarray           # (e,) Delaunay edges
    q: np.ndarray
    left: np.ndarray        # (e,) triangle on one side
    right: np.ndarray       # (e,) triangle on the other, -1 on the convex hull
    apex: np.ndarray        # (e,) vertex of `left` opposite the edge
    delaunay: Any = field(default=None, repr=False, compare=False)   # scipy.spatial.Delaunay

    @property
    def points(self) -> np.ndarray:
        return self.delaunay.points

    def locate(self, points: np.ndarray, rel_eps: float = 1e-9) -> np.ndarray:
        """The triangle strictly containing each point (k, 2): -1 outside the convex hull, -2
        on (within ``rel_eps`` in barycentric terms of) a triangle's edge or in a flat one."""
        if len(points) == 0:
            return np.zeros(0, dtype=np.int64)
        points = np.asarray(points, dtype=float)
        d = self.delaunay
        xy = d.points
        # qhull's walk from the previous point's triangle (points come in runs along their
        # contours)
        self._barycentric_transforms()
        cur = d.find_simplex(points).astype(np.int64)
        found = cur >= 0
        # on an edge (within rel_eps), or in a flat triangle, by the barycentric coordinates
        clear = found & self.inside(points, np.maximum(cur, 0), rel_eps)
        t = np.where(clear, cur, -2)
        # a point strictly inside a triangle is inside the hull; of the others, those outside
        # the hull are -1, those inside it (qhull found them in no triangle, or on an edge) on
        # the hull's border or an edge: -2
        rest = np.flatnonzero(~clear)
        if len(rest):
            t[rest[~in_convex_polygon(points[rest], xy[self._hull_ring])]] = -1
        return t

    def inside(self, points: np.ndarray, triangles: np.ndarray, rel_eps: float = 1e-9) -> np.ndarray:
        """(k,) bool: does each point lie strictly inside its triangle (beyond ``rel_eps`` of
        every edge in barycentric terms, the triangle not flat)? :meth:`locate`'s test of the
        triangle qhull's walk found."""
        xy = self.delaunay.points
        simplices = self.delaunay.simplices
        pa, pb, pc = (xy[simplices[triangles, i]] for i in range(3))
        ab, ac, ap = pb - pa, pc - pa, np.asarray(points, dtype=float) - pa
        den = cross2(ab, ac)
        with np.errstate(divide="ignore", invalid="ignore"):
            l1 = cross2(ap, ac) / den
            l2 = cross2(ab, ap) / den
        lam_min = np.minimum(np.minimum(l1, l2), 1.0 - l1 - l2)
        size2 = np.maximum(ab ** 2, ac ** 2).sum(axis=1)
        return (lam_min > rel_eps) & (np.abs(den) > rel_eps * size2)

    @functools.cached_property
    def _hull_ring(self) -> np.ndarray:
        """The convex hull's vertices counter-clockwise (for :func:`in_convex_polygon`)."""
        d = self.delaunay
        xy = d.points
        return hull_vertices(xy)

    def _barycentric_transforms(self) -> None:
        """Give qhull's point location its barycentric transforms, computed here with numpy
        (scipy computes them one triangle at a time through LAPACK, far slower on a level of
        refined samples: docs/performance.md); a scipy without the slot computes its own."""
        d = self.delaunay
        if getattr(d, "_transform", 0) is not None:
            return
        d._transform = barycentric_transforms(d.points, d.simplices)


def barycentric_transforms(xy: np.ndarray, simplices: np.ndarray) -> np.ndarray:
    """(t, 3, 2) the affine maps of scipy's ``Delaunay.transform``: ``T[:2]`` the inverse of
    the matrix of columns a − c and b − c, ``T[2]`` the vertex c; NaN for a triangle whose
    matrix is singular to machine precision (reciprocal condition number below eps), as scipy
    marks them."""
    a, b, c = (xy[simplices[:, i]] for i in range(3))
    m00, m01 = a[:, 0] - c[:, 0], b[:, 0] - c[:, 0]
    m10, m11 = a[:, 1] - c[:, 1], b[:, 1] - c[:, 1]
    det = m00 * m11 - m01 * m10
    out = np.empty((len(simplices), 3, 2))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        out[:, 0, 0], out[:, 0, 1] = m11 / det, -m01 / det
        out[:, 1, 0], out[:, 1, 1] = -m10 / det, m00 / det
        # reciprocal condition number in the 1-norm
        norm = np.maximum(np.abs(m00) + np.abs(m10), np.abs(m01) + np.abs(m11))
        inv_norm = np.maximum(np.abs(out[:, 0, 0]) + np.abs(out[:, 1, 0]), np.abs(out[:, 0, 1]) + np.abs(out[:, 1, 1]))
        bad = ~(1.0 / (norm * inv_norm) >= np.finfo(float).eps)
    out[:, 2] = c
    out[bad, :2] = np.nan
    return out


def triangulation(xy: np.ndarray) -> Triangulation:
    simplices, neighbors, dl = triangulate(xy, keep=True)
    centres, radii = circumcentres(xy, simplices)
    p, q, left, right, apex = delaunay_edges(simplices, neighbors)
    return Triangulation(simplices, centres, radii, p, q, left, right, apex, dl)


def one_step_crust(xy: np.ndarray, tri: Triangulation) -> np.ndarray:
    """Gold & Snoeyink's one-step test for every Delaunay edge.

    Edge pq with dual Voronoi edge vw is crust iff ``(v - p) · (w - p) <= 0``; a hull edge
    (w at infinity along the outward normal) is crust iff v lies on the triangle's side of pq.

    Returns
    -------
    crust : (e,) bool array
    """
    p = xy[tri.p]
    v = tri.centres[tri.left]
    interior = tri.right >= 0
    w = tri.centres[np.where(interior, tri.right, tri.left)]
    dot = ((v - p) * (w - p)).sum(axis=1)
    pq = xy[tri.q] - p
    side_v = cross2(pq, v - p)
    side_t = cross2(pq, xy[tri.apex] - p)
    hull_crust = side_v * side_t >= 0
    return np.where(interior, dot <= 0, hull_crust)


def remove_length_outliers(xy, p, q, crust, n_sigma):
    """Relabel as skeleton the crust edges longer than mean + n·σ of the layer's crust (SPEC §5.1)."""
    crust = crust.copy()
    idx = np.flatnonzero(crust)
    if len(idx) < 2:
        return crust, 0
    length = np.hypot(*(xy[q[idx]] - xy[p[idx]]).T)
    limit = length.mean() + n_sigma * length.std()
    out = idx[length > limit]
    crust[out] = False
    return crust, len(out)


def thin_crust(xy, p, q, crust):
    """Cut crust edges until no sample has more than two (SPEC §5.2), exactly as one at a time.

    The one-at-a-time process: while some sample has more than two crust edges, take the
    lowest-index such sample v; of its crust edges keep the pair with the largest angle between
    them (the straightest continuation; on a tie the first pair in the order of edge index) and
    disconnect one of the others; recount. v stays the lowest over-full sample until it has two
    edges, and its best pair stays the same, so the process is: for every sample in ascending
    index, if it has more than two crust edges *now*, cut all but its straightest pair.

    Vectorized rounds give the same result. Let H be the over-full samples of a round. A sample
    v of H with no crust edge to a lower-index sample of H is *ready*: only the processing of a
    lower over-full neighbour can change v's edges before v's turn, and such a neighbour is in H
    now, because degrees only fall and edges are only removed. So v's current edges are those it
    has at its turn, and its cuts are final. Ready samples are never adjacent to each other (the
    higher of two adjacent samples of H is not ready), so their cuts touch no other ready sample
    and can be made at once; the lowest sample of H is always ready, so every round progresses.

    Parameters
    ----------
    xy : (n, 2) float array, samples
    p, q : (e,) int arrays, Delaunay edges
    crust : (e,) bool array, crust labels

    Returns
    -------
    crust : (e,) bool array, the thinned labels
    removed : int, crust edges cut

    Notes
    -----
    O(e) per round; the rounds follow the chains of adjacent over-full samples, a handful on
    real data.
    """
    crust = crust.copy()
    removed = 0
    n = len(xy)
    while True:
        idx = np.flatnonzero(crust)
        a, b = p[idx], q[idx]
        deg = np.bincount(a, minlength=n) + np.bincount(b, minlength=n)
        hot = deg > 2
        if not hot.any():
            return crust, removed
        both = hot[a] & hot[b]
        ready = hot.copy()
        ready[np.maximum(a[both], b[both])] = False
        ends = np.concatenate([a, b])
        other = np.concatenate([b, a])
        edge = np.concatenate([idx, idx])
        sel = ready[ends]
        ends, other, edge = ends[sel], other[sel], edge[sel]
        gone = _cut_all_but_straightest(xy, ends, other, edge)
        crust[gone] = False
        removed += len(gone)


def _cut_all_but_straightest(xy, ends, other, edge):
    """Edges to cut at each sample of ``ends``: all but the pair with the largest angle.

    ``ends[k]``-``other[k]`` is crust edge ``edge[k]`` seen from sample ``ends[k]``; every sample
    here has at least three. Ties go to the first pair (i, j), i < j, in the order of edge index.
    """
    order = np.lexsort((edge, ends))
    ends, other, edge = ends[order], other[order], edge[order]
    verts, start, count = np.unique(ends, return_index=True, return_counts=True)
    kmax = count.max()
    slot = np.arange(len(ends)) - np.repeat(start, count)
    ang = np.full((len(verts), kmax), np.nan)
    eid = np.full((len(verts), kmax), -1, dtype=np.int64)
    row = np.repeat(np.arange(len(verts)), count)
    d = xy[other] - xy[ends]
    ang[row, slot] = np.arctan2(d[:, 1], d[:, 0])
    eid[row, slot] = edge
    best = np.full(len(verts), -1.0)
    bi = np.zeros(len(verts), dtype=np.int64)
    bj = np.zeros(len(verts), dtype=np.int64)
    for i in range(kmax):              # loops over slot pairs (k <= a handful), not samples
        for j in range(i + 1, kmax):
            diff = _angle_between(ang[:, i], ang[:, j])
            better = np.nan_to_num(diff, nan=-1.0) > best
            best = np.where(better, diff, best)
            bi = np.where(better, i, bi)
            bj = np.where(better, j, bj)
    slots = np.arange(kmax)[None, :]
    drop = (slots != bi[:, None]) & (slots != bj[:, None]) & (eid >= 0)
    return np.unique(eid[drop])


def _angle_between(a, b):
    """Angle in [0, pi] between directions of angles a and b (radians, from arctan2)."""
    diff = np.abs(a - b)
    return np.where(diff > np.pi, 2 * np.pi - diff, diff)


def chain_parts(xy, p, q, crust):
    """Chain crust edges (degree <= 2) into contour parts, like lines-mode parts (SPEC §4 points).

    Returns
    -------
    Samples with the chains as parts (isolated samples are parts of their own), and the chains
    as (order, offsets, closed) for the crust output.
    """
    n = len(xy)
    idx = np.flatnonzero(crust)
    order, offsets, closed = order_chains(p[idx], q[idx], n)
    nchain = len(closed)
    part = np.full(n, -1, dtype=np.int64)
    chain_of = np.repeat(np.arange(nchain), np.diff(offsets))
    part[order] = chain_of
    lonely = np.flatnonzero(part < 0)
    part[lonely] = nchain + np.arange(len(lonely))
    m = nchain + len(lonely)
    arc_w = np.zeros(n)
    step = np.zeros(len(order))
    if len(order) > 1:
        step[1:] = np.hypot(*(xy[order[1:]] - xy[order[:-1]]).T)
    step[offsets[:-1]] = 0.0
    cum = np.cumsum(step)
    cum -= np.repeat(cum[offsets[:-1]], np.diff(offsets))
    arc_w[order] = cum
    # segments in walking order, closing segments of cycles included
    same = np.ones(len(order), dtype=bool)
    same[offsets[1:] - 1] = False
    sa = order[same]
    sb = order[np.flatnonzero(same) + 1]
    ring = np.flatnonzero(closed)
    ca, cb = order[offsets[1:][ring] - 1], order[offsets[:-1][ring]]
    seglen_close = np.hypot(*(xy[cb] - xy[ca]).T)
    perimeter = np.zeros(m)
    last = offsets[1:] - 1
    perimeter[:nchain] = cum[last] if nchain else 0.0
    perimeter[ring] += seglen_close
    sa = np.concatenate([sa, ca])
    sb = np.concatenate([sb, cb])
    sp = part[sa]
    closed_all = np.zeros(m, dtype=bool)
    closed_all[:nchain] = closed
    prev, nxt = ring_links(n, sa, sb, sp, part, closed_all)
    first = xy[order[offsets[:-1]]] if nchain else np.zeros((0, 2))
    ccw = ring_orientation(xy, sa, sb, sp, first, m)
    samples = Samples(xy, part, arc_w, np.column_stack([sa, sb]).astype(np.int64), sp, prev, nxt,
                      closed_all, perimeter, ccw, xy[order], offsets, {})
    return samples, (order, offsets, closed)


def points_crust(layer: ContourLayer, params: Params, tol: float):
    """Points mode (SPEC §4, §5): the one-step crust of a level's samples, cleaned, chained.

    Returns
    -------
    xy, tri, crust (per Delaunay edge), Samples (the chains as parts), (order, offsets, closed)
    of the chains, and counts.

    Raises
    ------
    ValueError when the level has fewer than three distinct samples or all are collinear.
    """
    xy = np.asarray(layer.xy, dtype=float)
    xy = xy[np.unique(cluster(xy, tol))]
    stats = dict(input_samples=len(layer.xy), samples=len(xy), merged_samples=len(layer.xy) - len(xy))
    if len(xy) < 3:
        raise ValueError("fewer than three distinct samples")
    tri = triangulation(xy)
    crust = one_step_crust(xy, tri)
    crust, n_out = remove_length_outliers(xy, tri.p, tri.q, crust, params.outlier_sigma)
    crust, n_thin = thin_crust(xy, tri.p, tri.q, crust)
    stats.update(outliers=n_out, thinned=n_thin, crust_edges=int(crust.sum()))
    s, chains = chain_parts(xy, tri.p, tri.q, crust)
    return xy, tri, crust, s, chains, stats


def run_crust(layers: Sequence[ContourLayer], params: Params, progress=None, cancelled=None):
    """Points mode without the skeleton: the reconstructed contour lines of every level.

    Returns
    -------
    list of (elevation, coords (v, 2) local, offsets (c + 1,), closed (c,)), closed chains
    repeating their first vertex; a level with too few or collinear samples yields no chain.
    """
    layers = list(layers)
    if not layers:
        raise InputError("no elevation points in the input")
    _, tol, _ = extent_of(layers)
    out = []
    for i, lay in enumerate(layers):
        if cancelled is not None and cancelled():
            raise Cancelled("cancelled")
        try:
            xy, _, _, _, (order, offs, closed), _ = points_crust(lay, params, tol)
            coords, offsets = close_rings(xy[order], offs, closed)
        except ValueError:
            coords, offsets, closed = np.zeros((0, 2)), np.zeros(1, dtype=np.int64), np.zeros(0, dtype=bool)
        out.append((lay.elevation, coords, offsets, closed))
        if progress:
            progress(i + 1, len(layers), lay.elevation)
    return out
