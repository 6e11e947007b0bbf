"""Live comparison with a peer: ``pygeoops.centerline`` (which densifies the polygon first) on
sparse polygons of a few vertices, where the plain Voronoi skeleton would zig-zag (SPEC §14)."""
import numpy as np
import pytest

from terrain_skeleton.core.model import INTERNAL

from shapes import skeleton

SPARSE = {
    "rectangle, 4 vertices": [(0, 0), (1000, 0), (1000, 200), (0, 200)],
    "L, 6 vertices": [(0, 0), (600, 0), (600, 150), (150, 150), (150, 500), (0, 500)],
    "T, 8 vertices": [(0, 0), (700, 0), (700, 150), (425, 150), (425, 600), (275, 600), (275, 150), (0, 150)],
    "C, 10 vertices": [(0, 0), (500, 0), (500, 100), (150, 100), (150, 400), (600, 400), (600, 500), (50, 500),
                       (50, 100), (0, 100)],
    "bent strip, 8 vertices": [(0, 0), (400, 0), (700, 300), (700, 450), (600, 450), (600, 340), (360, 100), (0, 100)],
    "cross, 12 vertices": [(200, 0), (300, 0), (300, 200), (500, 200), (500, 300), (300, 300), (300, 500), (200, 500),
                           (200, 300), (0, 300), (0, 200), (200, 200)],
}


@pytest.mark.parametrize("name", sorted(SPARSE))
def test_kept_skeleton_follows_pygeoops_centerline(name):
    pygeoops = pytest.importorskip("pygeoops")
    import shapely
    xy = np.asarray(SPARSE[name], dtype=float) + [4.0e5, 6.1e6]
    poly = shapely.Polygon(xy)
    # the strip's width: twice the radius of its largest inscribed circle
    centre = shapely.get_coordinates(shapely.maximum_inscribed_circle(poly))[0] \
        if hasattr(shapely, "maximum_inscribed_circle") else None
    width = 2 * shapely.distance(shapely.Point(centre), poly.exterior) if centre is not None \
        else min(np.ptp(xy[:, 0]), np.ptp(xy[:, 1]))
    # a centre line, not the full medial axis: prune the corner bisectors (residual up to
    # about one width) with a threshold of 1.5 widths
    res = skeleton([(xy, True, 0.0)], threshold=1.5 * width)
    k = res.layers[0].kept
    assert len(k) > 0 and res.layers[0].report.medial_samples > 0
    # the centre line is the internal skeleton (a ring's external skeleton lies outside it)
    ours = shapely.MultiLineString([k.coords[a:b] + res.origin for a, b, c in zip(k.offsets[:-1], k.offsets[1:], k.cls)
                                    if c == INTERNAL])
    assert shapely.contains(poly.buffer(1e-6 * width), ours)
    # the peer pruned alike: branches shorter than 0.6 widths go (a corner bisector is about
    # 0.7 widths long; its default, longer, also cuts the axis of a stub like the C's end)
    peer = pygeoops.centerline(poly, min_branch_length=0.6 * width)
    assert shapely.hausdorff_distance(ours, peer, densify=0.05) / width <= 0.25


#: more sparse shapes, for the whole medial axis (where pruning rules differ most: a triangle's
#: or a star's centre line is a matter of taste, its medial axis is not)
MORE = {
    "U, 8 vertices": [(0, 0), (600, 0), (600, 500), (450, 500), (450, 150), (150, 150), (150, 500), (0, 500)],
    "Z, 10 vertices": [(0, 0), (500, 0), (500, 120), (200, 380), (500, 380), (500, 500), (0, 500), (0, 380),
                       (300, 120), (0, 120)],
    "triangle, 3 vertices": [(0, 0), (900, 0), (450, 300)],
    "zigzag, 10 vertices": [(0, 0), (200, 150), (400, 0), (600, 150), (800, 0), (800, 120), (600, 270), (400, 120),
                            (200, 270), (0, 120)],
    "star, 8 vertices": [(0, 300), (250, 250), (300, 0), (350, 250), (600, 300), (350, 350), (300, 600), (250, 350)],
    "wedge, 4 vertices": [(0, 0), (1000, 100), (1000, 200), (0, 130)],
}


@pytest.mark.parametrize("name", sorted(SPARSE) + sorted(MORE))
def test_whole_medial_axis_matches_pygeoops(name):
    """Nothing pruned on either side (threshold 0; the peer's min_branch_length 0 and dense
    sampling): the internal skeleton of the sparse polygon is its medial axis, within 5 % of
    the width (measured 0.6–3.1 %)."""
    pygeoops = pytest.importorskip("pygeoops")
    import shapely
    xy = np.asarray(SPARSE.get(name) or MORE[name], dtype=float) + [4.0e5, 6.1e6]
    poly = shapely.Polygon(xy)
    if not hasattr(shapely, "maximum_inscribed_circle"):
        pytest.skip("needs shapely 2.1 (maximum_inscribed_circle)")
    centre = shapely.get_coordinates(shapely.maximum_inscribed_circle(poly))[0]
    width = 2 * shapely.distance(shapely.Point(centre), poly.exterior)
    res = skeleton([(xy, True, 0.0)], threshold=0.0)
    k = res.layers[0].kept
    ours = shapely.MultiLineString([k.coords[a:b] + res.origin for a, b, c in zip(k.offsets[:-1], k.offsets[1:], k.cls)
                                    if c == INTERNAL])
    peer = pygeoops.centerline(poly, min_branch_length=0, densify_distance=width / 50, simplifytolerance=0)
    assert shapely.hausdorff_distance(ours, peer, densify=0.05) / width <= 0.05
    assert abs(ours.length - peer.length) <= 0.05 * peer.length
