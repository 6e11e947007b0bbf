"""The level source every run consumes (SPEC §13), for a file or contours in memory.

A level source is what is left of an input after the input rules (:mod:`.contours`) and the CRS
plan (:mod:`.crs`): ascending ``elevations``, the ``origin`` (world = local + origin), the
local ``extent`` and convex ``hull`` of all samples, ``crs_wkt``, ``metres_per_unit``, the
:class:`~.report.ReadReport` and ``level(i)``, the :class:`~.model.ContourLayer` of level *i*
in local coordinates (:class:`LevelSource`). :class:`ContoursSource` is the one over contours
held in memory: QGIS builds it from the contours it read through the same rules, and the command
line from a file it cannot read by elevation ranges; the file source that reads by elevation
ranges, so that memory follows the largest level, is :class:`~.io.stream.StreamSource`. Both
give the same levels.
"""
from __future__ import annotations

import dataclasses
from typing import Protocol, Sequence

import numpy as np

from .hull import convex_hull
from .levels import build_layers
from .model import ContourLayer, Contours, InputError
from .report import ReadReport


class LevelSource(Protocol):
    """What a run reads its levels from (:class:`ContoursSource`, :class:`~.io.stream.StreamSource`)."""

    elevations: np.ndarray
    origin: np.ndarray
    extent: tuple
    hull: np.ndarray
    crs_wkt: str | None
    metres_per_unit: float
    reprojected_to: str | None
    report: ReadReport

    def __len__(self) -> int: ...

    @property
    def sizes(self) -> list: ...

    def level(self, i: int) -> ContourLayer: ...


class ContoursSource:
    """A :class:`LevelSource` over contours held in memory (:class:`~.model.Contours`).

    Attributes
    ----------
    elevations : (L,) ascending distinct levels
    origin : (2,) world = local + origin
    extent : ((2,), (2,)) local lower and upper corners of all samples
    hull : (h, 2) local convex-hull vertices of all samples of all levels
    crs_wkt, metres_per_unit, report : from the contours
    """

    def __init__(self, contours: Contours, mode: str | None = None):
        layers, origin = build_layers(contours.xy, contours.offsets, contours.closed,
                                      contours.elevation, contours.contour_id, contours.part_index)
        self._layers = layers
        self.origin = origin
        self.elevations = np.array([lay.elevation for lay in layers])
        xy = np.asarray(contours.xy, dtype=float) - origin
        self.extent = (xy.min(axis=0), xy.max(axis=0))
        self.hull = convex_hull(xy)
        self.crs_wkt = contours.crs_wkt
        self.metres_per_unit = contours.metres_per_unit
        self.reprojected_to = getattr(contours, "reprojected_to", None)
        report = getattr(contours, "report", None) or ReadReport(source=contours.source, mode=mode or "lines")
        self.report = dataclasses.replace(report, levels=len(layers))

    @classmethod
    def from_layers(cls, layers: Sequence[ContourLayer], origin=(0.0, 0.0), crs_wkt: str | None = None,
                    metres_per_unit: float = 1.0) -> "ContoursSource":
        """A source over ready :class:`ContourLayer` s (local coordinates)."""
        self = cls.__new__(cls)
        self._layers = list(layers)
        if not self._layers:
            raise InputError("no contour layers in the input")
        self.origin = np.asarray(origin, dtype=float)
        self.elevations = np.array([lay.elevation for lay in self._layers])
        xy = np.concatenate([lay.xy for lay in self._layers])
        self.extent = (xy.min(axis=0), xy.max(axis=0))
        self.hull = convex_hull(xy)
        self.crs_wkt = crs_wkt
        self.metres_per_unit = metres_per_unit
        self.reprojected_to = None
        self.report = ReadReport(levels=len(self._layers))
        return self

    def __len__(self) -> int:
        return len(self._layers)

    @property
    def sizes(self) -> list:
        """Vertices of each level."""
        return [len(lay.xy) for lay in self._layers]

    def level(self, i: int) -> ContourLayer:
        return self._layers[i]


def source_of(source) -> LevelSource:
    """A level source from a LevelSource, :class:`~.model.Contours` or a list of layers."""
    if hasattr(source, "level") and hasattr(source, "elevations"):
        return source
    if hasattr(source, "offsets") and hasattr(source, "xy"):
        return ContoursSource(source)
    return ContoursSource.from_layers(source)


def check_points_levels(src: LevelSource, mode: str) -> None:
    """Points mode (SPEC §4) makes each level's contours from the samples at one elevation: a
    source where no elevation has three samples (spot heights, each at its own height) can give
    no crust and is refused with one line, before anything is written."""
    if mode != "points" or not len(src):
        return
    sizes = src.sizes
    if max(sizes) < 3:
        raise InputError(f"{src.report.source}: points mode makes each level's contours from the samples "
                         f"at one elevation, and none of the {len(sizes)} elevations has three samples "
                         f"({sum(sizes)} samples in all): these look like spot heights, not samples "
                         "of contour lines")
