"""Contour parts from features: the input rules shared by every door (files, QGIS layers).

A door reads features its own way and hands each one's parts to :class:`PartCollector`, which
applies the rules of docs/input-rules.md (what is skipped and counted, what is refused
with a one-line message naming the feature), so the command line and QGIS take exactly the
same contours from the same data.
"""
from __future__ import annotations

import dataclasses
import math
from collections import Counter

import numpy as np

from .crs import CrsInfo, plan_crs
from .model import Contours, InputError
from .report import ReadReport

#: coordinates farther than this from the origin (in the working CRS's unit) are no map's: the
#: triangulation would square them past the float range
MAX_COORDINATE = 1e12

#: Z values of one contour feature may differ by this fraction of their magnitude (min 1 unit)
Z_TOL = 1e-6


#: names of an elevation field, in order of preference (compared case-insensitively);
#: ``gdal_contour`` writes ``ELEV``
ELEVATION_NAMES = ("elev", "elevation", "height", "hoehe", "höhe", "z", "contour", "level")

#: how the command line (and the Python API, which reads files as it does) names the elevation
#: field in a refusal's hint; ``{}`` is a field's name
NAME_FIELD = "name one: --elevation-field {}"

#: a text field holds numbers (the hint of a refusal) when its values in this many features
#: all read as numbers (:func:`holds_numbers`)
NUMBER_TEXT_FEATURES = 1000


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
    by_name: dict[str, list[str]] = {}
    for name in field_names_numeric:
        by_name.setdefault(str(name).casefold(), []).append(name)
    for wanted in ELEVATION_NAMES:
        found = by_name.get(wanted, [])
        if len(found) == 1:
            return found[0]
        if len(found) > 1:
            return None
    return None


def resolve_elevation_field(source: str, fields, numeric, given: str | None, has_z: bool,
                            number_text=(), name_field: str = NAME_FIELD) -> tuple:
    """The field each feature's elevation comes from, by the one rule of both doors.

    Parameters
    ----------
    source : the input, named in messages
    fields : names of all its fields; numeric : those of its numeric fields
    given : the field the user gave ('' or None: none)
    has_z : the layer's geometries have Z
    number_text, name_field : the text fields holding numbers and how this door names a field,
        for a refusal (:func:`numeric_fields_hint`)

    Returns
    -------
    (field, chosen) : the field given (matched exactly, else case-insensitively where one
    field matches); with none given, None for the geometry's Z, else a numeric field named like
    an elevation (:func:`guess_elevation_field`, ``chosen`` True) or None when there is none
    (then the first feature without Z is refused with :func:`no_elevation`)

    Raises
    ------
    InputError when the field given is not there, naming the numeric fields
    """
    if given:
        if given in fields:
            return given, False
        folded = [f for f in fields if str(f).casefold() == given.casefold()]
        if len(folded) == 1:
            return folded[0], False
        raise InputError(f"{source}: no field {given!r}{numeric_fields_hint(numeric, number_text, name_field)}")
    if has_z:
        return None, False
    guess = guess_elevation_field(list(numeric))
    return guess, guess is not None


def holds_numbers(values) -> bool:
    """Do these values of a text field (NULLs as None) all read as finite numbers, and is there
    at least one? The values :func:`as_elevation` would take from the field."""
    seen = False
    for value in values:                # (a sample of one field's values, for a refusal's hint)
        if value is None or (hasattr(value, "isNull") and value.isNull()):
            continue
        try:
            number = float(str(value).strip())
        except ValueError:
            return False
        if not math.isfinite(number):
            return False
        seen = True
    return seen


def numeric_fields_hint(numeric, number_text=(), name_field: str = NAME_FIELD) -> str:
    """`` (numeric fields: a, b)``, or that there is none, for a message about fields; then the
    text fields holding numbers, which can be named as the elevation field, and how this door
    names one (``name_field``, ``{}`` the field).

    ``number_text`` : the names of the text fields whose values all read as numbers, or a
    callable giving them (called here only: reading values costs a pass over the features).
    """
    numeric = [str(f) for f in numeric]
    words = f"numeric fields: {', '.join(numeric)}" if numeric else "it has no numeric field"
    text = [str(f) for f in (number_text() if callable(number_text) else number_text)]
    if text:
        first = guess_elevation_field(text) or text[0]
        words += f"; text fields holding numbers: {', '.join(text)}; {name_field.format(first)}"
    return f" ({words})"


def no_elevation(source: str, what: str, numeric, number_text=(), name_field: str = NAME_FIELD) -> str:
    """The refusal of features without Z when no elevation field was given or found."""
    return (f"{source}: {what} has no Z values and no elevation field was chosen"
            f"{numeric_fields_hint(numeric, number_text, name_field)}")


def as_number(value, what: str, strict: bool | None = True) -> float | None:
    """A parameter given as a number or text (``"37.5"``) as a float; None when empty.

    Both doors parse their numeric parameters with this (the CLI's options, QGIS's number
    parameters), so ``abc`` or ``nan`` are refused the same way; ``strict`` None leaves the
    range to the parameter's own rule (the core's parameters, :class:`~.model.ParameterError`).

    Raises
    ------
    InputError : not a number, not finite, or not > 0 (``strict``) / >= 0 (``strict`` False)
    """
    if value is None or (isinstance(value, str) and not value.strip()):
        return None
    if isinstance(value, bool):
        raise InputError(f"{what} must be a number, not {value!r}")
    try:
        number = float(value.strip() if isinstance(value, str) else value)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be a number, not {value!r}") from None
    if not math.isfinite(number):
        raise InputError(f"{what} must be a number, not {value!r}")
    if strict is not None and not (number > 0 if strict else number >= 0):
        raise InputError(f"{what} must be a {'positive' if strict else 'non-negative'} number, not {value!r}")
    return number


def not_a_number(source: str, field: str, fid, value) -> InputError:
    """The refusal of an elevation ``value`` of feature ``fid`` that is not a number (one line,
    the same from every reader)."""
    return InputError(f"{source}: field {field!r} of feature {fid} is {value!r}, not a number")


def as_elevation(source: str, field: str, fid, value):
    """An attribute value as a float elevation; None for NULL; InputError if not a number."""
    if value is None:
        return None
    if isinstance(value, bool):
        raise not_a_number(source, field, fid, value)
    if isinstance(value, (int, float)):
        return float(value)
    if hasattr(value, "isNull") and value.isNull():   # a QGIS NULL QVariant
        return None
    try:
        return float(str(value).strip())
    except ValueError:
        raise not_a_number(source, field, fid, value) from None


#: polygons are refused as elevation bands when this share of their vertices lie on polygons of
#: other elevations (contours of two levels share no point; a few shared vertices are touching
#: faulty lines, a band's outline shares about all of them)
BAND_SHARE = 0.25


class PartCollector:
    """Collects contour parts (lines mode) or samples (points mode) feature by feature.

    Parameters
    ----------
    source : str, named in messages
    mode : {"lines", "points"}
    field : str or None, the elevation field (None: the geometry's Z)
    numeric : names of the layer's numeric fields, named when a feature has no Z
    field_chosen : bool, the door chose ``field`` by its name (:func:`guess_elevation_field`)
    number_text : the text fields holding numbers, or a callable giving them, named with
        ``numeric`` (:func:`numeric_fields_hint`); name_field : how the door names a field there
    """

    def __init__(self, source: str, mode: str = "lines", field: str | None = None, numeric=(),
                 field_chosen: bool = False, number_text=(), name_field: str = NAME_FIELD):
        self.source = source
        self.field_chosen = field_chosen
        self.mode = mode
        self.field = field
        self.numeric = tuple(numeric)
        self.number_text = number_text
        self.name_field = name_field
        self.skipped: Counter[str] = Counter()
        self.features = 0
        #: further lines for the report (reader warnings), added by the door
        self.notes: list[str] = []
        #: arrays collected since the last drain: vertices, and per part its vertex count, closed
        #: or not, elevation, contour id and part index
        self._xy: list[np.ndarray] = []
        self._count: list[np.ndarray] = []
        self._closed: list[np.ndarray] = []
        self._z: list[np.ndarray] = []
        self._cid: list[np.ndarray] = []
        self._pidx: list[np.ndarray] = []
        #: per part: a polygon's ring (not a line)
        self._ring: list[bool] = []
        #: vertices collected since the last :meth:`drain`
        self.pending = 0

    def skip(self, what: str, count: int = 1) -> None:
        self.skipped[what] += count

    def skip_feature(self, what: str) -> None:
        """A feature read and left out whole (no geometry, a point in a line layer, ...)."""
        self.features += 1
        self.skip(what)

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
        feature_z = None                      # lines mode, Z: the Z of the feature's first part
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
                    raise InputError(no_elevation(src, f"feature {fid}", self.numeric, self.number_text,
                                                  self.name_field))
                z = arr[:, 2]
                if not np.isfinite(z).all():
                    raise InputError(f"{src}: feature {fid} has non-finite Z")
                if self.mode == "lines":
                    zmin, zmax = float(z.min()), float(z.max())
                    if feature_z is not None:
                        zmin, zmax = min(zmin, feature_z), max(zmax, feature_z)
                    if zmax - zmin > Z_TOL * max(1.0, abs(zmin), abs(zmax)):
                        what = "its Z varies" if feature_z is None else "its parts lie at different Z,"
                        raise InputError(f"{src}: feature {fid} is not a contour: {what} from "
                                         f"{zmin:g} to {zmax:g} (one Z per feature)")
                    if feature_z is None:
                        feature_z = float(z[0])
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
            self.pending += len(xy)
            self._count.append(np.array([len(xy)], dtype=np.int64))
            self._closed.append(np.array([closed]))
            self._z.append(np.array([z[0]]))
            self._cid.append(np.array([fid if isinstance(fid, (int, np.integer)) else -1], dtype=np.int64))
            self._pidx.append(np.array([k], dtype=np.int64))
            self._ring.append(bool(ring))

    def refuse_read_errors(self, messages, expected: int = -1) -> None:
        """Raise when the reader reported errors: GDAL goes on after one (a truncated ``.dbf``
        ends the layer early), so the features read are not the file's. Both doors say it in
        the same words: the features read, of how many, and the reader's first message."""
        if not messages:
            return
        what = f"{self.features} of {expected} features read" if expected >= 0 else f"{self.features} features read"
        raise InputError(f"{self.source}: read errors ({what}): {messages[0]}")

    def drain(self):
        """The parts (lines mode) collected since the last call, and forget them: a reader that
        streams its input keeps what it needs of each batch of features and drops the rest.

        Returns
        -------
        None when nothing was collected, else ``(xy, counts, closed, z, cid, pidx, ring)``:
        the vertices part after part and one entry per part
        """
        if not self._xy:
            return None
        out = (np.concatenate(self._xy), np.concatenate(self._count), np.concatenate(self._closed),
               np.concatenate(self._z).astype(float), np.concatenate(self._cid), np.concatenate(self._pidx),
               np.asarray(self._ring, dtype=bool))
        self._xy, self._count, self._closed, self._z, self._cid, self._pidx = [], [], [], [], [], []
        self._ring = []
        self.pending = 0
        return out

    def coordinates(self) -> np.ndarray:
        """(n, 2) coordinates of everything collected, as read (for the CRS plan)."""
        return np.concatenate(self._xy) if self._xy else np.zeros((0, 2))

    def finish(self, crs: CrsInfo | None = None, transform=None, crs_hint: str = "give it with --crs",
               target_wkt=None) -> Contours:
        """The collected parts as :class:`Contours`, after the CRS plan and the rules that need
        the data's extent.

        Parameters
        ----------
        crs : the input's CRS, None when it has none (see :func:`.crs.plan_crs`)
        transform : callable ``(xy (n, 2), epsg) -> (n, 2)``, the door's reprojection; needed
            when the plan reprojects
        crs_hint : how a user of this door gives a CRS (in the refusal of CRS-less degrees)
        target_wkt : callable ``epsg -> WKT`` of the UTM zone, for the output (default "EPSG:n")

        Notes
        -----
        A part whose vertices all lie within the merge tolerance (``REL_TOL`` times the diagonal
        of the data, the engine's tolerance) of their neighbours would reach the outputs as a
        single vertex: it is skipped and counted. The decision uses twice the tolerance of the
        extent before skipping, so that rounding in the shift to local coordinates cannot keep
        a part here that the engine then collapses.
        """
        if not self._xy:
            self.refuse_empty()
        xy = self.coordinates()
        plan = plan_crs(crs, xy, self.source, crs_hint)
        output_wkt = crs.wkt if plan.output == "source" and crs is not None else None
        if plan.reproject:
            assert crs is not None, "a plan reprojects only from a CRS it knows"
            if transform is None:
                raise ValueError("the plan reprojects but no transform was given")
            xy = np.asarray(transform(xy, plan.target_epsg), dtype=float).reshape(-1, 2)
            if not np.isfinite(xy).all():
                raise InputError(f"{self.source}: coordinates outside the valid range of {crs.name}")
            output_wkt = target_wkt(plan.target_epsg) if target_wkt else f"EPSG:{plan.target_epsg}"
        big = float(np.abs(xy).max()) if len(xy) else 0.0
        if big > MAX_COORDINATE:
            raise InputError(f"{self.source}: coordinates up to {big:.3g} are beyond any map "
                             f"(more than {MAX_COORDINATE:g} units from the origin)")
        counts = np.concatenate(self._count)
        closed = np.concatenate(self._closed)
        z = np.concatenate(self._z).astype(float)
        cid, pidx = np.concatenate(self._cid), np.concatenate(self._pidx)
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        if self.mode == "lines":
            keep = self.long_enough(xy, offsets, closed)
            if not keep.all():
                self.skip_short(keep, closed)
                take = np.repeat(keep, counts)
                xy, counts = xy[take], counts[keep]
                closed, z, cid, pidx = closed[keep], z[keep], cid[keep], pidx[keep]
                offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
            self.refuse_bands(xy, counts, z, np.asarray(self._ring, dtype=bool)[keep] if self._ring else None)
        notes = (f"warning: {plan.warning}",) if plan.warning else ()
        report = dataclasses.replace(self.report(len(counts), int(counts.sum())), crs=plan.message,
                                     unit=plan.unit, notes=notes + tuple(self.notes))
        return Contours(xy, offsets, closed, z, cid, pidx, output_wkt, self.source,
                        reprojected_to=f"EPSG:{plan.target_epsg}" if plan.reproject else None,
                        metres_per_unit=plan.metres_per_unit, report=report)

    def refuse_bands(self, xy, counts, z, ring) -> None:
        """Refuse polygons that are elevation bands (``gdal_contour -p``): a band's outline runs
        along its lower and its upper contour, so most of its vertices are also vertices of the
        bands of other elevations. Contours of two levels never share a point."""
        if ring is None or not ring.any():
            return
        take = np.repeat(ring, counts)
        pts, pz = xy[take], np.repeat(z, counts)[take]
        _, at = np.unique(pts, axis=0, return_inverse=True)
        at = at.reshape(-1)
        _, zi = np.unique(pz, return_inverse=True)
        pairs = np.unique(at.astype(np.int64) * (int(zi.max()) + 1) + zi.reshape(-1))
        levels = np.bincount(pairs // (int(zi.max()) + 1), minlength=int(at.max()) + 1)
        shared = int((levels[at] > 1).sum())
        if shared >= BAND_SHARE * len(pts):
            raise InputError(f"{self.source}: {shared} of {len(pts)} polygon vertices are also vertices of "
                             "polygons at another elevation: these are elevation bands (gdal_contour -p), "
                             "whose outlines carry two levels, not contours; give contour lines "
                             "(gdal_contour without -p)")

    def skip_short(self, keep, closed) -> None:
        """Count the parts left out by :meth:`long_enough` (``keep`` False), lines and rings;
        refuse the input when none is left."""
        n_open = int((~keep & ~closed).sum())
        n_ring = int((~keep & closed).sum())
        if n_open:
            self.skip("lines shorter than the merge tolerance", n_open)
        if n_ring:
            self.skip("rings shorter than the merge tolerance", n_ring)
        if not keep.any():
            self._xy = []
            self.refuse_empty()

    @staticmethod
    def skip_tolerance(lo, hi) -> float:
        """The distance under which :meth:`long_enough` drops a vertex, for data from ``lo``
        to ``hi``: twice the engine's merge tolerance."""
        from .levels import REL_TOL
        return 2.0 * REL_TOL * float(np.hypot(*(np.asarray(hi) - np.asarray(lo))))

    @staticmethod
    def long_enough(xy, offsets, closed, tol: float | None = None) -> np.ndarray:
        """(m,) bool: does each part keep 2 vertices (a ring 3) once the vertices within twice
        the merge tolerance of the previous one are dropped, as the engine's cleaning does?
        ``tol``: that distance (default from the extent of ``xy``)."""
        if tol is None:
            tol = PartCollector.skip_tolerance(xy.min(axis=0), xy.max(axis=0))
        m = len(closed)
        counts = np.diff(offsets)
        pid = np.repeat(np.arange(m), counts)
        step = np.full(len(xy), np.inf)
        step[1:] = np.hypot(*(xy[1:] - xy[:-1]).T)
        step[offsets[:-1][counts > 0]] = np.inf        # a part's first vertex is always kept
        kept_xy = step > tol
        n_kept = np.bincount(pid[kept_xy], minlength=m)
        # the last kept vertex of a part is dropped when it is within tol of the first
        idx = np.flatnonzero(kept_xy)
        last_kept = np.full(m, -1)
        np.maximum.at(last_kept, pid[idx], idx)
        first = offsets[:-1]
        has = n_kept > 1
        back = np.zeros(m, dtype=bool)
        back[has] = np.hypot(*(xy[last_kept[has]] - xy[first[has]]).T) <= tol
        n_kept = n_kept - back
        return np.where(closed, n_kept >= 3, n_kept >= 2)

    def refuse_empty(self):
        what = "points" if self.mode == "points" else "contour lines"
        points = self.skipped.get("point features in a line layer", 0)
        if self.mode == "lines" and points and points == self.features:
            raise InputError(f"{self.source}: holds only points ({points} point features), not contour lines")
        raise InputError(f"{self.source}: no usable {what} ({self.features} features read"
                         + (f"; skipped: {', '.join(f'{c} {w}' for w, c in self.skipped.items())}"
                            if self.skipped else "")
                         + ")")

    def report(self, parts: int = 0, vertices: int = 0) -> ReadReport:
        """What was collected so far as a :class:`ReadReport` (levels and CRS filled in later)."""
        return ReadReport(source=self.source, features=self.features, parts=parts, vertices=vertices,
                          skipped=tuple(self.skipped.items()), field=self.field,
                          field_chosen=self.field_chosen, mode=self.mode)
