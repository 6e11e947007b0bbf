"""Live comparison with a peer: ``pygeoops.centerline`` (which densifies the polygon first) on
sparse polygons of a few vertices, where the plain Voronoi skeleton would zig-zag (SPEC §14)."""
import numpy as np
import pytest

from shapes import skeleton

SPARSE = {
    "rectangle, 4 vertices": [(0, 0), (1000, 0), (1000, 200), (0, 200)],
    "L, 6 vertices": [(0, 0), (600, 0), (600, 150), (150, 150), (150, 500), (0, 500)],
    "T, 8 vertices": [(0, 0), (700, 0), (700, 150), (425, 150), (425, 600), (275, 600), (275, 150), (0, 150)],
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
    ours = shapely.MultiLineString([k.coords[a:b] + res.origin for a, b in zip(k.offsets[:-1], k.offsets[1:])])
    peer = pygeoops.centerline(poly)
    assert shapely.hausdorff_distance(ours, peer, densify=0.05) / width <= 0.25
