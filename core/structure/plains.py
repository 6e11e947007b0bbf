"""Structure lines on flats, where the contours give them no support (SPEC §18).

The contours say where the ground bends into a valley or a spur; on a plain far from every
contour they say only that the ground lies within one interval of the nearest level. A line
drawn there follows the shape of the plain's edge (the medial axis of a wide band, the strips
of the contours around it), not the ground: a guess. A node of a network is *supported* when
it lies within :data:`FLAT_SPACINGS` contour spacings of a contour vertex.

- **Valleys** carry water, and water crosses a plain: a valley that comes down from the hills
  carries its drainage over the floodplain to its outlet, and a valley system that is one
  system on the ground stays one network. So a valley node stays when it, or a network node
  upstream of it, is supported (:func:`off_flats`): what goes is exactly the network's parts
  on a flat with nothing supported above them. Lines that begin on a flat are cut back to
  where they first come near a contour, and systems that lie wholly on a flat (first-order
  valleys over a floodplain) go whole; nothing below a supported node goes, so no network is
  broken in two and no outlet is lost.
- **Ridges** carry nothing: a divide exists where the ground falls away to both sides, and on
  a flat the contours show no fall. A ridge stops where it leaves the contours' support for
  longer than :data:`CROSSING_SPACINGS` spacings, twice the side of the square whose area
  begins a line (:func:`across_flats`): a ridge from a hill's foot over a plain to the next
  hill or to a spur beyond it is cut there, a ridge that keeps near the contours, or leaves
  them only for a short way (along a broad crest, over a terrace), stays whole.

The lines, their ``to_line``, Strahler orders and ``area`` are then made from the network
that stays (:func:`~.network.network_lines`), as before. The reach and the lengths are
measured: docs/structure-lines.md, "Lines on flats".
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .network import Lines, accumulate

#: a node farther than this many contour spacings from every contour vertex is on a flat: a
#: line there is a guess (docs/structure-lines.md, "Lines on flats")
FLAT_SPACINGS = 3.0
#: a ridge is cut where it runs on a flat for at least this many contour spacings (twice the
#: side of the square of the default ``min_area``, :data:`~.builder.MIN_AREA_SPACINGS`: at
#: once the side, dense contours' ridges were cut into pieces over flats a few cells of a
#: DEM long; docs/structure-lines.md, "Ridges over short flats stay whole")
CROSSING_SPACINGS = 16.0


def supported(xy: np.ndarray, contour_xy: np.ndarray, spacing: float,
              spacings: float = FLAT_SPACINGS) -> np.ndarray:
    """(n,) bool: the points ``xy`` within ``spacings`` · ``spacing`` of a point of
    ``contour_xy`` (the contour vertices). Without contour vertices, or with no spacing (a
    single level), every point is supported.

    Parameters
    ----------
    xy : (n, 2) float, the nodes asked about
    contour_xy : (m, 2) float, the contour vertices of every level
    spacing : float, the contour spacing (ground units)
    spacings : float, the reach of a contour in spacings
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    contour_xy = np.asarray(contour_xy, dtype=float).reshape(-1, 2)
    reach = float(spacings) * float(spacing)
    if len(xy) == 0 or len(contour_xy) == 0 or not (np.isfinite(reach) and reach > 0):
        return np.ones(len(xy), dtype=bool)
    # (the query's bound is strict: one step beyond it keeps a point at the reach exactly)
    dist, _ = cKDTree(contour_xy).query(xy, k=1, distance_upper_bound=np.nextafter(reach, np.inf))
    return dist <= reach


def off_flats(target: np.ndarray, head: np.ndarray, min_area: float, xy: np.ndarray,
              contour: np.ndarray, spacing: float, spacings: float = FLAT_SPACINGS) -> np.ndarray:
    """``head`` with the network nodes that lie on a flat below no supported node set to 0
    (the valleys' rule, module docstring).

    Parameters
    ----------
    target : (n,) int, each node's downstream node (-1: none), the forest after the spills
    head : (n,) float, the area by which a node is in the network (it is when ``head`` ≥
        ``min_area``: :func:`~.heads.head_area`, which never falls downstream)
    min_area : float
    xy : (n, 2) float, the nodes; contour : (n,) bool, the contour vertices among them
    spacing : float, the contour spacing; spacings : float, a contour's reach in spacings

    Returns
    -------
    (n,) float: ``head`` where a node stays or was not in the network, 0 where it goes. A node
    stays when it or a network node upstream of it lies within ``spacings`` · ``spacing`` of
    a contour vertex (:func:`supported`). The nodes that go are closed upstream (every node
    above one that goes goes too), so :func:`~.network.network_lines` on the result begins
    lines at the first supported node and keeps every path from a supported node to its
    outlet.

    Notes
    -----
    One nearest-neighbour query per network node and one accumulation down the forest:
    O(n log m) for m contour vertices.
    """
    target = np.asarray(target)
    head = np.asarray(head, dtype=float)
    net = np.flatnonzero(head >= min_area)
    if len(net) == 0:
        return head
    contour = np.asarray(contour, dtype=bool)
    ok = supported(np.asarray(xy)[net], np.asarray(xy)[contour], spacing, spacings)
    if ok.all():
        return head
    seed = np.zeros(len(head))
    seed[net[ok]] = 1.0
    # a node outside the network passes nothing on: only network nodes upstream count
    upstream = accumulate(np.where(head >= min_area, target, -1), seed, op=np.maximum)
    out = head.copy()
    out[net[upstream[net] <= 0]] = 0.0
    return out


def across_flats(lines: Lines, target: np.ndarray, xy: np.ndarray, contour: np.ndarray, spacing: float,
                 spacings: float = FLAT_SPACINGS, crossing: float = CROSSING_SPACINGS) -> np.ndarray:
    """``target`` without the steps of the lines' long runs over flats (the ridges' rule,
    module docstring): -1 at the first node of every step of such a run.

    Parameters
    ----------
    lines : :class:`~.network.Lines` of the network (each line's nodes in the flow's order)
    target : (n,) int, the forest the lines were made from
    xy : (n, 2) float, the nodes; contour : (n,) bool, the contour vertices among them
    spacing : float, the contour spacing; spacings : float, a contour's reach in spacings
    crossing : float, the length in spacings from which a run is cut

    Returns
    -------
    (n,) int: ``target``, or a copy with -1 at the source of each step that joins two
    unsupported nodes (:func:`supported`) in a run of such steps along one line at least
    ``crossing`` · ``spacing`` long (but a line's first step where other lines flow into it).
    :func:`~.network.network_lines` on it ends the line above the run at the run's first node
    and begins the line below at its last; the run's inner nodes (a line's, with no other way
    in) leave the network.

    Notes
    -----
    Whole-array over the lines' nodes: runs by a cumulative sum, their lengths by a bincount.
    """
    target = np.asarray(target)
    nodes, off = lines.nodes, lines.offsets
    if len(nodes) < 2:
        return target
    contour = np.asarray(contour, dtype=bool)
    ok = supported(np.asarray(xy)[nodes], np.asarray(xy)[contour], spacing, spacings)
    inner = np.ones(len(nodes) - 1, dtype=bool)
    inner[off[1:-1] - 1] = False                    # (no step from one line to the next)
    flat = inner & ~ok[:-1] & ~ok[1:]
    if not flat.any():
        return target
    p = np.asarray(xy)[nodes]
    step = np.hypot(*(p[1:] - p[:-1]).T)
    first = flat & ~np.concatenate([[False], flat[:-1]])
    run = np.cumsum(first) - 1
    length = np.bincount(run[flat], weights=step[flat])
    cut = np.zeros(len(flat), dtype=bool)
    cut[flat] = length[run[flat]] >= float(crossing) * float(spacing)
    # a line that begins at a confluence keeps its first step: cut there, the lines meeting
    # at the confluence would all end at one point with nowhere to flow, a point that joins
    # them though no ``to_line`` does
    to = np.asarray(lines.to_line)
    joined = np.bincount(to[to >= 0], minlength=len(to)) > 0
    cut[off[:-1][joined & (off[1:] - off[:-1] >= 2)]] = False
    if not cut.any():
        return target
    out = target.copy()
    out[nodes[:-1][cut]] = -1
    return out
