"""The DEM's grid (SPEC §16): its cell size and extent, and the surface evaluated on it in
strips of rows."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np

from ..domain import domain_rows
from ..model import NODATA, Cancelled, Grid, InputError
from .surface import Surface
from .tin import CHUNK

#: the default cell is this share of the contours' spacing (a finer grid adds no information
#: between the lines, a coarser one merges neighbouring contours), between these many cells
#: along the longer side of the grid
SPACING_SHARE = 0.25
MIN_CELLS, MAX_CELLS = 250, 4000


def contour_spacing(xy: np.ndarray, z: np.ndarray, sample: int = 20000) -> float | None:
    """The contours' horizontal spacing: the median distance from a contour vertex to the
    nearest vertex of the level below or above, over a fixed sample of ``sample`` vertices
    (None with fewer than two levels).

    Parameters
    ----------
    xy : (n, 2) float array, the vertices
    z : (n,) float array, each vertex's level

    Notes
    -----
    One k-d tree per level, each sampled vertex queried against its two neighbour levels:
    O(n log n), one loop over the levels.
    """
    from scipy.spatial import cKDTree
    xy = np.asarray(xy, dtype=float)
    z = np.asarray(z, dtype=float)
    levels, level_of = np.unique(z, return_inverse=True)
    if len(levels) < 2:
        return None
    pick = np.zeros(len(xy), dtype=bool)
    pick[np.random.default_rng(0).choice(len(xy), min(sample, len(xy)), replace=False)] = True
    order = np.argsort(level_of, kind="stable")
    bounds = np.searchsorted(level_of[order], np.arange(len(levels) + 1))
    members = [order[bounds[i]:bounds[i + 1]] for i in range(len(levels))]
    trees = [cKDTree(xy[m]) for m in members]
    nearest = []
    for i, m in enumerate(members):              # one iteration per level
        mine = m[pick[m]]
        if len(mine) == 0:
            continue
        d = np.full(len(mine), np.inf)
        for j in (i - 1, i + 1):
            if 0 <= j < len(levels):
                d = np.minimum(d, trees[j].query(xy[mine])[0])
        nearest.append(d)
    d = np.concatenate(nearest)
    return float(np.median(d[np.isfinite(d)]))


def _round_125(raw: float) -> float:
    """``raw`` to the nearest 1, 2 or 5 times a power of ten (in ratio)."""
    power = 10.0 ** math.floor(math.log10(raw))
    return min((m * power for m in (1, 2, 5, 10)), key=lambda v: abs(math.log(v / raw)))


def default_resolution(xmin, ymin, xmax, ymax, cells: int = 1000, spacing: float | None = None) -> float:
    """The default cell size: :data:`SPACING_SHARE` of the contours' ``spacing``
    (:func:`contour_spacing`), rounded to 1, 2 or 5 times a power of ten and kept between
    :data:`MIN_CELLS` and :data:`MAX_CELLS` cells along the longer side; without a spacing, a
    round size giving about ``cells`` along the longer side."""
    longer = max(xmax - xmin, ymax - ymin)
    if not longer > 0:
        raise InputError("the contours have no extent; give --resolution and --extent")
    if spacing is not None and spacing > 0:
        cell = _round_125(SPACING_SHARE * spacing)
        return min(max(cell, _round_125(longer / MAX_CELLS)), _round_125(longer / MIN_CELLS))
    raw = longer / cells
    power = 10.0 ** math.floor(math.log10(raw))
    return next(m * power for m in (1, 2, 5, 10) if m * power >= raw * 0.999)


def resolution_line(cell: float, spacing: float | None, hint: str) -> str:
    """How the default cell size was chosen, in one line (both doors say it)."""
    if spacing is None:
        return f"cell size {cell:g}, about 1000 cells along the longer side ({hint})"
    return (f"cell size {cell:g}, a quarter of the contours' spacing ({spacing:.3g} between neighbouring "
            f"levels, median) to the nearest 1, 2 or 5 x 10^k ({hint})")


def rasterize(surface: Surface, grid: Grid, rows: int | None = None,
              cancelled: Callable[[], bool] | None = None,
              to_work: Callable[[np.ndarray], np.ndarray] | None = None) -> Iterator[tuple]:
    """The surface on a grid, strip by strip: yields ``(row0, block)`` with ``block`` a
    (rows, width) float32 array, NODATA outside the TIN (the convex hull of the contours) and
    outside the surface's domain.

    ``to_work`` maps (k, 2) coordinates of the grid's CRS to the surface's world coordinates,
    for a grid in another CRS (a grid in degrees for contours worked in metres): each cell then
    gets the surface's height where its centre lies.
    """
    if rows is None:
        rows = max(1, CHUNK // grid.width)
    if to_work is not None:
        for row0 in range(0, grid.height, rows):
            if cancelled is not None and cancelled():
                raise Cancelled("cancelled")
            row1 = min(grid.height, row0 + rows)
            h = surface.heights(to_work(grid.centres(row0, row1))).reshape(row1 - row0, grid.width)
            yield row0, np.where(np.isfinite(h), h, NODATA).astype(np.float32)
        return
    for row0, row1, tin in _strips(surface, grid, rows):
        if cancelled is not None and cancelled():
            raise Cancelled("cancelled")
        h = surface.tin_heights(tin, grid.centres(row0, row1) - surface.origin).reshape(row1 - row0, grid.width)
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


@dataclass(frozen=True)
class CopiedGrid:
    """Another raster's grid for the DEM to copy (the command line's ``--like``, QGIS's LIKE).

    Attributes
    ----------
    grid : its Grid
    crs_wkt : its CRS as WKT, or None
    name : the raster, in messages
    path : its file (which the output may not replace), or None
    """

    grid: Grid
    crs_wkt: str | None = None
    name: str = "the raster"
    path: str | None = None


@dataclass(frozen=True)
class CrsOps:
    """How a door compares and carries CRSs (as WKT) for a copied grid: pyproj on the command
    line (:func:`~..io.raster.same_crs` and its neighbours), QGIS's own in QGIS.

    Attributes
    ----------
    same : ``same(a, b, at)``: one CRS, however written? (``at``: (k, 2) sample points in ``a``)
    geographic : ``geographic(wkt)``: in degrees?
    transformer : ``transformer(src, dst)`` -> a function (k, 2) -> (k, 2) from ``src`` to ``dst``
    name : ``name(wkt)``: the CRS for a message
    """

    same: Callable
    geographic: Callable
    transformer: Callable
    name: Callable


def like_crs_refusal(like_name: str, theirs: str, ours: str) -> str:
    """The refusal of a copied grid in another projected CRS than the contours' (SPEC §16's
    grid), naming both; every door says it in these words."""
    return (f"{like_name}: its CRS ({theirs}) differs from the contours' CRS ({ours}); "
            "warp it to the contours' CRS or give a cell size and an extent")


def plan_grid(contours, resolution=None, extent=None, like: CopiedGrid | None = None,
              crs_ops: CrsOps | None = None, log: Callable[[str], None] = lambda m: None) -> tuple:
    """The output grid, its CRS and how to reach the contours' coordinates from it, for contours
    (world coordinates): ``like``'s grid, or cells of ``resolution`` over ``extent`` (defaults:
    a quarter of the contours' spacing, their bounding box).

    A copied grid is in the contours' CRS when ``crs_ops.same`` says so for the contours'
    corners and centre (a CRS written another way); in degrees it is worked where the contours
    are; in another projected CRS it is refused, naming both. Without ``crs_ops`` its CRS is
    taken as the contours'.

    Returns
    -------
    grid : Grid
    crs : the grid's CRS (WKT or None)
    to_work : None when the grid is in the contours' CRS; else (k, 2) -> (k, 2), the grid's
        coordinates in the contours' (each cell takes the surface's height at its centre)
    """
    crs = contours.crs_wkt
    moved = getattr(contours, "reprojected_to", None)
    if like is not None:
        if extent is not None:
            raise InputError("--extent and --like cannot be combined: --like gives the whole grid")
        if crs is None:
            if like.crs_wkt is not None:
                log(f"note: the contours have no CRS; the DEM takes the CRS of {like.name}")
            refuse_outside(like.grid.bounds, contours, f"{like.name}'s grid")
            return like.grid, like.crs_wkt, None
        lo, hi = contours.xy.min(axis=0), contours.xy.max(axis=0)
        probe = np.array([lo, hi, [lo[0], hi[1]], [hi[0], lo[1]], (lo + hi) / 2])
        if like.crs_wkt is None or crs_ops is None or crs_ops.same(crs, like.crs_wkt, probe):
            refuse_outside(like.grid.bounds, contours, f"{like.name}'s grid")
            return like.grid, crs, None
        theirs = crs_ops.name(like.crs_wkt)
        if crs_ops.geographic(like.crs_wkt):
            to_work = crs_ops.transformer(like.crs_wkt, crs)
            work = moved or crs_ops.name(crs)
            refuse_outside(outline_box(like.grid, to_work), contours,
                           f"{like.name}'s grid (in {work}, where the contours are)")
            log(f"note: {like.name}'s grid is in degrees ({theirs}): the DEM is worked in {work} and each cell "
                "gets the height at its centre")
            return like.grid, like.crs_wkt, to_work
        if moved:
            raise InputError(f"{like.name}: its CRS ({theirs}) differs from the DEM's: the contours are geographic "
                             f"and go to {moved}; warp it to {moved}, give a grid in degrees, or give a cell size "
                             f"and an extent in {moved}")
        raise InputError(like_crs_refusal(like.name, theirs, crs_ops.name(crs)))
    lo, hi = contours.xy.min(axis=0), contours.xy.max(axis=0)
    box: tuple[float, float, float, float] = tuple(extent) if extent is not None else (lo[0], lo[1], hi[0], hi[1])
    if not (box[2] > box[0] and box[3] > box[1]):
        raise InputError(f"the extent {' '.join(f'{v:g}' for v in box)} is empty "
                         "(give XMIN YMIN XMAX YMAX with XMIN < XMAX and YMIN < YMAX)")
    refuse_outside(box, contours, f"the extent (in {moved}, where the geographic contours go)" if moved and extent
                   else "the extent")
    if resolution is None:
        spacing = contour_spacing(contours.xy, np.repeat(contours.elevation, np.diff(contours.offsets)))
        resolution = default_resolution(*box, spacing=spacing)
        log(resolution_line(resolution, spacing, "none given"))
    return Grid.covering(*box, resolution), crs, None


def outline_box(grid: Grid, to_work) -> tuple:
    """The bounding box (xmin, ymin, xmax, ymax) of a grid's outline carried by ``to_work``
    (all inf when no point of it can be carried)."""
    w = to_work(grid.outline())
    w = w[np.isfinite(w).all(axis=1)]
    if len(w) == 0:
        return (np.inf, np.inf, np.inf, np.inf)
    return (*w.min(axis=0), *w.max(axis=0))


def refuse_outside(bounds, contours, what: str) -> None:
    """Refuse a grid (its ``bounds``, xmin ymin xmax ymax) wholly beside the contours: every
    cell would be nodata."""
    lo, hi = contours.xy.min(axis=0), contours.xy.max(axis=0)
    xmin, ymin, xmax, ymax = bounds
    if xmax <= lo[0] or xmin >= hi[0] or ymax <= lo[1] or ymin >= hi[1]:
        raise InputError(f"{what} ({xmin:g} {ymin:g} {xmax:g} {ymax:g}) lies outside the contours "
                         f"({lo[0]:g} {lo[1]:g} {hi[0]:g} {hi[1]:g}): every cell would be nodata")
