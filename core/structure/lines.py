"""The structure lines of a run as features (SPEC §18): their vertices, the network's fields
and the fields derived from the geometry."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StructureLines:
    """The valley or ridge lines of a run, local coordinates (SPEC §18).

    coords : (v, 3) x, y, z of the lines' vertices; ``coords[offsets[k]:offsets[k+1]]`` is line
        k, a valley downhill, a ridge uphill toward its summit
    to_line, order, area : per line (:class:`~.network.Lines`)
    on_contour : (v,) bool, the vertices that are contour vertices (where the line crosses a
        level, at its exact height)
    """

    coords: np.ndarray
    offsets: np.ndarray
    to_line: np.ndarray
    order: np.ndarray
    area: np.ndarray
    on_contour: np.ndarray

    def __len__(self) -> int:
        return len(self.to_line)

    @property
    def levels(self) -> np.ndarray:
        """(n_lines,) contour levels each line crosses (its contour vertices)."""
        line = np.repeat(np.arange(len(self)), np.diff(self.offsets))
        return np.bincount(line[self.on_contour], minlength=len(self)).astype(np.int64)

    @property
    def z_top(self) -> np.ndarray:
        return _reduce(np.maximum, self.coords[:, 2], self.offsets)

    @property
    def z_bottom(self) -> np.ndarray:
        return _reduce(np.minimum, self.coords[:, 2], self.offsets)

    @property
    def length_3d(self) -> np.ndarray:
        if len(self.coords) < 2:
            return np.zeros(len(self))
        d = np.diff(self.coords, axis=0)
        step = np.hypot(np.hypot(d[:, 0], d[:, 1]), d[:, 2])       # no overflow on huge heights
        inner = np.ones(len(step), dtype=bool)
        inner[self.offsets[1:-1] - 1] = False
        line = np.repeat(np.arange(len(self)), np.diff(self.offsets))[:-1]
        return np.bincount(line[inner], weights=step[inner], minlength=len(self))


def _reduce(ufunc, values, offsets):
    if len(offsets) < 2:
        return np.zeros(0)
    return ufunc.reduceat(values, offsets[:-1]) if len(values) else np.zeros(len(offsets) - 1)
