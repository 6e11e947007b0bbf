"""The DEM run (SPEC §16), the one both doors call: contours in, a GeoTIFF's strips out.

    report = run_dem("contours.gpkg", DemParams(resolution=10), "dem.tif", elevation_field="elev")

The source is a file (read through the input rules) or :class:`~..model.Contours` a door read
itself; the output is a GeoTIFF path (written atomically) or a writer with
``write(grid, blocks, crs_wkt)``, which receives the grid, its strips ``(row0, float32 block)``
and the DEM's CRS (None: none). The
run plans the grid (:func:`~.grid.plan_grid`), builds the surface (:func:`~.surface.build_surface`)
and hands the surface's strips over; the doors only translate their parameters and show the
lines it logs.
"""
from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from typing import Callable

from ..domain import Domain
from ..levels import build_layers
from ..model import Contours, Grid, InputError, is_real, non_negative_number, positive_number
from ..report import ReadReport
from .grid import CopiedGrid, CrsOps, plan_grid, rasterize
from .points import CAP, SIDE_SIGHT, SIDES
from .profile import PROFILE_CUBIC, PROFILES
from .surface import DemReport, band_count, build_surface

#: the grid is evaluated and written in strips of about this many cells (whole 256-row blocks
#: of the GeoTIFF): the grid's share of the memory follows a strip, not the grid
STRIP_CELLS = 1 << 18


@dataclass(frozen=True)
class DemParams:
    """Parameters of the DEM run (SPEC §16).

    Parameters
    ----------
    cap : float
        c, the largest r/d: a skeleton point rises at most c times the interval (0: the plain
        TIN of the contour vertices).
    resolution : float or None
        Cell size in the CRS's unit; None: a quarter of the contours' spacing, rounded, between
        250 and 4000 cells along the longer side of the extent (:func:`~.grid.default_resolution`).
    extent : (xmin, ymin, xmax, ymax) or None
        Area of the grid in the output CRS; None: the contours' bounding box.
    like : CopiedGrid, the path of a raster, or None
        Another raster's grid to copy; it gives the whole grid (``resolution`` is then not
        used and ``extent`` may not be given).
    side : one of :data:`~.points.SIDES`, where a skeleton point's side comes from.
    profile : one of :data:`~.profile.PROFILES`, the rise across a band between two levels:
        ``"cubic"`` (the monotone cubic of :mod:`.profile`) or ``"linear"`` (the TIN's).
    """

    cap: float = CAP
    resolution: float | None = None
    extent: tuple | None = None
    like: CopiedGrid | str | None = None
    side: str = SIDE_SIGHT
    profile: str = PROFILE_CUBIC

    def __post_init__(self):
        object.__setattr__(self, "cap", non_negative_number(self.cap, "cap"))
        if self.resolution is not None:
            object.__setattr__(self, "resolution", positive_number(self.resolution, "resolution"))
        if self.extent is not None:
            box = tuple(self.extent)
            if len(box) != 4 or not all(is_real(v) and math.isfinite(v) for v in box):
                raise InputError(f"the extent must be four finite numbers XMIN YMIN XMAX YMAX, not {self.extent!r}")
            object.__setattr__(self, "extent", tuple(float(v) for v in box))
        if self.like is not None and self.extent is not None:
            raise InputError("--extent and --like cannot be combined: --like gives the whole grid")
        if self.side not in SIDES:
            raise InputError(f"side must be one of {', '.join(SIDES)}, not {self.side!r}")
        if self.profile not in PROFILES:
            raise InputError(f"--profile must be one of {', '.join(PROFILES)}, not {self.profile!r}")


@dataclass(frozen=True)
class DemRunReport:
    """What the DEM run read, built and wrote: the lines both doors show."""

    read: ReadReport
    surface: DemReport
    grid: Grid
    #: output CRS when it is not the input's (geographic input reprojected)
    output_crs: str | None = None

    def lines(self, include_read: bool = True) -> list[str]:
        """The facts of the run, one line each (without ``include_read``: what follows reading)."""
        out = self.read.lines() if include_read else []
        out += self.surface.lines()
        if self.output_crs:
            out.append(f"output CRS: {self.output_crs}")
        return out

    @property
    def cells(self) -> str:
        """The grid in words: ``W x H cells of RX x RY``."""
        g = self.grid
        return f"{g.width} x {g.height} cells of {g.res_x:g} x {g.res_y:g}"


def run_dem(source, params: DemParams, output, *, layer: str | None = None, elevation_field: str | None = None,
            crs: str | None = None, domain: Domain | str | None = None,
            crs_ops: CrsOps | None = None,
            progress: Callable[[int, int, float], None] | None = None,
            cancelled: Callable[[], bool] | None = None,
            log: Callable[[str], None] | None = None) -> DemRunReport:
    """A DEM from contour lines through the terrain skeleton (SPEC §16).

    Parameters
    ----------
    source : path of a contour file, or Contours (read through the input rules)
    params : DemParams
    output : path of the GeoTIFF to write (replaced only once complete), or a writer with
        ``write(grid, blocks, crs_wkt)``
    layer, elevation_field, crs : how to read a file ``source`` (see :func:`~..io.read_contours`)
    domain : Domain (world coordinates) or the path of a polygon file: the data domain of
        SPEC §15; default the convex hull of the contours
    crs_ops : how the door compares and carries CRSs for a copied grid (:class:`~.grid.CrsOps`;
        default, for a grid read from a file: pyproj's)
    progress : called as ``progress(done, total, vertices)``: once with ``done = 0`` when the
        levels' work begins, the contours' TIN made (``vertices``: all of them), then as each
        level of each band is through (a large input is worked in bands; ``vertices``: that
        step's share): the levels' work is paced level by level (:func:`~.surface.build_surface`)
    cancelled : polled between levels and strips; True raises :class:`~..model.Cancelled`
    log : called with each line a user should read (what was read, the cell size chosen, what
        the surface holds), in order

    Returns
    -------
    DemRunReport

    Raises
    ------
    InputError (OutputError) with one line when the input, a parameter or the output is bad.
    """
    say = log or (lambda line: None)
    source = os.fspath(source) if isinstance(source, os.PathLike) else source
    domain = os.fspath(domain) if isinstance(domain, os.PathLike) else domain
    if isinstance(output, (str, os.PathLike)):
        from ..runsafety import check_output
        output = os.fspath(output)
        if not output.lower().endswith((".tif", ".tiff")):
            raise InputError(f"{output}: the output must be a GeoTIFF (.tif)")
        like_path = params.like if isinstance(params.like, str) else getattr(params.like, "path", None)
        check_output(output, [p for p in (source, like_path, domain) if isinstance(p, str)])
    if isinstance(source, str):
        from .. import io
        if io.is_xyz(source):
            raise InputError(f"{source}: terrain-dem needs contour lines, not an x y z points file")
    contours = _contours_of(source, layer, elevation_field, crs)
    if isinstance(domain, str):
        from .. import io
        domain = io.read_domain(domain, contours.crs_wkt, log=say)
    like = params.like
    if isinstance(like, str):
        from ..io.raster import read_grid
        grid_of, like_crs = read_grid(like)
        like = CopiedGrid(grid_of, like_crs, like, like)
    if like is not None and crs_ops is None:
        from ..io import raster
        crs_ops = CrsOps(raster.same_crs, raster.is_geographic, raster.transformer, raster.describe_crs)
    grid, grid_crs, to_work = plan_grid(contours, params.resolution, params.extent, like, crs_ops, say)
    layers, origin = build_layers(contours.xy, contours.offsets, contours.closed,
                                  contours.elevation, contours.contour_id, contours.part_index)
    read = dataclasses.replace(contours.report or ReadReport(source=contours.source), levels=len(layers))
    for line in read.lines():
        say(line)
    # a large input is worked in bands, each level in each band a step (its vertices: a share)
    n_bands = band_count(len(contours.xy))
    sizes = [len(lay.xy) / n_bands for lay in layers] * n_bands
    steps = len(sizes)
    done = [-1]

    def tick(fraction, _message):
        if progress is None:
            return
        if done[0] < 0:
            # the levels begin (the contours' TIN is made): the run's size, and where the time
            # left starts counting, so that it follows the levels' pace alone
            done[0] = 0
            progress(0, steps, float(sum(sizes)))
        step = min(steps, max(1, round(fraction * steps))) if fraction > 0 else 0
        while done[0] < step:                 # each step once, in order
            done[0] += 1
            progress(done[0], steps, sizes[done[0] - 1])

    surface = build_surface(layers, None, origin, cap=params.cap, side=params.side, profile=params.profile,
                            cancelled=cancelled, domain=domain, progress=tick)
    grid_crs_name = crs_ops.name(grid_crs) if to_work is not None and crs_ops is not None else None
    report = DemRunReport(read, surface.report, grid, grid_crs_name or contours.reprojected_to)
    for line in report.lines(include_read=False):
        say(line)
    rows = max(256, STRIP_CELLS // grid.width // 256 * 256)
    blocks = rasterize(surface, grid, rows, cancelled=cancelled, to_work=to_work)
    if isinstance(output, str):
        from ..io.raster import write_geotiff
        write_geotiff(output, grid, blocks, grid_crs)
    else:
        output.write(grid, blocks, grid_crs)
    return report


def _contours_of(source, layer, elevation_field, crs) -> Contours:
    if isinstance(source, str):
        from .. import io
        return io.read_contours(source, layer=layer, elevation_field=elevation_field, mode="lines", crs=crs)
    if not isinstance(source, Contours):
        raise TypeError(f"run_dem reads a file or Contours, not {type(source).__name__}")
    return source
