"""The nodes of the structure lines between two levels: contour vertices and band vertices.

SPEC §18. Between level *z* and the level *z − Δ* below it lies a band of terrain. Its valley
lines run along the Voronoi vertices of level *z* that lie below *z* (§15: valley faces) and
above *z − Δ*; its ridge lines along those of level *z − Δ* that lie above *z − Δ* and below
*z*. A band vertex at clearance *r* from its own level (its circumradius) and at distance *d*
from the other level's contour gets the height interpolated between the two contours,

    h = z − Δ · r / (r + d)       (valley side of level z)
    h = z − Δ + Δ · r / (r + d)   (ridge side of level z − Δ)

exact on both contours (r = 0, d = 0). Which side of the other level a vertex lies on is the
landform of the other level's triangle that holds it (point location by a visibility walk).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..geometry import walk_triangles
from ..model import UNKNOWN, VALLEY, LayerResult

#: a level with no level beyond it (the lowest for valleys, the highest for ridges): its band
#: vertices rise (fall) by at most this share of the contour interval, at the largest clearance
#: of their face
END_BAND = 0.5


@dataclass(frozen=True)
class ContourNodes:
    """The vertices of a level's contour lines as nodes (SPEC §18): a structure line crosses a
    level at one of them, at the level's exact height.

    xy : (n, 2) vertices, each once (a closed part does not repeat its first vertex)
    strip : (n,) contour length each vertex stands for (half of its two segments)
    seg_a, seg_b : (s, 2) the contour segments (for crossing tests and distances)
    seg_i, seg_j : (s,) the vertices (indices into ``xy``) of each segment
    """

    xy: np.ndarray
    strip: np.ndarray
    seg_a: np.ndarray
    seg_b: np.ndarray
    seg_i: np.ndarray
    seg_j: np.ndarray

    def __len__(self) -> int:
        return len(self.xy)


def contour_nodes(level: LayerResult) -> ContourNodes:
    """The contour vertices of a level result's crust (its contour parts, a closed one with
    its first vertex repeated at the end) with the contour length each stands for."""
    c = np.asarray(level.crust_coords, dtype=float).reshape(-1, 2)
    off = np.asarray(level.crust_offsets, dtype=np.int64)
    if len(c) == 0:
        z2, z0 = np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
        return ContourNodes(z2, np.zeros(0), z2, z2, z0, z0)
    inner = np.ones(max(len(c) - 1, 0), dtype=bool)
    inner[off[1:-1] - 1] = False                    # no segment from one part to the next
    seg = np.flatnonzero(inner)
    seg_len = np.hypot(*(c[seg + 1] - c[seg]).T)
    strip = np.zeros(len(c))
    np.add.at(strip, seg, 0.5 * seg_len)
    np.add.at(strip, seg + 1, 0.5 * seg_len)
    # a closed part repeats its first vertex as its last: one node, both halves
    closed = np.asarray(level.crust_closed, dtype=bool)
    last = off[1:][closed] - 1
    first = off[:-1][closed]
    ok = last > first
    strip[first[ok]] += strip[last[ok]]
    keep = np.ones(len(c), dtype=bool)
    keep[last[ok]] = False
    # vertex index after dropping the repeated last vertices (which stand for the first)
    index = np.cumsum(keep) - 1
    alias = np.arange(len(c))
    alias[last[ok]] = first[ok]
    return ContourNodes(c[keep], strip[keep], c[seg], c[seg + 1], index[alias[seg]], index[alias[seg + 1]])


class LevelIndex:
    """A level prepared for the bands on either side of it: its contour nodes, a k-d tree of
    its samples (distances to its contours, and where point location starts) and a triangle
    at each sample. Made once per level, used by the band below and the band above it."""

    def __init__(self, level: LayerResult):
        self.level = level
        self.contour = contour_nodes(level)
        s = level.surface
        self.surface = s
        if s is None or len(s.simplices) == 0:
            self.tree = None
            return
        self.tree = cKDTree(s.points)
        seg = np.hypot(*(self.contour.seg_b - self.contour.seg_a).T)
        #: the longest contour segment: a point is within the distance to the nearest sample
        #: minus half of it from the contour lines, at least
        self.longest = float(seg.max()) if len(seg) else 0.0
        #: the median contour segment: the resolution of the level's lines
        self.step = float(np.median(seg)) if len(seg) else 0.0
        self.triangle_at = np.zeros(len(s.points), dtype=np.int64)
        self.triangle_at[s.simplices.ravel()] = np.repeat(np.arange(len(s.simplices)), 3)

    def near(self, pts: np.ndarray):
        """Distance of each point to the nearest sample (about the distance to the level's
        contours: the samples are Gabriel-dense, SPEC §2) and that sample."""
        pts = np.asarray(pts, dtype=float).reshape(-1, 2)
        if self.tree is None or len(pts) == 0:
            return np.full(len(pts), np.inf), np.zeros(len(pts), dtype=np.int64)
        d, i = self.tree.query(pts)
        return d, i

    def side(self, pts: np.ndarray, nearest: np.ndarray) -> np.ndarray:
        """(k,) int8: the landform of the level's triangle holding each point (RIDGE: above
        the level, VALLEY: below, UNKNOWN: outside its triangulation or undecided), by a walk
        from a triangle at the point's nearest sample."""
        out = np.full(len(pts), UNKNOWN, dtype=np.int8)
        s = self.surface
        if s is None or self.tree is None or len(pts) == 0:
            return out
        cur, lam = walk_triangles(s.points, s.simplices, s.neighbors, pts, self.triangle_at[nearest])
        inside = lam.min(axis=1) >= -1e-9
        out[inside] = s.landform[cur[inside]]
        return out


def _thin(xy: np.ndarray, r: np.ndarray, cell: float, ids: np.ndarray) -> np.ndarray:
    """``ids`` of the points with the largest ``r`` in each grid cell of side ``cell``."""
    if len(xy) == 0 or not cell > 0:
        return ids
    c = np.floor((xy - xy.min(axis=0)) / cell).astype(np.int64)
    key = c[:, 0] * (int(c[:, 1].max()) + 1) + c[:, 1]
    order = np.lexsort((-r, key))
    first = order[np.append(True, key[order][1:] != key[order][:-1])]
    return ids[np.sort(first)]


@dataclass(frozen=True)
class BandVertices:
    """Voronoi vertices of one level inside the band toward a neighbour level, with heights;
    ``medial`` the level's Voronoi vertices of that side before the band's bounds, with the
    largest clearance of each one's face."""

    xy: np.ndarray                # (k, 2)
    h: np.ndarray                 # (k,)
    medial: np.ndarray            # (m, 2)
    face_clearance: np.ndarray    # (m,)

    def __len__(self) -> int:
        return len(self.xy)


def band_vertices(own: LevelIndex, landform: int, other: LevelIndex | None,
                  interval: float = 1.0) -> BandVertices:
    """The vertices of ``level``'s skeleton on the side ``landform`` (VALLEY: below the level,
    toward ``other`` below; RIDGE: above, toward ``other`` above) that lie between the two
    levels, with their interpolated heights (module docstring).

    Without ``other`` (no level beyond), the vertices of that side get
    ``z ∓ END_BAND · Δ · r / r_face`` with ``r_face`` the largest clearance in their face and
    Δ = ``interval`` (the interval on the level's other side): the lowest valleys and highest
    ridges still have a direction.

    The Voronoi vertices follow the samples, which the densification made several times denser
    than the contour's own vertices: of the vertices in one cell of a grid as fine as the
    level's median contour segment, only the one with the largest clearance is kept (the
    most medial: the lowest of a valley, the highest of a ridge). The lines then have the
    contours' own resolution.
    """
    level = own.level
    s = level.surface
    if s is None or len(s.simplices) == 0:
        return BandVertices(np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2)), np.zeros(0))
    sel = np.flatnonzero((s.landform == landform) & s.bounded)
    sel = _thin(s.centres[sel], s.radii[sel], own.step, sel)
    xy, r = s.centres[sel], s.radii[sel]
    medial = xy
    face = s.face[sel]
    rmax = np.zeros(int(s.face.max()) + 1 if len(s.face) else 0)
    np.maximum.at(rmax, face, r)
    face_r = rmax[face]
    z = level.elevation
    sign = -1.0 if landform == VALLEY else 1.0
    if other is None or other.tree is None:
        frac = END_BAND * r / np.maximum(face_r, 1e-300)
        return BandVertices(xy, z + sign * interval * frac, medial, face_r)
    dz = abs(other.level.elevation - z)
    d, nearest = other.near(xy)
    # below the level below (valleys) or above the level above (ridges): not in this band. A
    # vertex there is cut off from its own contour by the other's, so its clearance is at
    # least its distance to the other's lines: a vertex nearer its own contour than that is
    # in the band without a walk
    inside = r < d - 0.5 * other.longest
    walk = np.flatnonzero(~inside)
    inside[walk] = other.side(xy[walk], nearest[walk]) != landform
    xy, r, d = xy[inside], r[inside], d[inside]
    frac = r / np.maximum(r + d, 1e-300)
    return BandVertices(xy, z + sign * dz * frac, medial, face_r)


#: a strip this many times wider than the band's median is checked for facing the other level
WIDE_STRIP = 2.0


def strip_width(own: LevelIndex, other: LevelIndex, band: BandVertices, landform: int,
                gap: np.ndarray, nearest: np.ndarray) -> np.ndarray:
    """The width of the strip of terrain each contour vertex of ``own`` stands for (SPEC §18:
    its contributing area is its contour length times this): the distance ``gap`` to the
    ``other`` level's nearest sample (index ``nearest``), where that sample lies on the
    band's side of the contour (``landform``); else the largest clearance of the band-side
    face the vertex borders, its medial axis, where the strips of facing contours meet.

    A summit ring with no higher contour inside (or a pit ring) is nearest to the next level
    on the far side of its own contour, often on another hill: its strip reached across the
    valley between them, and the ridges' areas summed to over a fifth more than the data's.
    Only the strips wider than :data:`WIDE_STRIP` times the median are tested (a point just
    off the vertex toward the other level's sample, located in the level's triangulation).
    """
    out = np.array(gap, dtype=float)
    if own.tree is None or other.surface is None or not len(band.medial) or not len(out):
        return out
    wide = np.flatnonzero(out > WIDE_STRIP * np.median(out))
    if not len(wide):
        return out
    v = own.contour.xy[wide]
    toward = other.surface.points[nearest[wide]] - v
    step = 1e-3 * np.minimum(own.step, out[wide])
    probe = v + toward / np.maximum(np.hypot(*toward.T), 1e-300)[:, None] * step[:, None]
    away = own.side(probe, own.near(probe)[1]) != landform
    medial = cKDTree(band.medial).query(v[away])[1]
    out[wide[away]] = np.minimum(out[wide[away]], band.face_clearance[medial])
    return out
