"""The DEM's surface (SPEC §16): the TIN of the contour vertices plus the heighted skeleton
points of every level (:mod:`.points`), banded for a large input.

Everything here is numpy/scipy (the QGIS door imports it too); writing the GeoTIFF lives in
:mod:`..io.raster`. Levels are processed one at a time (memory follows the largest level plus the
all-levels TIN) and the grid is evaluated in strips of rows (:mod:`.grid`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from scipy.spatial import cKDTree

from ..domain import in_domain
from ..geometry import cluster, cross2
from ..hull import hull_vertices, in_convex_polygon
from ..model import Cancelled, ContourLayer, InputError, Params, non_negative_number
from .points import (
    CAP,
    SIDE_SIGHT,
    SIDES,
    SkeletonPoints,
    face_sides,
    keep_bridges,
    level_vertices,
    medial_step,
    skeleton_points,
)
from .profile import PROFILE_CUBIC, PROFILE_LINEAR, PROFILES, band_profile, profile_heights
from .tin import Tin, contour_vertices, insert_points, make_tin

#: most contour vertices worked whole: the DEM's TIN grown from the contours' (1.2-1.8 KB a
#: contour vertex in all, so at most about 1.3 GB)
WHOLE_VERTICES = 700_000
#: a larger input is worked in bands of about this many contour vertices, each band's TINs made
#: anew within its margin (about 2.2 KB a band's contour vertex)
BAND_VERTICES = 400_000
#: the levels' skeleton points are worked in groups of levels of about this many Voronoi
#: vertices, each group's walks (locating them, their rays) at once: fewer, longer numpy steps
#: than one walk a level, in memory that follows the group
GROUP_VERTICES = 1 << 18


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
    structure_points: int = 0       # of ``points``, the vertices of structure lines given as breaklines

    def lines(self) -> list:
        out = [f"{self.contour_vertices} contour vertices on {self.levels} levels; "
               f"{self.flat_triangles_before} flat triangles in their TIN",
               f"{self.points} skeleton points heighted ({self.points - self.radial_points} of the "
               f"{self.flat_candidates} "
               f"skeleton vertices in flat or two-corner triangles, {self.skeleton_vertices} in all, and "
               f"{self.radial_points} on their empty circles' radii; side from the {self.side}, cap {self.cap:g})"
               + (f"; {self.flat_triangles_after} flat triangles of contour vertices remain"
                  if self.flat_triangles_after >= 0 else f"; worked in {self.bands} bands")]
        if self.structure_points:
            out.append(f"{self.structure_points} vertices of structure lines in the TIN with their heights")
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
    #: across the band triangles (two adjacent levels): PROFILE_CUBIC (:mod:`.profile`) or PROFILE_LINEAR
    profile: str = PROFILE_LINEAR

    def tin_heights(self, tin: Tin, xy: np.ndarray) -> np.ndarray:
        """The surface's heights at local points in one of its TINs (NaN outside it): the TIN's,
        with the cubic profile across its band triangles when the surface has it."""
        # the start table's walks: a point on an edge may end in either triangle, and the
        # surface is continuous across every edge
        simplex, h = tin.locate(xy, tin.starts(xy))
        if self.profile != PROFILE_CUBIC:
            return h
        kept = self.__dict__.get("_profile_cache")
        if kept is None or kept[0] is not tin:
            kept = (tin, band_profile(tin))
            object.__setattr__(self, "_profile_cache", kept)
        return profile_heights(tin, kept[1], xy, simplex, h)

    def band_tin(self, k: int) -> Tin:
        """The TIN of band ``k`` (the whole TIN when there are no bands); the last one made is
        kept until another band's is asked for (one band's TIN in memory at a time)."""
        if self.bands is None:
            return self.tin
        kept = self.__dict__.get("_band_cache")
        if kept is not None and kept[0] == k:
            return kept[1]
        # the band before (and the profile made on its TIN) gives way before the next is made
        object.__setattr__(self, "_band_cache", None)
        object.__setattr__(self, "_profile_cache", None)
        xy, z, lev = self.vertices
        near, at = self.bands.near(xy[:, 1], k, vertices=True), self.bands.near(self.points.xy[:, 1], k)
        tin = make_tin(np.concatenate([xy[near], self.points.xy[at]]), np.concatenate([z[near], self.points.z[at]]),
                       np.concatenate([lev[near], np.full(int(at.sum()), -1, dtype=np.int64)]), hull=self.hull)
        object.__setattr__(self, "_band_cache", (k, tin))
        return tin

    def local_heights(self, xy: np.ndarray) -> np.ndarray:
        """Heights at local points (NaN outside the TIN), band by band."""
        if self.bands is None:
            return self.tin_heights(self.tin, xy)
        h = np.full(len(xy), np.nan)
        band = self.bands.owner(xy[:, 1])
        order = [int(k) for k in np.unique(band)]
        kept = self.__dict__.get("_band_cache")
        if kept is not None and kept[0] in order:          # the band whose TIN is made first
            order.remove(kept[0])
            order.insert(0, kept[0])
        for k in order:
            idx = np.flatnonzero(band == k)
            h[idx] = self.tin_heights(self.band_tin(int(k)), xy[idx])
        return h

    def heights(self, xy_world: np.ndarray) -> np.ndarray:
        """The surface's height at world points (NaN outside the TIN and the domain)."""
        xy = np.asarray(xy_world, dtype=float).reshape(-1, 2) - self.origin
        h = self.local_heights(xy)
        if self.domain is not None:
            h[~in_domain(xy, self.domain)] = np.nan
        return h


def build_surface(layers: Sequence[ContourLayer], params: Params | None = None, origin=(0.0, 0.0), cap: float = CAP,
                  skeleton: bool = True, side: str = SIDE_SIGHT,
                  progress: Callable[[float, str], None] | None = None,
                  cancelled: Callable[[], bool] | None = None, domain=None, step: float | None = None,
                  band_vertices: int | None = BAND_VERTICES, breaklines=None,
                  profile: str = PROFILE_CUBIC, whole_vertices: int | None = WHOLE_VERTICES) -> Surface:
    """The TIN of SPEC §16 for contour layers (ascending, local coordinates).

    ``side`` says where the side s of a skeleton point comes from (:data:`SIDES`).
    ``skeleton=False`` gives the plain TIN of the contour vertices (what QGIS's TIN
    interpolation makes), for comparison. ``progress(fraction, message)`` is called once with
    0 when the levels begin (the contours' TIN made), then as each level is through (a group's
    levels one by one as its work passes them: :func:`~.points.skeleton_points`);
    ``cancelled()`` is polled between levels and raises :class:`Cancelled` when it returns True.
    ``domain`` (a :class:`~..domain.Domain` in world coordinates, e.g. from :func:`~..io.vector.read_domain`)
    is the data domain of SPEC §15: points outside it get no height, and cells outside it are
    nodata; by default it is the convex hull of the contours (the TIN's). ``params`` is not
    used (the points come from the levels' Voronoi vertices, not from the map-scale skeleton);
    ``step`` is the sampling of :func:`level_vertices` (default :func:`medial_step`). More than
    ``whole_vertices`` contour vertices (None: ``band_vertices``) are worked in :class:`Bands` of
    about ``band_vertices`` (:func:`split_bands`): memory then follows a band, not the input.

    ``profile`` is the rise across a band triangle (corners on two adjacent levels):
    PROFILE_CUBIC, the monotone cubic of :mod:`.profile`, or PROFILE_LINEAR, the TIN's. The
    plain TIN (``skeleton=False`` or ``cap`` 0) is linear throughout.

    ``breaklines`` (a sequence of ``(xy (k, 2), z (k,))`` polylines in local coordinates, e.g.
    the valley and ridge lines of SPEC §18 with their heights) are put in the DEM's TIN:
    their vertices, and points added along them every ``step``, keep their heights, and a
    skeleton point closer than ``step / 2`` to one gives way (:func:`breakline_points`).

    Notes
    -----
    Memory: the contour vertices and the points (about 100 bytes a contour vertex), and the
    TINs of one band: those of its contour vertices, then of them and the points (about 2.5
    times the vertices; qhull takes about 600 bytes a point).
    """
    from ..levels import plan_of
    from ..source import ContoursSource

    non_negative_number(cap, "cap")
    layers = list(layers)
    if not layers:
        raise InputError("no contour levels in the input")
    if profile not in PROFILES:
        raise InputError(f"profile must be one of {', '.join(PROFILES)}, not {profile!r}")
    if side not in SIDES:
        raise InputError(f"side must be one of {', '.join(SIDES)}, not {side!r}")
    plan = plan_of(ContoursSource.from_layers(layers, origin), domain)
    levels = np.array([lay.elevation for lay in layers], dtype=float)
    xy, z, lev, segments = contour_vertices(layers, plan.tol)
    if len(xy) < 3:
        raise InputError("the contours have fewer than three distinct vertices: no surface")
    left = np.bincount(lev, minlength=len(layers))
    hull_idx = hull_vertices(xy)
    if len(hull_idx) < 3 or not cross2(xy[hull_idx] - xy[hull_idx[0]], xy[hull_idx[1]] - xy[hull_idx[0]]).any():
        raise InputError("the contour vertices are all collinear: no surface")
    hull = xy[hull_idx]
    bands = split_bands(xy, band_vertices, hull_idx, whole_vertices)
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
    whole = None            # without bands: the contours' TIN, which the DEM's TIN grows from

    ticked = [(-1, -1)]

    def level_done(k, here, j):
        """Level ``here[j]`` of band ``k`` is through (each level's tick once, in order)."""
        if progress and (k, j) > ticked[0]:
            ticked[0] = (k, j)
            progress((k + (j + 1) / len(here)) / n_bands,
                     f"level {levels[here[j]]:g}" + (f", band {k + 1}/{n_bands}" if bands is not None else ""))

    for k in range(n_bands):
        check()
        base, _ = band_of(k)
        if bands is None:
            whole = base
        if progress and k == 0:
            progress(0.0, "levels")         # the contours' TIN is made: the levels begin
        flat_t = np.flatnonzero(base.level >= 0)
        n_flat += int(mine(base.xy[base.delaunay.simplices[flat_t]].mean(axis=1)[:, 1], k).sum())
        if not (skeleton and cap > 0):
            continue
        faces = face_sides(base)
        here = np.unique(base.vertex_level[base.vertex_level >= 0])
        found, size, first = [], 0, 0
        for j, i in enumerate(here):
            check()
            found.append((int(i), level_vertices(base, int(i), step)))
            size += len(found[-1][1][0])
            if size < GROUP_VERTICES and j + 1 < len(here):
                continue
            # the levels gathered so far, their points at once; each level's tick as its share
            # of the group's work is through (the time left follows the levels' pace)
            pts, n_cand, n_vert = skeleton_points(base, found, levels, faces, cap, side,
                                                  None if bands is None else (lambda c, k=k: mine(c[:, 1], k)),
                                                  done=lambda g, k=k, here=here, first=first:
                                                  level_done(k, here, first + g))
            seen[[i for i, _ in found]] |= n_vert > 0
            if len(pts):
                pts = pts.take(mine(pts.xy[:, 1], k))
            if domain is not None and len(pts):
                pts = pts.take(in_domain(pts.xy, plan.domain))
            n_candidates += n_cand
            n_vertices += int(n_vert.sum())
            pieces.append(pts)
            found, size, first = [], 0, j + 1
            level_done(k, here, j)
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
            flat = ~points.bridge & (True if bands is None else bands.near(points.xy[:, 1], k))
            if bands is None:
                first = whole = insert_points(whole, points.xy[flat], points.z[flat])
            else:
                near = bands.near(xy[:, 1], k, vertices=True)
                first = make_tin(np.concatenate([xy[near], points.xy[flat]]),
                                 np.concatenate([z[near], points.z[flat]]), hull=hull)
            own = np.flatnonzero(points.bridge & mine(points.xy[:, 1], k))
            keep[own] = keep_bridges(points.take(own), first, levels)
            del first
        points = points.take(keep)
        added = points.bridge                   # the flat triangles' points are in ``whole``
    else:
        added = np.ones(len(points), dtype=bool)
    n_structure = 0
    if breaklines:
        fixed = breakline_points(breaklines, step, hull, np.concatenate([xy, points.xy]), plan.tol)
        if len(fixed):
            if len(points):
                near = cKDTree(fixed.xy).query(points.xy, distance_upper_bound=0.5 * step)[0]
                points = points.take(~np.isfinite(near))
            points = SkeletonPoints.concat([points, fixed])
            n_structure = len(fixed)
    report_after = -1
    tin = None
    if bands is None:
        # the points lie inside the TIN of the contour vertices: its hull is the hull
        if whole is not None and not n_structure:
            tin = insert_points(whole, points.xy[added], points.z[added])
        else:
            tin = make_tin(np.concatenate([xy, points.xy]), np.concatenate([z, points.z]),
                           np.concatenate([lev, np.full(len(points), -1, dtype=np.int64)]), hull=hull)
        del whole
        # flat triangles of contour vertices of one level (a plateau of heighted points at the
        # cap is not a terrace left in the TIN)
        report_after = int((tin.level >= 0).sum())
    report = DemReport(len(layers), len(xy), n_vertices, n_candidates, len(points), n_flat,
                       report_after, tuple(skipped), side, float(cap), int(points.radial.sum()),
                       1 if bands is None else len(bands), n_structure)
    return Surface(tin, np.asarray(origin, dtype=float), points, report, plan.domain if domain is not None else None,
                   bands, None if bands is None else (xy, z, lev), hull,
                   profile if skeleton and cap > 0 else PROFILE_LINEAR)


def breakline_points(lines, step: float, hull: np.ndarray, taken: np.ndarray, tol: float) -> SkeletonPoints:
    """The points a set of breaklines puts in the DEM's TIN: each polyline's vertices and points
    every ``step`` or less along its segments, heights linear between its vertices; those outside
    the convex ``hull`` or within ``tol`` of a point already ``taken`` (a contour vertex) are left out.

    Raises
    ------
    InputError when a line's heights do not match its vertices or are not finite.
    """
    xs, zs = [], []
    for k, (lxy, lz) in enumerate(lines):
        lxy, lz = np.asarray(lxy, dtype=float).reshape(-1, 2), np.asarray(lz, dtype=float).ravel()
        if len(lxy) != len(lz) or not (np.isfinite(lxy).all() and np.isfinite(lz).all()):
            raise InputError(f"structure line {k}: {len(lxy)} vertices and {len(lz)} heights, all finite")
        if len(lxy) == 0:
            continue
        seg = np.hypot(*np.diff(lxy, axis=0).T)
        pieces = np.maximum(1, np.ceil(seg / step - 1e-9).astype(np.int64)) if math.isfinite(step) and step > 0 \
            else np.ones(len(seg), dtype=np.int64)
        own = np.repeat(np.arange(len(seg)), pieces)
        t = (np.arange(len(own)) - np.repeat(np.cumsum(pieces) - pieces, pieces)) / pieces[own]
        xs.append(np.concatenate([lxy[own] + t[:, None] * (lxy[own + 1] - lxy[own]), lxy[-1:]]))
        zs.append(np.concatenate([lz[own] + t * (lz[own + 1] - lz[own]), lz[-1:]]))
    if not xs:
        return SkeletonPoints.concat([])
    pxy, pz = np.concatenate(xs), np.concatenate(zs)
    keep = in_convex_polygon(pxy, hull)
    if len(taken):
        d, _ = cKDTree(taken).query(pxy, distance_upper_bound=tol)
        keep &= ~np.isfinite(d) | (d > tol)
    rep = cluster(pxy, tol)
    keep &= rep == np.arange(len(pxy))
    pxy, pz = pxy[keep], pz[keep]
    n = len(pz)
    return SkeletonPoints(pxy, pz, np.full(n, -1, dtype=np.int64), np.zeros(n, dtype=np.int8), np.zeros(n),
                          np.zeros(n), np.zeros(n), structure=np.ones(n, dtype=bool))


def band_count(n: int, most: int | None = BAND_VERTICES, whole: int | None = WHOLE_VERTICES) -> int:
    """How many bands ``n`` contour vertices are worked in: one up to ``whole`` (None: ``most``),
    else bands of about ``most`` each."""
    if most is None or n <= (most if whole is None else max(whole, most)):
        return 1
    return int(math.ceil(n / most))


def split_bands(xy: np.ndarray, most: int, always: np.ndarray | None = None,
                whole: int | None = None) -> "Bands | None":
    """Bands of about ``most`` contour vertices each, by height in y, with a margin of half
    the median band's height; None when all fit in one (:func:`band_count`, up to ``whole``)."""
    count = band_count(len(xy), most, whole)
    if count == 1:
        return None
    edges = np.quantile(xy[:, 1], np.linspace(1.0, 0.0, count + 1)[1:-1])     # from the top down
    lo = np.concatenate([edges, [-np.inf]])
    hi = np.concatenate([[np.inf], edges])
    inner = np.concatenate([[xy[:, 1].max()], edges, [xy[:, 1].min()]])
    margin = 0.5 * float(np.median(-np.diff(inner)))
    return Bands(lo, hi, margin, always)


