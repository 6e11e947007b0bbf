"""The linear TIN of contour vertices (and of them with the skeleton points), with point location
by a vectorized walk (SPEC §16)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.spatial import Delaunay, QhullError, cKDTree

from ..geometry import circumcentres, cluster, cross2, union_labels, walk_triangles
from ..hull import hull_vertices, in_convex_polygon
from ..model import ContourLayer, InputError
from .triangulation import Triangulation, delaunay, edge_twins

#: most grid cells (or ray samples) evaluated at once
CHUNK = 1 << 20
#: :meth:`Tin.locate`'s walks start from a table of cells over the TIN, about this many TIN
#: vertices a cell, each cell holding a triangle of the vertex nearest its centre
START_CELL_VERTICES = 4


@dataclass(frozen=True)
class Tin:
    """A linear TIN: Delaunay triangulation of points with heights (local coordinates)."""

    delaunay: Delaunay | Triangulation      # points, simplices, neighbors
    z: np.ndarray                 # (n,) height of each vertex
    flat: np.ndarray              # (t,) bool: all three vertices at one height
    level: np.ndarray             # (t,) index of the flat triangle's level, -1 when not flat
    hull: np.ndarray              # (h, 2) convex-hull vertices, counter-clockwise
    segments: np.ndarray | None   # (m, 2) vertex pairs that are contour segments (None: unknown)
    vertex_level: np.ndarray      # (n,) level index of each vertex (-1: none)

    @property
    def xy(self) -> np.ndarray:
        return self.delaunay.points

    def locate(self, xy: np.ndarray, start: np.ndarray | None = None):
        """Triangle of each point (-1 outside) and the TIN's height there (NaN outside).

        Points outside the convex hull are found by a wedge search; the others by a visibility
        walk, all points stepping at once, from ``start`` (a triangle near each point, -1 for
        none) or else from a triangle of the point's nearest TIN vertex. A point on an edge
        (or a vertex) is in either triangle: which one depends on where its walk starts.
        """
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        simplex = np.full(len(xy), -1, dtype=np.int64)
        height = np.full(len(xy), np.nan)
        for a in range(0, len(xy), CHUNK):
            pts = xy[a:a + CHUNK]
            idx = np.flatnonzero(in_convex_polygon(pts, self.hull))
            if len(idx) == 0:
                continue
            s, h = self._walk(pts[idx], None if start is None else start[a + idx])
            simplex[a + idx] = s
            height[a + idx] = h
        return simplex, height

    def walk_from(self, xy: np.ndarray, start: np.ndarray):
        """:meth:`locate` for points near known triangles ``start`` (k,) (all valid), without
        the convex-hull test: a walk that the hull stops with a barycentric coordinate below
        -1e-9 is outside (-1, NaN). For the many short steps of :func:`ray_crossings`."""
        d = self.delaunay
        cur, lam = walk_triangles(d.points, d.simplices, d.neighbors, np.asarray(xy, dtype=float), start)
        outside = lam.min(axis=1) < -1e-9
        lam = np.clip(lam, 0.0, 1.0)
        total = lam.sum(axis=1)
        lam /= np.where(total > 0, total, 1.0)[:, None]
        lam[total == 0] = 1.0 / 3.0
        t = d.simplices[cur]
        height = (lam * self.z[t]).sum(axis=1)
        sliver_heights(d.points[t], self.z[t], np.asarray(xy, dtype=float), height)
        return np.where(outside, -1, cur), np.where(outside, np.nan, height)

    def _walk(self, pts: np.ndarray, start: np.ndarray | None):
        d = self.delaunay
        vertices = d.points
        tri = d.simplices
        nb = d.neighbors
        if start is None:
            cur = self.star[self._tree.query(pts)[1]]
        else:
            cur = np.asarray(start, dtype=np.int64).copy()
            none = np.flatnonzero(cur < 0)
            if len(none):
                cur[none] = self.star[self._tree.query(pts[none])[1]]
        cur, lam = walk_triangles(vertices, tri, nb, pts, cur)
        # a walk stuck at the hull in a sliver triangle has huge barycentrics (a 1e12 m
        # extrapolation): clamp to the triangle, so the height stays between its corners
        lam = np.clip(lam, 0.0, 1.0)
        lam /= np.where(lam.sum(axis=1) > 0, lam.sum(axis=1), 1.0)[:, None]
        lam[lam.sum(axis=1) == 0] = 1.0 / 3.0
        t = tri[cur]
        height = (lam * self.z[t]).sum(axis=1)
        sliver_heights(vertices[t], self.z[t], pts, height)
        return cur, height

    @property
    def _tree(self) -> cKDTree:
        tree = self.__dict__.get("_tree_cache")
        if tree is None:
            tree = cKDTree(self.delaunay.points)
            object.__setattr__(self, "_tree_cache", tree)
        return tree

    def starts(self, pts: np.ndarray) -> np.ndarray:
        """(k,) a triangle near each of ``pts`` (k, 2) where a walk to it can start: the start
        table's for the point's cell (points beyond the TIN's box: for the nearest cell).

        The table (made once, kept with the TIN) covers the box of the TIN's vertices with
        square cells of about :data:`START_CELL_VERTICES` vertices each and holds, for each
        cell, a triangle of the vertex nearest its centre: a walk from it (``locate(pts,
        tin.starts(pts))``) is as short as one from the point's own nearest vertex, without a
        k-d tree query a point."""
        kept = self.__dict__.get("_start_cache")
        if kept is None:
            xy = self.delaunay.points
            lo, span = xy.min(axis=0), np.ptp(xy, axis=0)
            cell = max(float(np.sqrt(span[0] * span[1] * START_CELL_VERTICES / len(xy))),
                       float(span.max()) / len(xy), 1e-300)
            nx, ny = (np.floor(span / cell).astype(np.int64) + 1).tolist()
            cx, cy = np.meshgrid(lo[0] + (np.arange(nx) + 0.5) * cell, lo[1] + (np.arange(ny) + 0.5) * cell)
            table = self.star[self._tree.query(np.column_stack([cx.ravel(), cy.ravel()]))[1]]
            kept = (lo, cell, nx, ny, table)
            object.__setattr__(self, "_start_cache", kept)
        lo, cell, nx, ny, table = kept
        ij = np.nan_to_num(np.floor((np.asarray(pts, dtype=float).reshape(-1, 2) - lo) / cell))
        ix = np.clip(ij[:, 0], 0, nx - 1).astype(np.int64)
        iy = np.clip(ij[:, 1], 0, ny - 1).astype(np.int64)
        return table[iy * nx + ix]

    @property
    def star(self) -> np.ndarray:
        """A triangle of each vertex."""
        star = self.__dict__.get("_star_cache")
        if star is None:
            s = self.delaunay.simplices
            star = np.zeros(len(self.delaunay.points), dtype=np.int64)
            star[s.ravel()] = np.repeat(np.arange(len(s)), 3)
            object.__setattr__(self, "_star_cache", star)
        return star


#: a triangle whose area is below this share of its longest edge squared is a sliver: its
#: corners lie on one line (a straight data edge of many vertices), barycentric weights mean nothing
SLIVER = 1e-9


def sliver_heights(corners: np.ndarray, z: np.ndarray, pts: np.ndarray, height: np.ndarray) -> None:
    """Heights in zero-area triangles, in place: along the line of their corners, linear between
    the two corners on either side of the point's projection (so a point on a corner gets that
    corner's height).

    Parameters
    ----------
    corners : (k, 3, 2) the triangles' corners
    z : (k, 3) their heights
    pts : (k, 2) the points
    height : (k,) the heights from barycentric weights, replaced where the triangle is a sliver
    """
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    ab, ac = b - a, c - a
    area = np.abs(ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0])
    longest = np.max(np.stack([(ab ** 2).sum(axis=1), (ac ** 2).sum(axis=1), ((c - b) ** 2).sum(axis=1)]), axis=0)
    idx = np.flatnonzero(area <= SLIVER * longest)
    if len(idx) == 0:
        return
    q, zz, p = corners[idx], z[idx], pts[idx]
    span = q.max(axis=1) - q.min(axis=1)
    axis = (span[:, 1] > span[:, 0]).astype(np.int64)          # the line's longer extent
    rows = np.arange(len(idx))
    s = q[rows[:, None], np.arange(3)[None, :], axis[:, None]]    # (m, 3) corners along it
    order = np.argsort(s, axis=1)
    s, zz = np.take_along_axis(s, order, axis=1), np.take_along_axis(zz, order, axis=1)
    sp = np.clip(p[rows, axis], s[:, 0], s[:, 2])
    second = sp > s[:, 1]
    s0, s1 = np.where(second, s[:, 1], s[:, 0]), np.where(second, s[:, 2], s[:, 1])
    z0, z1 = np.where(second, zz[:, 1], zz[:, 0]), np.where(second, zz[:, 2], zz[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(s1 > s0, (sp - s0) / (s1 - s0), 0.0)
    height[idx] = z0 + w * (z1 - z0)


def make_tin(xy: np.ndarray, z: np.ndarray, level: np.ndarray | None = None,
             segments: np.ndarray | None = None, hull: np.ndarray | None = None) -> Tin:
    """Linear TIN of points with heights; ``level`` (n,) marks vertices of one level (-1: none),
    ``segments`` (m, 2) the vertex pairs that are contour segments, ``hull`` (h, 2) the convex
    hull counter-clockwise where it is known (points added inside a TIN keep its hull).

    Raises
    ------
    InputError when the points span no triangle (fewer than three or all collinear).
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    z = np.asarray(z, dtype=float)
    if level is None:
        level = np.full(len(xy), -1, dtype=np.int64)
    if len(xy) < 3:
        raise InputError("the contours have fewer than three distinct vertices: no surface")
    try:
        d = delaunay(xy)
        hull = xy[hull_vertices(xy)] if hull is None else np.asarray(hull, dtype=float)
    except QhullError:
        raise InputError("the contour vertices are all collinear: no surface") from None
    return _tin_of(d, z, level, segments, hull)


def _tin_of(d, z: np.ndarray, level: np.ndarray, segments, hull) -> Tin:
    """The :class:`Tin` of a triangulation ``d`` (a qhull Delaunay or a :class:`Triangulation`)."""
    s = d.simplices
    lv = level[s]
    flat = (z[s[:, 0]] == z[s[:, 1]]) & (z[s[:, 1]] == z[s[:, 2]])
    on_level = flat & (lv[:, 0] >= 0) & (lv[:, 0] == lv[:, 1]) & (lv[:, 1] == lv[:, 2])
    return Tin(d, z, flat, np.where(on_level, lv[:, 0], -1), hull, segments, level)


#: a triangle is in conflict with a new point closer to its circumcentre than this share above
#: its circumradius (squared): cocircular points count as inside, so the edges the cavity keeps
#: are Delaunay with room to spare
INCIRCLE_SLACK = 1e-7


def insert_points(tin: Tin, xy: np.ndarray, z: np.ndarray) -> Tin:
    """``tin`` with points added inside it, as the Delaunay triangulation of all its vertices
    and them, remade only where they change it (SPEC §16's DEM TIN).

    The triangles whose circumcircle holds a new point (the cavity, found by a walk outward
    from each point's triangle) are the only ones a Delaunay triangulation of all points
    replaces; every edge on the cavity's border stays Delaunay. The cavity's corners and the new
    points are triangulated alone, and the triangles whose centroid lies in the cavity fill it.
    The result is checked (the cavity's area filled, every edge between two triangles or on
    the hull); where the check fails (degenerate input), every point is triangulated anew.

    ``xy`` must lie inside ``tin``'s convex hull; the new vertices get no level (-1).
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    z = np.asarray(z, dtype=float)
    old = tin.xy
    n_old = len(old)
    level = np.concatenate([tin.vertex_level if tin.vertex_level is not None else np.full(n_old, -1, dtype=np.int64),
                            np.full(len(xy), -1, dtype=np.int64)])
    all_xy, all_z = np.concatenate([old, xy]), np.concatenate([tin.z, z])
    if len(xy) == 0:
        return tin
    s, nb = tin.delaunay.simplices, tin.delaunay.neighbors
    host, _ = tin.locate(xy)
    cavity = _cavity(tin, xy, host) if (host >= 0).all() else None
    merged = None if cavity is None else _fill(tin, xy, cavity, host)
    if merged is None:
        return make_tin(all_xy, all_z, level, tin.segments, hull=tin.hull)
    keep = np.ones(len(s), dtype=bool)
    keep[cavity] = False
    simplices = np.concatenate([s[keep], merged])
    neighbors = _neighbors(s, nb, keep, merged, len(all_xy))
    # Euler: each new vertex adds two triangles, less one for each hull edge it splits (a
    # point on the hull); a triangulation that lost or gained a triangle otherwise is refused
    if neighbors is None or (len(simplices) - len(s) != 2 * len(xy) - ((neighbors < 0).sum() - (nb < 0).sum())):
        return make_tin(all_xy, all_z, level, tin.segments, hull=tin.hull)
    return _tin_of(Triangulation(all_xy, simplices, neighbors), all_z, level, tin.segments, tin.hull)


def _cavity(tin: Tin, xy: np.ndarray, host: np.ndarray) -> np.ndarray:
    """The triangles of ``tin`` whose circumcircle holds one of ``xy`` (each in ``host``):
    their indices, each once.

    Each point's such triangles are connected and hold its host, so a walk outward from the
    hosts through triangles that hold a point (the nearest new point to its circumcentre
    within its circumradius) finds them all."""
    s, nb = tin.delaunay.simplices, tin.delaunay.neighbors
    tree = cKDTree(xy)
    seen = np.zeros(len(s), dtype=bool)
    front = np.unique(host)
    seen[front] = True
    found = [front]
    while len(front):
        t = nb[front].ravel()
        t = np.unique(t[t >= 0])
        t = t[~seen[t]]
        seen[t] = True
        if len(t) == 0:
            break
        centre, radius = circumcentres(tin.xy, s[t])
        d, _ = tree.query(centre)
        # a zero-area triangle (collinear corners along the hull) holds no point inside the hull
        front = t[(radius > 0) & (d * d < radius * radius * (1.0 + INCIRCLE_SLACK))]
        found.append(front)
    return _with_ties(tin, np.unique(np.concatenate(found)))


def _with_ties(tin: Tin, cavity: np.ndarray) -> np.ndarray:
    """``cavity`` and the triangles beside it co-circular with it: each triangle across its
    border whose circumcircle passes (within :data:`INCIRCLE_SLACK`) through the far corner of
    the cavity's triangle there, until there are none.

    Four co-circular points across the cavity's border have two Delaunay diagonals, and a fill
    may take the one that crosses the border (then no triangulation is made of it). Without
    such a quad every edge of the border is the only Delaunay edge of its ends, so the fill's
    triangles meet the kept ones edge to edge, whatever points it triangulates at once."""
    s, nb = tin.delaunay.simplices, tin.delaunay.neighbors
    inside = np.zeros(len(s), dtype=bool)
    inside[cavity] = True
    front = cavity
    while len(front):
        across = nb[front]
        t, j = np.nonzero((across >= 0) & ~inside[np.maximum(across, 0)])
        kept = across[t, j]
        far = tin.xy[s[front[t], j]]                   # the corner opposite the shared edge
        centre, radius = circumcentres(tin.xy, s[kept])
        d2 = ((far - centre) ** 2).sum(axis=1)
        front = np.unique(kept[(radius > 0) & (d2 < radius * radius * (1.0 + INCIRCLE_SLACK))])
        inside[front] = True
    return np.flatnonzero(inside)


#: the cavity's pieces (its triangles joined across edges) are filled in groups of about this
#: many corners and new points, one qhull run each: qhull's time a point grows with the points
#: it triangulates at once (:mod:`.triangulation`)
FILL_GROUP = 10_000


def _fill(tin: Tin, xy: np.ndarray, cavity: np.ndarray, host: np.ndarray):
    """The triangles (k, 3), in the numbering of ``tin``'s vertices followed by ``xy``, that
    fill the cavity with the new points; None when they do not fill it exactly.

    Each piece of the cavity is filled by the Delaunay triangles of its own corners and new
    points (a Delaunay triangle of all points is one of any subset holding its corners, and
    those of a piece tile it), pieces near each other triangulated together in groups of
    about :data:`FILL_GROUP` points."""
    s, nb = tin.delaunay.simplices, tin.delaunay.neighbors
    n_old = len(tin.xy)
    group_of = np.full(len(s), -1, dtype=np.int64)
    group_of[cavity] = _groups(tin, cavity, host)
    point_group = group_of[host]
    order = np.argsort(point_group, kind="stable")
    point_starts = np.searchsorted(point_group[order], np.arange(group_of.max() + 2))
    cav = cavity[np.argsort(group_of[cavity], kind="stable")]
    cav_starts = np.searchsorted(group_of[cav], np.arange(group_of.max() + 2))
    tris, owner = [], []
    for g in range(len(cav_starts) - 1):
        corners = np.unique(s[cav[cav_starts[g]:cav_starts[g + 1]]].ravel())
        new = order[point_starts[g]:point_starts[g + 1]]
        try:
            d = Delaunay(np.concatenate([tin.xy[corners], xy[new]]))
        except QhullError:
            return None
        tris.append(np.concatenate([corners, n_old + new])[d.simplices])
        owner.append(np.full(len(d.simplices), g, dtype=np.int64))
    tri, own = np.concatenate(tris), np.concatenate(owner)
    # a local triangle with a new point for a corner fills that point's piece: the piece's
    # Delaunay triangles are the group's (above) and the new point lies inside its piece, so every
    # triangle at it is one of them. The others (only old corners, within a piece or bridging the
    # gaps between a group's pieces) are kept where their centroid lies in a cavity triangle of
    # their group: walked to in the old TIN from a triangle of their first corner
    all_xy = np.concatenate([tin.xy, xy])
    keep = (tri >= n_old).any(axis=1)
    old_only = np.flatnonzero(~keep)
    first = tri[old_only, 0]
    inside, lam = walk_triangles(tin.xy, s, nb, all_xy[tri[old_only]].mean(axis=1), tin.star[first])
    keep[old_only] = (group_of[inside] == own[old_only]) & (lam.min(axis=1) > -1e-9)
    fill = tri[keep]
    # qhull closes a group's own hull with zero-area triangles where its points there are
    # collinear; one such whose centroid falls in the cavity is none of the cavity's (a
    # triangulation has zero-area triangles only along its hull: the TIN's)
    areas = _areas(all_xy, fill)
    corner = all_xy[fill]
    longest = ((corner - np.roll(corner, 1, axis=1)) ** 2).sum(axis=2).max(axis=1)
    zero = np.flatnonzero(np.abs(areas) <= SLIVER * longest)
    if len(zero):
        off = _off_hull(tin.hull, all_xy[fill[zero]].mean(axis=1))
        fill, areas = np.delete(fill, zero[off], axis=0), np.delete(areas, zero[off])
    area = np.abs(areas).sum()
    want = np.abs(_areas(tin.xy, s[cavity])).sum()
    if not abs(area - want) <= 1e-9 * max(want, 1e-300) + 1e-12:
        return None
    return fill


def _off_hull(hull: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(k,) bool: which of ``pts`` (inside the convex ``hull``, counter-clockwise) lie farther
    than a relative 1e-9 of its extent from its boundary (the nearest of its edges' lines)."""
    a = hull
    ab = np.roll(hull, -1, axis=0) - a
    length = np.maximum(np.hypot(*ab.T), 1e-300)
    gap = np.abs(ab[None, :, 0] * (pts[:, None, 1] - a[None, :, 1])
                 - ab[None, :, 1] * (pts[:, None, 0] - a[None, :, 0])) / length
    return gap.min(axis=1) > 1e-9 * float(np.ptp(hull, axis=0).max())


def _groups(tin: Tin, cavity: np.ndarray, host: np.ndarray) -> np.ndarray:
    """The fill group of each of the ``cavity``'s triangles: its pieces (triangles joined across
    edges), ordered by x and gathered into groups of about :data:`FILL_GROUP` corners and new
    points (a piece is never split)."""
    s, nb = tin.delaunay.simplices, tin.delaunay.neighbors
    index = np.full(len(s), -1, dtype=np.int64)
    index[cavity] = np.arange(len(cavity))
    across = index[nb[cavity]]
    t, j = np.nonzero(across >= 0)
    piece = np.unique(union_labels(t, across[t, j], len(cavity)), return_inverse=True)[1].ravel()
    n_pieces = int(piece.max()) + 1
    # a piece's size: its triangles (about its corners) and its new points
    size = np.bincount(piece, minlength=n_pieces) + np.bincount(piece[index[host]], minlength=n_pieces)
    x = np.full(n_pieces, np.inf)
    np.minimum.at(x, piece, tin.xy[s[cavity, 0], 0])
    by_x = np.argsort(x, kind="stable")
    group = np.empty(n_pieces, dtype=np.int64)
    group[by_x] = np.cumsum(size[by_x]) // FILL_GROUP
    _, group = np.unique(group, return_inverse=True)
    return group[piece]


def _areas(xy: np.ndarray, t: np.ndarray) -> np.ndarray:
    a, b, c = xy[t[:, 0]], xy[t[:, 1]], xy[t[:, 2]]
    return 0.5 * cross2(b - a, c - a)


def _neighbors(s: np.ndarray, nb: np.ndarray, keep: np.ndarray, fill: np.ndarray, n: int):
    """The neighbours (the triangle opposite each corner, -1: none) of the triangles ``s[keep]``
    followed by ``fill``: the kept ones keep theirs among themselves, and the edges of the new
    triangles and of the cavity's border are matched by their ends. None when an edge has more
    than two triangles or a border edge none (not a triangulation)."""
    index = np.cumsum(keep) - 1                     # old triangle -> its place among the kept
    out_old = nb[keep].copy()
    inside = out_old >= 0
    gone = np.zeros_like(inside)
    gone[inside] = ~keep[out_old[inside]]           # across the cavity's border
    out_old[inside] = index[out_old[inside]]
    kept_s = s[keep]
    k_old = len(kept_s)
    bt, bj = np.nonzero(gone)
    ends = np.column_stack([kept_s[bt, (bj + 1) % 3], kept_s[bt, (bj + 2) % 3]])
    m = len(fill)
    a = np.concatenate([fill[:, [1, 2, 0]].ravel(), ends[:, 0]])
    b = np.concatenate([fill[:, [2, 0, 1]].ravel(), ends[:, 1]])
    owner = np.concatenate([k_old + np.arange(3 * m) // 3, bt])             # the triangle of each edge
    twin = edge_twins(a, b, n)
    if twin is None:
        return None
    other = np.where(twin >= 0, owner[twin], -1)
    if (other[3 * m:] < 0).any():                   # a border edge the new triangles do not meet
        return None
    out_old[bt, bj] = other[3 * m:]
    return np.concatenate([out_old, other[:3 * m].reshape(m, 3)])


def contour_vertices(layers: Sequence[ContourLayer], tol: float):
    """Every contour vertex of every level, once: (n, 2) local xy, (n,) height, (n,) level index,
    and the contour segments between them, (m, 2) vertex indices.

    Vertices closer than ``tol`` are one (a vertex shared by touching contours keeps the lower
    level's height).
    """
    xy = np.concatenate([lay.xy for lay in layers])
    lev = np.concatenate([np.full(len(lay.xy), i, dtype=np.int64) for i, lay in enumerate(layers)])
    z = np.array([lay.elevation for lay in layers], dtype=float)[lev]
    rep = cluster(xy, tol)
    keep = np.unique(rep)
    new = np.searchsorted(keep, rep)
    # segments: consecutive vertices of each part, and the closing one of a closed part
    starts = np.concatenate([[0], np.cumsum([len(lay.xy) for lay in layers])[:-1]])
    offs = np.concatenate([lay.offsets[:-1] + s0 for lay, s0 in zip(layers, starts)]).astype(np.int64)
    ends = np.concatenate([lay.offsets[1:] + s0 for lay, s0 in zip(layers, starts)]).astype(np.int64)
    closed = np.concatenate([np.asarray(lay.closed, dtype=bool) for lay in layers])
    a = np.arange(len(xy))
    last = np.zeros(len(xy), dtype=bool)
    last[ends[ends > offs] - 1] = True
    b = a + 1
    first_of = np.repeat(offs, ends - offs)
    closed_of = np.repeat(closed, ends - offs)
    b = np.where(last, np.where(closed_of, first_of, -1), b)
    ok = b >= 0
    seg = np.column_stack([new[a[ok]], new[b[ok]]])
    seg = seg[seg[:, 0] != seg[:, 1]]
    return xy[keep], z[keep], lev[keep], seg
