"""The whole run: contour parts -> layers -> per-layer skeletons -> arcs and spheres.

SPEC §1, §10, §11. The per-layer stage (:func:`~.skeleton.process_layer`) sees one layer only;
arcs and spheres need a layer and its neighbour. So the run is a map over layers (serial, in
threads or in processes) followed by a cheap pass over consecutive pairs.
"""
from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import os
from typing import Callable, Sequence

import numpy as np
from scipy.spatial import cKDTree

from .graph import Domain, LayerContext
from ..geometry import SegmentGrid, crosses_segments, cross2  # noqa: F401 (re-exported)
from ..model import Arcs, Cancelled, ContourLayer, InputError, LayerResult, Params, Result, Spheres
from ..runsafety import worker_init
from .skeleton import process_layer

_NO_ARCS = Arcs(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0))
_NO_SPHERES = Spheres(np.zeros((0, 3)), np.zeros(0), np.zeros(0, dtype=np.int64))

#: relative size of the merge / touch tolerance (times the diagonal of the data extent)
REL_TOL = 1e-9
#: the data's extent must be at least this fraction of its largest coordinate, so that the
#: merge tolerance (REL_TOL of the extent) spans several units of the coordinates' last place
REL_RESOLUTION = 1e-6
#: relative size of the shortest segment the densification may make
REL_MIN_LENGTH = 1e-7


def build_layers(xy, offsets, closed, elevation, contour_id, part_index):
    """Group contour parts by elevation into layers in local coordinates (SPEC §1).

    Parameters
    ----------
    xy : (n, 2) float array, world coordinates of all parts, part after part; a closed part
        may or may not repeat its first vertex
    offsets : (m + 1,) int array
    closed : (m,) bool array
    elevation : (m,) float array
    contour_id, part_index : (m,) int arrays

    Returns
    -------
    layers : list of ContourLayer, ascending elevation
    origin : (2,) float array, subtract from world coordinates to get local ones
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    offsets = np.asarray(offsets, dtype=np.int64)
    closed = np.asarray(closed, dtype=bool)
    elevation = np.asarray(elevation, dtype=float)
    contour_id = np.asarray(contour_id, dtype=np.int64)
    part_index = np.asarray(part_index, dtype=np.int64)
    m = len(closed)
    if len(offsets) != m + 1 or len(elevation) != m or len(contour_id) != m or len(part_index) != m:
        raise ValueError("offsets, closed, elevation, contour_id and part_index do not match")
    if m == 0 or len(xy) == 0:
        raise InputError("no contour vertices in the input")
    if not np.isfinite(xy).all():
        raise InputError("non-finite coordinates in the input")
    if not np.isfinite(elevation).all():
        raise InputError("non-finite elevations in the input")
    origin = xy.min(axis=0)
    local = xy - origin
    check_ranges(origin, xy.max(axis=0), elevation.min(), elevation.max())
    levels, layer_of = group_levels(elevation)
    counts = np.diff(offsets)
    layers = []
    # parts of a level in the order of their ids, not of the input: a sample shared by two
    # parts (touching rings) belongs to the first, so the result must not depend on file order
    order = np.lexsort((part_index, contour_id, layer_of))
    bounds = np.searchsorted(layer_of[order], np.arange(len(levels) + 1))
    for li, z in enumerate(levels):                 # one iteration per elevation layer
        parts = order[bounds[li]:bounds[li + 1]]
        take = _ranges(offsets[parts], counts[parts])
        lay_off = np.concatenate([[0], np.cumsum(counts[parts])])
        layers.append(ContourLayer(float(z), li, local[take], lay_off, closed[parts],
                                   contour_id[parts], part_index[parts]))
    return layers, origin


def check_ranges(lo, hi, low: float, high: float) -> None:
    """Refuse coordinates from ``lo`` to ``hi`` (corners) and elevations from ``low`` to
    ``high`` whose differences overflow, or an extent finer than the coordinates resolve."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    with np.errstate(over="ignore"):
        diag = float(np.hypot(*(hi - lo)))
    magnitude = float(max(np.abs(lo).max(), np.abs(hi).max()))
    if not np.isfinite(diag):
        raise InputError(f"coordinates from {lo.min():g} to {hi.max():g}: their differences "
                         "overflow floating point")
    if 0 < diag < REL_RESOLUTION * magnitude:
        raise InputError(f"the contours span {diag:.3g} units at coordinates of {magnitude:.3g}: "
                         "finer than the coordinates resolve; shift them nearer to 0")
    with np.errstate(over="ignore"):
        span = high - low
    if not np.isfinite(span):
        raise InputError(f"elevations from {low:g} to {high:g}: their differences overflow "
                         "floating point")


#: elevations closer than this (relative, at least this absolute) are one level: float32 Z or
#: rounding in a file must not split one contour level into several
LEVEL_TOL = 1e-7


def group_levels(elevation: np.ndarray):
    """Distinct levels (ascending) and the level of each value; values within LEVEL_TOL of
    the previous distinct value are one level, which takes the smallest of them."""
    values, inverse = np.unique(elevation, return_inverse=True)
    if len(values) < 2:
        return values, inverse
    gap = np.diff(values) > LEVEL_TOL * np.maximum(1.0, np.abs(values[1:]))
    group = np.concatenate([[0], np.cumsum(gap)])
    levels = values[np.concatenate([[True], gap])]
    return levels, group[inverse]


def _ranges(starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Concatenation of ``arange(s, s + c)`` for each pair, vectorized."""
    total = counts.sum()
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    rel = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    return np.repeat(starts, counts) + rel


def extent_of(layers: Sequence[ContourLayer]):
    """Lower and upper corner of all layers' vertices and the working tolerances."""
    lo = np.min([lay.xy.min(axis=0) for lay in layers if len(lay.xy)], axis=0)
    hi = np.max([lay.xy.max(axis=0) for lay in layers if len(lay.xy)], axis=0)
    diag = float(np.hypot(*(hi - lo)))
    if not diag > 0:
        raise InputError("the contours have no extent (all vertices coincide)")
    return (lo, hi), diag * REL_TOL, diag * REL_MIN_LENGTH


def hull_of(layers: Sequence[ContourLayer]) -> np.ndarray:
    """(h, 2) vertices of the convex hull of all samples of all layers (the default domain)."""
    from scipy.spatial import ConvexHull, QhullError
    pts = []
    for lay in layers:
        if len(lay.xy) >= 3:
            try:
                pts.append(lay.xy[ConvexHull(lay.xy).vertices])
                continue
            except QhullError:
                pass
        pts.append(np.asarray(lay.xy, dtype=float))
    pts = np.concatenate(pts)
    try:
        return pts[ConvexHull(pts).vertices]
    except QhullError:
        return np.zeros((0, 2))


def domain_polygon(hull: np.ndarray, domain=None, origin=(0.0, 0.0)):
    """The data domain in local coordinates: the user's :class:`~.graph.Domain` (world
    coordinates, shifted by ``origin``) or else the polygon of the hull vertices; None when
    neither spans an area."""
    if domain is not None:
        return domain.shifted(origin)
    if len(hull) < 3:
        return None
    return Domain.from_rings([hull])


def layer_contexts(layers: Sequence[ContourLayer], domain=None, origin=(0.0, 0.0)):
    """One LayerContext per layer: extent, tolerances, the domain and the neighbour layers."""
    extent, tol, min_length = extent_of(layers)
    poly = domain_polygon(hull_of(layers) if domain is None else np.zeros((0, 2)), domain, origin)
    n = len(layers)
    return [LayerContext(extent, tol, min_length, poly, layers[i - 1] if i > 0 else None,
                         layers[i + 1] if i + 1 < n else None) for i in range(n)]


#: arcs try this many nearest kept vertices of the layer below (SPEC §15)
ARC_CANDIDATES = 8


def contour_segments(lay: LayerResult):
    """(s, 2) start and end points of the contour segments of a layer result's crust."""
    c, off = lay.crust_coords, lay.crust_offsets
    if len(c) < 2:
        return np.zeros((0, 2)), np.zeros((0, 2))
    inner = np.ones(len(c) - 1, dtype=bool)
    inner[off[1:-1] - 1] = False                    # no segment from one part to the next
    idx = np.flatnonzero(inner)
    return c[idx], c[idx + 1]


def layer_arcs(upper: LayerResult, lower: LayerResult) -> Arcs:
    """Join each kept-skeleton vertex of ``upper`` to the nearest one of ``lower`` whose arc
    crosses no contour segment of either level (SPEC §10, §15), among the
    :data:`ARC_CANDIDATES` nearest; a vertex with none gets no arc (counted by
    :func:`layer_arcs_counted`)."""
    arcs, _ = layer_arcs_counted(upper, lower)
    return arcs


def layer_arcs_counted(upper: LayerResult, lower: LayerResult):
    """:func:`layer_arcs` and the number of kept vertices of ``upper`` left without an arc."""
    if len(upper.kept_vertices) == 0 or len(lower.kept_vertices) == 0:
        return _NO_ARCS, 0
    kc = min(ARC_CANDIDATES, len(lower.kept_vertices))
    _, cand = cKDTree(lower.kept_vertices).query(upper.kept_vertices, k=kc)
    cand = cand.reshape(len(upper.kept_vertices), kc)
    ua, ub = contour_segments(upper)
    la, lb = contour_segments(lower)
    sa, sb = np.concatenate([ua, la]), np.concatenate([ub, lb])
    choice = np.full(len(cand), -1, dtype=np.int64)
    todo = np.arange(len(cand))
    uv, lv = upper.kept_vertices, lower.kept_vertices
    allxy = np.concatenate([uv, lv, sa, sb])
    # the grid's cell: the geometric mean of the typical arc and contour segment (the larger
    # of the two made cells that held hundreds of segments where levels lie far apart: 2.3
    # times slower on 8 levels of closed contours, the same on Jacksboro; same answers)
    arc_h = float(np.median(np.hypot(*(lv[cand[:, 0]] - uv).T)))
    seg_h = float(np.median(np.hypot(*(sb - sa).T))) if len(sa) else 0.0
    h = max(float(np.sqrt(arc_h * seg_h)), seg_h, arc_h if seg_h == 0 else 0.0)
    grid = SegmentGrid(sa, sb, h, bounds=(allxy.min(axis=0), allxy.max(axis=0)))
    for j in range(kc):                    # candidate rank (at most 8), each round vectorized
        if len(todo) == 0:
            break
        c = cand[todo, j]
        bad = grid.crosses(uv[todo], lv[c])
        choice[todo[~bad]] = c[~bad]
        todo = todo[bad]
    ok = np.flatnonzero(choice >= 0)
    nearest = choice[ok]
    k = len(nearest)
    arcs = Arcs(upper.kept_vertices[ok], lower.kept_vertices[nearest],
                np.full(k, upper.elevation), np.full(k, lower.elevation),
                np.full(k, upper.index, dtype=np.int64),
                upper.kept_vertex_branch[ok], lower.kept_vertex_branch[nearest],
                upper.kept_vertex_node[ok], lower.kept_vertex_node[nearest])
    return arcs, int(len(cand) - k)


def layer_spheres(layer: LayerResult, upper: LayerResult, factor: float | None = None) -> Spheres:
    """Spheres through a kept-skeleton triangle of ``layer`` and the nearest sample above (SPEC §11).

    The triangle's vertices a, b, c lie on the circle of radius r0 around the circumcentre at
    height z; the sphere's centre is above the circumcentre at ``z + t`` with
    ``t = (s + h² - r0²) / (2h)``, s the squared 2D distance of the upper sample d from the
    circumcentre and h the height step, and its radius is ``sqrt(r0² + t²)``. Computed as
    ``t = h/2 + (√s - r0)(√s + r0) / (2h)`` and ``hypot(r0, t)``, which square neither h nor a
    coordinate: elevations near 1e200 (h² overflows) give finite spheres; what overflows even
    so is refused.

    Raises
    ------
    InputError when a centre or radius is not a finite number.

    With ``factor`` a sphere whose radius exceeds ``factor · r0`` is degenerate (a flat area,
    SPEC §15) and left out (:func:`layer_spheres_counted` counts them).
    """
    return layer_spheres_counted(layer, upper, factor)[0]


def layer_spheres_counted(layer: LayerResult, upper: LayerResult, factor: float | None = None):
    """:func:`layer_spheres` and the number of degenerate spheres left out."""
    c = layer.sphere_centres
    if len(c) == 0 or len(upper.samples) == 0:
        return _NO_SPHERES, 0
    dist, _ = cKDTree(upper.samples).query(c)
    h = upper.elevation - layer.elevation
    r0 = layer.sphere_radii
    with np.errstate(over="ignore", invalid="ignore"):
        t = 0.5 * h + (dist - r0) * (dist + r0) / (2.0 * h)
        z = layer.elevation + t
        radius = np.hypot(r0, t)
    if not (np.isfinite(z).all() and np.isfinite(radius).all()):
        raise InputError(f"levels {layer.elevation:g} and {upper.elevation:g}: the spheres between "
                         "them overflow floating point (elevations or coordinates too large)")
    centre = np.column_stack([c, z])
    ok = np.ones(len(c), dtype=bool) if factor is None else radius <= factor * r0
    return (Spheres(centre[ok], radius[ok], np.full(int(ok.sum()), layer.index, dtype=np.int64)),
            int((~ok).sum()))


def _concat(items, cls, empty):
    """One Arcs or Spheres from per-level pieces (``empty`` when there are none)."""
    items = list(items)
    if not items:
        return empty
    return cls(*(np.concatenate([getattr(x, f.name) for x in items]) for f in dataclasses.fields(cls)))


def run(layers: Sequence[ContourLayer], params: Params, origin=(0.0, 0.0), workers: int = 1,
        executor: str = "process", progress: Callable[[int, int, LayerResult], None] | None = None,
        cancelled: Callable[[], bool] | None = None, domain=None) -> Result:
    """Compute the 3D terrain skeleton of contour layers.

    Parameters
    ----------
    layers : list of ContourLayer, ascending elevation, local coordinates
    params : Params
    origin : (2,) local origin of the coordinates (kept in the result)
    workers : int, layers processed at once
    executor : {"process", "thread"}, how ``workers > 1`` runs
    progress : called as ``progress(done, total, layer_result)`` after each layer
    cancelled : polled between layers; when it returns True, :class:`Cancelled` is raised
    domain : Domain in world coordinates, the data domain (SPEC §15); default
        the convex hull of all samples of all layers

    Returns
    -------
    Result
    """
    layers = list(layers)
    if not layers:
        raise InputError("no contour layers in the input")
    contexts = layer_contexts(layers, domain, origin)
    total = len(layers)
    results: list = [None] * total

    def check():
        if cancelled is not None and cancelled():
            raise Cancelled("cancelled")

    if workers <= 1 or total == 1:
        for i, lay in enumerate(layers):
            check()
            results[i] = process_layer(lay, params, contexts[i], check=check)
            if progress:
                progress(i + 1, total, results[i])
    else:
        if executor == "process":
            # workers leave Ctrl-C, SIGTERM and SIGHUP to this process and die with it
            pool = cf.ProcessPoolExecutor(max_workers=workers, initializer=worker_init,
                                          initargs=(os.getpid(),))
        else:
            pool = cf.ThreadPoolExecutor(max_workers=workers)
        futures = {pool.submit(process_layer, lay, params, contexts[i]): i
                   for i, lay in enumerate(layers)}
        try:
            done = 0
            for fut in cf.as_completed(futures):
                check()
                i = futures[fut]
                results[i] = fut.result()
                done += 1
                if progress:
                    progress(done, total, results[i])
        except BaseException:
            # stop now: drop queued layers and end the worker processes
            pool.shutdown(wait=False, cancel_futures=True)
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                proc.kill()
            raise
        pool.shutdown(wait=True)
    check()
    arc_parts = [layer_arcs_counted(results[i], results[i - 1]) for i in range(1, total)]
    arcs = _concat((a for a, _ in arc_parts), Arcs, _NO_ARCS)
    dropped = sum(n for _, n in arc_parts)
    parts = [layer_spheres_counted(results[i], results[i + 1], params.sphere_factor) for i in range(total - 1)]
    spheres = _concat((s for s, _ in parts), Spheres, _NO_SPHERES)
    degenerate = sum(n for _, n in parts)
    return Result(results, arcs, spheres, np.asarray(origin, dtype=float), params, dropped, degenerate)


def run_crust(layers: Sequence[ContourLayer], params: Params, progress=None, cancelled=None):
    """Points mode without the skeleton: the reconstructed contour lines of every level.

    Returns
    -------
    list of (elevation, coords (v, 2) local, offsets (c + 1,), closed (c,)), closed chains
    repeating their first vertex; a level with too few or collinear samples yields no chain.
    """
    from .skeleton import close_rings, points_crust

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
