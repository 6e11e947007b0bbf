"""The DEM's triangulations (SPEC §16): the Delaunay triangulation made in strips, and points
inserted on the hull, against qhull's triangulation of all the points."""
import numpy as np
from scipy.spatial import ConvexHull, Delaunay, cKDTree

from terrain_skeleton.core.dem.tin import Triangulation, insert_points, make_tin
from terrain_skeleton.core.dem.triangulation import delaunay
from terrain_skeleton.core.geometry import circumcentres, cross2


def _triangles(simplices):
    return {tuple(sorted(t)) for t in np.asarray(simplices).tolist()}


def _valid(tri, area: float):
    """Each neighbour holds the edge opposite its corner and has the triangle as its neighbour
    there; no zero-area triangle; the triangles cover ``area``; Euler's count of all the points."""
    s, nb, xy = tri.simplices, tri.neighbors, tri.points
    t, j = np.nonzero(nb >= 0)
    o = nb[t, j]
    a, b = s[t, (j + 1) % 3], s[t, (j + 2) % 3]
    holds = (s[o] == a[:, None]).any(axis=1) & (s[o] == b[:, None]).any(axis=1)
    assert (holds & (nb[o] == t[:, None]).any(axis=1)).all()
    tri_area = 0.5 * np.abs(cross2(xy[s[:, 1]] - xy[s[:, 0]], xy[s[:, 2]] - xy[s[:, 0]]))
    assert (tri_area > 0).all() and abs(tri_area.sum() - area) < 1e-9 * area
    assert len(s) == 2 * len(xy) - 2 - (nb < 0).sum()


def test_the_triangulation_in_strips_is_qhulls_of_all_the_points():
    """Random points (one Delaunay triangulation): the strips' triangles are qhull's of all the
    points, the neighbours consistent."""
    rng = np.random.default_rng(3)
    xy = rng.random((6000, 2)) * [300.0, 100.0]
    got = delaunay(xy, strip=700)
    assert isinstance(got, Triangulation)              # made in strips, not by one qhull run
    want = Delaunay(xy)
    assert _triangles(got.simplices) == _triangles(want.simplices)
    assert (got.neighbors < 0).sum() == len(want.convex_hull)
    _valid(got, float(np.abs(_hull_area(xy))))


def test_the_triangulation_in_strips_of_contour_like_points_is_delaunay():
    """Points on concentric rings and a straight data edge (many co-circular and collinear
    points, where the triangulation is not unique): a valid triangulation whose every triangle's
    circumcircle holds no point inside, and qhull's triangles wherever they are unique."""
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    rings = [np.column_stack([50 + r * np.cos(t), 50 + r * np.sin(t)]) for r in (5, 12, 20, 31, 40)]
    edge = np.column_stack([np.linspace(0, 100, 301), np.zeros(301)])
    rng = np.random.default_rng(5)
    xy = np.concatenate(rings + [edge, rng.random((1500, 2)) * 100])
    got = delaunay(xy, strip=600)
    assert isinstance(got, Triangulation)
    _valid(got, float(np.abs(_hull_area(xy))))
    centre, radius = circumcentres(xy, got.simplices)
    assert (cKDTree(xy).query_ball_point(centre, radius * (1 - 1e-9), return_length=True) == 0).all()
    # qhull's triangles whose circumcircle has no fourth point on it are the unique ones
    want = Delaunay(xy).simplices
    centre, radius = circumcentres(xy, want)
    unique = cKDTree(xy).query_ball_point(centre, radius * (1 + 1e-9), return_length=True) == 3
    assert _triangles(want[unique]) <= _triangles(got.simplices)


def test_a_point_inserted_on_the_hull_grows_the_tin():
    """A new point on a hull edge splits it (one more hull edge): the TIN is still grown from
    the old one (not made anew), valid, and gives the heights of qhull's of all the points."""
    from scipy.interpolate import LinearNDInterpolator

    rng = np.random.default_rng(11)
    xy = np.concatenate([[[0, 0], [100, 0], [100, 100], [0, 100]], rng.random((500, 2)) * 98 + 1])
    z = rng.random(len(xy))
    new = np.concatenate([[[37.5, 0.0]], rng.random((40, 2)) * 90 + 5])
    nz = rng.random(len(new))
    grown = insert_points(make_tin(xy, z), new, nz)
    assert isinstance(grown.delaunay, Triangulation)
    _valid(grown.delaunay, 100.0 * 100.0)
    q = rng.random((3000, 2)) * 100
    np.testing.assert_allclose(grown.locate(q)[1], LinearNDInterpolator(np.concatenate([xy, new]),
                                                                        np.concatenate([z, nz]))(q), atol=1e-9)


def _hull_area(xy):
    return ConvexHull(xy).volume
