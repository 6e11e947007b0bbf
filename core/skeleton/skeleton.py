"""One layer: triangulation, crust/skeleton labels, residuals, classes, pruning, branches.

SPEC §3–§9. :func:`process_layer` is the per-layer stage: one :class:`ContourLayer` in, one
:class:`LayerResult` out, independent of every other layer, so layers can run in parallel.
"""
from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from .sampling import (MEDIAL_ROUNDS, Samples, densify, insert_samples, join_pieces, medial_splits,
                      ring_links, ring_orientation)
from ..geometry import (SegmentGrid, circumcentres, clip_segments, cluster, cross2, delaunay_edges, edge_keys,
                       first_index, group_reduce, in_convex_polygon, order_chains, triangulate,
                       union_labels, walk_triangles)
from .graph import LayerContext, disc_inside, faces, innermost_rings, node_table, sampling_bulge
from ..model import (BACKGROUND, END, EXTERNAL, INTERNAL, PIT, SUMMIT, Branches, ContourLayer,
                    LayerResult, Nodes, Params)
from ..report import LevelReport


#: Voronoi edges shorter than this fraction of their circumradius are collapsed (SPEC §3)
REL_COLLAPSE = 1e-5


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
    delaunay: object = field(default=None, repr=False, compare=False)

    @property
    def points(self) -> np.ndarray:
        return self.delaunay.points

    def locate(self, points: np.ndarray, rel_eps: float = 1e-9) -> np.ndarray:
        """The triangle strictly containing each point (k, 2): -1 outside the convex hull, -2
        on (within ``rel_eps`` in barycentric terms of) a triangle's edge or in a flat one."""
        if len(points) == 0:
            return np.zeros(0, dtype=np.int64)
        points = np.asarray(points, dtype=float)
        # points outside the convex hull first: qhull's point location walks or searches every
        # simplex for those (seconds on thin triangulations)
        d = self.delaunay
        xy = d.points
        ring, centroids = self._search
        t = np.full(len(points), -1, dtype=np.int64)
        cand = np.flatnonzero(in_convex_polygon(points, xy[ring]))
        if len(cand) == 0:
            return t
        # a walk from the triangle with the nearest centroid (qhull's find_simplex needs its
        # barycentric transforms, about a second per level of refined samples; a walk from a
        # triangle at the nearest sample turns around that sample's whole fan first)
        cur, lam = walk_triangles(xy, d.simplices, d.neighbors, points[cand],
                                  centroids.query(points[cand])[1])
        # on an edge (within rel_eps), stopped outside at the hull, or in a flat triangle
        pa, pb, pc = (xy[d.simplices[cur, i]] for i in range(3))
        area2 = np.abs(cross2(pb - pa, pc - pa))
        size2 = np.maximum((pb - pa) ** 2, (pc - pa) ** 2).sum(axis=1)
        clear = (lam.min(axis=1) > rel_eps) & (area2 > rel_eps * size2)
        t[cand] = np.where(clear, cur, -2)
        return t

    @functools.cached_property
    def _search(self):
        """The convex hull's vertices counter-clockwise and a k-d tree of the triangles'
        centroids, made once for all :meth:`locate` calls."""
        d = self.delaunay
        xy = d.points
        ends = np.unique(d.convex_hull)
        ring = ends[np.argsort(np.arctan2(*(xy[ends] - xy[ends].mean(axis=0)).T[::-1]), kind="stable")]
        return ring, cKDTree(xy[d.simplices].mean(axis=1))


def triangulation(xy: np.ndarray) -> Triangulation:
    simplices, neighbors, dl = triangulate(xy, keep=True)
    centres, radii = circumcentres(xy, simplices)
    p, q, left, right, apex = delaunay_edges(simplices, neighbors)
    return Triangulation(simplices, centres, radii, p, q, left, right, apex, dl)


# --------------------------------------------------------------------------------------------
# crust labels (SPEC §4, §5)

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
    W = np.zeros(n)
    step = np.zeros(len(order))
    if len(order) > 1:
        step[1:] = np.hypot(*(xy[order[1:]] - xy[order[:-1]]).T)
    step[offsets[:-1]] = 0.0
    cum = np.cumsum(step)
    cum -= np.repeat(cum[offsets[:-1]], np.diff(offsets))
    W[order] = cum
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
    samples = Samples(xy, part, W, np.column_stack([sa, sb]).astype(np.int64), sp, prev, nxt,
                      closed_all, perimeter, ccw, xy[order], offsets, {})
    return samples, (order, offsets, closed)


# --------------------------------------------------------------------------------------------
# skeleton: residual, classes, pruning (SPEC §6–§8)

def potential_residual(s: Samples, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Ogniewicz–Kübler potential residual of the skeleton edges dual to Delaunay edges p-q.

    ``min(|ΔW|, w - |ΔW|)`` on a closed part of perimeter w, ``|ΔW|`` on an open part and
    ``+inf`` between different parts (SPEC §6).
    """
    same = s.part[p] == s.part[q]
    dw = np.abs(s.W[p] - s.W[q])
    per = s.perimeter[s.part[p]]
    ring = s.closed[s.part[p]]
    r = np.where(ring, np.minimum(dw, per - dw), dw)
    return np.where(same, r, np.inf)


def _inside_at(s: Samples, a: np.ndarray, b: np.ndarray):
    """Is the direction a->b inside a's ring at a? Returns (inside, valid)."""
    valid = (s.prev[a] >= 0) & (s.next[a] >= 0)
    nx = np.where(valid, s.next[a], a)
    pv = np.where(valid, s.prev[a], a)
    u = s.xy[nx] - s.xy[a]
    v = s.xy[pv] - s.xy[a]
    ccw = s.ccw[s.part[a]]
    u, v = np.where(ccw[:, None], u, v), np.where(ccw[:, None], v, u)
    d = s.xy[b] - s.xy[a]
    cu, cv = cross2(u, d), cross2(d, v)
    convex = cross2(u, v) >= 0
    inside = np.where(convex, (cu > 0) & (cv > 0), (cu > 0) | (cv > 0))
    return inside, valid


def classify(s: Samples, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Class of the skeleton edges dual to Delaunay edges p-q (SPEC §7).

    Background between different parts; on one closed part, internal when the chord p-q runs
    inside the ring, which the wedge of the ring at p (or at q) decides exactly because no
    Delaunay edge crosses a contour segment; external otherwise and on open parts.
    """
    cls = np.full(len(p), BACKGROUND, dtype=np.int8)
    same = s.part[p] == s.part[q]
    cls[same] = EXTERNAL
    ring = same & s.closed[s.part[p]]
    idx = np.flatnonzero(ring)
    inside_p, valid_p = _inside_at(s, p[idx], q[idx])
    inside_q, valid_q = _inside_at(s, q[idx], p[idx])
    inside = np.where(valid_p, inside_p, valid_q & inside_q)
    cls[idx[inside]] = INTERNAL
    return cls


# --------------------------------------------------------------------------------------------
# branches (SPEC §9)

def close_rings(coords: np.ndarray, offsets: np.ndarray, closed: np.ndarray):
    """Repeat the first vertex at the end of every closed chain; returns (coords, offsets)."""
    offsets = np.asarray(offsets, dtype=np.int64)
    closed = np.asarray(closed, dtype=bool)
    out = np.insert(coords, offsets[1:][closed], coords[offsets[:-1][closed]], axis=0)
    return out, offsets + np.concatenate([[0], np.cumsum(closed)]).astype(np.int64)

def build_branches(u, v, coords, residual, cls, part, part_contour_id, landform=None,
                   bounded=None, breaks=None, return_ends=False):
    """Merge skeleton edges into maximal chains between nodes of degree other than 2.

    A chain also ends where the class, the contour, the landform or the boundedness changes,
    so each branch has one of each, and at the vertices ``breaks`` (summit and pit nodes).
    Cycles (a background ring between nested contours) are closed branches.

    With ``return_ends`` also returns the first and last vertex of each branch (b,) and the
    branch of each vertex (n,) (-1: on no edge).
    """
    E = len(u)
    n = len(coords)
    if E == 0:
        empty = Branches.empty()
        if return_ends:
            return empty, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.full(n, -1, dtype=np.int64)
        return empty
    landform = np.zeros(E, dtype=np.int8) if landform is None else np.asarray(landform, dtype=np.int8)
    bounded = np.ones(E, dtype=bool) if bounded is None else np.asarray(bounded, dtype=bool)
    inc_v = np.concatenate([u, v])
    inc_e = np.concatenate([np.arange(E), np.arange(E)])
    deg = np.bincount(inc_v, minlength=n)
    key = cls.astype(np.int64) * (np.int64(len(part_contour_id)) + 2) + (part + 1)
    key = key * 8 + landform.astype(np.int64) * 2 + bounded
    order = np.argsort(inc_v, kind="stable")
    se = inc_e[order]
    pos = np.concatenate([[0], np.cumsum(deg)])[:-1]
    through = deg == 2
    if breaks is not None and len(breaks):
        through[np.asarray(breaks, dtype=np.int64)] = False
    tv = np.flatnonzero(through)
    through[tv] = key[se[pos[tv]]] == key[se[pos[tv] + 1]]
    eu = np.where(through[u], u, n + np.arange(E))
    ev = np.where(through[v], v, n + E + np.arange(E))
    orig = np.concatenate([np.arange(n), u, v])
    N = n + 2 * E
    vorder, offs, closed = order_chains(eu, ev, N)
    nb = len(closed)
    chain_of = np.full(N, -1, dtype=np.int64)
    chain_of[vorder] = np.repeat(np.arange(nb), np.diff(offs))
    ec = chain_of[eu]
    elen = np.hypot(*(coords[u] - coords[v]).T)
    rmin = group_reduce(np.minimum, ec, residual, nb, np.inf)
    rmax = group_reduce(np.maximum, ec, residual, nb, -np.inf)
    length = np.bincount(ec, weights=elen, minlength=nb)
    first_edge = first_index(ec, nb, np.arange(E), E)
    bcls = cls[first_edge]
    bpart = part[first_edge]
    cid = np.where((bcls != BACKGROUND) & (bpart >= 0),
                   part_contour_id[np.maximum(bpart, 0)], -1).astype(np.int64)
    pts, new_offs = close_rings(coords[orig[vorder]], offs, closed)
    br = Branches(pts, new_offs, bcls, rmin, rmax, length, cid, landform[first_edge], bounded[first_edge])
    if not return_ends:
        return br
    starts = orig[vorder[offs[:-1]]]
    ends = np.where(closed, starts, orig[vorder[offs[1:] - 1]])
    vertex_branch = np.full(n, -1, dtype=np.int64)
    vertex_branch[u] = ec
    vertex_branch[v] = ec
    return br, starts, ends, vertex_branch


# --------------------------------------------------------------------------------------------
# the per-layer stage

def skeleton_graph(s: Samples, tri: Triangulation, crust: np.ndarray, extent, tol):
    """Skeleton edges: Voronoi edges dual to non-crust interior Delaunay edges, zero-length ones
    collapsed, hull rays dropped, edges clipped to the data extent.

    Returns
    -------
    coords : (k, 2) Voronoi vertices (triangle circumcentres, then clip points)
    n_tri_vertices : int, vertices below this index are circumcentres (``vertex_triangle``)
    vertex_triangle : (n_tri_vertices,) a triangle whose circumcentre the vertex is
    u, v : (s,) skeleton edges
    p, q : (s,) their dual Delaunay edges
    collapsed : (vertex, p, q) of the zero-length skeleton edges: the vertex they collapsed into
        and their dual Delaunay edges (the medial axis of a circle is such a single vertex)
    edge_triangle : (s,) a triangle at each skeleton edge (its face is the edge's face)
    triangle_vertex : (t,) the skeleton vertex of each triangle's circumcentre
    """
    sk = ~crust & (tri.right >= 0)
    left, right = tri.left[sk], tri.right[sk]
    p, q = tri.p[sk], tri.q[sk]
    c = tri.centres
    nt = len(c)
    # zero length: coincident circumcentres of co-circular samples, up to the rounding of the
    # samples, which moves a circumcentre by about eps·R²/edge² (REL_COLLAPSE·R covers it)
    zero = np.hypot(*(c[left] - c[right]).T) <= tol + REL_COLLAPSE * np.minimum(tri.radii[left], tri.radii[right])
    if zero.any():
        rep = union_labels(left[zero], right[zero], nt)
    else:
        rep = np.arange(nt)
    used, vid = np.unique(rep, return_inverse=True)
    collapsed = (vid[left[zero]], p[zero], q[zero])
    u, v = vid[left[~zero]], vid[right[~zero]]
    p, q, et = p[~zero], q[~zero], left[~zero]
    _, first = np.unique(edge_keys(u, v, len(used)), return_index=True)
    first.sort()
    u, v, p, q, et = u[first], v[first], p[first], q[first], et[first]
    coords = c[used]
    lo, hi = extent
    outside = np.any((coords < lo) | (coords > hi), axis=1)
    cut = outside[u] | outside[v]
    if cut.any():
        ci = np.flatnonzero(cut)
        keep, a2, b2 = clip_segments(coords[u[ci]], coords[v[ci]], lo, hi)
        extra = []
        nv = len(coords)
        uu, vv = u.copy(), v.copy()
        mu = outside[u[ci]] & keep
        mv = outside[v[ci]] & keep
        uu[ci[mu]] = nv + np.arange(mu.sum())
        extra.append(a2[mu])
        nv += mu.sum()
        vv[ci[mv]] = nv + np.arange(mv.sum())
        extra.append(b2[mv])
        coords = np.concatenate([coords] + extra)
        alive = np.ones(len(u), dtype=bool)
        alive[ci[~keep]] = False
        u, v, p, q, et = uu[alive], vv[alive], p[alive], q[alive], et[alive]
        degenerate = np.hypot(*(coords[u] - coords[v]).T) <= tol
        u, v, p, q, et = u[~degenerate], v[~degenerate], p[~degenerate], q[~degenerate], et[~degenerate]
    return coords, len(used), used, u, v, p, q, collapsed, et, vid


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


def _empty_result(layer: ContourLayer, stats) -> LayerResult:
    z2 = np.zeros((0, 2))
    return LayerResult(layer.elevation, layer.index, Branches.empty(), Branches.empty(),
                       z2, np.zeros(1, dtype=np.int64), np.zeros(0, dtype=bool),
                       np.zeros(0, dtype=np.int64), z2, z2, z2, np.zeros(0), z2,
                       LevelReport.of(layer.elevation, layer.index, **stats))


def process_layer(layer: ContourLayer, params: Params, context: LayerContext, check=None) -> LayerResult:
    """Skeleton of one layer and its terrain graph (SPEC §2–§9, §15).

    Parameters
    ----------
    layer : ContourLayer, local coordinates
    params : Params
    context : LayerContext: the data extent (skeleton edges are clipped to it), tolerances,
        the data domain and the raw neighbour levels below and above (None at the ends), whose
        samples decide which side of this level each face lies on
    check : callable or None, called between stages (and densification rounds); it raises
        to stop the work (cancellation)
    """
    extent, tol, min_length = context.extent, context.tol, context.min_length
    if min_length is None:
        min_length = 10.0 * tol
    check = check or (lambda: None)
    stats = dict(elevation=layer.elevation, parts=layer.n_parts)
    if params.mode == "lines":
        layer, joined = join_pieces(layer, tol)
        stats["joined_pieces"] = joined
        s = densify(layer, tol, min_length, check=check)
        check()
        stats.update(s.stats)
        if len(s.xy) < 3:
            stats["skipped"] = "fewer than three distinct samples"
            return _empty_result(layer, stats)
        crust_s = s
        if params.medial_sampling:
            s, medial, rounds = _medial_sampling(layer, s, params, tol, min_length, check)
        try:
            tri = triangulation(s.xy)
        except ValueError as exc:
            if s is crust_s:
                stats["skipped"] = str(exc)
                return _empty_result(layer, stats)
            # the refined samples lie on the segments of the first ones, which did span
            # triangles: never seen; the level without medial sampling then
            s, medial, rounds = crust_s, 0, 0
            try:
                tri = triangulation(s.xy)
            except ValueError as exc:
                stats["skipped"] = str(exc)
                return _empty_result(layer, stats)
        if params.medial_sampling:
            first = crust_s.stats
            stats.update(s.stats)        # the Gabriel densification of the refined contours
            # counted against the input, not the refined contours: samples = input (distinct)
            # + Gabriel's + the medial ones
            distinct = first["input_samples"] - first["merged_samples"]
            stats.update(medial_samples=medial, medial_rounds=rounds, input_samples=first["input_samples"],
                         merged_samples=first["merged_samples"],
                         added_samples=max(0, len(s.xy) - distinct - medial))
        n = len(s.xy)
        dkeys = edge_keys(tri.p, tri.q, n)
        skeys = edge_keys(s.seg[:, 0], s.seg[:, 1], n)
        crust = np.isin(dkeys, skeys)
        stats["missing_segments"] = int(len(np.unique(skeys)) - crust.sum())
        crust_closed = s.closed
        crust_coords, crust_offsets = close_rings(crust_s.parts_xy, crust_s.parts_offsets, crust_closed)
        crust_cid = np.asarray(layer.contour_id, dtype=np.int64)
        part_cid = crust_cid
    else:
        try:
            xy, tri, crust, s, (order, offs, closed), pstats = points_crust(layer, params, tol)
        except ValueError as exc:
            stats["skipped"] = str(exc)
            return _empty_result(layer, stats)
        stats.update(pstats)
        crust_coords, crust_offsets = close_rings(xy[order], offs, closed)
        crust_closed = closed
        crust_cid = np.full(len(closed), -1, dtype=np.int64)
        part_cid = np.full(len(s.closed), -1, dtype=np.int64)
    check()
    coords, n_tv, vtri, u, v, p, q, (zv, zp, zq), etri, tri_vertex = skeleton_graph(s, tri, crust, extent, tol)
    # faces and their side (SPEC §15): the landform of each skeleton edge and collapsed point
    edge_part = np.where(s.part[tri.p] == s.part[tri.q], s.part[tri.p], -1)
    tri_bounded = None
    if context.domain is not None:
        # a disc through the level's samples on the domain's border bulges beyond their chord
        # by up to the bulge of its longest segment (not a length set by the threshold: the
        # kept skeleton must shrink as the threshold grows)
        seg = s.xy[s.seg[:, 1]] - s.xy[s.seg[:, 0]]
        spacing = float(np.hypot(*seg.T).max()) if len(seg) else 0.0
        tri_bounded = disc_inside(tri.centres, tri.radii, context.domain,
                                  allowance=sampling_bulge(tri.radii, spacing))
    # the walking direction of each contour segment's Delaunay edge (which side of an open line
    # the plane behind it lies on)
    nsam = np.int64(len(s.xy))
    forward = np.isin(tri.p.astype(np.int64) * nsam + tri.q, s.seg[:, 0].astype(np.int64) * nsam + s.seg[:, 1]) \
        if len(s.seg) else None
    fc = faces(tri, crust, edge_part, len(s.closed), tri.locate, context.below, context.above, tol,
               bounded=tri_bounded, edge_forward=forward)
    tri_landform = fc.landform
    landform = tri_landform[etri]
    # data domain: a vertex's empty disc must lie inside it; clip points lie outside the extent
    vertex_bounded = np.full(len(coords), context.domain is None)
    if tri_bounded is not None:
        vertex_bounded[:n_tv] = tri_bounded[vtri]
    bounded = vertex_bounded[u] & vertex_bounded[v]
    # an edge across a contour segment of its level lies in no face (a sliver's circumcentre
    # beyond it, at the data's border): it depends on what the data does not show
    if bounded.any() and len(s.seg):
        b_idx = np.flatnonzero(bounded)
        sa, sb = s.xy[s.seg[:, 0]], s.xy[s.seg[:, 1]]
        qa, qb = coords[u[b_idx]], coords[v[b_idx]]
        # (bounded edges lie inside the domain: their extent is the data's, not the far
        # circumcentres' of the unbounded ones)
        every = np.concatenate([qa, qb, s.xy])
        grid = SegmentGrid(sa, sb, float(np.median(np.hypot(*(sb - sa).T))),
                           bounds=(every.min(axis=0), every.max(axis=0)))
        bounded[b_idx[grid.crosses(qa, qb)]] = False
    residual = potential_residual(s, p, q)
    zkept = zv[(potential_residual(s, zp, zq) >= params.residual_threshold) & vertex_bounded[zv]]
    cls = classify(s, p, q)
    part = np.where(s.part[p] == s.part[q], s.part[p], -1)
    kept = (residual >= params.residual_threshold) & bounded
    # hill tops and pit bottoms: one node per innermost ring, at its largest empty circle
    rings, ring_face, ring_tri = innermost_rings(s, tri, crust, fc, classify)
    side = fc.side[ring_face]
    decided = side != 0
    top_v = tri_vertex[ring_tri[decided]]
    top_kind = np.where(side[decided] > 0, SUMMIT, PIT).astype(np.int8)
    # a summit or pit whose empty disc reaches beyond the data domain is none (SPEC §15)
    inside = vertex_bounded[top_v]
    top_v, top_kind = top_v[inside], top_kind[inside]
    top_v, first = np.unique(top_v, return_index=True)
    top_kind = top_kind[first]
    check()
    kb, k_start, k_end, k_vbranch = build_branches(
        u[kept], v[kept], coords, residual[kept], cls[kept], part[kept], part_cid,
        landform[kept], bounded[kept], breaks=top_v, return_ends=True)
    check()
    pb, p_start, p_end, _ = build_branches(
        u[~kept], v[~kept], coords, residual[~kept], cls[~kept], part[~kept], part_cid,
        landform[~kept], bounded[~kept], return_ends=True)
    kv = np.unique(np.concatenate([u[kept], v[kept]]))
    # a kept vertex with no kept edge: the whole medial axis collapsed to a point (a circle),
    # or the top of a ring whose skeleton is all pruned
    point_v = np.setdiff1d(np.union1d(zkept, top_v), kv)
    extra_v = np.concatenate([point_v, top_v])
    extra_kind = np.concatenate([np.full(len(point_v), END, dtype=np.int8), top_kind])
    node_v, node_kind, node_deg, k_from, k_to = node_table(
        len(coords), u[kept], v[kept], extra_v, extra_kind, k_start, k_end)
    nodes = Nodes(coords[node_v], node_kind, node_deg)
    kb = _with_nodes(kb, k_from, k_to)
    pb = _with_nodes(pb, _node_of(node_v, p_start), _node_of(node_v, p_end))
    all_kv = np.concatenate([kv, point_v])
    tv = all_kv[all_kv < n_tv]
    stats.update(triangles=len(tri.simplices), skeleton_edges=len(u), kept_edges=int(kept.sum()),
                 kept_branches=len(kb), pruned_branches=len(pb),
                 unbounded_edges=int((~bounded).sum()),
                 summits=int((node_kind == SUMMIT).sum()), pits=int((node_kind == PIT).sum()),
                 unknown_side_faces=int((fc.side == 0).sum()))
    return LayerResult(layer.elevation, layer.index, kb, pb, np.asarray(crust_coords, dtype=float),
                       np.asarray(crust_offsets, dtype=np.int64), crust_closed, crust_cid,
                       s.xy, coords[all_kv], coords[tv], tri.radii[vtri[tv]], coords[point_v],
                       LevelReport.of(layer.elevation, layer.index, **stats),
                       nodes=nodes, kept_vertex_branch=k_vbranch[all_kv],
                       kept_vertex_node=_node_of(node_v, all_kv))


#: a medial round is given up when its Gabriel densification needs more than this many samples
#: per midpoint (lines that cross or touch)
MEDIAL_DENSIFY_BUDGET = 4


def _medial_sampling(layer, s, params, tol, min_length, check):
    """SPEC §14: split contour segments at their midpoints while ``|pq| > ρ·r(pq)`` and
    ``|pq| > L_min``, then make them Gabriel again, at most 8 rounds. r(pq) is found around
    each segment (:func:`densify.segment_radii`): the rounds triangulate nothing, the caller
    triangulates the final samples once.

    Returns the final samples, the samples the rounds added (the medial samples, before
    Gabriel densification of the new segments) and the rounds run.
    """
    added = rounds = 0
    l_min = max(params.medial_min_length, min_length)
    depth = 0                            # halvings used so far (SPEC §14: at most 8)
    while depth < MEDIAL_ROUNDS:
        part, w, mid, m = medial_splits(s, l_min, depth=MEDIAL_ROUNDS - depth)
        if len(part) == 0:
            break
        check()
        # the midpoints keep Gabriel segments Gabriel except next to other lines; where making
        # them Gabriel again needs more than a few samples per midpoint, the lines cross or
        # touch there (r -> 0, SPEC §14 would refine without end): keep the previous round
        budget = len(s.xy) + len(part) + MEDIAL_DENSIFY_BUDGET * len(part) + 64
        layer_new = insert_samples(layer, part, w, mid)
        s_new = densify(layer_new, tol, min_length, check=check, max_samples=budget)
        if s_new.stats.get("over_budget") or s_new.stats.get("non_gabriel", 0) > s.stats.get("non_gabriel", 0):
            break
        rounds += 1
        depth += m
        added += len(part)
        layer, s = layer_new, s_new
    return s, added, rounds


def _node_of(node_vertex: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Local node id of each vertex, -1 where it is not a node (node_vertex ascending)."""
    vertices = np.asarray(vertices, dtype=np.int64)
    if len(node_vertex) == 0:
        return np.full(len(vertices), -1, dtype=np.int64)
    at = np.minimum(np.searchsorted(node_vertex, vertices), len(node_vertex) - 1)
    return np.where(node_vertex[at] == vertices, at, -1).astype(np.int64)


def _with_nodes(br: Branches, from_node, to_node) -> Branches:
    return dataclasses.replace(br, from_node=np.asarray(from_node, dtype=np.int64),
                               to_node=np.asarray(to_node, dtype=np.int64))
