"""Contour parts grouped into levels: the layers every product works on (SPEC §1).

:func:`build_layers` turns the parts of an input (world coordinates) into one
:class:`~.model.ContourLayer` per elevation, in local coordinates; the tolerances every product
derives from the data's extent live here too.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .domain import Domain, disc_inside
from .geometry import ranges
from .model import ContourLayer, InputError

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
        take = ranges(offsets[parts], counts[parts])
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


def extent_of(layers: Sequence[ContourLayer]):
    """Lower and upper corner of all layers' vertices and the working tolerances."""
    lo = np.min([lay.xy.min(axis=0) for lay in layers if len(lay.xy)], axis=0)
    hi = np.max([lay.xy.max(axis=0) for lay in layers if len(lay.xy)], axis=0)
    diag = float(np.hypot(*(hi - lo)))
    if not diag > 0:
        raise InputError("the contours have no extent (all vertices coincide)")
    return (lo, hi), diag * REL_TOL, diag * REL_MIN_LENGTH


@dataclass(frozen=True)
class Plan:
    """What every level shares: the data extent, the working tolerances and the domain."""

    extent: tuple
    tol: float
    min_length: float
    hull: np.ndarray
    #: the data domain of SPEC §15 in local coordinates (None: no domain test)
    domain: Domain | None = None


def plan_of(source, domain: Domain | None = None) -> Plan:
    """The shared plan; ``domain`` (world coordinates) replaces the convex hull of the samples
    as the data domain."""
    lo, hi = (np.asarray(c, dtype=float) for c in source.extent)
    diag = float(np.hypot(*(hi - lo)))
    if not diag > 0:
        raise InputError("the contours have no extent (all vertices coincide)")
    hull = np.asarray(source.hull, dtype=float)
    local: Domain | None
    if domain is not None:
        local = domain.shifted(np.asarray(source.origin, dtype=float))
        # a domain that holds none of the data (another CRS, another place) would prune
        # everything: refuse it (the hull's vertices and a 128 x 128 grid over the data's
        # bounding box stand for the data)
        gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 128), np.linspace(lo[1], hi[1], 128))
        probe = np.vstack([hull.reshape(-1, 2), np.column_stack([gx.ravel(), gy.ravel()])])
        if not disc_inside(probe, np.zeros(len(probe)), local).any():
            raise InputError("the domain holds none of the contours (another place, or another CRS?)")
    else:
        local = Domain.from_rings([hull]) if len(hull) >= 3 else None
    return Plan((lo, hi), diag * REL_TOL, diag * REL_MIN_LENGTH, hull, local)
