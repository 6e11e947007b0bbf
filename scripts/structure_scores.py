"""Measures of a structure-line network against a truth network (SPEC §18).

The geometry half of ``scripts/bench_structure.py``, kept free of GRASS, rasters and files so
that it can be tested on hand-checked cases and called quickly on a candidate network:

- :func:`contour_spacing`: the contour spacing that sets the benchmark's threshold area and buffer;
- :func:`score`: precision, recall and F1 of a network against the truth within a buffer;
- :func:`components`: the connected components of a network;
- :func:`crossings`, :func:`v_ness` and :func:`no_valley`: where a truth line runs down a plain
  slope, with no valley (or, for ridges, no spur) in the contours it crosses;
- :func:`straight_runs`: where a truth line runs straight along one direction, as a grid
  router's line runs down a plane.

All lengths and distances are planar, in the ground units of the data. Networks are arrays of
shapely geometries (LineString, MultiLineString or collections of them); points and empty parts
are ignored.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

_LINESTRING, _LINEARRING = 1, 2
_MULTI_OR_COLLECTION = (4, 5, 6, 7)


def explode_lines(geoms) -> np.ndarray:
    """The LineStrings of ``geoms`` (multi-parts and collections taken apart, rings as lines,
    points and empty or zero-length parts dropped)."""
    parts = np.asarray(geoms, dtype=object).ravel()
    parts = parts[~shapely.is_missing(parts)] if len(parts) else parts
    while len(parts) and np.isin(shapely.get_type_id(parts), _MULTI_OR_COLLECTION).any():
        parts = shapely.get_parts(parts)
    if not len(parts):
        return np.empty(0, dtype=object)
    kind = shapely.get_type_id(parts)
    rings = kind == _LINEARRING
    if rings.any():
        parts[rings] = shapely.linestrings(shapely.get_coordinates(parts[rings]),
                                           indices=np.repeat(np.arange(rings.sum()),
                                                             shapely.get_num_coordinates(parts[rings])))
        kind = shapely.get_type_id(parts)
    parts = parts[kind == _LINESTRING]
    return parts[shapely.length(parts) > 0]


def segments(lines):
    """The straight segments of LineStrings: start points ``(n, 2)``, end points ``(n, 2)`` and
    the index of the line each belongs to."""
    lines = np.asarray(lines, dtype=object)
    if not len(lines):
        return np.empty((0, 2)), np.empty((0, 2)), np.empty(0, dtype=np.int64)
    xy, idx = shapely.get_coordinates(lines, return_index=True)
    same = idx[1:] == idx[:-1]
    return xy[:-1][same], xy[1:][same], idx[:-1][same]


def segment_tree(lines):
    """A spatial index over the two-point segments of ``lines`` (long lines have large boxes;
    their segments do not)."""
    a, b, _ = segments(lines)
    return shapely.STRtree(shapely.linestrings(np.stack([a, b], axis=1))) if len(a) else None


@dataclass(frozen=True)
class Samples:
    """A network cut into short pieces: the midpoint of each piece, its length, the line
    (an index into :func:`explode_lines` of the network) it lies on and the distance of the
    midpoint along that line."""

    xy: np.ndarray
    length: np.ndarray
    line: np.ndarray
    along: np.ndarray


def line_samples(lines, step: float) -> Samples:
    """Cut LineStrings into pieces no longer than ``step``; each segment into equal pieces."""
    a, b, line = segments(lines)
    seg_len = np.hypot(*(b - a).T)
    n = np.maximum(1, np.ceil(seg_len / step)).astype(np.int64)
    seg = np.repeat(np.arange(len(a)), n)
    k = np.arange(len(seg)) - np.repeat(np.cumsum(n) - n, n)
    t = (k + 0.5) / n[seg]
    xy = a[seg] + t[:, None] * (b - a)[seg]
    seg_start = np.cumsum(seg_len) - seg_len
    first = np.zeros(len(lines) if len(a) else 0, dtype=np.int64)
    if len(a):
        uniq, at = np.unique(line, return_index=True)
        first[uniq] = at
    along = seg_start[seg] - seg_start[first[line[seg]]] + t * seg_len[seg]
    return Samples(xy=xy, length=seg_len[seg] / n[seg], line=line[seg], along=along)


def near(xy, lines, distance: float) -> np.ndarray:
    """For each point, is it within ``distance`` of any of ``lines``?"""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    hit = np.zeros(len(xy), dtype=bool)
    tree = segment_tree(explode_lines(lines))
    if tree is None or not len(xy):
        return hit
    idx = tree.query_nearest(shapely.points(xy), max_distance=distance, all_matches=False)
    hit[idx[0]] = True
    return hit


@dataclass(frozen=True)
class Score:
    """Precision (share of the method's length within the buffer of the truth), recall (share
    of the truth's length within the buffer of the method) and their harmonic mean F1; NaN
    precision for an empty method."""

    precision: float
    recall: float
    f1: float
    method_length: float
    truth_length: float


def f1_of(precision: float, recall: float) -> float:
    """The harmonic mean of precision and recall (0 where either is 0 or undefined)."""
    if not (precision > 0 and recall > 0):
        return 0.0
    return 2 * precision * recall / (precision + recall)


def score(method, truth, buffer: float, step: float | None = None) -> Score:
    """Precision, recall and F1 of the network ``method`` against ``truth`` within ``buffer``.

    Both networks are cut into pieces of at most ``step`` (default: an eighth of the buffer);
    a piece counts as within the buffer when its midpoint is, so the shares are exact to half
    a piece at each place where a line enters or leaves the other network's buffer.
    """
    step = buffer / 8 if step is None else step
    method, truth = explode_lines(method), explode_lines(truth)
    ms, ts = line_samples(method, step), line_samples(truth, step)
    m_len, t_len = float(ms.length.sum()), float(ts.length.sum())
    precision = float(ms.length[near(ms.xy, truth, buffer)].sum()) / m_len if m_len > 0 else float("nan")
    recall = float(ts.length[near(ts.xy, method, buffer)].sum()) / t_len if t_len > 0 else float("nan")
    return Score(precision, recall, f1_of(precision, recall), m_len, t_len)


@dataclass(frozen=True)
class Components:
    """Connected components of a network: their number, the share of the network's length the
    largest holds, and the component of each line (of :func:`explode_lines`)."""

    count: int
    largest_share: float
    label: np.ndarray


def components(lines, tolerance: float) -> Components:
    """Lines joined where they come within ``tolerance`` of each other (they touch, meet at
    their ends or cross), and the connected components of that graph."""
    lines = explode_lines(lines)
    if not len(lines):
        return Components(0, float("nan"), np.empty(0, dtype=np.int64))
    i, j = shapely.STRtree(lines).query(lines, predicate="dwithin", distance=tolerance)
    graph = coo_matrix((np.ones(len(i)), (i, j)), shape=(len(lines), len(lines)))
    count, label = connected_components(graph, directed=False)
    length = np.bincount(label, weights=shapely.length(lines))
    return Components(int(count), float(length.max() / length.sum()), label)


def contour_spacing(lines, elevation) -> float:
    """The contour spacing: the median, over the vertices of every level but the highest, of
    the distance from the vertex to the nearest line of the next higher level.

    A closed ring's closing vertex (a repeat of its first) is not counted. Levels are the
    distinct values of ``elevation`` (one per line); the next higher level is the next distinct
    value, whatever the gap. Vertices whose next level lies only on another hill count with
    their (large) distance: the median is robust to them.
    """
    lines = np.asarray(lines, dtype=object)
    elevation = np.asarray(elevation, dtype=float)
    levels = np.unique(elevation)
    found = []
    for lo, hi in zip(levels[:-1], levels[1:]):   # one pass per level
        tree = segment_tree(lines[elevation == hi])
        below = lines[elevation == lo]
        xy, idx = shapely.get_coordinates(below, return_index=True)
        last = np.r_[idx[1:] != idx[:-1], True]
        keep = ~(last & shapely.is_closed(below)[idx])
        if tree is None or not keep.any():
            continue
        _, dist = tree.query_nearest(shapely.points(xy[keep]), return_distance=True, all_matches=False)
        found.append(dist)
    if not found:
        raise ValueError("contour spacing: fewer than two levels")
    return float(np.median(np.concatenate(found)))


@dataclass(frozen=True)
class Crossings:
    """Where network lines cross contour lines: the point, the network line (of
    :func:`explode_lines`) and the distance along it, the contour line and the distance along
    that contour."""

    xy: np.ndarray
    line: np.ndarray
    along: np.ndarray
    contour: np.ndarray
    at: np.ndarray


def chunks(lines, size: int = 32):
    """LineStrings cut into pieces of at most ``size`` segments (consecutive pieces share a
    vertex): the pieces, the index of the line each comes from and the distance along that
    line at which each begins. Spatial queries on pieces do not pay for a long line's box."""
    lines = np.asarray(lines, dtype=object)
    a, b, line = segments(lines)
    if not len(a):
        return np.empty(0, dtype=object), np.empty(0, dtype=np.int64), np.empty(0)
    seg_len = np.hypot(*(b - a).T)
    first = np.r_[True, line[1:] != line[:-1]]
    rank = np.arange(len(a)) - np.maximum.accumulate(np.where(first, np.arange(len(a)), 0))
    piece = np.cumsum(first | (rank % size == 0)) - 1
    # each piece: its segments' start points and the end point of its last segment
    last = np.r_[piece[1:] != piece[:-1], True]
    xy = np.concatenate([a, b[last]])
    owner = np.concatenate([piece, piece[last]])
    order = np.argsort(np.concatenate([np.arange(len(a)) * 2, np.flatnonzero(last) * 2 + 1]), kind="stable")
    pieces = shapely.linestrings(xy[order], indices=owner[order])
    start = np.cumsum(seg_len) - seg_len
    line_start = start[np.flatnonzero(first)][np.cumsum(first) - 1]
    head = np.flatnonzero(np.r_[True, piece[1:] != piece[:-1]])
    return pieces, line[head], (start - line_start)[head]


def crossings(lines, contours) -> Crossings:
    """Every point where one of ``lines`` (LineStrings) crosses one of ``contours``
    (LineStrings); stretches where a line runs along a contour are left out."""
    lp, l_of, l_off = chunks(lines)
    cp, c_of, c_off = chunks(contours)
    none = np.empty(0, dtype=np.int64)
    empty = Crossings(np.empty((0, 2)), none, np.empty(0), none, np.empty(0))
    if not len(lp) or not len(cp):
        return empty
    li, ci = shapely.STRtree(cp).query(lp, predicate="intersects")
    if not len(li):
        return empty
    parts, k = shapely.get_parts(shapely.intersection(lp[li], cp[ci]), return_index=True)
    point = shapely.get_type_id(parts) == 0
    parts, li, ci = parts[point], li[k[point]], ci[k[point]]
    along = l_off[li] + shapely.line_locate_point(lp[li], parts)
    at = c_off[ci] + shapely.line_locate_point(cp[ci], parts)
    # a crossing at a vertex two pieces share is found twice
    key = np.stack([l_of[li], c_of[ci], np.round(along, 6), np.round(at, 6)], axis=1)
    _, keep = np.unique(key, axis=0, return_index=True)
    keep.sort()
    return Crossings(xy=shapely.get_coordinates(parts[keep]), line=l_of[li][keep], along=along[keep],
                     contour=c_of[ci][keep], at=at[keep])


def v_ness(contours, cross: Crossings, arm: float, height) -> np.ndarray:
    """How far each contour bends into a V at a crossing, pointing uphill.

    The contour is followed ``arm`` along its length to both sides of the crossing point p
    (around the ring where it is closed), to points a and b; the V-ness is the distance from p
    to the chord's midpoint (a + b) / 2 over ``arm``, signed positive where the terrain rises
    from p in the direction away from the chord, i.e. the V points uphill, as a contour does
    where it crosses a valley. ``height(xy)`` gives the terrain's height at points. A straight
    contour has 0; a V of half-opening angle θ has cos θ (a right-angled V 0.71). NaN where the
    contour ends within half an arm of p.
    """
    c = np.asarray(contours, dtype=object)[cross.contour]
    total, closed = shapely.length(c), shapely.is_closed(c)
    lo, hi = cross.at - arm, cross.at + arm
    lo = np.where(closed, np.mod(lo, total), np.maximum(lo, 0.0))
    hi = np.where(closed, np.mod(hi, total), np.minimum(hi, total))
    short = ~closed & (np.minimum(cross.at - lo, hi - cross.at) < arm / 2)
    a = shapely.get_coordinates(shapely.line_interpolate_point(c, lo))
    b = shapely.get_coordinates(shapely.line_interpolate_point(c, hi))
    d = cross.xy - (a + b) / 2
    dist = np.hypot(*d.T)
    unit = d / np.where(dist > 0, dist, 1.0)[:, None]
    step = arm / 4
    rise = np.asarray(height(cross.xy + step * unit)) - np.asarray(height(cross.xy - step * unit))
    v = np.sign(rise) * dist / arm
    v[short | ~np.isfinite(rise)] = np.nan
    return v


def straight_steps(lines, min_length: float):
    """The steps of ``lines`` (start points, end points) and which of them belong to a run of
    consecutive steps of one direction (to 1/1000 of the unit vector) at least ``min_length``
    long (``straight_runs``)."""
    a, b, line = segments(explode_lines(lines))
    if len(a) == 0:
        return a, b, np.zeros(0, dtype=bool)
    d = b - a
    length = np.hypot(*d.T)
    unit = np.round(1000 * d / np.where(length > 0, length, 1.0)[:, None]).astype(np.int64)
    # a run goes on while the next step is of the same line and keeps the direction
    goes_on = (line[1:] == line[:-1]) & np.all(unit[1:] == unit[:-1], axis=1)
    run = np.cumsum(np.concatenate([[True], ~goes_on])) - 1
    return a, b, np.bincount(run, weights=length)[run] >= min_length


def straight_runs(lines, xy, min_length: float) -> np.ndarray:
    """Which points ``xy`` lie on a straight run of ``lines``: the nearest step of the lines
    to each point (a step: two consecutive vertices) belongs to a run of consecutive steps of
    one direction (to 1/1000 of the unit vector) at least ``min_length`` long. A grid router's
    line runs straight that way down a plane, along one of its eight directions, where a
    valley of the ground would make it turn from cell to cell."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    a, b, straight = straight_steps(lines, min_length)
    if len(a) == 0 or len(xy) == 0:
        return np.zeros(len(xy), dtype=bool)
    tree = shapely.STRtree(shapely.linestrings(np.stack([a, b], axis=1)))
    nearest = tree.query_nearest(shapely.points(xy), all_matches=False)
    out = np.zeros(len(xy), dtype=bool)
    out[nearest[0]] = straight[nearest[1]]
    return out


def no_valley(xy, cross: Crossings, flat: np.ndarray, far: float) -> np.ndarray:
    """Which points of a network lie where the contours show no valley: the two contour
    crossings of the network nearest to the point (in plan) are both ``flat`` (one flag per
    crossing: no V there), or the nearest crossing is farther than ``far`` (no contour near)."""
    from scipy.spatial import cKDTree
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    if not len(cross.xy):
        return np.ones(len(xy), dtype=bool)
    k = min(2, len(cross.xy))
    dist, idx = cKDTree(cross.xy).query(xy, k=k)
    dist, idx = dist.reshape(len(xy), k), idx.reshape(len(xy), k)
    return np.asarray(flat, dtype=bool)[idx].all(axis=1) | (dist[:, 0] > far)
