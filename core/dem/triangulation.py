"""The Delaunay triangulation of many points, made in strips (SPEC §16's TINs).

qhull's time a point grows with the points it triangulates at once (docs/performance.md has
the timings), and its working memory with them. :func:`delaunay` triangulates vertical strips of points apart, keeps
each strip's triangles whose circumcircle holds no point of another strip (they are triangles
of the Delaunay triangulation of all the points), and triangulates the rest again: the corners
of the other triangles and the strips' hull vertices, whose Delaunay triangles fill the seams
between the kept ones.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import Delaunay, QhullError, cKDTree

from ..geometry import circumcentres, cross2, edge_keys, walk_triangles
from ..hull import hull_vertices

#: a strip holds about this many points; fewer than two strips' worth are triangulated at once
STRIP_POINTS = 20_000
#: a point closer to a triangle's circumcentre than this share above its circumradius (squared)
#: counts as inside its circumcircle: co-circular points send the triangle to the seams
INCIRCLE_SLACK = 1e-7


@dataclass(frozen=True)
class Triangulation:
    """A triangulation as :class:`~.tin.Tin` walks it: ``points`` (n, 2), ``simplices`` (t, 3)
    and ``neighbors`` (t, 3), the triangle opposite each corner (-1 at the hull), as qhull gives
    them."""

    points: np.ndarray
    simplices: np.ndarray
    neighbors: np.ndarray


def delaunay(xy: np.ndarray, strip: int = STRIP_POINTS):
    """The Delaunay triangulation of (n, 2) distinct points: qhull's ``Delaunay`` for up to
    two strips' worth, else a :class:`Triangulation` made in strips of about ``strip`` points
    (the module's notes). Where several points are co-circular the triangulation is not unique
    and the two may choose different diagonals.

    The strips' result is checked (every edge between at most two triangles, the hull's area
    covered, as many triangles as a triangulation of all the points has); where the check
    fails, qhull triangulates all the points at once.

    Raises
    ------
    QhullError when the points span no triangle.
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    if len(xy) < 2 * strip:
        return Delaunay(xy)
    try:
        made = _in_strips(xy, strip)
    except QhullError:
        made = None
    return Delaunay(xy) if made is None else made


def _in_strips(xy: np.ndarray, strip: int) -> Triangulation | None:
    order = np.argsort(xy[:, 0], kind="stable")
    parts = np.array_split(order, int(np.ceil(len(xy) / strip)))
    tree = cKDTree(xy)
    tris, nbs, goods, seam, count = [], [], [], [], 0
    for idx in parts:
        d = Delaunay(xy[idx])
        s = idx[d.simplices]
        lo, hi = xy[idx[0], 0], xy[idx[-1], 0]
        centre, radius = circumcentres(xy, s)
        reach = radius * (1.0 + INCIRCLE_SLACK)
        # only a circumcircle that reaches the strip's x-range's ends can hold another strip's point
        near_end = (radius <= 0) | (centre[:, 0] - reach <= lo) | (centre[:, 0] + reach >= hi)
        good = ~near_end
        ask = np.flatnonzero(near_end & (radius > 0))
        if len(ask):
            # no fourth point within reach (the corners are three): the k-d tree's four nearest,
            # whose cost does not grow with the circle as a count of the points in it does
            good[ask] = tree.query(centre[ask], k=4)[0][:, 3] > reach[ask]
        tris.append(s)
        nbs.append(np.where(d.neighbors >= 0, d.neighbors + count, -1))
        goods.append(good)
        seam += [s[~good].ravel(), idx[d.convex_hull.ravel()]]
        count += len(s)
    tri, nb, good = np.concatenate(tris), np.concatenate(nbs), np.concatenate(goods)
    del tris, nbs, goods
    corners = np.unique(np.concatenate(seam))
    fill = corners[Delaunay(xy[corners]).simplices]
    # a seam triangle whose centroid lies in a kept triangle is one of the kept ones' place: walk
    # there in the strip of its first corner (a kept triangle's corners are all of its strip)
    star = np.empty(len(xy), dtype=np.int64)
    star[tri.ravel()] = np.repeat(np.arange(len(tri)), 3)
    at, lam = walk_triangles(xy, tri, nb, xy[fill].mean(axis=1), star[fill[:, 0]])
    taken = (lam.min(axis=1) > -1e-9) & good[at]
    kept = [tri[good]]
    simplices = np.concatenate(kept + [fill[~taken]]).astype(np.int64)
    del tri, nb, kept
    neighbors = _neighbors(simplices, len(xy))
    if neighbors is None:
        return None
    hull = xy[hull_vertices(xy)]
    want = abs(_area(hull, np.column_stack([np.zeros(len(hull) - 2, dtype=np.int64),
                                            np.arange(1, len(hull) - 1), np.arange(2, len(hull))])).sum())
    area = np.abs(_area(xy, simplices)).sum()
    boundary = int((neighbors < 0).sum())
    if not abs(area - want) <= 1e-9 * want or len(simplices) != 2 * len(xy) - 2 - boundary:
        return None
    return Triangulation(xy, simplices, neighbors)


def _area(xy: np.ndarray, t: np.ndarray) -> np.ndarray:
    a = xy[t[:, 0]]
    return 0.5 * cross2(xy[t[:, 1]] - a, xy[t[:, 2]] - a)


def _neighbors(simplices: np.ndarray, n: int) -> np.ndarray | None:
    """The triangle opposite each corner (-1 at the hull), from the edges' ends; None when an
    edge has more than two triangles."""
    twin = edge_twins(simplices[:, [1, 2, 0]].ravel(), simplices[:, [2, 0, 1]].ravel(), n)
    if twin is None:
        return None
    return np.where(twin >= 0, twin // 3, -1).reshape(len(simplices), 3)


def edge_twins(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray | None:
    """For each edge ``a[i]``-``b[i]`` (vertex ids below ``n``), the index of the other edge with
    the same two ends (-1 if none); None when three or more edges share their ends."""
    key = edge_keys(a, b, n)
    order = np.argsort(key, kind="stable")
    k = key[order]
    same = k[1:] == k[:-1]
    if (same[1:] & same[:-1]).any():
        return None
    twin = np.full(len(key), -1, dtype=np.int64)
    i = np.flatnonzero(same)
    twin[order[i]] = order[i + 1]
    twin[order[i + 1]] = order[i]
    return twin
