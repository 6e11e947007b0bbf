"""Data model of the engine: parameters, contour layers and per-layer results.

Everything here is plain numpy arrays in small frozen dataclasses, so that a layer can be
pickled to a worker process, streamed from disk, or handed over from QGIS without copies of
Python objects per vertex.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np

from .report import LevelReport, ReadReport

#: Class codes of skeleton edges (SPEC §7).
INTERNAL, EXTERNAL, BACKGROUND = 0, 1, 2
CLASS_NAMES = ("internal", "external", "background")

#: Landform of a skeleton edge: the side of its level its face lies on (SPEC §15).
UNKNOWN, RIDGE, VALLEY = 0, 1, 2
LANDFORM_NAMES = ("unknown", "ridge", "valley")

#: Kinds of nodes of the terrain graph (SPEC §15).
SUMMIT, PIT, JUNCTION, END = 0, 1, 2, 3
NODE_KINDS = ("summit", "pit", "junction", "end")

MODES = ("lines", "points")

#: The default of a field that ``__post_init__`` fills in (from the other fields), so that the
#: field is never None once the object exists; typed ``Any`` so that the field keeps its type.
FILLED_IN: Any = None


class InputError(ValueError):
    """Bad input: the message is one line naming the file, field or feature at fault."""


class ParameterError(InputError):
    """A run parameter's value breaks its rule (SPEC §13). The rule and its words live here, in
    the core, once; ``parameter`` is the parameter's name in the core (``svo_mm``, a field of
    :class:`SkeletonParams`), and each door names it in its own words with :meth:`worded`: the
    command line by its flag (``--svo-mm``), QGIS by the dialog's label and the parameter's key.
    The message itself names it as the Python API does (``svo_mm must be a positive number, not 0``).

    Parameters
    ----------
    parameter : the parameter's name in the core.
    text : the message, with ``{name}`` where the parameter is named.
    """

    def __init__(self, parameter: str, text: str):
        self.parameter, self.text = parameter, text
        super().__init__(self.worded(parameter))

    def worded(self, name: str) -> str:
        """The message with the parameter called ``name``."""
        return self.text.replace("{name}", name)


class OutputError(InputError):
    """OUTPUT cannot be written (folder missing or read-only, disk full, file-size limit):
    a user's problem like bad input, one line naming the file."""


class ClusterError(RuntimeError):
    """The Dask cluster was lost during a run (scheduler gone, connection closed): one line."""


class Cancelled(RuntimeError):
    """The caller asked the run to stop (Ctrl-C, QGIS cancel button)."""


def is_real(value) -> bool:
    """A real number (Python or numpy int/float), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def positive_number(value, name: str, what: str = "number") -> float:
    """``value`` as a float when it is a finite number above 0: the rule of parameter ``name``
    (its name in the core), ``what`` saying what it is ("distance in ground units").

    Raises
    ------
    ParameterError
    """
    if not (is_real(value) and math.isfinite(value) and value > 0):
        raise ParameterError(name, f"{{name}} must be a positive {what}, not {value!r}")
    return float(value)


def non_negative_number(value, name: str, what: str = "number") -> float:
    """``value`` as a float when it is a finite number of at least 0 (as :func:`positive_number`).

    Raises
    ------
    ParameterError
    """
    if not (is_real(value) and math.isfinite(value) and value >= 0):
        raise ParameterError(name, f"{{name}} must be a non-negative {what}, not {value!r}")
    return float(value)


def check_scales(source_scale: float, target_scale: float) -> None:
    """The rule of the map scales, for every product and both doors (SPEC §8): generalization
    goes to a smaller scale, so the target's denominator is at least the source's.

    Raises
    ------
    InputError
    """
    if target_scale < source_scale:
        raise InputError(f"the target scale 1:{target_scale:g} is larger than the source scale 1:{source_scale:g}: "
                         "generalization goes to a smaller scale (a larger denominator)")


@dataclass(frozen=True)
class SkeletonParams:
    """Run parameters (SPEC §5, §8, §13).

    Parameters
    ----------
    mode : {"lines", "points"}
        ``lines``: the contour segments are the crust; ``points``: the crust comes from the
        one-step test on bare samples.
    outlier_sigma : float
        Points mode: crust edges longer than mean + n·σ of their layer are relabelled skeleton.
    source_scale, target_scale : float
        Scale denominators Ss and St (1:Ss source map, 1:St target map).
    svo_mm : float
        Smallest drawable diameter D on the target map, in millimetres.
    threshold : float or None
        Residual threshold in ground units (the CRS's unit); when given it replaces
        ``svo * pi / 2``.
    metres_per_unit : float
        Length of the CRS's unit in metres (0.3048 for feet), so that the SVO, a length on the
        ground, is compared with residuals in the coordinates' unit.
    medial_sampling : bool
        Lines mode: refine sparse contour segments until the skeleton approximates the medial
        axis (SPEC §14).
    sphere_factor : float
        A sphere whose radius exceeds this times its triangle's circumradius is degenerate
        (a flat area) and is dropped (SPEC §15).
    medial_length : float or None
        Shortest segment the medial sampling splits, in the coordinates' unit; None: SPEC §14's
        L_min (SVO / 4, or T / (2π) with a threshold T). A caller that prunes nothing
        (threshold 0, the DEM) gives it so that the refinement still stops at a map's detail.
    """

    mode: str = "lines"
    outlier_sigma: float = 6.0
    source_scale: float = 10_000.0
    target_scale: float = 50_000.0
    svo_mm: float = 0.6
    threshold: float | None = None
    metres_per_unit: float = 1.0
    medial_sampling: bool = True
    sphere_factor: float = 3.0
    medial_length: float | None = None

    def __post_init__(self):
        if self.mode not in MODES:
            raise InputError(f"mode must be one of {', '.join(MODES)}, not {self.mode!r}")
        for name in ("outlier_sigma", "source_scale", "target_scale", "svo_mm", "sphere_factor"):
            object.__setattr__(self, name, positive_number(getattr(self, name), name))
        check_scales(self.source_scale, self.target_scale)
        if not (is_real(self.metres_per_unit) and math.isfinite(self.metres_per_unit) and self.metres_per_unit > 0):
            raise InputError(f"the CRS unit's length in metres must be positive, not {self.metres_per_unit!r}")
        object.__setattr__(self, "metres_per_unit", float(self.metres_per_unit))
        if self.medial_length is not None:
            object.__setattr__(self, "medial_length", non_negative_number(self.medial_length, "medial_length"))
        if self.threshold is not None:
            object.__setattr__(self, "threshold",
                               non_negative_number(self.threshold, "threshold", "number of ground units"))

    @property
    def svo(self) -> float:
        """Smallest visible object in metres on the ground: ``D · (St - Ss)`` (SPEC §8, Li & Openshaw)."""
        return self.svo_mm / 1000.0 * (self.target_scale - self.source_scale)

    @property
    def medial_min_length(self) -> float:
        """Shortest segment the medial sampling (SPEC §14) splits, in the coordinates' unit:
        ``medial_length`` when given, else SVO / 4, or T / (2π) with a threshold T given."""
        if self.medial_length is not None:
            return self.medial_length
        if self.threshold is not None:
            return float(self.threshold) / (2.0 * math.pi)
        return self.svo / self.metres_per_unit / 4.0

    @property
    def residual_threshold(self) -> float:
        """Skeleton edges with a potential residual below this (in the coordinates' unit) are
        pruned (SPEC §8)."""
        if self.threshold is not None:
            return float(self.threshold)
        return self.svo / self.metres_per_unit * math.pi / 2.0



#: the skeleton's parameters by their short name
Params = SkeletonParams


@dataclass(frozen=True)
class Contours:
    """Contour parts as read from a source, in world coordinates of a projected CRS.

    ``xy[offsets[k]:offsets[k+1]]`` is part k (a closed part need not repeat its first vertex).
    In points mode every part is a single sample.
    """

    xy: np.ndarray                # (n, 2)
    offsets: np.ndarray           # (m + 1,)
    closed: np.ndarray            # (m,) bool
    elevation: np.ndarray         # (m,)
    contour_id: np.ndarray        # (m,) source feature id
    part_index: np.ndarray        # (m,) index of the part in its feature
    crs_wkt: str | None = None
    source: str = ""
    reprojected_to: str | None = None
    metres_per_unit: float = 1.0
    #: what reading found (features, skipped parts and why, CRS decision)
    report: ReadReport | None = None

    @property
    def n_parts(self) -> int:
        return len(self.closed)


@dataclass(frozen=True)
class ContourLayer:
    """All contour parts of one elevation, in local coordinates.

    Parameters
    ----------
    elevation : float
    index : int
        Position of this layer in the ascending list of elevations (0 = lowest).
    xy : (n, 2) float array
        Vertices of all parts, part after part; a closed part does not repeat its first vertex.
    offsets : (m + 1,) int array
        Part k holds vertices ``offsets[k]:offsets[k+1]``.
    closed : (m,) bool array
    contour_id : (m,) int array
        Source feature id of each part.
    part_index : (m,) int array
        Index of the part within its source feature.
    """

    elevation: float
    index: int
    xy: np.ndarray
    offsets: np.ndarray
    closed: np.ndarray
    contour_id: np.ndarray
    part_index: np.ndarray

    @property
    def n_parts(self) -> int:
        return len(self.closed)


@dataclass(frozen=True)
class Branches:
    """Chains of skeleton edges between nodes of degree other than 2 (SPEC §9).

    ``coords[offsets[k]:offsets[k+1]]`` are the 2D vertices of branch k (a closed branch repeats
    its first vertex at the end). Residuals are ``inf`` where infinite (background).
    """

    coords: np.ndarray            # (v, 2)
    offsets: np.ndarray           # (b + 1,)
    cls: np.ndarray               # (b,) int8, INTERNAL / EXTERNAL / BACKGROUND
    residual_min: np.ndarray      # (b,)
    residual_max: np.ndarray      # (b,)
    length: np.ndarray            # (b,)
    contour_id: np.ndarray        # (b,) int64, -1 for background
    #: (b,) int8 RIDGE / VALLEY / UNKNOWN: the side of the level its face lies on (SPEC §15)
    landform: np.ndarray = FILLED_IN
    #: (b,) bool, False where the branch's empty discs reach beyond the data domain (SPEC §15)
    bounded: np.ndarray = FILLED_IN
    #: (b,) int64 node ids (local to the level, see ``LayerResult.nodes``) of the first and
    #: last vertex; -1 where that vertex is not a node (pruned branches ending off the graph)
    from_node: np.ndarray = FILLED_IN
    to_node: np.ndarray = FILLED_IN

    def __post_init__(self):
        b = len(self.cls)
        for name, value in (("landform", np.zeros(b, dtype=np.int8)), ("bounded", np.ones(b, dtype=bool)),
                            ("from_node", np.full(b, -1, dtype=np.int64)),
                            ("to_node", np.full(b, -1, dtype=np.int64))):
            if getattr(self, name) is None:
                object.__setattr__(self, name, value)

    def __len__(self) -> int:
        return len(self.cls)

    @staticmethod
    def empty() -> "Branches":
        return Branches(np.zeros((0, 2)), np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int8),
                        np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0, dtype=np.int64))


@dataclass(frozen=True)
class Nodes:
    """Nodes of a level's kept skeleton (SPEC §15): branch ends, junctions, collapsed points,
    summits and pits. Ids are positions in these arrays (local to the level)."""

    xy: np.ndarray                # (k, 2)
    kind: np.ndarray              # (k,) int8, SUMMIT / PIT / JUNCTION / END
    degree: np.ndarray            # (k,) int64, kept skeleton edges at the node

    def __len__(self) -> int:
        return len(self.kind)

    @staticmethod
    def empty() -> "Nodes":
        return Nodes(np.zeros((0, 2)), np.zeros(0, dtype=np.int8), np.zeros(0, dtype=np.int64))


@dataclass(frozen=True)
class LevelSurface:
    """A level's triangulation as the structure lines need it (SPEC §15, §18): its samples and
    triangles with their neighbours (for point location), and per triangle the Voronoi vertex
    (circumcentre), its clearance (circumradius), the side of the level it lies on and whether
    its empty disc is inside the data domain."""

    points: np.ndarray            # (n, 2) samples
    simplices: np.ndarray         # (t, 3) int32
    neighbors: np.ndarray         # (t, 3) int32, qhull's: neighbour j opposite vertex j, -1 none
    centres: np.ndarray           # (t, 2)
    radii: np.ndarray             # (t,)
    landform: np.ndarray          # (t,) int8 RIDGE / VALLEY / UNKNOWN
    bounded: np.ndarray           # (t,) bool
    face: np.ndarray              # (t,) int32, the face of each triangle
    #: (t,) int32, the face of each triangle across every edge but the contour segments (the
    #: arcs' crossing filter, SPEC §10); None: not known (points mode)
    contour_face: np.ndarray | None = None

    @staticmethod
    def empty() -> "LevelSurface":
        z2 = np.zeros((0, 2))
        return LevelSurface(z2, np.zeros((0, 3), dtype=np.int32), np.zeros((0, 3), dtype=np.int32), z2,
                            np.zeros(0), np.zeros(0, dtype=np.int8), np.zeros(0, dtype=bool),
                            np.zeros(0, dtype=np.int32))


@dataclass(frozen=True)
class LayerResult:
    """What one layer yields; enough for its arcs and spheres without the triangulation."""

    elevation: float
    index: int
    kept: Branches
    pruned: Branches
    #: crust: contour parts as labelled (lines mode: the input parts; points mode: the chains)
    crust_coords: np.ndarray      # (v, 2)
    crust_offsets: np.ndarray     # (c + 1,)
    crust_closed: np.ndarray      # (c,) bool
    crust_contour_id: np.ndarray  # (c,) int64 (points mode: -1)
    samples: np.ndarray           # (n, 2) samples after densification, for spheres of the layer below
    kept_vertices: np.ndarray     # (k, 2) vertices of kept skeleton edges, for arcs
    #: triangles whose circumcentre is a kept-skeleton vertex: centre (t, 2) and circumradius (t,)
    sphere_centres: np.ndarray
    sphere_radii: np.ndarray
    #: (p, 2) skeleton vertices that are kept but on no kept edge: a medial axis collapsed to a
    #: point (co-circular samples, e.g. a circle), or a summit / pit vertex whose ring's skeleton
    #: was all pruned. They are nodes and take part in arcs and spheres (SPEC §15).
    point_vertices: np.ndarray
    #: counts of what the per-level stage did
    report: LevelReport
    nodes: Nodes = FILLED_IN
    #: (k,) local branch id and node id of each kept vertex (-1: none), for the arcs' fields
    kept_vertex_branch: np.ndarray = FILLED_IN
    kept_vertex_node: np.ndarray = FILLED_IN
    #: (k,) int32 the contour face (:attr:`LevelSurface.contour_face`) of the level's own
    #: triangle strictly containing each kept vertex, -1: none or not known (the arcs' filter)
    kept_vertex_face: np.ndarray = FILLED_IN
    #: the level's triangulation for the structure lines (SPEC §18); None: not kept
    surface: LevelSurface | None = None

    def __post_init__(self):
        if self.nodes is None:
            object.__setattr__(self, "nodes", Nodes.empty())
        k = len(self.kept_vertices)
        for name in ("kept_vertex_branch", "kept_vertex_node"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.full(k, -1, dtype=np.int64))
        if self.kept_vertex_face is None:
            object.__setattr__(self, "kept_vertex_face", np.full(k, -1, dtype=np.int32))


@dataclass(frozen=True)
class Arcs:
    """3D segments joining kept-skeleton vertices of a layer to the nearest of the layer below."""

    upper: np.ndarray             # (a, 2)
    lower: np.ndarray             # (a, 2)
    z_upper: np.ndarray           # (a,)
    z_lower: np.ndarray           # (a,)
    #: (a,) index of the upper layer (the lower one is the layer below it)
    upper_layer: np.ndarray = FILLED_IN
    #: (a,) local branch / node ids of the two ends in their layers (-1: none)
    upper_branch: np.ndarray = FILLED_IN
    lower_branch: np.ndarray = FILLED_IN
    upper_node: np.ndarray = FILLED_IN
    lower_node: np.ndarray = FILLED_IN

    def __post_init__(self):
        a = len(self.upper)
        for name in ("upper_layer", "upper_branch", "lower_branch", "upper_node", "lower_node"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.full(a, -1, dtype=np.int64))

    @property
    def length_2d(self) -> np.ndarray:
        return np.hypot(*(self.upper - self.lower).T) if len(self.upper) else np.zeros(0)

    @property
    def length_3d(self) -> np.ndarray:
        return np.hypot(self.length_2d, self.z_upper - self.z_lower)


@dataclass(frozen=True)
class Spheres:
    centre: np.ndarray            # (s, 3)
    radius: np.ndarray            # (s,)
    layer: np.ndarray             # (s,) int


@dataclass(frozen=True)
class Result:
    """The whole 3D skeleton; coordinates local to ``origin`` (add it for the input's projected CRS)."""

    layers: list                  # [LayerResult], ascending elevation, coordinates local
    arcs: Arcs
    spheres: Spheres
    origin: np.ndarray            # (2,) local origin; add it to every 2D coordinate
    params: Params
    #: kept vertices left without an arc (every candidate crossed a contour, SPEC §15)
    dropped_arcs: int = 0
    #: spheres dropped as degenerate (radius above ``params.sphere_factor`` × circumradius)
    degenerate_spheres: int = 0


#: the GeoTIFF's nodata value (outside the data domain and the TIN)
NODATA = -9999.0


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

    def outline(self, samples: int = 64) -> np.ndarray:
        """(4·samples, 2) points along the grid's outer edges (to carry the grid into another CRS)."""
        xmin, ymin, xmax, ymax = self.bounds
        t = np.linspace(0.0, 1.0, samples)
        rows = [np.column_stack([xmin + t * (xmax - xmin), np.full(samples, y)]) for y in (ymin, ymax)]
        cols = [np.column_stack([np.full(samples, x), ymin + t * (ymax - ymin)]) for x in (xmin, xmax)]
        return np.concatenate(rows + cols)

    def centres(self, row0: int, row1: int) -> np.ndarray:
        """(k, 2) world coordinates of the cell centres of rows ``row0:row1``, row-major."""
        x = self.left + (np.arange(self.width) + 0.5) * self.res_x
        y = self.top - (np.arange(row0, row1) + 0.5) * self.res_y
        xx, yy = np.meshgrid(x, y)
        return np.column_stack([xx.ravel(), yy.ravel()])

    @staticmethod
    def covering(xmin: float, ymin: float, xmax: float, ymax: float, resolution: float) -> "Grid":
        """The grid of square ``resolution`` cells aligned on multiples of it that covers a box."""
        resolution = positive_number(resolution, "resolution")
        if not (xmax > xmin and ymax > ymin):
            raise InputError(f"the extent {xmin:g} {ymin:g} {xmax:g} {ymax:g} is empty "
                             "(give XMIN YMIN XMAX YMAX with XMIN < XMAX and YMIN < YMAX)")
        left = math.floor(xmin / resolution) * resolution
        top = math.ceil(ymax / resolution) * resolution
        width = max(1, math.ceil((xmax - left) / resolution - 1e-9))
        height = max(1, math.ceil((top - ymin) / resolution - 1e-9))
        if width * height > 4_000_000_000:
            raise ParameterError("resolution", f"a {resolution:g} cell size gives {width} x {height} cells; "
                                 "choose a larger {name}")
        return Grid(left, top, resolution, resolution, width, height)
