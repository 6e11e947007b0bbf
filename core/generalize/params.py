"""Parameters and reports of Li–Openshaw generalization (SPEC §8, §12, §13)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import InputError, check_scales, positive_number

METHODS = ("vector", "raster")


@dataclass(frozen=True)
class GeneralizeParams:
    """Parameters of Li–Openshaw generalization (SPEC §8, §12, §13).

    Parameters
    ----------
    method : {"vector", "raster"}
    source_scale, target_scale : float
        Scale denominators Ss and St.
    svo_mm : float
        Smallest drawable diameter D on the target map, millimetres.
    svo : float or None
        The SVO given directly in ground units (the CRS's unit); replaces ``D · (St − Ss)``.
    topology : bool
        Keep every part inside its region (SPEC §17); off: plain Li–Openshaw.
    drop_small_rings : bool
        A ring too small to give three points vanishes instead of becoming a minimal ring.
    metres_per_unit : float
        Length of the CRS's unit in metres.
    """

    method: str = "vector"
    source_scale: float = 10_000.0
    target_scale: float = 50_000.0
    svo_mm: float = 0.6
    svo: float | None = None
    topology: bool = True
    drop_small_rings: bool = False
    metres_per_unit: float = 1.0

    def __post_init__(self):
        if self.method not in METHODS:
            raise InputError(f"method must be one of {', '.join(METHODS)}, not {self.method!r}")
        for name in ("source_scale", "target_scale", "svo_mm", "metres_per_unit"):
            positive_number(getattr(self, name), name)
        if self.svo is None:
            check_scales(self.source_scale, self.target_scale)
            if self.target_scale == self.source_scale:
                raise InputError(f"the smallest visible object is 0 at equal scales (1:{self.target_scale:g}): "
                                 "give a smaller target scale, or an SVO")
        else:
            positive_number(self.svo, "svo", "distance in ground units")

    @property
    def svo_metres(self) -> float:
        """``D · (St − Ss)`` in metres (SPEC §8)."""
        return self.svo_mm / 1000.0 * (self.target_scale - self.source_scale)

    @property
    def radius(self) -> float:
        """The SVO in the coordinates' unit: circle radius (vector) or cell size (raster)."""
        if self.svo is not None:
            return float(self.svo)
        return self.svo_metres / self.metres_per_unit


def svo_line(params: GeneralizeParams, unit: str | None = None) -> str:
    """The SVO of ``params`` in words, for the report: the radius (or cell) in the coordinates'
    ``unit`` (its symbol, :attr:`~..report.ReadReport.unit`; ground units where it is not
    known), as the skeleton's threshold is said (:func:`~..report.threshold_line`)."""
    what = "circle radius" if params.method == "vector" else "grid cell"
    where = unit or "ground units"
    if params.svo is not None:
        return (f"SVO {params.radius:g} {where} (given): Li-Openshaw {params.method} mode, "
                f"{what} {params.radius:g} {where}")
    return (f"SVO = {params.svo_metres:g} m (1:{params.source_scale:g} -> 1:{params.target_scale:g}, "
            f"{params.svo_mm:g} mm): Li-Openshaw {params.method} mode, {what} {params.radius:g} {where}")


@dataclass(frozen=True)
class LevelGeneralization:
    """Counts of one level's generalization."""

    elevation: float
    index: int
    parts: int
    vertices_in: int
    vertices_out: int
    #: stretches of the plain generalization that left their region and were refined
    refined_stretches: int = 0
    #: refinement steps in all (a stretch may be refined several times)
    refinements: int = 0
    minimal_rings: int = 0
    vanished_rings: int = 0


@dataclass(frozen=True)
class GeneralizedLevel:
    """Generalized parts of one level, local coordinates, in the order of the input layer.

    ``xy[offsets[k]:offsets[k+1]]`` is part k (a closed part does not repeat its first vertex);
    a vanished ring has no part here. ``source_part`` is the part's index in the input layer.
    """

    elevation: float
    index: int
    xy: np.ndarray
    offsets: np.ndarray
    closed: np.ndarray
    contour_id: np.ndarray
    part_index: np.ndarray
    source_part: np.ndarray
    report: LevelGeneralization
    #: (k, 2) where the plain generalization left its region: the stretches refined first
    refined_xy: np.ndarray | None = None


@dataclass(frozen=True)
class GeneralizeReport:
    """Totals of a run, with the lines both doors print."""

    levels: tuple
    radius: float
    params: GeneralizeParams
    #: features written (one per input feature and level, or per part)
    features: int = 0

    def total(self, name: str) -> int:
        return int(sum(getattr(lev, name) for lev in self.levels))

    def lines(self) -> list:
        vin, vout = self.total("vertices_in"), self.total("vertices_out")
        out = [f"{self.total('parts')} contour parts on {len(self.levels)} levels: "
               f"{vin} vertices -> {vout} ({100.0 * (1 - vout / vin) if vin else 0:.1f} % fewer)"]
        if self.params.topology:
            out.append(f"topology safety: {self.total('refined_stretches')} stretches left their "
                       f"region and were refined ({self.total('refinements')} refinement steps)")
        else:
            out.append("topology safety off: generalized contours may cross")
        if self.total("minimal_rings"):
            out.append(f"{self.total('minimal_rings')} rings smaller than the SVO kept as minimal rings")
        if self.total("vanished_rings"):
            out.append(f"{self.total('vanished_rings')} rings smaller than the SVO dropped")
        return out
