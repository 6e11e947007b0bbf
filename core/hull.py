"""Convex hulls: the hull's vertices (qhull's, or a streaming source's candidates' stable hull) and
the point-in-convex-polygon test. Whole arrays; no Python loop over points.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError


def in_convex_polygon(xy: np.ndarray, hull: np.ndarray) -> np.ndarray:
    """Inside (or on) a convex polygon given counter-clockwise, by a binary search of the wedge
    around an interior point: O(k log h). (k,) bool."""
    inside = np.zeros(len(xy), dtype=bool)
    if len(xy) == 0 or len(hull) < 3:
        return inside
    c = hull.mean(axis=0)
    ang = np.arctan2(hull[:, 1] - c[1], hull[:, 0] - c[0])
    start = int(np.argmin(ang))
    hull = np.roll(hull, -start, axis=0)
    ang = np.roll(ang, -start)
    theta = np.arctan2(xy[:, 1] - c[1], xy[:, 0] - c[0])
    j = (np.searchsorted(ang, theta, side="right") - 1) % len(hull)
    a, b = hull[j], hull[(j + 1) % len(hull)]
    ab, ap = b - a, xy - a
    cross = ab[:, 0] * ap[:, 1] - ab[:, 1] * ap[:, 0]
    scale = np.hypot(*ab.T) * (np.abs(ap).max(axis=1) + np.abs(ab).max(axis=1))
    return cross >= -1e-12 * scale


#: sine of the turn below which a convex-hull vertex counts as on the line of its neighbours
HULL_TURN = 1e-7


def hull_vertices(xy: np.ndarray) -> np.ndarray:
    """Indices of the convex hull's vertices of (n, 2) points, counter-clockwise (qhull's: a
    vertex all but on the line of its neighbours may be kept or not); the first index of each
    distinct point, ascending, when the points span no area (fewer than three, or collinear)."""
    if len(xy) >= 3:
        try:
            return ConvexHull(xy).vertices
        except (QhullError, ValueError):
            pass
    _, first = np.unique(xy, axis=0, return_index=True)
    return np.sort(first)


def convex_hull(xy: np.ndarray) -> np.ndarray:
    """The convex hull's vertices, counter-clockwise from the lowest (x, then y): the same
    array whichever superset of the hull's vertices ``xy`` is (a streaming source has only
    candidates): :func:`hull_vertices` without the vertices turning by less than
    :data:`HULL_TURN`.

    Parameters
    ----------
    xy : (n, 2) float array

    Returns
    -------
    (h, 2) float array; the distinct points when they span no area (fewer than three, or
    collinear)
    """
    try:
        hull = xy[ConvexHull(xy).vertices]
    except (QhullError, ValueError):
        return np.unique(xy, axis=0)
    # qhull keeps or drops vertices all but on a line through their neighbours depending on
    # the other points: such vertices (turning by less than HULL_TURN) are dropped, so that
    # the hull of all samples and that of a superset of its vertices agree
    while len(hull) > 3:
        a, c = np.roll(hull, 1, axis=0), np.roll(hull, -1, axis=0)
        u, v = hull - a, c - hull
        turn = (u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]) / np.maximum(np.hypot(*u.T) * np.hypot(*v.T), 1e-300)
        k = int(np.argmin(turn))
        if turn[k] > HULL_TURN:
            break
        hull = np.delete(hull, k, axis=0)
    first = int(np.lexsort((hull[:, 1], hull[:, 0]))[0])
    return np.roll(hull, -first, axis=0)
