"""Contours to a DEM through the skeleton (SPEC §16).

A linear TIN of contour vertices (what QGIS's TIN interpolation and ``gdal_grid linear`` make)
has *flat triangles*, all three corners on one level, along ridge crests, hilltops and valley
bottoms. The skeleton of a level runs through exactly those places. Its vertices here are the
Voronoi vertices of the level's contours alone: the circumcentres of a Delaunay triangulation of
the level's vertices, with points added along its segments up to the median segment length
(:func:`level_vertices`). Every such vertex *v* of level *z* that lies in a flat triangle of
level *z* gets a height

    h(v) = z + s · Δ · min(c, r / d)

with *r* its clearance (the radius of its empty circle), *d* the distance from a sample *p* on
that circle onward, away from *v*, to the next contour of another level, Δ the interval to that
level, and *s* = +1 on a ridge, −1 in a valley: the slope outside the contour continued inward
and capped below the next level. Every sample on the circle gives an r/d (the crest's sides);
the point takes the mean of the largest and the smallest, and every radius of that circle gets
a point too, ``RADIUS_POINT`` of the way from the sample, at the height of the sample's own
slope continued to it (capped alike). A vertex in a triangle with two corners on its level and
the third on its side (a TIN edge across the crest) gets the same height where that lifts the
TIN holding the flat triangles' points by more than ``BRIDGE_LIFT``·Δ. The side s comes from
the contour vertices of the neighbour levels in sight (:func:`sight_sides`) and from SPEC §15's
faces, made on the TIN of the contour vertices (:func:`face_sides`); where they disagree the
point gets no height. The DEM is the linear interpolation of the TIN of the contour vertices
plus these points.

The map-scale skeleton of SPEC §§2–9 is not run: a DEM wants every crest (no pruning), and the
level's Voronoi vertices in flat triangles are that skeleton's vertices there, found at a
quarter of the cost (Jacksboro: 24 s against 103 s, the RMSE ratio 0.513 against 0.511).

Everything here is numpy/scipy (the QGIS door imports it too); writing the GeoTIFF lives in
:mod:`.raster`. Levels are processed one at a time (memory follows the largest level plus the
all-levels TIN) and the grid is evaluated in strips of rows.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Iterator, Sequence

import numpy as np
from scipy.spatial import ConvexHull, Delaunay, QhullError, cKDTree

from ..geometry import circumcentres, cluster, in_convex_polygon, walk_triangles
from ..model import Cancelled, ContourLayer, InputError, Params

try:                                     # landform codes of SPEC §15 (the terrain graph)
    from ..model import RIDGE, VALLEY
except ImportError:                      # pragma: no cover - before the terrain graph
    RIDGE, VALLEY = 1, 2

#: default cap c of r/d: a skeleton point rises at most c·Δ above its level (SPEC §16)
CAP = 0.6
#: the GeoTIFF's nodata value (outside the data domain and the TIN)
NODATA = -9999.0
#: ray samples: from RAY_START·r to RAY_END·r from p, geometric with ratio RAY_RATIO
RAY_START, RAY_END, RAY_RATIO = 0.02, 50.0, 1.3
#: bisection steps that refine the crossing found between two ray samples
RAY_REFINE = 10
#: most grid cells (or ray samples) evaluated at once
CHUNK = 1 << 20
#: most contour vertices worked at once: a larger input is worked in bands of about this
#: many (their TINs: about 1.5 KB a contour vertex, so about 600 MB a band)
BAND_VERTICES = 400_000

#: where the side s (ridge +1 / valley -1) of a skeleton point comes from
SIDE_SLOPE = "slope"            # the direction in which the terrain leaves the contour at p
SIDE_LANDFORM = "landform"      # the landform of its branch (SPEC §15); where unknown, the slope
SIDE_CHECKED = "checked"        # the slope, kept only where the landform does not contradict it
SIDE_SIGHT = "sight"            # default: the nearest vertices of the neighbour levels, each across
                                # an even or odd number of the level's contours (:func:`sight_sides`);
                                # where they tie, the landform, then the slope; no point where the
                                # sight and the landform disagree. Measured best on every shared set
                                # (scripts/bench_dem.py)
#: a skeleton point in a triangle with two corners on its level (a TIN edge across the crest,
#: the third corner on the next level) is added only where h(v) lies more than this many
#: intervals beyond the TIN's height there, toward that corner
BRIDGE_LIFT = 0.1
#: nearest vertices of the neighbour levels that vote for the side (SIDE_SIGHT)
SIGHT_K = 8
#: samples within (1 + CIRCLE_TOL)·r of a skeleton point lie on its empty circle (of the
#: CIRCLE_K nearest): each gives the point a ray to the next level
CIRCLE_K, CIRCLE_TOL = 6, 1e-3
#: each radius of a heighted point's empty circle (from a sample p on the circle to the point)
#: also gets a point this fraction of the way from p, at the height of p's slope continued to
#: it (SPEC §16's rule at that distance from the contour)
RADIUS_POINT = 1.0 / 3.0
SIDES = (SIDE_SLOPE, SIDE_LANDFORM, SIDE_CHECKED, SIDE_SIGHT)


@dataclass(frozen=True)
class Grid:
    """A north-up raster grid in world coordinates of the contours' CRS.

    ``left``/``top`` are the outer edges of the upper-left cell; cell (row, col) has its centre
    at ``(left + (col + 0.5)·res_x, top - (row + 0.5)·res_y)``.
    """

    left: float
    top: float
    res_x: float
    res_y: float
    width: int
    height: int

    def __post_init__(self):
        for name in ("res_x", "res_y"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"the grid's cell size must be a positive number, not {v!r}")
        if self.width < 1 or self.height < 1:
            raise InputError(f"the grid has no cells ({self.width} x {self.height})")

    @property
    def bounds(self):
        """(xmin, ymin, xmax, ymax) of the grid's outer edges."""
        return (self.left, self.top - self.height * self.res_y,
                self.left + self.width * self.res_x, self.top)

    def centres(self, row0: int, row1: int) -> np.ndarray:
        """(k, 2) world coordinates of the cell centres of rows ``row0:row1``, row-major."""
        x = self.left + (np.arange(self.width) + 0.5) * self.res_x
        y = self.top - (np.arange(row0, row1) + 0.5) * self.res_y
        xx, yy = np.meshgrid(x, y)
        return np.column_stack([xx.ravel(), yy.ravel()])

    @staticmethod
    def covering(xmin: float, ymin: float, xmax: float, ymax: float, resolution: float) -> "Grid":
        """The grid of square ``resolution`` cells aligned on multiples of it that covers a box."""
        if not (math.isfinite(resolution) and resolution > 0):
            raise InputError(f"--resolution must be a positive number, not {resolution!r}")
        if not (xmax > xmin and ymax > ymin):
            raise InputError(f"the extent {xmin:g} {ymin:g} {xmax:g} {ymax:g} is empty "
                             "(give XMIN YMIN XMAX YMAX with XMIN < XMAX and YMIN < YMAX)")
        left = math.floor(xmin / resolution) * resolution
        top = math.ceil(ymax / resolution) * resolution
        width = max(1, math.ceil((xmax - left) / resolution - 1e-9))
        height = max(1, math.ceil((top - ymin) / resolution - 1e-9))
        if width * height > 4_000_000_000:
            raise InputError(f"a {resolution:g} cell size gives {width} x {height} cells; choose a larger --resolution")
        return Grid(left, top, resolution, resolution, width, height)


def default_resolution(xmin, ymin, xmax, ymax, cells: int = 1000) -> float:
    """A round cell size (1, 2 or 5 times a power of ten) giving about ``cells`` along the longer side."""
    raw = max(xmax - xmin, ymax - ymin) / cells
    if not raw > 0:
        raise InputError("the contours have no extent; give --resolution and --extent")
    power = 10.0 ** math.floor(math.log10(raw))
    return next(m * power for m in (1, 2, 5, 10) if m * power >= raw * 0.999)


@dataclass(frozen=True)
class Tin:
    """A linear TIN: Delaunay triangulation of points with heights (local coordinates)."""

    delaunay: Delaunay
    z: np.ndarray                 # (n,) height of each vertex
    flat: np.ndarray              # (t,) bool: all three vertices at one height
    level: np.ndarray             # (t,) index of the flat triangle's level, -1 when not flat
    hull: np.ndarray              # (h, 2) convex-hull vertices, counter-clockwise
    segments: np.ndarray = None   # (m, 2) vertex pairs that are contour segments (None: unknown)
    vertex_level: np.ndarray = None  # (n,) level index of each vertex (-1: none; None: unknown)

    @property
    def xy(self) -> np.ndarray:
        return self.delaunay.points

    def locate(self, xy: np.ndarray, start: np.ndarray | None = None):
        """Triangle of each point (-1 outside) and the TIN's height there (NaN outside).

        Points outside the convex hull are found by a wedge search; the others by a visibility
        walk, all points stepping at once, from ``start`` (a triangle near each point, -1 for
        none) or else from a triangle of the point's nearest TIN vertex.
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
        height = (lam * self.z[d.simplices[cur]]).sum(axis=1)
        return np.where(outside, -1, cur), np.where(outside, np.nan, height)

    def _walk(self, pts: np.ndarray, start: np.ndarray | None):
        d = self.delaunay
        P = d.points
        tri = d.simplices
        nb = d.neighbors
        if start is None:
            cur = self._star[self._tree.query(pts)[1]]
        else:
            cur = np.asarray(start, dtype=np.int64).copy()
            none = np.flatnonzero(cur < 0)
            if len(none):
                cur[none] = self._star[self._tree.query(pts[none])[1]]
        cur, lam = walk_triangles(P, tri, nb, pts, cur)
        # a walk stuck at the hull in a sliver triangle has huge barycentrics (a 1e12 m
        # extrapolation): clamp to the triangle, so the height stays between its corners
        lam = np.clip(lam, 0.0, 1.0)
        lam /= np.where(lam.sum(axis=1) > 0, lam.sum(axis=1), 1.0)[:, None]
        lam[lam.sum(axis=1) == 0] = 1.0 / 3.0
        t = tri[cur]
        height = (lam * self.z[t]).sum(axis=1)
        return cur, height

    @property
    def _tree(self) -> cKDTree:
        tree = self.__dict__.get("_tree_cache")
        if tree is None:
            tree = cKDTree(self.delaunay.points)
            object.__setattr__(self, "_tree_cache", tree)
        return tree

    @property
    def _star(self) -> np.ndarray:
        """A triangle of each vertex."""
        star = self.__dict__.get("_star_cache")
        if star is None:
            s = self.delaunay.simplices
            star = np.zeros(len(self.delaunay.points), dtype=np.int64)
            star[s.ravel()] = np.repeat(np.arange(len(s)), 3)
            object.__setattr__(self, "_star_cache", star)
        return star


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
        d = Delaunay(xy)
        hull = xy[ConvexHull(xy).vertices] if hull is None else np.asarray(hull, dtype=float)
    except QhullError:
        raise InputError("the contour vertices are all collinear: no surface") from None
    s = d.simplices
    lv = level[s]
    flat = (z[s[:, 0]] == z[s[:, 1]]) & (z[s[:, 1]] == z[s[:, 2]])
    on_level = flat & (lv[:, 0] >= 0) & (lv[:, 0] == lv[:, 1]) & (lv[:, 1] == lv[:, 2])
    return Tin(d, z, flat, np.where(on_level, lv[:, 0], -1), hull, segments, level)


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
    exact orientation test; a segment crossed by several pieces of one query counts once.
    """
    k = len(a)
    if k == 0 or len(sa) == 0:
        return np.zeros(k, dtype=np.int64)
    slen = np.hypot(*(sb - sa).T)
    # a few long segments (open lines prolonged to the hull) would make every query piece
    # long and pair it with everything: those beyond twice the 99th percentile are cut into
    # pieces of that length (a query crosses one piece where it crosses the segment; the
    # ends are half-open)
    h = max(2.0 * float(np.percentile(slen, 99)), 1e-12)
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
    owner = np.repeat(np.arange(k), pieces)
    rel = np.arange(len(owner)) - np.repeat(np.cumsum(pieces) - pieces, pieces)
    mid = a[owner] + ((rel + 0.5) / pieces[owner])[:, None] * (b - a)[owner]
    dm = cKDTree(mid).sparse_distance_matrix(cKDTree(0.5 * (sa + sb)), h, output_type="ndarray")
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
    n_seg = int(seg_of[-1]) + 1 if seg_of is not None else len(sa)
    key = np.unique(qi[hit] * n_seg + sj[hit])
    return np.bincount(key // n_seg, minlength=k)


def inside_rings(v: np.ndarray, tin: Tin, z: float) -> np.ndarray:
    """(k,) bool: points inside an odd number of the closed contours of level ``z`` (rings:
    connected sets of its contour segments in which every vertex has two segments); all True
    for a TIN made without its contour segments (nothing to tell)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if tin.segments is None:
        return np.ones(len(v), dtype=bool)
    out = np.zeros(len(v), dtype=bool)
    hz = tin.z
    if len(v) == 0:
        return out
    seg = tin.segments[(hz[tin.segments[:, 0]] == z) & (hz[tin.segments[:, 1]] == z)]
    if len(seg) == 0:
        return out
    n = len(hz)
    deg = np.bincount(seg.ravel(), minlength=n)
    _, comp = connected_components(coo_matrix((np.ones(len(seg)), (seg[:, 0], seg[:, 1])), shape=(n, n)),
                                   directed=False)
    open_comp = np.zeros(comp.max() + 1, dtype=bool)
    open_comp[comp[deg == 1]] = True
    ring = seg[~open_comp[comp[seg[:, 0]]]]
    if len(ring) == 0:
        return out
    from ..skeleton.graph import Domain
    return in_domain(v, Domain(tin.xy[ring[:, 0]], tin.xy[ring[:, 1]]))


def sight_sides(v: np.ndarray, tin: Tin, z: float, z_below: float, z_above: float, k: int = SIGHT_K) -> np.ndarray:
    """The side of level ``z`` at points ``v`` (+1 above, -1 below, 0 unknown) from the ``k``
    nearest contour vertices of the neighbour levels (the faces of SPEC §15, made local).

    The terrain crosses ``z`` only at its contours. A vertex *w* joined to *v* by a straight
    line that crosses the contours of ``z`` an even number of times lies on the side of *v*,
    an odd number on the other side: each of the ``k`` nearest votes the sign of its height
    minus ``z``, flipped by the parity of its crossings, and the majority decides (a tie is
    unknown). Open lines are prolonged to the hull (:func:`open_end_walls`).
    """
    side = np.zeros(len(v), dtype=np.int8)
    xy, hz = tin.xy, tin.z
    near = np.flatnonzero((hz == z_below) | (hz == z_above))
    if len(v) == 0 or len(near) == 0 or tin.segments is None:
        return side
    k = min(k, len(near))
    _, j = cKDTree(xy[near]).query(v, k=k)
    w = near[np.asarray(j).reshape(len(v), k)]
    seg = tin.segments[(hz[tin.segments[:, 0]] == z) & (hz[tin.segments[:, 1]] == z)]
    sa, sb = open_end_walls(xy, seg, tin.hull)
    count = crossing_counts(np.repeat(v, k, axis=0), xy[w.ravel()], sa, sb).reshape(len(v), k)
    vote = np.sign(hz[w] - z) * np.where(count % 2 == 1, -1, 1)
    return np.sign(vote.sum(axis=1)).astype(np.int8)


@dataclass(frozen=True)
class SkeletonPoints:
    """Heighted skeleton points of SPEC §16 (local coordinates)."""

    xy: np.ndarray                # (k, 2)
    z: np.ndarray                 # (k,) h(v)
    level: np.ndarray             # (k,) level index of v
    side: np.ndarray              # (k,) int8: +1 ridge, -1 valley
    clearance: np.ndarray         # (k,) r
    reach: np.ndarray             # (k,) d
    interval: np.ndarray          # (k,) Δ
    landform: np.ndarray = None   # (k,) int8: the branch's landform as a side (+1, -1, 0 unknown)
    slope: np.ndarray = None      # (k,) int8: the side from the slope at the contour
    sight: np.ndarray = None      # (k,) int8: the side from the vertices in sight (0 unknown)
    bridge: np.ndarray = None     # (k,) bool: in a triangle with two corners on its level, not flat
    radial: np.ndarray = None     # (k,) bool: on a radius of a skeleton point's empty circle, not on the skeleton

    def __post_init__(self):
        for name in ("landform", "slope", "sight"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.zeros(len(self.z), dtype=np.int8))
        for name in ("bridge", "radial"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.zeros(len(self.z), dtype=bool))

    def take(self, which: np.ndarray) -> "SkeletonPoints":
        """The points selected by a boolean mask or index array."""
        return SkeletonPoints(*(getattr(self, f)[which] for f in _POINT_FIELDS))

    def __len__(self) -> int:
        return len(self.z)

    @staticmethod
    def concat(items: Sequence["SkeletonPoints"]) -> "SkeletonPoints":
        items = [x for x in items if len(x)]
        if not items:
            return SkeletonPoints(np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=np.int64),
                                  np.zeros(0, dtype=np.int8), np.zeros(0), np.zeros(0), np.zeros(0))
        return SkeletonPoints(*(np.concatenate([getattr(x, f) for x in items]) for f in _POINT_FIELDS))


_POINT_FIELDS = ("xy", "z", "level", "side", "clearance", "reach", "interval", "landform", "slope", "sight", "bridge",
                 "radial")


def _reached(z_below: float, z_above: float):
    """The heights at which a ray has reached the level above and below (a relative 1e-9
    short of them; ±inf where there is no such level)."""
    hi = z_above - 1e-9 * max(1.0, abs(z_above)) if math.isfinite(z_above) else math.inf
    lo = z_below + 1e-9 * max(1.0, abs(z_below)) if math.isfinite(z_below) else -math.inf
    return hi, lo


def ray_crossings(tin: Tin, start: np.ndarray, direction: np.ndarray, scale: np.ndarray,
                  z: float, z_below: float, z_above: float):
    """Distance along rays to where the TIN's height first reaches the next level.

    Each ray walks across the TIN's triangles, edge to edge (all rays a step at once); in each
    triangle the height is linear along the ray, so where it reaches the level above or below
    is solved exactly.

    Parameters
    ----------
    tin : the TIN of contour vertices (its height between levels is linear in each triangle)
    start : (k, 2) ray origins (points on the contour of level z)
    direction : (k, 2) unit directions
    scale : (k,) lengths; a ray ends at RAY_END·scale
    z, z_below, z_above : the level and its neighbours (±inf where there is none)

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
    P, S, NB, Z = tin.xy, tin.delaunay.simplices, tin.delaunay.neighbors, tin.z
    hi_t, lo_t = _reached(z_below, z_above)
    limit = RAY_END * scale
    eps = 1e-7 * scale
    cur = tin.locate(start + eps[:, None] * direction)[0]
    alive = np.flatnonzero(cur >= 0)
    s_in = np.zeros(k)
    near = 1.0 - 2.0 ** -(RAY_REFINE - 3)
    stuck = np.zeros(k, dtype=bool)
    for _ in range(100_000):          # steps of the walk, each over all unfinished rays
        if len(alive) == 0:
            break
        t = cur[alive]
        tri = S[t]
        a, b, c = P[tri[:, 0]], P[tri[:, 1]], P[tri[:, 2]]
        o, u = start[alive], direction[alive]
        # barycentric coordinates of o and their rates along u
        ab, ac = b - a, c - a
        den = ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            ao = o - a
            l1 = (ao[:, 0] * ac[:, 1] - ao[:, 1] * ac[:, 0]) / den
            l2 = (ab[:, 0] * ao[:, 1] - ab[:, 1] * ao[:, 0]) / den
            d1 = (u[:, 0] * ac[:, 1] - u[:, 1] * ac[:, 0]) / den
            d2 = (ab[:, 0] * u[:, 1] - ab[:, 1] * u[:, 0]) / den
        lam = np.column_stack([1.0 - l1 - l2, l1, l2])
        dl = np.column_stack([-d1 - d2, d1, d2])
        with np.errstate(divide="ignore", invalid="ignore"):
            s_edge = np.where(dl < 0, -lam / dl, np.inf)
        s_edge = np.where(s_edge >= s_in[alive][:, None] - 1e-12 * limit[alive][:, None], s_edge, np.inf)
        j = s_edge.argmin(axis=1)
        s_out = s_edge[np.arange(len(alive)), j]
        zc = Z[tri]
        h0 = (lam * zc).sum(axis=1)
        g = (dl * zc).sum(axis=1)
        s_a = s_in[alive]
        s_end = np.minimum(s_out, limit[alive])
        with np.errstate(divide="ignore", invalid="ignore"):
            s_hi = np.where(g > 0, (hi_t - h0) / g, np.inf)
            s_lo = np.where(g < 0, (lo_t - h0) / g, np.inf)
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
        nxt = NB[t, j]
        leave = ~done & (nxt < 0)
        if leave.any():
            # the ray leaves the TIN: the next level if it got (almost) there (the hull is the
            # last contour of a slope)
            he = h0[leave] + g[leave] * s_out[leave]
            f_up = (he - z) / (z_above - z) if math.isfinite(z_above) else np.zeros(len(he))
            f_dn = (z - he) / (z - z_below) if math.isfinite(z_below) else np.zeros(len(he))
            got = (f_up >= near) | (f_dn >= near)
            r_l = alive[leave]
            reach[r_l[got]] = s_out[leave][got]
            up[r_l[got]] = f_up[got] >= near
        go = ~done & (nxt >= 0)
        cur[alive[go]] = nxt[go]
        s_in[alive[go]] = s_out[go]
        alive = alive[go]
    if stuck.any():                  # through a vertex into a sliver: march those
        idx = np.flatnonzero(stuck)
        reach[idx], up[idx] = _ray_march(tin, start[idx], direction[idx], scale[idx], z, z_below, z_above)
    return reach, up


def _ray_march(tin: Tin, start: np.ndarray, direction: np.ndarray, scale: np.ndarray,
                  z: float, z_below: float, z_above: float):
    """:func:`ray_crossings` by marching: samples along each ray, geometric from RAY_START·scale
    to RAY_END·scale, and a bisection between the last two (for the few rays the edge-to-edge
    walk cannot follow: through a vertex into a sliver).

    Parameters
    ----------
    tin : the TIN of contour vertices (its height between levels is linear in each triangle)
    start : (k, 2) ray origins (points on the contour of level z)
    direction : (k, 2) unit directions
    scale : (k,) lengths; the ray is sampled from RAY_START·scale to RAY_END·scale
    z, z_below, z_above : the level and its neighbours (±inf where there is none)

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
        hi = inside & (h >= hi_t)
        lo = inside & (h <= lo_t)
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
    # bisection between the last sample before the event and the first after it
    for _ in range(RAY_REFINE):
        m = 0.5 * (a + b)
        s, h = tin.walk_from(s0 + m[:, None] * d0, tri0)
        inside = s >= 0
        reached = ~inside | np.where(going_up, h >= hi_t, h <= lo_t)
        reached |= exit_ & inside & ((h >= hi_t) | (h <= lo_t))
        b = np.where(reached, m, b)
        a = np.where(reached, a, m)
        tri0 = np.where(inside & ~reached, s, tri0)
    # a ray that leaves the TIN crosses the next level if it got (almost) there: the last
    # contour of a slope is the hull
    if exit_.any():
        _, h = tin.walk_from(s0 + a[:, None] * d0, tri0)
        h = np.where(np.isfinite(h), h, z)
        frac_up = (h - z) / (z_above - z) if math.isfinite(z_above) else np.zeros(len(h))
        frac_dn = (z - h) / (z - z_below) if math.isfinite(z_below) else np.zeros(len(h))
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


def face_sides(tin: Tin) -> np.ndarray:
    """(t,) int8: the side of each flat triangle's level there (+1 above, -1 below, 0 unknown):
    SPEC §15's faces, on the TIN of the contour vertices.

    The flat triangles of a level that meet across a TIN edge which is not one of its contour
    segments form a face. A neighbouring triangle across such an edge with its third corner on
    another level votes that level's side; one across a contour segment votes the opposite
    side (the terrain crosses the level there); the majority decides.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    s, nb = tin.delaunay.simplices, tin.delaunay.neighbors
    nt, n = len(s), len(tin.xy)
    side = np.zeros(nt, dtype=np.int8)
    flat = np.flatnonzero(tin.level >= 0)
    if len(flat) == 0:
        return side
    t = np.repeat(flat, 3)
    j = np.tile(np.arange(3), len(flat))
    a, b = s[t, (j + 1) % 3], s[t, (j + 2) % 3]                       # the edge opposite corner j
    on_contour = np.zeros(len(t), dtype=bool)
    if tin.segments is not None and len(tin.segments):
        seg = tin.segments.astype(np.int64)
        keys = np.unique(np.minimum(seg[:, 0], seg[:, 1]) * n + np.maximum(seg[:, 0], seg[:, 1]))
        on_contour = np.isin(np.minimum(a, b).astype(np.int64) * n + np.maximum(a, b), keys)
    other = nb[t, j]
    o = np.maximum(other, 0)
    same = (other >= 0) & ~on_contour & (tin.level[o] == tin.level[t])
    _, face = connected_components(coo_matrix((np.ones(int(same.sum())), (t[same], other[same])), shape=(nt, nt)),
                                   directed=False)
    votes = (other >= 0) & (tin.level[o] < 0)
    z_t = tin.z[s[t[votes], 0]]
    third = tin.z[s[other[votes]]].sum(axis=1) - 2.0 * z_t             # its corners: two on the shared edge
    vote = np.sign(third - z_t) * np.where(on_contour[votes], -1.0, 1.0)
    total = np.bincount(face[t[votes]], weights=vote, minlength=nt)
    side[flat] = np.sign(total[face[flat]]).astype(np.int8)
    return side


def medial_step(xy: np.ndarray, segments: np.ndarray | None) -> float:
    """The spacing to which :func:`level_vertices` samples the contours: the median length of
    the contour segments (the vertices a contour tracer or a digitizer put down)."""
    if segments is None or len(segments) == 0:
        return math.inf
    return float(np.median(np.hypot(*(xy[segments[:, 1]] - xy[segments[:, 0]]).T)))


def level_vertices(tin: Tin, i: int, step: float):
    """The Voronoi vertices of level ``i``'s contours alone: the circumcentres of the Delaunay
    triangles of its vertices, with points added along its segments every ``step`` or less.

    Returns
    -------
    centres (k, 2), radii (k,), corners (k, 3) indices into samples, samples (m, 2), and for
    each sample a TIN vertex beside it (m,), where a walk to the centre can start
    """
    own = np.flatnonzero(tin.vertex_level == i)
    empty = (np.zeros((0, 2)), np.zeros(0), np.zeros((0, 3), dtype=np.int64), np.zeros((0, 2)),
             np.zeros(0, dtype=np.int64))
    if len(own) < 3:
        return empty
    seg = np.zeros((0, 2), dtype=np.int64)
    if tin.segments is not None:
        lv = tin.vertex_level
        seg = tin.segments[(lv[tin.segments[:, 0]] == i) & (lv[tin.segments[:, 1]] == i)]
    a, b = tin.xy[seg[:, 0]], tin.xy[seg[:, 1]]
    pieces = np.ones(len(seg), dtype=np.int64)
    if math.isfinite(step) and step > 0:
        pieces = np.maximum(1, np.ceil(np.hypot(*(b - a).T) / step - 1e-9).astype(np.int64))
    owner = np.repeat(np.arange(len(seg)), pieces - 1)
    k = np.arange(len(owner)) - np.repeat(np.cumsum(pieces - 1) - (pieces - 1), pieces - 1) + 1
    extra = a[owner] + (k / pieces[owner])[:, None] * (b - a)[owner]
    samples = np.concatenate([tin.xy[own], extra])
    host = np.concatenate([own, seg[owner, 0]])
    try:
        d = Delaunay(samples)
    except QhullError:                      # the level's vertices are collinear: no Voronoi vertex
        return empty
    centres, radii = circumcentres(samples, d.simplices)
    return centres, radii, d.simplices.astype(np.int64), samples, host


def two_corner(tin: Tin, t: np.ndarray, i: int) -> np.ndarray:
    """(k,) bool: triangles ``t`` with two corners on level ``i`` and the third on the level
    next to it (a TIN edge across a crest or valley bottom). A third corner further away is a
    sliver along the data edge that spans levels with no contour between: its heights say
    nothing of the crest (a point there stood 2 m from a contour three levels down)."""
    lv = tin.vertex_level[tin.delaunay.simplices[t]]
    on = (lv == i).sum(axis=1)
    third = lv.sum(axis=1) - 2 * i
    return (on == 2) & (np.abs(third - i) == 1)


def level_points(tin: Tin, i: int, levels: np.ndarray, faces: np.ndarray, cap: float = CAP,
                 side_from: str = SIDE_SIGHT, step: float | None = None, counted=None):
    """The heighted skeleton points of one level (SPEC §16).

    The skeleton vertices of level *z* = ``levels[i]`` are the Voronoi vertices of its contours
    (:func:`level_vertices`); those in a flat triangle of the level, or in one with two corners
    on it (a TIN edge across the crest), get h(v) = z + s·Δ·min(c, r/d), and the radii of their
    empty circles a point each (see the module's notes).

    Parameters
    ----------
    tin : the all-levels TIN of the contour vertices, made with level indices and segments
    i : the level's index in ``levels`` (ascending elevations of all levels)
    faces : :func:`face_sides` of ``tin`` (the landform of a flat triangle's face)
    cap : c, the largest r/d used
    side_from : one of :data:`SIDES`
    step : the sampling of :func:`level_vertices` (default :func:`medial_step`)
    counted : which centres (k, 2) -> (k,) bool the two counts count (default: all)

    Returns
    -------
    (SkeletonPoints, candidates: Voronoi vertices in flat or two-corner triangles,
    vertices: Voronoi vertices inside the TIN)
    """
    empty = SkeletonPoints.concat([])
    z = float(levels[i])
    centres, radii, corners, samples, host = level_vertices(
        tin, i, medial_step(tin.xy, tin.segments) if step is None else step)
    if len(centres) == 0:
        return empty, 0, 0
    z_below = float(levels[i - 1]) if i > 0 else -math.inf
    z_above = float(levels[i + 1]) if i + 1 < len(levels) else math.inf
    simplex, _ = tin.locate(centres, tin._star[host[corners[:, 0]]])
    inside = (simplex >= 0) & (radii > 0)
    n_vertices = int(inside.sum()) if counted is None else int(counted(centres[inside]).sum())
    t = np.where(inside, simplex, 0)
    tri = tin.delaunay.simplices[t]
    flat = inside & (tin.level[t] == i)
    two = inside & ~flat & two_corner(tin, t, i)
    take = np.flatnonzero(flat | two)
    if len(take) == 0:
        return empty, 0, n_vertices
    v, r, corners, t, bridge = centres[take], radii[take], corners[take], t[take], two[take]
    n_candidates = len(take) if counted is None else int(counted(v).sum())
    # the landform: the face's side in a flat triangle, the third corner's in a two-corner one
    third = tin.z[tin.delaunay.simplices[t]].sum(axis=1) - 2.0 * z
    landform = np.where(bridge, np.sign(third - z), faces[t]).astype(np.int8)
    sight = sight_sides(v, tin, z, z_below, z_above) if side_from == SIDE_SIGHT else np.zeros(len(v), dtype=np.int8)
    if side_from == SIDE_SIGHT:
        # two independent sides that disagree: no height (a wrong side costs up to 1.6 Δ where
        # the flat TIN is off by less than Δ, so the worst cell does not get worse)
        agree = (sight == 0) | (landform == 0) | (sight == landform)
        v, r, corners, t, bridge, landform, sight = (x[agree] for x in (v, r, corners, t, bridge, landform, sight))
    # the slope outside the contour, continued inward from each corner of v's empty circle
    # (the samples on it): q = r/d of each, the point takes the mean of the largest and the
    # smallest (both sides of a crest count once)
    p = samples[corners.ravel()]
    rr = np.repeat(r, 3)
    reach, up_i = ray_crossings(tin, p, (p - np.repeat(v, 3, axis=0)) / rr[:, None], rr, z, z_below, z_above)
    got = (np.isfinite(reach) & (reach > 0)).reshape(-1, 3)
    q = np.where(got.ravel(), rr / np.where(got.ravel(), reach, 1.0), 0.0).reshape(-1, 3)
    hit = got.any(axis=1)
    q_mid = np.where(hit, 0.5 * (np.where(got, q, 0.0).max(axis=1) + np.where(got, q, np.inf).min(axis=1)), 1.0)
    d = np.where(hit, r / q_mid, np.inf)
    up = (np.where(got, np.where(up_i.reshape(-1, 3), 1, -1), 0).sum(axis=1)) > 0
    keep = hit
    slope = slope_side(up)
    if side_from == SIDE_SLOPE:
        side = slope
    elif side_from == SIDE_LANDFORM:
        side = np.where(landform != 0, landform, slope).astype(np.int8)
    elif side_from == SIDE_CHECKED:
        keep = keep & ((landform == 0) | (landform == slope))
        side = slope
    else:
        side = np.where(sight != 0, sight, np.where(landform != 0, landform, slope)).astype(np.int8)
    # beyond the highest or lowest level the data say how far the terrain goes only inside a
    # ring of the level (a hilltop, a pit bottom: the terrain turns there); elsewhere (between
    # a line and the data edge) it may go on rising or falling beyond the data: no point
    beyond = keep & (((side > 0) & (not math.isfinite(z_above))) | ((side < 0) & (not math.isfinite(z_below))))
    if beyond.any():
        keep[beyond] = inside_rings(v[beyond], tin, z)
    above, below = z_above - z, z - z_below
    interval = np.where(side > 0, above if math.isfinite(above) else below,
                        below if math.isfinite(below) else above)
    keep &= np.isfinite(interval)                         # a single level: no interval
    h = z + side * np.where(keep, interval, 0.0) * np.minimum(cap, np.where(np.isfinite(d), r / np.where(np.isfinite(d), d, 1.0), 0.0))
    # in a triangle with two corners on the level the TIN already leans toward the third; the
    # point is added where that corner lies on its side and h(v) lifts the surface by more than
    # BRIDGE_LIFT·Δ beyond the TIN there (a smaller lift mostly re-triangulates the slope)
    if bridge.any():
        b = np.flatnonzero(bridge & keep)
        th = tin.locate(v[b], t[b])[1]
        tol = 1e-9 * max(1.0, abs(z))
        keep[b] = ((th - z) * side[b] > tol) & ((h[b] - th) * side[b] > BRIDGE_LIFT * interval[b])
    cols = (v, h, side, r, d, interval, landform, slope, sight, bridge)
    out = SkeletonPoints(*(x[keep] for x in cols[:2]), np.full(int(keep.sum()), i, dtype=np.int64),
                         *(x[keep] for x in cols[2:]))
    # the points on the radii: the TIN from v to the contour is linear, but the slope continued
    # inward from each corner (its own r/d, capped) bends where the cap takes over, and gives
    # each side of a crest its own slope; only where the TIN is flat (or has two corners) on
    # this level there too
    ray = np.flatnonzero((keep[:, None] & got).ravel())
    j = ray // 3
    m = p[ray] + RADIUS_POINT * (v[j] - p[ray])
    h_m = z + side[j] * interval[j] * np.minimum(cap, RADIUS_POINT * q.ravel()[ray])
    s_m = tin.locate(m, t[j])[0]
    good = s_m >= 0
    s_ok = s_m[good]
    good[good] = (tin.level[s_ok] == i) | two_corner(tin, s_ok, i)
    j, ray = j[good], ray[good]
    radial = SkeletonPoints(m[good], h_m[good], np.full(len(j), i, dtype=np.int64), side[j], RADIUS_POINT * r[j],
                            r[j] / q.ravel()[ray], interval[j], landform[j], slope[j], sight[j], bridge[j],
                            np.ones(len(j), dtype=bool))
    return SkeletonPoints.concat([out, radial]), n_candidates, n_vertices


def keep_bridges(points: "SkeletonPoints", tin: "Tin", levels: np.ndarray) -> np.ndarray:
    """(k,) bool: the points to add to ``tin`` (the TIN of the contour vertices and the points
    of flat triangles): every point of a flat triangle, and a point of a two-corner triangle
    (``points.bridge``) where its height still lies more than BRIDGE_LIFT·Δ beyond that TIN's,
    on its side (elsewhere the flat triangles' points already shaped the slope)."""
    keep = ~points.bridge
    idx = np.flatnonzero(points.bridge)
    if len(idx) == 0:
        return keep
    th = tin.locate(points.xy[idx])[1]
    z = levels[points.level[idx]]
    side = points.side[idx]
    tol = 1e-9 * np.maximum(1.0, np.abs(z))
    keep[idx] = (((th - z) * side >= -tol) & ((points.z[idx] - th) * side > BRIDGE_LIFT * points.interval[idx]))
    return keep


@dataclass(frozen=True)
class DemReport:
    """What the DEM run did, for the CLI's stderr and QGIS's feedback alike."""

    levels: int
    contour_vertices: int
    skeleton_vertices: int          # skeleton vertices of all levels (kept and unbounded branches)
    flat_candidates: int            # of those, in a flat (or two-corner) triangle of their own level
    points: int                     # heighted points added to the TIN (skeleton vertices and on their radii)
    flat_triangles_before: int      # triangles of contour vertices of one level in the contours' TIN
    flat_triangles_after: int       # ... left in the DEM's TIN (not the plateaus of capped points)
    skipped_levels: tuple = ()      # (elevation, reason) of levels without a skeleton or not in the TIN
    side: str = SIDE_SIGHT
    cap: float = CAP
    radial_points: int = 0          # of ``points``, those on the radii of the skeleton vertices' empty circles
    bands: int = 1                  # bands the input was worked in (:func:`split_bands`)

    def lines(self) -> list:
        out = [f"{self.contour_vertices} contour vertices on {self.levels} levels; "
               f"{self.flat_triangles_before} flat triangles in their TIN",
               f"{self.points} skeleton points heighted ({self.points - self.radial_points} of the {self.flat_candidates} "
               f"skeleton vertices in flat or two-corner triangles, {self.skeleton_vertices} in all, and "
               f"{self.radial_points} on their empty circles' radii; side from the {self.side}, cap {self.cap:g})"
               + (f"; {self.flat_triangles_after} flat triangles of contour vertices remain"
                  if self.flat_triangles_after >= 0 else f"; worked in {self.bands} bands")]
        for z, why in self.skipped_levels:
            out.append(f"warning: level {z:g}: {why}")
        return out


@dataclass(frozen=True)
class Bands:
    """Horizontal bands of the data for a large input (memory: one band's TINs at a time).

    Band k holds what lies in ``lo[k] <= y < hi[k]`` (local coordinates, from the top down;
    ±inf at the ends); its TINs are made of what lies within ``margin`` of it."""

    lo: np.ndarray
    hi: np.ndarray
    margin: float
    #: contour vertices in every band's TINs: the convex hull's (a band's TIN then has the
    #: hull of all, and its triangles along the hull are those of the whole TIN)
    always: np.ndarray = None

    def __len__(self) -> int:
        return len(self.lo)

    def near(self, y: np.ndarray, k: int, vertices: bool = False) -> np.ndarray:
        """Which of ``y`` lie within the margin of band ``k`` (with ``vertices``: ``y`` are the
        contour vertices', and the hull's are in too)."""
        out = (y >= self.lo[k] - self.margin) & (y < self.hi[k] + self.margin)
        if vertices and self.always is not None:
            out[self.always] = True
        return out

    def owner(self, y: np.ndarray) -> np.ndarray:
        """The band of each y."""
        return np.searchsorted(-self.lo, -np.asarray(y, dtype=float), side="left").clip(0, len(self.lo) - 1)


@dataclass(frozen=True)
class Surface:
    """The DEM's TIN: contour vertices plus heighted skeleton points (local coordinates).

    A large input is held in :class:`Bands`: ``tin`` is None, and each band's TIN is made from
    the vertices and points within its margin when its heights are asked for."""

    tin: Tin | None
    origin: np.ndarray            # (2,) world = local + origin
    points: SkeletonPoints
    report: DemReport
    #: the data domain given by the user (local coordinates; None: the TIN's convex hull)
    domain: object = None
    bands: Bands | None = None
    vertices: tuple = None        # (xy, z, level) of the contour vertices, for the bands' TINs
    hull: np.ndarray = None

    def band_tin(self, k: int) -> Tin:
        """The TIN of band ``k`` (the whole TIN when there are no bands)."""
        if self.bands is None:
            return self.tin
        xy, z, lev = self.vertices
        near, at = self.bands.near(xy[:, 1], k, vertices=True), self.bands.near(self.points.xy[:, 1], k)
        return make_tin(np.concatenate([xy[near], self.points.xy[at]]), np.concatenate([z[near], self.points.z[at]]),
                        np.concatenate([lev[near], np.full(int(at.sum()), -1, dtype=np.int64)]), hull=self.hull)

    def local_heights(self, xy: np.ndarray) -> np.ndarray:
        """Heights at local points (NaN outside the TIN), band by band."""
        if self.bands is None:
            return self.tin.locate(xy)[1]
        h = np.full(len(xy), np.nan)
        band = self.bands.owner(xy[:, 1])
        for k in np.unique(band):
            idx = np.flatnonzero(band == k)
            h[idx] = self.band_tin(int(k)).locate(xy[idx])[1]
        return h

    def heights(self, xy_world: np.ndarray) -> np.ndarray:
        """The surface's height at world points (NaN outside the TIN and the domain)."""
        xy = np.asarray(xy_world, dtype=float).reshape(-1, 2) - self.origin
        h = self.local_heights(xy)
        if self.domain is not None:
            h[~in_domain(xy, self.domain)] = np.nan
        return h


def in_domain(xy: np.ndarray, domain) -> np.ndarray:
    """(k,) bool: points inside a :class:`~.graph.Domain` (even-odd rule over all its rings)."""
    a, b = domain.a, domain.b
    out = np.zeros(len(xy), dtype=bool)
    step = max(1, 2_000_000 // max(len(a), 1))
    d = b - a
    for i in range(0, len(xy), step):
        x, y = xy[i:i + step, 0:1], xy[i:i + step, 1:2]
        up = (a[:, 1] <= y) != (b[:, 1] <= y)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = a[:, 0] + (y - a[:, 1]) * d[:, 0] / d[:, 1]
        out[i:i + step] = (up & (x_at > x)).sum(axis=1) % 2 == 1
    return out


def domain_rows(domain, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(len(y), len(x)) bool: the cells of a grid (centre columns ``x``, rows ``y``, local
    coordinates) inside the domain, one scan line per row: O(rows · (edges + columns))."""
    a, b = domain.a, domain.b
    d = b - a
    up = (a[:, 1] <= y[:, None]) != (b[:, 1] <= y[:, None])             # (rows, edges)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = a[:, 0] + (y[:, None] - a[:, 1]) * d[:, 0] / d[:, 1]
    out = np.zeros((len(y), len(x)), dtype=bool)
    for r in range(len(y)):                                             # one scan line per row
        xs = np.sort(x_at[r, up[r]])
        out[r] = (len(xs) - np.searchsorted(xs, x, side="right")) % 2 == 1
    return out


def build_surface(layers: Sequence[ContourLayer], params: Params | None = None, origin=(0.0, 0.0), cap: float = CAP,
                  skeleton: bool = True, side: str = SIDE_SIGHT,
                  progress: Callable[[float, str], None] | None = None,
                  cancelled: Callable[[], bool] | None = None, domain=None, step: float | None = None,
                  band_vertices: int | None = BAND_VERTICES) -> Surface:
    """The TIN of SPEC §16 for contour layers (ascending, local coordinates).

    ``side`` says where the side s of a skeleton point comes from (:data:`SIDES`).
    ``skeleton=False`` gives the plain TIN of the contour vertices (what QGIS's TIN
    interpolation makes), for comparison. ``progress(fraction, message)`` is called per level;
    ``cancelled()`` is polled between levels and raises :class:`Cancelled` when it returns True.
    ``domain`` (a :class:`~.graph.Domain` in world coordinates, e.g. from :func:`.io.read_domain`)
    is the data domain of SPEC §15: points outside it get no height, and cells outside it are
    nodata; by default it is the convex hull of the contours (the TIN's). ``params`` is not
    used (the points come from the levels' Voronoi vertices, not from the map-scale skeleton);
    ``step`` is the sampling of :func:`level_vertices` (default :func:`medial_step`). More than
    ``band_vertices`` contour vertices are worked in :class:`Bands` of about that many
    (:func:`split_bands`): memory then follows a band, not the input.

    Notes
    -----
    Memory: the contour vertices and the points (about 100 bytes a contour vertex), and the
    TINs of one band: those of its contour vertices, then of them and the points (about 2.5
    times the vertices; qhull takes about 600 bytes a point).
    """
    from ..skeleton.run import ContoursSource, plan_of

    if not (isinstance(cap, (int, float)) and math.isfinite(cap) and cap >= 0):
        raise InputError(f"--cap must be a non-negative number, not {cap!r}")
    layers = list(layers)
    if not layers:
        raise InputError("no contour levels in the input")
    if side not in SIDES:
        raise InputError(f"side must be one of {', '.join(SIDES)}, not {side!r}")
    plan = plan_of(ContoursSource.from_layers(layers, origin), domain)
    levels = np.array([lay.elevation for lay in layers], dtype=float)
    xy, z, lev, segments = contour_vertices(layers, plan.tol)
    if len(xy) < 3:
        raise InputError("the contours have fewer than three distinct vertices: no surface")
    left = np.bincount(lev, minlength=len(layers))
    try:
        hull_idx = ConvexHull(xy).vertices
    except QhullError:
        raise InputError("the contour vertices are all collinear: no surface") from None
    hull = xy[hull_idx]
    bands = split_bands(xy, band_vertices, hull_idx)
    if step is None:
        step = medial_step(xy, segments)

    def check():
        if cancelled is not None and cancelled():
            raise Cancelled("cancelled")

    def band_of(k):
        """The TIN of the contour vertices near band k (all of them without bands), and which
        of its vertices are in the band itself."""
        if bands is None:
            return make_tin(xy, z, lev, segments, hull=hull), None
        near = bands.near(xy[:, 1], k, vertices=True)
        index = np.full(len(xy), -1, dtype=np.int64)
        index[near] = np.arange(int(near.sum()))
        seg = index[segments]
        seg = seg[(seg >= 0).all(axis=1)]
        return make_tin(xy[near], z[near], lev[near], seg, hull=hull), near

    def mine(pts_y, k):
        return np.ones(len(pts_y), dtype=bool) if bands is None else bands.owner(pts_y) == k

    # a level all of whose vertices are another level's (touching contours: the lower level's
    # height) is not in the TIN: say so
    skipped = [(float(levels[i]), "every vertex of its contours is also a vertex of another level "
                                  "(touching contours keep the lower level's height): it is not in the DEM")
               for i in np.flatnonzero(left == 0)]
    pieces, n_vertices, n_candidates, n_flat = [], 0, 0, 0
    seen = np.zeros(len(layers), dtype=bool)
    n_bands = 1 if bands is None else len(bands)
    for k in range(n_bands):
        check()
        base, _ = band_of(k)
        flat_t = np.flatnonzero(base.level >= 0)
        n_flat += int(mine(base.xy[base.delaunay.simplices[flat_t]].mean(axis=1)[:, 1], k).sum())
        if not (skeleton and cap > 0):
            continue
        faces = face_sides(base)
        here = np.unique(base.vertex_level[base.vertex_level >= 0])
        for j, i in enumerate(here):
            check()
            pts, n_cand, n_vert = level_points(base, int(i), levels, faces, cap, side, step,
                                               None if bands is None else (lambda c, k=k: mine(c[:, 1], k)))
            seen[i] |= n_vert > 0
            if len(pts):
                pts = pts.take(mine(pts.xy[:, 1], k))
            if domain is not None and len(pts):
                pts = pts.take(in_domain(pts.xy, plan.domain))
            n_candidates += n_cand
            n_vertices += n_vert
            pieces.append(pts)
            if progress:
                progress((k + (j + 1) / len(here)) / n_bands,
                         f"level {levels[i]:g}" + (f", band {k + 1}/{n_bands}" if bands is not None else ""))
        del base, faces
    if skeleton and cap > 0:
        skipped += [(float(levels[i]), "no skeleton: no Voronoi vertex of its contours inside the data")
                    for i in np.flatnonzero(~seen & (left > 0))]
    points = SkeletonPoints.concat(pieces)
    del pieces
    if len(points):
        # co-circular samples (a round ring) give one Voronoi vertex many times, and corners
        # shared by them the same points on the radii: one point per place (closer than the
        # merge tolerance), none on a contour vertex (a zero-area triangle stops the walk)
        rep = cluster(np.concatenate([xy, points.xy]), plan.tol)[len(xy):]
        points = points.take(rep == len(xy) + np.arange(len(points)))
    if points.bridge.any():
        # the points of two-corner triangles against the TIN with the flat triangles' points
        keep = np.ones(len(points), dtype=bool)
        for k in range(n_bands):
            check()
            near = np.ones(len(xy), dtype=bool) if bands is None else bands.near(xy[:, 1], k, vertices=True)
            flat = ~points.bridge & (True if bands is None else bands.near(points.xy[:, 1], k))
            first = make_tin(np.concatenate([xy[near], points.xy[flat]]), np.concatenate([z[near], points.z[flat]]),
                             hull=hull)
            own = np.flatnonzero(points.bridge & mine(points.xy[:, 1], k))
            keep[own] = keep_bridges(points.take(own), first, levels)
            del first
        points = points.take(keep)
    report_after = -1
    tin = None
    if bands is None:
        # the points lie inside the TIN of the contour vertices: its hull is the hull
        tin = make_tin(np.concatenate([xy, points.xy]), np.concatenate([z, points.z]),
                       np.concatenate([lev, np.full(len(points), -1, dtype=np.int64)]), hull=hull)
        # flat triangles of contour vertices of one level (a plateau of heighted points at the
        # cap is not a terrace left in the TIN)
        report_after = int((tin.level >= 0).sum())
    report = DemReport(len(layers), len(xy), n_vertices, n_candidates, len(points), n_flat,
                       report_after, tuple(skipped), side, float(cap), int(points.radial.sum()),
                       1 if bands is None else len(bands))
    return Surface(tin, np.asarray(origin, dtype=float), points, report, plan.domain if domain is not None else None,
                   bands, None if bands is None else (xy, z, lev), hull)


def split_bands(xy: np.ndarray, most: int, always: np.ndarray | None = None) -> "Bands | None":
    """Bands of about ``most`` contour vertices each, by height in y, with a margin of half
    the median band's height; None when all fit in one."""
    n = len(xy)
    if most is None or n <= most:
        return None
    count = int(math.ceil(n / most))
    edges = np.quantile(xy[:, 1], np.linspace(1.0, 0.0, count + 1)[1:-1])     # from the top down
    lo = np.concatenate([edges, [-np.inf]])
    hi = np.concatenate([[np.inf], edges])
    inner = np.concatenate([[xy[:, 1].max()], edges, [xy[:, 1].min()]])
    margin = 0.5 * float(np.median(-np.diff(inner)))
    return Bands(lo, hi, margin, always)


def rasterize(surface: Surface, grid: Grid, rows: int | None = None,
              cancelled: Callable[[], bool] | None = None) -> Iterator[tuple]:
    """The surface on a grid, strip by strip: yields ``(row0, block)`` with ``block`` a
    (rows, width) float32 array, NODATA outside the TIN (the convex hull of the contours) and
    outside the surface's domain."""
    if rows is None:
        rows = max(1, CHUNK // grid.width)
    for row0, row1, tin in _strips(surface, grid, rows):
        if cancelled is not None and cancelled():
            raise Cancelled("cancelled")
        h = tin.locate(grid.centres(row0, row1) - surface.origin)[1].reshape(row1 - row0, grid.width)
        if surface.domain is not None:
            x = grid.left + (np.arange(grid.width) + 0.5) * grid.res_x - surface.origin[0]
            y = grid.top - (np.arange(row0, row1) + 0.5) * grid.res_y - surface.origin[1]
            h[~domain_rows(surface.domain, x, y)] = np.nan
        block = np.where(np.isfinite(h), h, NODATA).astype(np.float32)
        yield row0, block


def _strips(surface: Surface, grid: Grid, rows: int):
    """(row0, row1, TIN) strips of the grid from the top, each within one band (its TIN made
    once, when its first strip comes)."""
    if surface.bands is None:
        for row0 in range(0, grid.height, rows):
            yield row0, min(grid.height, row0 + rows), surface.tin
        return
    y = grid.top - (np.arange(grid.height) + 0.5) * grid.res_y - surface.origin[1]
    band = surface.bands.owner(y)
    row0 = 0
    while row0 < grid.height:
        k = int(band[row0])
        end = row0 + int(np.searchsorted(band[row0:], k, side="right"))
        tin = surface.band_tin(k)
        for r0 in range(row0, end, rows):
            yield r0, min(end, r0 + rows), tin
        del tin
        row0 = end


def flat_cells(surface: Surface, grid: Grid) -> tuple:
    """(cells inside the TIN, of those in a flat triangle) on a grid, band by band."""
    inside = flat = 0
    for row0, row1, tin in _strips(surface, grid, max(1, CHUNK // grid.width)):
        s, _ = tin.locate(grid.centres(row0, row1) - surface.origin)
        ok = s >= 0
        inside += int(ok.sum())
        flat += int(tin.flat[s[ok]].sum())
    return inside, flat
