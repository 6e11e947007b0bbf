"""The heighted skeleton points of a level (SPEC §16).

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
slope continued to it (capped alike), where that lies more than ``RADIAL_BEND``·Δ off the
straight line from the sample to the vertex. A vertex in a triangle with two corners on its level and
the third on its side (a TIN edge across the crest) gets the same height where that lifts the
TIN holding the flat triangles' points by more than ``BRIDGE_LIFT``·Δ. The side s comes from
the contour vertices of the neighbour levels in sight (:func:`sight_sides`) and from SPEC §15's
faces, made on the TIN of the contour vertices (:func:`face_sides`); where they disagree the
point gets no height. The DEM is the linear interpolation of the TIN of the contour vertices
plus these points (:mod:`.surface`).

The map-scale skeleton of SPEC §§2–9 is not run: a DEM wants every crest (no pruning), and the
level's Voronoi vertices in flat triangles are that skeleton's vertices there, found at a
fraction of its cost.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from scipy.spatial import Delaunay, QhullError, cKDTree

from ..domain import Domain, in_domain
from ..geometry import circumcentres
from ..hull import in_convex_polygon
from .rays import crossing_counts, open_end_walls, ray_crossings, slope_side
from .tin import Tin

#: default cap c of r/d: a skeleton point rises at most c·Δ above its level (SPEC §16)
CAP = 0.6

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
#: a point on a radius is added only where its height lies more than this many intervals off
#: the straight line from p to the skeleton vertex (where the cap bends the slope, or the
#: crest's sides differ): elsewhere the TIN's edge from p to the vertex gives the same heights
RADIAL_BEND = 0.05
SIDES = (SIDE_SLOPE, SIDE_LANDFORM, SIDE_CHECKED, SIDE_SIGHT)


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
    structure: np.ndarray = None  # (k,) bool: a vertex of a structure line given with its height (a breakline)

    def __post_init__(self):
        for name in ("landform", "slope", "sight"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.zeros(len(self.z), dtype=np.int8))
        for name in ("bridge", "radial", "structure"):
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
                 "radial", "structure")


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


def two_corner(tin: Tin, t: np.ndarray, i) -> np.ndarray:
    """(k,) bool: triangles ``t`` with two corners on level ``i`` (one for all, or (k,) each
    its own) and the third on the level next to it (a TIN edge across a crest or valley
    bottom). A third corner further away is a sliver along the data edge that spans levels with
    no contour between: its heights say nothing of the crest (a point there stood 2 m from a
    contour three levels down)."""
    i = np.asarray(i)
    lv = tin.vertex_level[tin.delaunay.simplices[t]]
    on = (lv == i[..., None]).sum(axis=1)
    third = lv.sum(axis=1) - 2 * i
    return (on == 2) & (np.abs(third - i) == 1)


def level_points(tin: Tin, i: int, levels: np.ndarray, faces: np.ndarray, cap: float = CAP,
                 side_from: str = SIDE_SIGHT, step: float | None = None, counted=None):
    """The heighted skeleton points of one level (SPEC §16): :func:`skeleton_points` of level
    ``i``'s Voronoi vertices (:func:`level_vertices`, sampled every ``step``, default
    :func:`medial_step`).

    Returns
    -------
    (SkeletonPoints, candidates: Voronoi vertices in flat or two-corner triangles,
    vertices: Voronoi vertices inside the TIN)
    """
    found = level_vertices(tin, i, medial_step(tin.xy, tin.segments) if step is None else step)
    pts, n_candidates, n_vertices = skeleton_points(tin, [(i, found)], levels, faces, cap, side_from, counted)
    return pts, n_candidates, int(n_vertices[0])


def skeleton_points(tin: Tin, found: Sequence[tuple], levels: np.ndarray, faces: np.ndarray, cap: float = CAP,
                    side_from: str = SIDE_SIGHT, counted=None, done: Callable[[int], None] | None = None):
    """The heighted skeleton points of several levels at once (SPEC §16), every step over all
    of their Voronoi vertices together (one walk of all their rays, not one a level).

    The skeleton vertices of level *z* are the Voronoi vertices of its contours
    (:func:`level_vertices`); those in a flat triangle of the level, or in one with two corners
    on it (a TIN edge across the crest), get h(v) = z + s·Δ·min(c, r/d), and the radii of their
    empty circles a point each (see the module's notes).

    Parameters
    ----------
    tin : the all-levels TIN of the contour vertices, made with level indices and segments
    found : ``(i, level_vertices(tin, i, step))`` for each level worked: ``i`` its index in
        ``levels`` (ascending elevations of all levels)
    faces : :func:`face_sides` of ``tin`` (the landform of a flat triangle's face)
    cap : c, the largest r/d used
    side_from : one of :data:`SIDES`
    counted : which centres (k, 2) -> (k,) bool the two counts count (default: all)
    done : called with each level's place in ``found`` as the work passes it (after its sight
        sides, the one stage worked a level at a time), for a progress that follows the levels

    Returns
    -------
    points : SkeletonPoints, level by level in the order of ``found``, each level's skeleton
        vertices before the points on their radii
    candidates : int, Voronoi vertices in flat or two-corner triangles
    vertices : (len(found),) int, each level's Voronoi vertices inside the TIN
    """
    empty = SkeletonPoints.concat([])
    n_found = len(found)
    sizes = np.array([len(f[1][0]) for f in found], dtype=np.int64)
    n_vertices = np.zeros(n_found, dtype=np.int64)
    if sizes.sum() == 0:
        return empty, 0, n_vertices
    # every level's centres in one array; corners index the samples of all levels
    offsets = np.concatenate([[0], np.cumsum([len(f[1][3]) for f in found])])
    centres = np.concatenate([f[1][0] for f in found])
    radii = np.concatenate([f[1][1] for f in found])
    corners = np.concatenate([f[1][2] + offsets[j] for j, f in enumerate(found)])
    samples = np.concatenate([f[1][3] for f in found])
    host = np.concatenate([f[1][4] for f in found])
    which = np.repeat(np.arange(n_found), sizes)              # the centre's place in ``found``
    index = np.array([f[0] for f in found], dtype=np.int64)
    below = np.array([levels[i - 1] if i > 0 else -math.inf for i in index], dtype=float)
    above = np.array([levels[i + 1] if i + 1 < len(levels) else math.inf for i in index], dtype=float)
    # inside the TIN: within its hull (where a walk finds a triangle)
    inside = in_convex_polygon(centres, tin.hull) & (radii > 0)
    counts = inside if counted is None else inside & _counted(counted, centres, inside)
    n_vertices = np.bincount(which[counts], minlength=n_found)
    lev = index[which]
    # only the centres that may lie in a triangle with two corners on their level are walked
    # to theirs, from the start table: walks as short as from the nearest TIN vertex
    walked = np.flatnonzero(inside & may_lie_on_level(tin, centres, lev))
    t = np.zeros(len(centres), dtype=np.int64)
    t[walked] = tin.locate(centres[walked], tin.starts(centres[walked]))[0]
    on = np.zeros(len(centres), dtype=bool)
    on[walked] = True
    flat = on & (tin.level[t] == lev)
    two = on & ~flat & two_corner(tin, t, lev)
    take = np.flatnonzero(flat | two)
    if len(take) == 0:
        return empty, 0, n_vertices
    v, r, corners, t, bridge, which = centres[take], radii[take], corners[take], t[take], two[take], which[take]
    n_candidates = len(take) if counted is None else int(counted(v).sum())
    lev, z, z_below, z_above = index[which], levels[index[which]].astype(float), below[which], above[which]
    # the landform: the face's side in a flat triangle, the third corner's in a two-corner one
    third = tin.z[tin.delaunay.simplices[t]].sum(axis=1) - 2.0 * z
    landform = np.where(bridge, np.sign(third - z), faces[t]).astype(np.int8)
    if bridge.any():
        # the two-corner candidates that no side and no ray could keep get none of their work
        b = np.flatnonzero(bridge)
        stay = np.ones(len(v), dtype=bool)
        stay[b] = bridge_may_lift(tin.locate(v[b], t[b])[1], z[b], third[b], cap)
        v, r, corners, t, bridge, landform, which, lev, z, z_below, z_above = (
            x[stay] for x in (v, r, corners, t, bridge, landform, which, lev, z, z_below, z_above))
    sight = np.zeros(len(v), dtype=np.int8)
    if side_from == SIDE_SIGHT:
        starts = np.searchsorted(which, np.arange(n_found + 1))
        for j in range(n_found):            # the contours of each level (a k-d tree query and crossings a level)
            a, b = starts[j], starts[j + 1]
            if b > a:
                sight[a:b] = sight_sides(v[a:b], tin, float(levels[index[j]]), below[j], above[j])
            if done is not None:
                done(j)
        # two independent sides that disagree: no height (a wrong side costs up to 1.6 Δ where
        # the flat TIN is off by less than Δ, so the worst cell does not get worse)
        agree = (sight == 0) | (landform == 0) | (sight == landform)
        v, r, corners, t, bridge, landform, sight, which, lev, z, z_below, z_above = (
            x[agree] for x in (v, r, corners, t, bridge, landform, sight, which, lev, z, z_below, z_above))
    # the slope outside the contour, continued inward from each corner of v's empty circle
    # (the samples on it): q = r/d of each, the point takes the mean of the largest and the
    # smallest (both sides of a crest count once); the rays of all levels walk at once
    p = samples[corners.ravel()]
    rr = np.repeat(r, 3)
    reach, up_i = ray_crossings(tin, p, (p - np.repeat(v, 3, axis=0)) / rr[:, None], rr, np.repeat(z, 3),
                                np.repeat(z_below, 3), np.repeat(z_above, 3), tin.star[host[corners.ravel()]])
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
    beyond = keep & (((side > 0) & ~np.isfinite(z_above)) | ((side < 0) & ~np.isfinite(z_below)))
    for j in np.unique(which[beyond]):      # the highest and the lowest level
        b = np.flatnonzero(beyond & (which == j))
        keep[b] = inside_rings(v[b], tin, float(levels[index[j]]))
    with np.errstate(invalid="ignore"):
        above_z, below_z = z_above - z, z - z_below
    interval = np.where(side > 0, np.where(np.isfinite(above_z), above_z, below_z),
                        np.where(np.isfinite(below_z), below_z, above_z))
    keep &= np.isfinite(interval)                         # a single level: no interval
    q_v = np.where(np.isfinite(d), r / np.where(np.isfinite(d), d, 1.0), 0.0)
    h = z + side * np.where(keep, interval, 0.0) * np.minimum(cap, q_v)
    # in a triangle with two corners on the level the TIN already leans toward the third; the
    # point is added where that corner lies on its side and h(v) lifts the surface by more than
    # BRIDGE_LIFT·Δ beyond the TIN there (a smaller lift mostly re-triangulates the slope)
    if bridge.any():
        b = np.flatnonzero(bridge & keep)
        th = tin.locate(v[b], t[b])[1]
        tol = 1e-9 * np.maximum(1.0, np.abs(z[b]))
        keep[b] = ((th - z[b]) * side[b] > tol) & ((h[b] - th) * side[b] > BRIDGE_LIFT * interval[b])
    cols = (v, h, lev, side, r, d, interval, landform, slope, sight, bridge)
    out = SkeletonPoints(*(x[keep] for x in cols))
    # the points on the radii: the TIN from v to the contour is linear, but the slope continued
    # inward from each corner (its own r/d, capped) bends where the cap takes over, and gives
    # each side of a crest its own slope; only where the TIN is flat (or has two corners) on
    # this level there too
    ray = np.flatnonzero((keep[:, None] & got).ravel())
    j = ray // 3
    m = p[ray] + RADIUS_POINT * (v[j] - p[ray])
    h_m = z[j] + side[j] * interval[j] * np.minimum(cap, RADIUS_POINT * q.ravel()[ray])
    # a point on the straight line from p to v adds nothing but triangles
    bends = np.abs(h_m - (z[j] + RADIUS_POINT * (h[j] - z[j]))) > RADIAL_BEND * interval[j]
    j, ray, m, h_m = j[bends], ray[bends], m[bends], h_m[bends]
    s_m = tin.locate(m, t[j])[0]
    good = s_m >= 0
    s_ok = s_m[good]
    good[good] = (tin.level[s_ok] == lev[j][good]) | two_corner(tin, s_ok, lev[j][good])
    j, ray = j[good], ray[good]
    radial = SkeletonPoints(m[good], h_m[good], lev[j], side[j], RADIUS_POINT * r[j],
                            r[j] / q.ravel()[ray], interval[j], landform[j], slope[j], sight[j], bridge[j],
                            np.ones(len(j), dtype=bool))
    both = SkeletonPoints.concat([out, radial])
    # level by level, each level's skeleton vertices before its radii's points (the order in
    # which one level at a time gives them: the first of coincident points is the one kept)
    order = np.lexsort((both.radial, np.concatenate([which[keep], which[j]])))
    return both.take(order), n_candidates, n_vertices


#: :func:`may_lie_on_level` marks cells of about this many TIN vertices
LEVEL_CELL_VERTICES = 4


def may_lie_on_level(tin: Tin, pts: np.ndarray, lev: np.ndarray) -> np.ndarray:
    """(k,) bool: which of ``pts`` (k, 2) may lie in a triangle of ``tin`` with two or more
    corners on their level ``lev`` (k,): True for every point that does (and some that do not).

    The box of each such triangle (grown by a relative 1e-9 of the TIN's extent) marks the
    square cells it meets, of about :data:`LEVEL_CELL_VERTICES` TIN vertices each, for its
    level; a point is asked in its cell for its own level. Where the boxes would mark more than
    about eight cells a point, or the table (levels by cells) would pass 2**25 (32 MB), every point is
    True."""
    out = np.ones(len(pts), dtype=bool)
    s = tin.delaunay.simplices
    if len(pts) == 0 or len(s) == 0 or tin.vertex_level is None:
        return out
    l0, l1, l2 = (tin.vertex_level[s[:, j]] for j in range(3))
    pair = np.where((l0 == l1) | (l0 == l2), l0, np.where(l1 == l2, l1, -1))
    wanted = np.unique(lev)
    asked = np.zeros(max(int(wanted[-1]), int(pair.max())) + 2, dtype=bool)
    asked[wanted] = True
    tri = np.flatnonzero(asked[pair])          # pair -1: the last entry, False
    if len(tri) == 0:
        return np.zeros(len(pts), dtype=bool)
    xy = tin.xy
    lo, span = xy.min(axis=0), np.ptp(xy, axis=0)
    cell = max(float(np.sqrt(span[0] * span[1] * LEVEL_CELL_VERTICES / len(xy))), float(span.max()) / len(xy), 1e-300)
    nx, ny = (np.floor(span / cell).astype(np.int64) + 1).tolist()
    pad = 1e-9 * float(span.max())
    a, b, c = xy[s[tri, 0]], xy[s[tri, 1]], xy[s[tri, 2]]
    first = np.floor((np.minimum(np.minimum(a, b), c) - pad - lo) / cell)
    last = np.floor((np.maximum(np.maximum(a, b), c) + pad - lo) / cell)
    top = np.array([nx - 1, ny - 1], dtype=float)
    first, last = np.clip(first, 0, top).astype(np.int64), np.clip(last, 0, top).astype(np.int64)
    w, h = last[:, 0] - first[:, 0] + 1, last[:, 1] - first[:, 1] + 1
    n_cells = w * h
    if int(n_cells.sum()) > 8 * (len(pts) + len(tri)) or len(wanted) * nx * ny > 1 << 25:
        return out
    own = np.repeat(np.arange(len(tri)), n_cells)
    rel = np.arange(len(own)) - np.repeat(np.cumsum(n_cells) - n_cells, n_cells)
    ix, iy = first[own, 0] + rel % w[own], first[own, 1] + rel // w[own]
    rank = np.searchsorted(wanted, pair[tri])
    marked = np.zeros(len(wanted) * ny * nx, dtype=bool)
    marked[(rank[own] * ny + iy) * nx + ix] = True
    p = np.clip(np.floor((np.asarray(pts, dtype=float) - lo) / cell), 0, top).astype(np.int64)
    return marked[(np.searchsorted(wanted, lev) * ny + p[:, 1]) * nx + p[:, 0]]


def bridge_may_lift(th: np.ndarray, z: np.ndarray, third: np.ndarray, cap: float) -> np.ndarray:
    """(k,) bool: which skeleton vertices of two-corner triangles may still be kept, from the
    TIN's heights ``th`` at them, their level ``z`` and the third corners' heights ``third``.

    Such a point is kept only where h(v) lies more than BRIDGE_LIFT·Δ beyond the TIN there,
    toward the third corner (Δ = |third - z|, :func:`skeleton_points`), and h(v) lies at most
    cap·Δ beyond its level: where the TIN already lies (cap - BRIDGE_LIFT)·Δ toward that corner
    (the far part of a band triangle), no side and no ray can keep it. A relative 1e-6 of Δ
    more is let through (the rounding of the test itself)."""
    return np.abs(th - z) <= (cap - BRIDGE_LIFT + 1e-6) * np.abs(third - z)


def _counted(counted, centres: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """``counted`` of the centres inside (False elsewhere)."""
    out = np.zeros(len(centres), dtype=bool)
    out[inside] = counted(centres[inside])
    return out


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
