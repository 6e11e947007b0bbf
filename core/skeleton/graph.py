"""The terrain graph of one level: faces and their side, the data domain, nodes (SPEC §15).

Everything here works on the triangulation of one level and whole arrays: faces are connected
components of triangles, votes are point locations of the neighbour levels' samples, the side
of a face without votes spreads over the face graph one ring of faces per round.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..components import components
from ..domain import Domain, nearest_segment
from ..geometry import cluster, cross2, walk_triangles
from ..model import END, INTERNAL, JUNCTION, RIDGE, UNKNOWN, VALLEY, ContourLayer, LevelSurface


@dataclass(frozen=True)
class LayerContext:
    """What the per-level stage needs beyond its own layer (SPEC §15).

    Parameters
    ----------
    extent : ((2,), (2,)) lower and upper corner of all samples, local coordinates; skeleton
        edges are clipped to it
    tol : float, merge / touch / zero-length tolerance in ground units
    min_length : float, shortest segment the densification may make
    domain : Domain in local coordinates or None: the data domain (the convex hull of all
        samples of all levels, or the user's polygon); None: no domain test
    below, above : ContourLayer or None, the raw neighbour levels (their samples vote for the
        side of this level's faces)
    """

    extent: tuple
    tol: float
    min_length: float
    domain: Domain | None = None
    below: ContourLayer | None = None
    above: ContourLayer | None = None


@dataclass(frozen=True)
class Faces:
    """Faces of a level's triangulation and their side.

    Attributes
    ----------
    of_triangle : (t + 2m,) int, the face of each triangle, then of the plane outside the
        convex hull behind the contour segments of each of the m parts, on their left and on
        their right (along the part's walking order)
    behind : (e,) int, per Delaunay edge on the hull that is a contour segment, the index in
        ``of_triangle`` of the plane behind it (-1 for the other edges)
    side : (f,) int8, +1 above the level, -1 below, 0 unknown
    votes : (f,) int, samples of the neighbour levels located in the face (above minus below
        counts as the sign; this is the number of samples)
    landform : (t,) int8, RIDGE / VALLEY / UNKNOWN of each triangle (its face's side)
    """

    of_triangle: np.ndarray
    side: np.ndarray
    votes: np.ndarray
    n_triangles: int
    behind: np.ndarray | None = None

    @property
    def landform(self) -> np.ndarray:
        lf = np.where(self.side > 0, RIDGE, np.where(self.side < 0, VALLEY, UNKNOWN))
        return lf.astype(np.int8)[self.of_triangle[:self.n_triangles]]


def faces(tri, crust: np.ndarray, edge_part: np.ndarray, n_parts: int, locate,
          below: ContourLayer | None, above: ContourLayer | None, tol: float = 0.0,
          max_rounds: int | None = None, bounded: np.ndarray | None = None,
          edge_forward: np.ndarray | None = None) -> Faces:
    """Faces of a level and the side of each (SPEC §15, "Side of a level").

    Parameters
    ----------
    tri : the level's Triangulation (simplices, left/right triangles per Delaunay edge)
    crust : (e,) bool, Delaunay edges that are contour segments
    edge_part : (e,) int, the part of each contour segment
    n_parts : int, number of parts of the level
    locate : callable mapping (k, 2) points to the triangle strictly containing each (-1
        outside the hull, -2 on an edge or in a flat triangle: such a sample does not vote)
    below, above : the neighbour levels or None
    tol : a sample outside the hull but closer than this to it does not vote
    bounded : (t,) bool, triangles whose empty disc lies inside the data domain (None: all).
        Only bounded triangles join: the unbounded ones fill the space between the data's
        border and the level's convex hull, where open contours end, and joining through them
        would make one face of the terrain above and below the level around those ends.
    edge_forward : (e,) bool, does Delaunay edge p -> q follow its contour segment's walking
        order? It tells on which side of its part the plane behind a hull contour segment lies:
        an open line on the hull (S-shaped, or bent round the data) has the hull on its left
        in some places and on its right in others, and the plane behind it there is two
        faces, not one (None: one face per part, as for rings).

    Notes
    -----
    Triangles joined by a non-crust edge are one face (connected components, O(t)). Beyond the
    convex hull, the plane behind a hull edge belongs to that edge's triangle, except behind a
    contour segment on the hull: that is one more face per part (the outside of a ring that
    is the hull, for example). A sample outside the hull votes for that face when the nearest
    hull edge is a contour segment (beyond a plain hull edge the plane is no face). Samples of
    the level above located in a face vote "above", of the level below "below"; the majority
    decides. A face without votes takes the side opposite to its neighbours across contour
    segments (majority of decided neighbours), one ring of faces per round, until nothing
    changes; faces still undecided (a tie, or no level around) are unknown.
    """
    nt = len(tri.simplices)
    flat = flat_triangles(tri.points, tri.simplices)
    # a flat triangle (collinear samples on the hull, which qhull emits) has no area and joins
    # nothing: an edge beside one is a hull edge of the triangle on its other side
    left = np.where(flat[tri.left], tri.right, tri.left)
    right = np.where(flat[tri.left], -1, tri.right)
    right = np.where((right >= 0) & flat[np.maximum(right, 0)], -1, right)
    alive = left >= 0
    hull = alive & (right < 0)
    left = np.maximum(left, 0)
    # behind a hull edge: its own triangle, or (a contour segment) the outside of its part on
    # the side of it away from the triangle
    out_right = np.zeros(len(left), dtype=np.int64)
    if edge_forward is not None:
        h = np.flatnonzero(hull & crust)
        third = tri.simplices[left[h]].sum(axis=1) - tri.p[h] - tri.q[h]
        pts = tri.points
        tri_left = cross2(pts[tri.q[h]] - pts[tri.p[h]], pts[third] - pts[tri.p[h]]) > 0
        out_right[h] = tri_left == np.asarray(edge_forward, dtype=bool)[h]
    behind = np.where(hull & crust, nt + 2 * np.maximum(edge_part, 0) + out_right, -1)
    right = np.where(hull, np.where(crust, behind, left), right)
    join = alive & ~crust & ~hull
    if bounded is not None:
        ok = np.append(np.asarray(bounded, dtype=bool), np.ones(2 * n_parts, dtype=bool))
        join &= ok[left] & ok[right]
    nf, face = components(left[join], right[join], nt + 2 * n_parts)
    score = np.zeros(nf, dtype=np.int64)
    count = np.zeros(nf, dtype=np.int64)
    he = np.flatnonzero(hull)
    voters, signs = [], []
    for lay, sign in ((below, -1), (above, 1)):
        if lay is None or len(lay.xy) == 0:
            continue
        pts = np.asarray(lay.xy, dtype=float)
        # one vote per place: a stretch drawn twice on the neighbour level votes once
        pts = pts[np.unique(cluster(pts, tol))] if tol > 0 else np.unique(pts, axis=0)
        voters.append(pts)
        signs.append(np.full(len(pts), sign, dtype=np.int64))
    if voters:
        # both neighbours located in one pass (in their order along the contours: qhull's walk
        # from the previous point is short)
        pts, sign_of_pt = np.concatenate(voters), np.concatenate(signs)
        t = locate(pts)
        out = np.flatnonzero(t < 0)
        if len(out) and len(he):
            xy = tri.points
            dist, nearest = nearest_segment(pts[out], xy[tri.p[he]], xy[tri.q[he]])
            # only the outside of a contour on the hull is a face out there; a sample on the
            # hull's border (contour ends on the data frame) tells nothing
            t[out] = np.where((dist > tol) & crust[he[nearest]], right[he[nearest]], -1)
        votes = t >= 0
        # (bincount, not np.add.at: a sum of small integers, exact in float64)
        score = np.bincount(face[t[votes]], weights=sign_of_pt[votes], minlength=nf).astype(np.int64)
        count = np.bincount(face[t[votes]], minlength=nf).astype(np.int64)
    side = np.sign(score).astype(np.int8)
    # propagate over contour segments (terrain crosses the level there: the opposite side) and
    # over the edges of unbounded triangles that did not join (no contour between: the same
    # side; in a wide empty plain every triangle's disc reaches beyond the data and each is a
    # face of its own, most without a vote)
    across = alive & crust
    beside = alive & ~crust & ~hull & ~join
    fa = np.concatenate([face[left[across]], face[left[beside]]])
    fb = np.concatenate([face[right[across]], face[right[beside]]])
    sign_of = np.concatenate([np.full(int(across.sum()), -1), np.ones(int(beside.sum()))]).astype(np.int64)
    diff = fa != fb
    fa, fb, sign_of = (np.concatenate([fa[diff], fb[diff]]), np.concatenate([fb[diff], fa[diff]]),
                       np.tile(sign_of[diff], 2))
    # a face with no votes, or as many above as below, takes its side from its neighbours
    open_ = side == 0
    rounds = 0
    limit = nf if max_rounds is None else max_rounds
    while rounds < limit:
        rounds += 1
        want = open_[fa] & (side[fa] == 0) & (side[fb] != 0)
        if not want.any():
            break
        pull = np.bincount(fa[want], weights=sign_of[want] * side[fb[want]], minlength=nf).astype(np.int64)
        new = (side == 0) & open_ & (pull != 0)
        if not new.any():
            break
        side[new] = np.sign(pull[new])
    return Faces(face, side, count, nt, behind)


def contour_faces(tri, crust: np.ndarray) -> np.ndarray:
    """(t,) int32: the face of each triangle when triangles join across every Delaunay edge
    that is not a contour segment, flat and unbounded triangles included (SPEC §10, §15).

    Unlike :func:`faces` (whose faces stop at unbounded and flat triangles too), these faces
    are split by contour segments only: a straight segment between points strictly inside two
    different faces crosses a contour segment of the level (the arcs' crossing filter,
    :func:`~.arcs.layer_arcs_counted`). A contour segment that is no Delaunay edge only merges
    faces, which keeps that true.
    """
    nt = len(tri.simplices)
    join = (tri.right >= 0) & ~np.asarray(crust, dtype=bool)
    return components(tri.left[join], tri.right[join], nt)[1].astype(np.int32)


#: :func:`spatial_order` puts points on a grid of this many cells a side (a power of two)
ORDER_CELLS = 1 << 16


def spatial_order(pts: np.ndarray) -> np.ndarray:
    """(k,) int: the indices that put points (k, 2) in Morton (Z) order of the cells of an
    :data:`ORDER_CELLS` grid over their bounding square (points of one cell in their given
    order)."""
    pts = np.asarray(pts, dtype=float)
    if len(pts) < 2:
        return np.arange(len(pts))
    lo = pts.min(axis=0)
    span = float((pts.max(axis=0) - lo).max())
    if not span > 0:
        return np.arange(len(pts))
    cell = np.minimum((pts - lo) * ((ORDER_CELLS - 1) / span), ORDER_CELLS - 1).astype(np.int64)
    key = np.zeros(len(pts), dtype=np.int64)
    for axis in (0, 1):
        x = cell[:, axis]
        # spread the 16 bits of x to every other bit
        x = (x | (x << 8)) & 0x00FF00FF
        x = (x | (x << 4)) & 0x0F0F0F0F
        x = (x | (x << 2)) & 0x33333333
        x = (x | (x << 1)) & 0x55555555
        key |= x << axis
    return np.argsort(key, kind="stable")


def in_spatial_order(locate, pts: np.ndarray) -> np.ndarray:
    """``locate(pts)`` (a point location whose walk starts from the previous point's
    triangle, as qhull's does) with the points given to it in :func:`spatial_order`: each walk
    then starts next to its point. The answers are the points' own (a point strictly inside a
    triangle has one)."""
    if len(pts) < 64:
        return locate(pts)
    order = spatial_order(pts)
    out = np.empty(len(pts), dtype=np.int64)
    out[order] = locate(np.asarray(pts, dtype=float)[order])
    return out


#: :func:`contour_face_of` starts its walks from the nearest centroid of every this many triangles
START_STRIDE = 2

#: a point is strictly inside its triangle when its barycentric coordinates there all exceed this
#: (and the triangle's area this share of its longest edge squared)
STRICT_INSIDE = 1e-9


def contour_face_of(surface: LevelSurface | None, pts: np.ndarray, start: np.ndarray | None = None) -> np.ndarray:
    """(k,) int64: the contour face (:attr:`LevelSurface.contour_face`) of the triangle of
    ``surface`` strictly containing each point; -1 outside the convex hull, on or near an
    edge, in a flat triangle, or when the level has no contour faces. The walk to each point
    starts in triangle ``start`` (k,) if given (a triangle near the point), else in the
    triangle whose centroid is nearest to it of every :data:`START_STRIDE`-th (a coarser
    index builds faster and the walk from it is a step or two longer)."""
    k = len(pts)
    out = np.full(k, -1, dtype=np.int64)
    if surface is None or surface.contour_face is None or k == 0 or len(surface.simplices) == 0:
        return out
    xy, simp = surface.points, surface.simplices
    if start is None:
        # the nearest centroid's triangle, of every START_STRIDE-th: a sample's own triangles
        # lie many slivers away from a point in the middle of a band
        some = np.arange(0, len(simp), START_STRIDE)
        tree = cKDTree(xy[simp[some]].mean(axis=1), balanced_tree=False, compact_nodes=False)
        start = some[tree.query(pts)[1]]
    cur, lam = walk_triangles(xy, simp, surface.neighbors, pts, start)
    t = simp[cur]
    ab, ac = xy[t[:, 1]] - xy[t[:, 0]], xy[t[:, 2]] - xy[t[:, 0]]
    size2 = np.maximum(ab ** 2, ac ** 2).sum(axis=1)
    clear = (lam.min(axis=1) > STRICT_INSIDE) & (np.abs(cross2(ab, ac)) > STRICT_INSIDE * size2)
    out[clear] = surface.contour_face[cur[clear]]
    return out


def flat_triangles(xy: np.ndarray, simplices: np.ndarray, rel: float = 1e-10) -> np.ndarray:
    """(t,) bool: triangles whose area is below ``rel`` times their longest edge squared."""
    a, b, c = xy[simplices[:, 0]], xy[simplices[:, 1]], xy[simplices[:, 2]]
    area2 = np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    longest = np.maximum.reduce([((b - a) ** 2).sum(1), ((c - b) ** 2).sum(1), ((a - c) ** 2).sum(1)])
    return area2 <= rel * longest


def innermost_rings(s, tri, crust: np.ndarray, fc: Faces, cls: np.ndarray):
    """Closed parts with no contour of another level inside them: hill tops and pit bottoms.

    A ring's inside is the face of the triangles on its internal chords (the Delaunay edges of
    the ring's own samples that run inside it). It is innermost when that face has no votes of
    another level and no contour segment of another part on its border. ``cls`` is the class
    (SPEC §7, :func:`~.residual.classify`) of each non-crust interior Delaunay edge
    (``~crust & (tri.right >= 0)``, in their order).

    Returns
    -------
    part : (r,) int, the ring
    face : (r,) int, its inside face
    triangle : (r,) int, the triangle on its internal chords with the largest circumradius:
        the centre of the largest empty circle in the ring, where its summit or pit node goes
    """
    sk = ~crust & (tri.right >= 0)
    p, left = tri.p[sk], tri.left[sk]
    inner = cls == INTERNAL
    m = len(s.closed)
    ring_face = np.full(m, -1, dtype=np.int64)
    ring_face[s.part[p[inner]]] = fc.of_triangle[left[inner]]
    # parts on the border of each face, from the contour segments (Delaunay edges that are crust)
    edge_part = np.where(s.part[tri.p] == s.part[tri.q], s.part[tri.p], -1)
    c = np.flatnonzero(crust & (edge_part >= 0))
    nt = len(tri.simplices)
    behind = fc.behind[c] if fc.behind is not None else nt + edge_part[c]
    sides = [fc.of_triangle[tri.left[c]],
             fc.of_triangle[np.where(tri.right[c] >= 0, tri.right[c], np.maximum(behind, 0))]]
    parts = [edge_part[c], edge_part[c]]
    f_all, p_all = np.concatenate(sides), np.concatenate(parts)
    nf = len(fc.side)
    pairs = np.unique(f_all * np.int64(m + 1) + p_all)
    n_border = np.bincount(pairs // (m + 1), minlength=nf)
    ring = np.flatnonzero(ring_face >= 0)
    rf = ring_face[ring]
    ok = (fc.votes[rf] == 0) & (n_border[rf] == 1)
    # the widest triangle on each ring's internal chords whose circumcentre lies in the ring's
    # inside face (a sliver of nearly collinear samples has its centre far outside)
    tri_in = np.concatenate([left[inner], tri.right[sk][inner]])
    part_in = np.tile(s.part[p[inner]], 2)
    best = widest_home(tri, fc.of_triangle, tri_in, part_in, ring_face)
    ok &= best[ring] >= 0
    ring, rf = ring[ok], rf[ok]
    return ring, rf, best[ring]


#: candidates of each ring located per round by :func:`widest_home` (the last round takes the rest)
HOME_ROUNDS = (1, 4, 16)


def widest_home(tri, of_triangle: np.ndarray, tri_in: np.ndarray, part_in: np.ndarray,
                ring_face: np.ndarray) -> np.ndarray:
    """(m,) int: for each ring, the triangle of largest circumradius among its candidates
    ``tri_in`` (ring ``part_in``) whose circumcentre lies in the ring's inside face
    (``ring_face``); of equal radii the last candidate; -1 where none does.

    A circumcentre on an edge (-2 from :meth:`~.crust.Triangulation.locate`, as the common
    centre of cocircular samples is) counts as inside. Candidates are located from the widest
    down, the first of each ring, then the next 4, the next 16, then all left, only for rings
    still without one: nearly always the widest triangle's centre is in the ring, and a level
    of refined rings has tens of thousands of candidates.
    """
    m = len(ring_face)
    best = np.full(m, -1, dtype=np.int64)
    if len(tri_in) == 0:
        return best
    # widest first within each ring; of equal radii the later candidate first
    order = np.lexsort((-np.arange(len(tri_in)), -tri.radii[tri_in], part_in))
    cand, part = tri_in[order], part_in[order]
    start = np.flatnonzero(np.append(True, part[1:] != part[:-1]))
    rank = np.arange(len(cand)) - np.repeat(start, np.diff(np.append(start, len(cand))))
    lo = 0
    for hi in HOME_ROUNDS + (len(cand),):          # a few rounds, not one per candidate
        open_ = best[part] < 0
        if not open_.any():
            break
        take = np.flatnonzero(open_ & (rank >= lo) & (rank < hi))
        lo = hi
        if len(take) == 0:
            continue
        at = in_spatial_order(tri.locate, tri.centres[cand[take]])
        home = (at == -2) | (np.where(at >= 0, of_triangle[np.maximum(at, 0)], -1) == ring_face[part[take]])
        hit = take[home]
        # the first home candidate of each ring in this round (the earlier rounds had none)
        first = hit[np.append(True, part[hit][1:] != part[hit][:-1])] if len(hit) else hit
        best[part[first]] = cand[first]
    return best


def sampling_bulge(radii: np.ndarray, spacing: float) -> np.ndarray:
    """How far a disc of each radius through two samples ``spacing`` apart reaches beyond
    their chord: r − √(r² − c²/4) (the disc's own radius when c > 2r)."""
    r = np.asarray(radii, dtype=float)
    return r - np.sqrt(np.maximum(r * r - 0.25 * spacing * spacing, 0.0))


def node_table(n_vertices: int, ku, kv, extra_vertices: np.ndarray, extra_kind: np.ndarray,
               starts: np.ndarray, ends: np.ndarray):
    """Nodes of a level's kept skeleton (SPEC §15, "Nodes").

    Parameters
    ----------
    n_vertices : number of skeleton vertices of the level
    ku, kv : (s,) kept skeleton edges (vertex ids)
    extra_vertices : (x,) vertex ids that are nodes of their own (collapsed points, summit and
        pit vertices), with ``extra_kind`` (x,) int8 (SUMMIT, PIT or END)
    starts, ends : (b,) vertex id of each kept branch's first and last vertex

    Returns
    -------
    vertex : (k,) int, the vertex of each node (ascending)
    kind : (k,) int8
    degree : (k,) int, number of kept skeleton edges at the node
    from_node, to_node : (b,) int, local node ids of each kept branch's ends
    """
    deg = np.bincount(np.concatenate([ku, kv]).astype(np.int64), minlength=n_vertices)
    vertex = np.unique(np.concatenate([starts, ends, extra_vertices]).astype(np.int64))
    degree = deg[vertex]
    kind = np.where(degree == 1, END, JUNCTION).astype(np.int8)
    kind[degree == 0] = END
    if len(extra_vertices):
        at = np.searchsorted(vertex, extra_vertices)
        special = extra_kind != END
        kind[at[special]] = extra_kind[special]
    return (vertex, kind, degree, np.searchsorted(vertex, starts).astype(np.int64),
            np.searchsorted(vertex, ends).astype(np.int64))
