"""Typed run report: what was read, skipped, joined, merged and densified (SPEC §13).

Both doors print the same facts: the command line writes :meth:`RunReport.lines` to stderr,
QGIS sends them to ``feedback.pushInfo`` (and the lines starting with ``warning:`` to
``feedback.pushWarning``). Stages return these small frozen dataclasses instead of string-keyed
dicts; a stage that learns a new count adds a field with a default.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, fields, replace

from .units import area_words

#: prefix of the report lines that are warnings (QGIS: pushWarning)
WARNING = "warning: "


@dataclass(frozen=True)
class ReadReport:
    """What reading a source found, before the levels are processed.

    Attributes
    ----------
    source : name of the file or layer
    features : features read (every feature handed out by the reader)
    parts : contour parts (points mode: samples) kept
    vertices : vertices of the kept parts
    levels : distinct elevation levels
    skipped : ((reason, count), ...) features or parts left out and why, in first-seen order
    field : elevation field used, or None for the geometry's Z
    field_chosen : True when the door chose ``field`` itself (no field given, no Z)
    crs : the CRS decision in words (kept, reprojected to ..., no CRS, ...)
    unit : the coordinates' unit for messages (``m``, ``ft``, ...; None: not known),
        :attr:`~.crs.CrsPlan.unit`
    notes : further facts a user should know (reader warnings, assumptions), one line each;
        those starting with :data:`WARNING` are warnings
    """

    source: str = ""
    features: int = 0
    parts: int = 0
    vertices: int = 0
    levels: int = 0
    skipped: tuple = ()
    field: str | None = None
    field_chosen: bool = False
    crs: str = ""
    notes: tuple = ()
    mode: str = "lines"
    unit: str | None = None

    @property
    def skipped_total(self) -> int:
        return sum(n for _, n in self.skipped)

    def lines(self) -> list[str]:
        """The facts of reading, one line each (warnings start with :data:`WARNING`)."""
        what = "samples" if self.mode == "points" else "contour parts"
        out = [f"read {self.parts} {what} ({self.vertices} vertices) on {self.levels} levels "
               f"from {self.features} features of {self.source}"]
        if self.field is not None:
            out.append(f"elevation field {self.field!r}" + (" (chosen by its name)" if self.field_chosen else ""))
        elif self.features:
            out.append("elevations from the geometries' Z")
        if self.crs:
            out.append(self.crs)
        for reason, n in self.skipped:
            out.append(f"{WARNING}skipped {n} {reason}")
        out.extend(self.notes)
        return out


@dataclass(frozen=True)
class LevelReport:
    """What the per-level stage did on one level (SPEC §2–§9).

    Counts that do not apply to the mode stay 0; ``skipped`` is the reason the level has no
    skeleton, or None.
    """

    elevation: float
    index: int
    parts: int = 0
    #: parts dropped as repeats of other parts of the level, open parts whose overlapping ends
    #: were cut (:func:`~.skeleton.sampling.drop_repeats`)
    repeated_parts: int = 0
    trimmed_parts: int = 0
    joined_pieces: int = 0
    input_samples: int = 0
    merged_samples: int = 0
    samples: int = 0
    #: samples added by the Gabriel densification (SPEC §2)
    added_samples: int = 0
    touch_insertions: int = 0
    rounds: int = 0
    #: contour segments still not Gabriel when the densification stopped
    non_gabriel: int = 0
    #: contour segments that are not Delaunay edges
    missing_segments: int = 0
    #: points mode (SPEC §5)
    outliers: int = 0
    thinned: int = 0
    crust_edges: int = 0
    triangles: int = 0
    skeleton_edges: int = 0
    kept_edges: int = 0
    kept_branches: int = 0
    pruned_branches: int = 0
    skipped: str | None = None
    #: terrain graph (SPEC §15): skeleton edges whose empty disc leaves the data domain (never
    #: kept), summit and pit nodes, faces whose side no level decided
    unbounded_edges: int = 0
    #: samples added by the medial sampling (SPEC §14) and its rounds
    medial_samples: int = 0
    medial_rounds: int = 0
    summits: int = 0
    pits: int = 0
    unknown_side_faces: int = 0
    #: ((stage, seconds), ...): wall time of each stage of the level (:class:`StageClock`);
    #: not a fact of the result (reports of the same run compare equal whatever the timings)
    seconds: tuple = field(default=(), compare=False)

    @classmethod
    def of(cls, elevation: float, index: int, /, **counts) -> "LevelReport":
        """A report from keyword counts; names that are not fields are ignored."""
        names = {f.name for f in fields(cls)} - {"elevation", "index"}
        given: dict = {k: (v if k in ("skipped", "seconds") else int(v)) for k, v in counts.items() if k in names}
        return cls(float(elevation), int(index), **given)


class StageClock:
    """Wall seconds per stage of a piece of work, in the order the stages first ran.

    ``lap(stage)`` charges the time since the previous lap (or the clock's start) to
    ``stage``; :meth:`items` gives ``((stage, seconds), ...)`` for the reports.
    """

    def __init__(self):
        self.seconds: dict = {}
        self._last = time.perf_counter()

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self.seconds[stage] = self.seconds.get(stage, 0.0) + now - self._last
        self._last = now

    def skip(self) -> None:
        """Charge the time since the previous lap to no stage."""
        self._last = time.perf_counter()

    def items(self) -> tuple:
        return tuple(self.seconds.items())


def add_seconds(total: dict, items) -> dict:
    """Add ``((stage, seconds), ...)`` into ``total`` (stage -> seconds) and return it."""
    for stage, sec in items:
        total[stage] = total.get(stage, 0.0) + float(sec)
    return total


def _total(levels, name: str) -> int:
    return sum(getattr(lev, name) for lev in levels)


@dataclass(frozen=True)
class RunReport:
    """The read report, one report per level (ascending), and what the run produced."""

    read: ReadReport
    levels: tuple = ()
    arcs: int = 0
    spheres: int = 0
    #: kept vertices without an arc (every candidate crossed a contour) and degenerate
    #: spheres left out (SPEC §15)
    dropped_arcs: int = 0
    degenerate_spheres: int = 0
    #: the pruning rule in words (SVO and threshold), from :func:`threshold_line`
    pruning: str = ""
    #: output CRS when it is not the input's (geographic input reprojected)
    output_crs: str | None = None
    #: structure lines (SPEC §18): (valley lines, ridge lines, min_area used), None: not made
    structure: tuple | None = None
    #: ((stage, seconds), ...) of the run's own process: reading the levels, waiting for
    #: workers, arcs, spheres, output (the levels' own stages are in their reports); not
    #: compared
    seconds: tuple = field(default=(), compare=False)

    def stage_seconds(self) -> dict:
        """Seconds per stage: the levels' stages (summed over levels, in whatever process
        computed them) and the run's own, stage -> seconds."""
        total: dict = {}
        for lev in self.levels:
            add_seconds(total, lev.seconds)
        return add_seconds(total, self.seconds)

    def total(self, name: str) -> int:
        """Sum of one :class:`LevelReport` count over the levels."""
        return _total(self.levels, name)

    def lines(self, include_read: bool = True) -> list[str]:
        """The facts of the run, one line each, in the order a user reads them; without
        ``include_read`` only what follows reading (for a door that printed
        :meth:`ReadReport.lines` and the pruning rule before the run)."""
        r = self.read
        out = r.lines() if include_read else []
        if self.pruning and include_read:
            out.append(self.pruning)
        for lev in self.levels:
            if lev.skipped:
                out.append(f"{WARNING}level {lev.elevation:g} has no skeleton: {lev.skipped}")
        repeated, trimmed = self.total("repeated_parts"), self.total("trimmed_parts")
        if repeated or trimmed:
            out.append(f"{WARNING}{repeated} contour parts repeat other parts of their level (left out), "
                       f"{trimmed} overlap the parts they continue (overlap cut)")
        joined = self.total("joined_pieces")
        if joined:
            out.append(f"joined {joined} line pieces to the contours they continue")
        merged = self.total("merged_samples")
        if merged:
            out.append(f"merged {merged} samples closer than the merge tolerance")
        if r.mode == "lines":
            out.append(f"medial sampling added {self.total('medial_samples')} samples "
                       f"(at most {max([lev.medial_rounds for lev in self.levels] or [0])} rounds)")
            out.append(f"densification added {self.total('added_samples')} samples; "
                       f"{self.total('non_gabriel')} segments stayed non-Gabriel, "
                       f"{self.total('missing_segments')} contour segments are not Delaunay edges")
        else:
            out.append(f"points crust: {self.total('outliers')} outlier edges dropped, "
                       f"{self.total('thinned')} edges thinned")
        out.append(f"{self.total('kept_branches')} kept and {self.total('pruned_branches')} pruned branches, "
                   f"{self.arcs} arcs, {self.spheres} spheres")
        out.append(f"terrain graph: {self.total('summits')} summits, {self.total('pits')} pits; "
                   f"{self.total('unbounded_edges')} skeleton edges reach beyond the data domain (pruned); "
                   f"{self.dropped_arcs} kept vertices without an arc (every candidate would cross a contour, "
                   "which §15 forbids; not an error), "
                   f"{self.degenerate_spheres} degenerate spheres left out")
        if self.structure is not None:
            nv, nr, area = self.structure
            if area == float("inf"):
                out.append("structure lines: none (a single level has no contour spacing; give --min-area)")
            else:
                out.append(f"structure lines: {nv} valley and {nr} ridge lines, beginning at a contributing "
                           f"area of {area_words(area, r.unit)}")
        if self.output_crs:
            out.append(f"output CRS: {self.output_crs}")
        return out


def run_report(read: ReadReport, result, levels: int | None = None, output_crs: str | None = None) -> RunReport:
    """The :class:`RunReport` of a finished :class:`~.model.Result` read as ``read``."""
    reports = tuple(lay.report for lay in result.layers)
    read = replace(read, levels=len(reports) if levels is None else levels)
    return RunReport(read, reports, arcs=len(result.arcs.upper), spheres=len(result.spheres.radius),
                     dropped_arcs=getattr(result, "dropped_arcs", 0),
                     degenerate_spheres=getattr(result, "degenerate_spheres", 0),
                     pruning=threshold_line(result.params, read.unit), output_crs=output_crs)


def threshold_line(params, unit: str | None = None) -> str:
    """The pruning rule of ``params`` (a :class:`~.model.Params`) in words, the residual
    threshold in the coordinates' ``unit`` (its symbol, :attr:`ReadReport.unit`; ground units
    where it is not known)."""
    where = unit or "ground units"
    if params.threshold is None:
        return (f"SVO = {params.svo:g} m (1:{params.source_scale:g} -> 1:{params.target_scale:g}, "
                f"{params.svo_mm:g} mm); residual threshold SVO*pi/2 = {params.residual_threshold:g} {where}")
    return f"residual threshold {params.residual_threshold:g} {where} (given)"


def is_warning(line: str) -> bool:
    return line.startswith(WARNING)
