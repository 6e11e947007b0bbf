"""Contour parts from features: the input rules shared by every door (files, QGIS layers).

A door reads features its own way and hands each one's parts to :class:`PartCollector`, which
applies the rules of the README's input table (what is skipped and counted, what is refused
with a one-line message naming the feature), so the command line and QGIS take exactly the
same contours from the same data.
"""
from __future__ import annotations

import math
from collections import Counter

import numpy as np

from .model import Contours, InputError
from .report import ReadReport

#: Z values of one contour feature may differ by this fraction of their magnitude (min 1 unit)
Z_TOL = 1e-6


#: names of an elevation field, in order of preference (compared case-insensitively);
#: ``gdal_contour`` writes ``ELEV``
ELEVATION_NAMES = ("elev", "elevation", "height", "hoehe", "höhe", "z", "contour", "level")


def guess_elevation_field(field_names_numeric: list[str]) -> str | None:
    """The numeric field to take the elevation from when none is given and there is no Z.

    Parameters
    ----------
    field_names_numeric : names of the numeric fields of the layer

    Returns
    -------
    The first field (in the order of :data:`ELEVATION_NAMES`) whose name is one of those
    names, case-insensitively; None when there is none or the match is ambiguous (two fields
    differing only in case). ``fid`` is never chosen.
    """
    by_name = {}
    for name in field_names_numeric:
        by_name.setdefault(str(name).casefold(), []).append(name)
    for wanted in ELEVATION_NAMES:
        found = by_name.get(wanted, [])
        if len(found) == 1:
            return found[0]
        if len(found) > 1:
            return None
    return None


def as_elevation(source: str, field: str, fid, value):
    """An attribute value as a float elevation; None for NULL; InputError if not a number."""
    if value is None:
        return None
    if isinstance(value, bool):
        raise InputError(f"{source}: field {field!r} of feature {fid} is {value!r}, not a number")
    if isinstance(value, (int, float)):
        return float(value)
    if hasattr(value, "isNull") and value.isNull():   # a QGIS NULL QVariant
        return None
    try:
        return float(str(value).strip())
    except ValueError:
        raise InputError(f"{source}: field {field!r} of feature {fid} is {value!r}, not a number") from None


class PartCollector:
    """Collects contour parts (lines mode) or samples (points mode) feature by feature.

    Parameters
    ----------
    source : str, named in messages
    mode : {"lines", "points"}
    field : str or None, the elevation field (None: the geometry's Z)
    field_hint : str, appended to the "no Z" message (for example the numeric fields)
    field_chosen : bool, the door chose ``field`` by its name (:func:`guess_elevation_field`)
    """

    def __init__(self, source: str, mode: str = "lines", field: str | None = None, field_hint: str = "",
                 field_chosen: bool = False):
        self.source = source
        self.field_chosen = field_chosen
        self.mode = mode
        self.field = field
        self.field_hint = field_hint
        self.skipped = Counter()
        self.features = 0
        self._xy, self._count, self._closed, self._z, self._cid, self._pidx = [], [], [], [], [], []

    def skip(self, what: str, count: int = 1) -> None:
        self.skipped[what] += count

    def add(self, fid, parts, z_attr=None) -> None:
        """Add one feature.

        Parameters
        ----------
        fid : feature id (named in messages, stored as contour_id)
        parts : list of (coords, ring) with coords an (n, 2) or (n, 3) array
        z_attr : the feature's elevation attribute, already through :func:`as_elevation`;
            None when the elevation comes from Z
        """
        self.features += 1
        src = self.source
        if self.field is not None:
            if z_attr is None:
                self.skip(f"features with a NULL {self.field!r}")
                return
            if not math.isfinite(z_attr):
                self.skip(f"features with a non-finite {self.field!r}")
                return
        if not parts:
            self.skip("empty geometries")
            return
        for k, (arr, ring) in enumerate(parts):
            arr = np.asarray(arr, dtype=float)
            if arr.ndim == 1 and arr.size >= 2:
                arr = arr.reshape(1, -1)
            if arr.ndim != 2 or len(arr) == 0:
                self.skip("empty parts")
                continue
            if not np.isfinite(arr[:, :2]).all():
                raise InputError(f"{src}: feature {fid} has non-finite coordinates")
            if self.field is None:
                if arr.shape[1] < 3:
                    raise InputError(f"{src}: feature {fid} has no Z and no elevation field was given"
                                     + self.field_hint)
                z = arr[:, 2]
                if not np.isfinite(z).all():
                    raise InputError(f"{src}: feature {fid} has non-finite Z")
                if self.mode == "lines" and z.max() - z.min() > Z_TOL * max(1.0, float(np.abs(z).max())):
                    raise InputError(f"{src}: feature {fid} is not a contour: its Z varies from "
                                     f"{z.min():g} to {z.max():g}")
            else:
                z = np.full(len(arr), z_attr)
            xy = arr[:, :2]
            if self.mode == "points":
                if ring and len(xy) > 1 and np.array_equal(xy[0], xy[-1]):
                    xy, z = xy[:-1], z[:-1]
                n = len(xy)
                self._xy.append(xy)
                self._count.append(np.ones(n, dtype=np.int64))
                self._closed.append(np.zeros(n, dtype=bool))
                self._z.append(z)
                self._cid.append(np.full(n, fid if isinstance(fid, (int, np.integer)) else -1, dtype=np.int64))
                self._pidx.append(np.full(n, k, dtype=np.int64))
                continue
            if len(xy) < 2:
                self.skip("points in a line layer" if not ring else "rings with fewer than three vertices")
                continue
            if np.all(xy == xy[0]):
                self.skip("zero-length lines")
                continue
            closed = ring or bool(np.array_equal(xy[0], xy[-1]))
            if closed and np.array_equal(xy[0], xy[-1]):
                xy = xy[:-1]
            if closed and len(xy) < 3:
                self.skip("rings with fewer than three vertices")
                continue
            self._xy.append(xy)
            self._count.append(np.array([len(xy)], dtype=np.int64))
            self._closed.append(np.array([closed]))
            self._z.append(np.array([z[0]]))
            self._cid.append(np.array([fid if isinstance(fid, (int, np.integer)) else -1], dtype=np.int64))
            self._pidx.append(np.array([k], dtype=np.int64))

    def warnings(self):
        return [f"warning: skipped {count} {what}" for what, count in self.skipped.items()]

    def finish(self, crs_wkt: str | None = None) -> Contours:
        if not self._xy:
            what = "points" if self.mode == "points" else "contour lines"
            raise InputError(f"{self.source}: no usable {what} ({self.features} features read"
                             + (f"; skipped: {', '.join(f'{c} {w}' for w, c in self.skipped.items())}" if self.skipped else "")
                             + ")")
        counts = np.concatenate(self._count)
        return Contours(np.concatenate(self._xy), np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
                        np.concatenate(self._closed), np.concatenate(self._z).astype(float),
                        np.concatenate(self._cid), np.concatenate(self._pidx), crs_wkt, self.source,
                        report=self.report(len(counts), int(counts.sum())))

    def report(self, parts: int = 0, vertices: int = 0) -> ReadReport:
        """What was collected so far as a :class:`ReadReport` (levels and CRS filled in later)."""
        return ReadReport(source=self.source, features=self.features, parts=parts, vertices=vertices,
                          skipped=tuple(self.skipped.items()), field=self.field,
                          field_chosen=self.field_chosen, mode=self.mode)
