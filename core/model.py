"""Data model of the engine: parameters, contour layers and per-layer results.

Everything here is plain numpy arrays in small frozen dataclasses, so that a layer can be
pickled to a worker process, streamed from disk, or handed over from QGIS without copies of
Python objects per vertex.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from .report import LevelReport, ReadReport

#: Class codes of skeleton edges (SPEC §7).
INTERNAL, EXTERNAL, BACKGROUND = 0, 1, 2
CLASS_NAMES = ("internal", "external", "background")

MODES = ("lines", "points")


class InputError(ValueError):
    """Bad input: the message is one line naming the file, field or feature at fault."""


class OutputError(InputError):
    """OUTPUT cannot be written (folder missing or read-only, disk full, file-size limit):
    a user's problem like bad input, one line naming the file."""


class Cancelled(RuntimeError):
    """The caller asked the run to stop (Ctrl-C, QGIS cancel button)."""


def _is_real(value) -> bool:
    """A real number (Python or numpy int/float), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


@dataclass(frozen=True)
class Params:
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
    """

    mode: str = "lines"
    outlier_sigma: float = 6.0
    source_scale: float = 10_000.0
    target_scale: float = 50_000.0
    svo_mm: float = 0.6
    threshold: float | None = None
    metres_per_unit: float = 1.0

    def __post_init__(self):
        if self.mode not in MODES:
            raise InputError(f"mode must be one of {', '.join(MODES)}, not {self.mode!r}")
        for name in ("outlier_sigma", "source_scale", "target_scale", "svo_mm"):
            value = getattr(self, name)
            if not (_is_real(value) and math.isfinite(value) and value > 0):
                raise InputError(f"{name.replace('_', '-')} must be a positive number, not {value!r}")
            object.__setattr__(self, name, float(value))
        if self.target_scale < self.source_scale:
            raise InputError(
                f"target scale 1:{self.target_scale:g} is larger than source scale "
                f"1:{self.source_scale:g}; generalization goes to a smaller scale (larger denominator)")
        if not (_is_real(self.metres_per_unit) and math.isfinite(self.metres_per_unit) and self.metres_per_unit > 0):
            raise InputError(f"the CRS unit's length in metres must be positive, not {self.metres_per_unit!r}")
        object.__setattr__(self, "metres_per_unit", float(self.metres_per_unit))
        if self.threshold is not None:
            if not (_is_real(self.threshold) and math.isfinite(self.threshold) and self.threshold >= 0):
                raise InputError(f"threshold must be a non-negative number of ground units, not {self.threshold!r}")
            object.__setattr__(self, "threshold", float(self.threshold))

    @property
    def svo(self) -> float:
        """Smallest visible object in metres on the ground: ``D · (St - Ss)`` (SPEC §8, Li & Openshaw)."""
        return self.svo_mm / 1000.0 * (self.target_scale - self.source_scale)

    @property
    def residual_threshold(self) -> float:
        """Skeleton edges with a potential residual below this (in the coordinates' unit) are
        pruned (SPEC §8)."""
        if self.threshold is not None:
            return float(self.threshold)
        return self.svo / self.metres_per_unit * math.pi / 2.0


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

    def __len__(self) -> int:
        return len(self.cls)

    @staticmethod
    def empty() -> "Branches":
        return Branches(np.zeros((0, 2)), np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int8),
                        np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0, dtype=np.int64))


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
    #: point (co-circular samples, e.g. a circle). Not in the skeleton layer, arcs or spheres.
    point_vertices: np.ndarray
    #: counts of what the per-level stage did
    report: LevelReport


@dataclass(frozen=True)
class Arcs:
    """3D segments joining kept-skeleton vertices of a layer to the nearest of the layer below."""

    upper: np.ndarray             # (a, 2)
    lower: np.ndarray             # (a, 2)
    z_upper: np.ndarray           # (a,)
    z_lower: np.ndarray           # (a,)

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
    """The whole 3D skeleton, coordinates back in the input's (projected) CRS."""

    layers: list                  # [LayerResult], ascending elevation, coordinates local
    arcs: Arcs
    spheres: Spheres
    origin: np.ndarray            # (2,) local origin; add it to every 2D coordinate
    params: Params
