"""Structure lines streamed level by level (SPEC §18).

:class:`StructureBuilder` takes the level results in ascending order, as the engine hands them
out, and keeps of each level only its flow nodes: position, height, own area and the node it
drains to (a few numbers per contour vertex and band vertex). When the last level is in,
:meth:`StructureBuilder.finish` accumulates the areas and cuts the networks into lines.

Valleys: the contour vertices of level *z* and its band vertices below it drain into the band
vertices and the contour vertices of the level below (:mod:`.flow`). A contour vertex stands
for the strip of terrain between its contour and the next lower one (its contour length times
the distance to that contour): that is its own area, and the area of the band vertices is
theirs. Ridges: the same on the terrain turned upside down, the strip up to the next higher
contour.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..model import RIDGE, VALLEY, Cancelled, LayerResult, positive_number
from ..units import area_unit
from .band import LevelIndex, band_vertices, strip_width
from .crossings import band_crossings, border_distance
from .depressions import spill
from .flow import segment_grid, steepest_lower
from .flowon import flow_on, ridges_flow_on, root_ends
from .heads import head_area
from .lines import StructureLines
from .network import Lines, accumulate, filled_heights, network_lines, next_piece, strahler
from .nodes import DiskColumn, FlowNodes
from .plains import across_flats, off_flats
from .separate import separate

#: a structure line begins where its contributing area reaches a square of this many contour
#: spacings a side (the default ``min_area``, SPEC §18)
MIN_AREA_SPACINGS = 8.0
#: nodes this many contour spacings from the data's border or nearer are outlets: the water
#: leaves the data there (a flow router on a DEM beyond the data would take it on), it does not
#: run along the border from contour end to contour end
EDGE_SPACINGS = 0.5
#: chains ending this many contour spacings from the data's border or nearer leave the data there
OUTLET_SPACINGS = 2.0
#: a valley's part above a gap flows on to a valley below (a ridge's part below a gap to a
#: ridge above) no farther than this many contour spacings (:func:`~.flowon.flow_on`; the
#: side of the default ``min_area``'s square)
FLOW_ON_SPACINGS = MIN_AREA_SPACINGS


def check_min_area(min_area: float | None, unit: str | None = None) -> float | None:
    """``min_area`` as a float, None staying None (the default): the parameter's rule, an area
    above 0 (SPEC §18), for every door; ``unit``, the coordinates' unit when the door knows it
    (:attr:`~..crs.CrsPlan.unit`), names the area's unit in the refusal (m²).

    Raises
    ------
    ~..model.ParameterError
    """
    if min_area is None:
        return None
    return positive_number(min_area, "min_area", "number" if unit is None else f"number of {area_unit(unit)}")


class StructureBuilder:
    """Collect the flow of valleys and ridges level by level; :meth:`finish` gives the lines.

    Parameters
    ----------
    min_area : float or None, contributing area at which a line begins (square ground units);
        None: a square of :data:`MIN_AREA_SPACINGS` contour spacings a side, the spacing the
        median distance from a level's contour vertices to the next lower level's lines
    hull : (h, 2) or None, the data domain's convex hull (local coordinates; None: that of
        the contour vertices): chains ending near its border leave the data there

    Notes
    -----
    Each band between two levels is routed as its two levels arrive (:mod:`.flow`); what a
    band keeps is its nodes: position, height, own area, target and the candidates its step
    was chosen from. At the end the depressions of the whole run fill and spill
    (:mod:`.depressions`), the areas accumulate and the networks are cut into lines.
    """

    def __init__(self, min_area: float | None = None, hull: np.ndarray | None = None):
        self.min_area = check_min_area(min_area)
        self.hull = None if hull is None else np.asarray(hull, dtype=float).reshape(-1, 2)
        self.valleys = FlowNodes()
        self.ridges = FlowNodes()
        self._prev: LevelIndex | None = None        # the previous level's
        self._count = 0                             # levels added (a level's ordinal: the count before it)
        self._spacing = DiskColumn()                # per level: distances of its vertices to the level below
        self._interval = 1.0
        self._valley_base = -1      # global id of the last level's first valley contour vertex

    def add(self, level: LayerResult) -> None:
        """The next level up (results in ascending order)."""
        # (kept until the next level: its contours and triangulation, not its branches)
        index = LevelIndex(replace(level, kept=level.kept.__class__.empty(), pruned=level.pruned.__class__.empty()))
        lower = self._prev
        self._prev = index
        k = self._count                     # this level's ordinal, the lower's k - 1
        self._count += 1
        if lower is None:
            return
        self._interval = level.elevation - lower.level.elevation
        if self._valley_base < 0:           # the lowest level: its valleys end in its own band
            self._valley_base = self._band(self.valleys, lower, None, VALLEY, -1, levels=(k - 1, -1))
        # the contour segments of the band's two levels, which no step may cross (one grid for
        # the band's valleys and its ridges)
        a, b = index.contour, lower.contour
        grid = segment_grid(np.concatenate([a.seg_a, b.seg_a]), np.concatenate([a.seg_b, b.seg_b]))
        self._valley_base = self._band(self.valleys, index, lower, VALLEY, self._valley_base, grid, (k, k - 1))
        # ridges: the other level's contour vertices are the next band's own, the next ids
        self._band(self.ridges, lower, index, RIDGE, None, grid, (k - 1, k))

    @property
    def nodes(self) -> int:
        """The flow nodes gathered so far (valleys and ridges)."""
        return self.valleys.n + self.ridges.n

    def end_levels(self) -> None:
        """The last level is in: route the bands beyond it (its ridges; its valleys too when
        it is the only level) and free it. Then only the nodes on disk are left for the
        lines, and the builder can go to another process (:meth:`StructureProcess.taking
        <.process.StructureProcess.taking>`); :meth:`finish` calls it first. No level is
        added after it."""
        if self._prev is None:
            return
        top, k = self._prev, self._count - 1
        if self._valley_base < 0:
            self._band(self.valleys, top, None, VALLEY, -1, levels=(k, -1))
        self._band(self.ridges, top, None, RIDGE, -1, levels=(k, -1))
        self._prev = None                       # (the last level freed before the lines)
        for column in (self.valleys, self.ridges, self._spacing):
            column.flush()

    def close(self) -> None:
        """Remove the nodes' temporary files (a process the builder went to keeps its own)."""
        for column in (self.valleys, self.ridges, self._spacing):
            column.close()

    def finish(self, step=None, cancelled=None):
        """(valleys, ridges) as :class:`StructureLines`, and the min_area used.

        Parameters
        ----------
        step : called as ``step(fraction)`` with the share of this work done, each share
            once and rising (0 first, 1 last; each round of the spills' crossing tests, each
            network's lines)
        cancelled : polled at each of those points, and where the share has not moved; when
            it returns True, :class:`~..model.Cancelled` is raised
        """
        said = [-1.0]

        def report(fraction):
            if cancelled is not None and cancelled():
                raise Cancelled("cancelled")
            if step is not None and fraction > said[0]:
                said[0] = fraction
                step(fraction)
        report(0.0)
        self.end_levels()
        spacings = self._spacing.read(np.float64)
        spaced = len(spacings) > 0
        spacing = float(np.median(spacings)) if spaced else 0.0
        del spacings
        # (a single level, or levels without vertices facing another, has no spacing: by default
        # it has no lines)
        min_area = self.min_area if self.min_area is not None else \
            (MIN_AREA_SPACINGS * spacing) ** 2 if spaced else float("inf")
        # the valleys and the ridges a share each in proportion to their nodes, their parting a tenth
        share = 0.9 * self.valleys.n / max(self.valleys.n + self.ridges.n, 1)
        valleys = _lines(self.valleys, min_area, 1.0, self._border(spacing), spacing,
                         lambda f: report(share * f))[0]
        self.valleys = FlowNodes()                 # (its nodes freed before the ridges' are joined)
        # (the contour segments' ends taken from the ridges' nodes, the last read: both networks
        # hold every level's contour segments, in level order, so they are not held meanwhile)
        ridges, contour_a, contour_b = _lines(self.ridges, min_area, -1.0, self._border(spacing), spacing,
                                              lambda f: report(share + (0.9 - share) * f), ends=True)
        assert contour_a is not None and contour_b is not None
        outlets = valleys.coords[valleys.offsets[1:][valleys.to_line < 0] - 1, :2]
        tops = root_ends(ridges)
        valleys, ridges = separate(valleys, ridges)
        # the parts above a valley's gap flow on to the nearest valley below they reach, then
        # the parts below a ridge's gap to the nearest ridge above (the valleys' steps on
        # obstacles to them)
        valleys = flow_on(valleys, ridges, outlets, contour_a, contour_b, FLOW_ON_SPACINGS * spacing)
        ridges = ridges_flow_on(ridges, valleys, tops, contour_a, contour_b, FLOW_ON_SPACINGS * spacing)
        del contour_a, contour_b
        # orders over the lines as written (:func:`monotone_pieces`, :func:`separate`): a line
        # that begins at a pass or after a gap is a head there
        valleys = replace(valleys, order=strahler(valleys.to_line, len(valleys)))
        ridges = replace(ridges, order=strahler(ridges.to_line, len(ridges)))
        report(1.0)
        return valleys, ridges, min_area

    def _border(self, spacing: float):
        """A test of nodes near the data's border: ``near(xy, spacings)``, within that many
        contour spacings of the hull."""
        hull = self.hull

        def near(xy, spacings):
            h = hull
            if h is None or len(h) < 3:
                from scipy.spatial import ConvexHull, QhullError
                try:
                    h = xy[ConvexHull(xy).vertices]
                except (QhullError, ValueError):
                    return np.ones(len(xy), dtype=bool)
            if len(xy) == 0:
                return np.zeros(0, dtype=bool)
            return border_distance(xy, h) <= spacings * spacing
        return near

    def _band(self, graph: FlowNodes, own: LevelIndex, other: LevelIndex | None, landform: int,
              other_base: int | None, grid=None, levels=(-1, -1)) -> int:
        """Route the band between level ``own`` and level ``other`` (below for valleys, above
        for ridges; None: the lowest level's valleys or the highest level's ridges, which
        drain among their own nodes) and add its nodes to ``graph``: own's contour vertices
        and its band vertices drain into the band vertices and other's contour vertices, each
        to the steepest (heights negated for ridges: the terrain turned upside down).
        ``other_base``: the id of other's first contour vertex (None: the next ids after this
        band's nodes); ``levels``: the ordinals of own and other (-1: none). Returns the id of
        own's first contour vertex."""
        sign = 1.0 if landform == VALLEY else -1.0
        ucn = own.contour
        z_own = own.level.elevation
        if other is None:
            band = band_vertices(own, landform, None, self._interval)
            lcn_xy, lcn_h = np.zeros((0, 2)), np.zeros(0)
            grid = segment_grid(ucn.seg_a, ucn.seg_b, band.xy)
            gap = None
        else:
            lcn = other.contour
            band = band_vertices(own, landform, other)
            lcn_xy, lcn_h = lcn.xy, np.full(len(lcn), other.level.elevation)
            gap, nearest = other.near(ucn.xy)       # own contour to the other's
            if landform == VALLEY:
                self._spacing.append(gap[np.isfinite(gap)].astype(float, copy=False))
            gap = strip_width(own, other, band, landform, np.where(np.isfinite(gap), gap, 0.0), nearest)
        tgt_xy = np.concatenate([band.xy, lcn_xy])
        tgt_h = sign * np.concatenate([band.h, lcn_h])
        src_xy = np.concatenate([ucn.xy, band.xy])
        src_h = sign * np.concatenate([np.full(len(ucn), z_own), band.h])
        t, cand = steepest_lower(src_xy, src_h, tgt_xy, tgt_h, grid)
        n_own, nb = len(ucn), len(band)
        if gap is None:     # a level with none beyond: the strip up to the band vertex drained to
            tc = t[:n_own]
            gap = np.where(tc >= 0, np.hypot(*(ucn.xy - band.xy[np.maximum(tc, 0)]).T), 0.0) \
                if nb else np.zeros(n_own)
        base = graph.n
        if other_base is None:
            other_base = base + n_own + nb

        def global_of(i):
            return np.where(i < 0, -1, np.where(i < nb, base + n_own + i, other_base + (i - nb)))

        glob, gcand = global_of(t), global_of(cand)
        seg = np.column_stack([base + ucn.seg_i, base + ucn.seg_j]) if len(ucn.seg_i) else np.zeros((0, 2), np.int64)
        graph.add(ucn.xy, src_h[:n_own], ucn.strip * gap, glob[:n_own], True, gcand[:n_own], seg, levels)
        graph.add(band.xy, sign * band.h, None, glob[n_own:], False, gcand[n_own:], levels=levels)
        return base


def _lines(graph: FlowNodes, min_area: float, sign: float, border, spacing: float,
           report=None, ends: bool = False) -> tuple[StructureLines, np.ndarray | None, np.ndarray | None]:
    """The lines of a graph's network (heights ``sign`` · h) once its depressions spilled
    (nodes at the data's border and chains ending near it are outlets, as ``border`` says),
    without their parts on flats (:mod:`.plains`: farther than its reach in contour spacings
    ``spacing`` from every contour; valleys: those with nothing supported above them, ridges:
    long runs), their heights filled
    (valleys: every depression, to the pass it spills over; ridges: the dips that hold no
    contour vertex) and cut into pieces of one slope. ``report(fraction)``
    is called at each round of the spills' crossing tests (the rounds halve the share left:
    their number is not known before) and at the end. Returns the lines and (``ends``) the
    contour segments' two ends (s, 2) each, made last (else None, None)."""
    report = report or (lambda fraction: None)
    xy, h, area, target, contour, levels = graph.arrays()
    edge = border(xy, EDGE_SPACINGS)
    target = np.where(edge, -1, target)
    outlet = np.zeros(len(target), dtype=bool)
    sinks = np.flatnonzero(target < 0)
    outlet[sinks] = border(xy[sinks], OUTLET_SPACINGS)
    segments = graph.contour_segments()
    test = band_crossings(xy, levels, segments)
    if not ends:
        del segments                # (else held as node ids, the ends made from them last)
    rounds = [0]

    def crosses(a, b, test=test):
        report(0.8 * (1.0 - 0.5 ** rounds[0]))
        rounds[0] += 1
        return test(a, b)
    steepest = target
    # (the candidates read for the basins' pairs and freed for the spills' rounds, the lines'
    # peak, then read again for the heads)
    target = spill(target, h, lambda: graph.candidates(again=True), outlet, crosses)
    del levels, outlet, test, crosses           # (the crossing test's index with them)
    report(0.8)

    def candidates():
        cand = graph.candidates()
        cand[edge] = -1                      # (no area leaves the data and comes back)
        return cand
    # where lines begin: the area with the band vertices' flow split (:mod:`.heads`; the
    # candidates held only until its steps are found)
    head = head_area(xy, h, area, candidates, steepest, contour, target, min_area)
    graph.close()
    acc = accumulate(target, area)
    del area, steepest
    # on flats, where the contours show nothing, no valley begins and no ridge runs far
    # (SPEC §18, :mod:`.plains`)
    if sign > 0:
        head = off_flats(target, head, min_area, xy, contour, spacing)
    lines = network_lines(target, head, min_area)
    if sign < 0:
        cut = across_flats(lines, target, xy, contour, spacing)
        if cut is not target:
            lines = network_lines(cut, head, min_area)
        del cut
    z = sign * filled_heights(target, h, keep=None if sign > 0 else contour)
    # the area a line carries: the single-direction accumulation, or where it is smaller (near
    # a head) the split area by which the line began, so that no line reports less than
    # ``min_area``; both grow downstream, so their larger does too
    out = monotone_pieces(lines, xy, z, contour, np.maximum(acc, head), falling=sign > 0)
    del lines, z, acc, head, target
    contour_a, contour_b = (xy[segments[:, 0]], xy[segments[:, 1]]) if ends else (None, None)
    report(1.0)
    return out, contour_a, contour_b


def monotone_pieces(lines: Lines, xy: np.ndarray, z: np.ndarray, contour: np.ndarray, acc: np.ndarray,
                    falling: bool) -> StructureLines:
    """Lines of a flow network as features whose Z runs one way (SPEC §18).

    Where a chain spills out of a closed depression it climbs from the depression's bottom to
    its pass and falls beyond it. Each line is cut where its height turns (at the bottom and
    at the pass), and a piece that runs against the slope (rising along a valley, falling
    along a ridge) is turned round: it then runs down into the depression (a valley ending in
    a pit) or up to the summit (a ridge ending at a hilltop). So every feature's Z is
    monotone, and each crosses a level at most once. ``to_line`` of a piece is the piece the
    flow enters next (:func:`~.network.next_piece`: a valley's from its lower end; a ridge's
    from its upper end, or from its lower end where it is turned round), -1 where the flow
    ends (an outlet, a pit or a summit that does not spill); pieces keep their line's
    Strahler order; ``area`` is the contributing area at the piece's last step downstream in
    the flow (that of the node above its end there: the tributaries meeting there are not its
    own; a turned piece's is at its lower end, where the flow leaves it). Heights filled to
    the passes (:func:`~.network.filled_heights`) leave nothing to turn: the line is one piece.
    """
    nodes, off = lines.nodes, lines.offsets
    n_lines = len(lines)
    if n_lines == 0:
        z0 = np.zeros(0, dtype=np.int64)
        return StructureLines(np.zeros((0, 3)), np.zeros(1, dtype=np.int64), z0, z0, np.zeros(0),
                              np.zeros(0, dtype=bool))
    line = np.repeat(np.arange(n_lines), np.diff(off))
    zz = z[nodes]
    # the slope of each step within a line: with the flow (+1), against it (-1), flat (0)
    dz = np.diff(zz)
    step_ok = np.sign(-dz if falling else dz).astype(np.int64)
    step_ok[off[1:-1] - 1] = 0                       # (no step from one line to the next)
    inner = np.ones(len(dz), dtype=bool)
    inner[off[1:-1] - 1] = False
    # flat steps take the way of the sloped step before them in their line, or else of the
    # one after them; a line flat all along runs with the flow
    k = np.arange(len(dz))
    sloped = (step_ok != 0) & inner
    k_line = line[:-1]
    before = np.maximum.accumulate(np.where(sloped, k, -1))
    after = np.minimum.accumulate(np.where(sloped, k, len(dz))[::-1])[::-1]
    way = np.where(before >= off[k_line], step_ok[np.maximum(before, 0)],
                   np.where(after <= off[k_line + 1] - 2, step_ok[np.minimum(after, len(dz) - 1)], 1))
    way[~inner] = 0
    # pieces: runs of steps of one way within a line
    step_line = line[:-1]
    new_piece = np.ones(len(dz), dtype=bool)
    new_piece[1:] = (way[1:] != way[:-1]) | (step_line[1:] != step_line[:-1])
    new_piece &= inner
    piece_of_step = np.cumsum(new_piece) - 1
    steps = np.flatnonzero(inner)
    pstep = piece_of_step[steps]
    n_parts = int(pstep.max()) + 1 if len(steps) else 0
    n_steps = np.bincount(pstep, minlength=n_parts)
    first = np.full(n_parts, len(dz), dtype=np.int64)
    np.minimum.at(first, pstep, steps)
    p_line = step_line[first]
    p_way = way[first]
    # vertices of each piece: its steps' first vertices and the last step's end
    p_off = np.concatenate([[0], np.cumsum(n_steps + 1)]).astype(np.int64)
    # (made piece by piece in one run: a matrix of every piece by the longest one's length
    # took hundreds of MB where a long valley met many short pieces)
    pos_in = np.arange(int(p_off[-1])) - np.repeat(p_off[:-1], n_steps + 1)
    vidx = np.repeat(first, n_steps + 1) + pos_in     # positions in ``nodes``, flow order
    # turn the pieces that run against the slope
    turn = p_way < 0
    flip = np.repeat(turn, n_steps + 1)
    src = np.repeat(p_off[:-1], n_steps + 1) + np.where(flip, np.repeat(n_steps, n_steps + 1) - pos_in, pos_in)
    vidx = vidx[src]
    pn = nodes[vidx]
    coords = np.column_stack([xy[pn], z[pn]])
    to_piece = next_piece(p_line, lines.to_line)
    above_end = nodes[first + n_steps - 1]            # each piece's last node but its end, in the flow
    return StructureLines(coords, p_off, to_piece, lines.order[p_line], acc[above_end], contour[pn])
