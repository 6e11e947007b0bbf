"""Live comparison with a peer: ``pygeoops.centerline`` (which densifies the polygon first) on
sparse polygons of a few vertices, where the plain Voronoi skeleton would zig-zag (SPEC §14)."""
import numpy as np
import pytest

from shapes import skeleton
from terrain_skeleton.core.model import INTERNAL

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
