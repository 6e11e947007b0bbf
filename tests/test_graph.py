"""The terrain graph (SPEC §15): faces and landform, summit and pit nodes, against shapes and
an analytic terrain whose ridges and valleys are known."""
import os

import numpy as np
import pytest

from terrain_skeleton.core import EXTERNAL, INTERNAL, RIDGE, UNKNOWN, VALLEY, Domain
from terrain_skeleton.core.model import NODE_KINDS, PIT, SUMMIT

from shapes import circle, crossing_truth, dist_to_segments, points_on_segments, polyline_distance, skeleton


def ngon(n, r, centre=(0.0, 0.0)):
    t = np.arange(n) * 2 * np.pi / n
    return np.column_stack([centre[0] + r * np.cos(t), centre[1] + r * np.sin(t)])


def test_concentric_regular_rings_give_a_summit_and_an_arc_between_centres():
    # the case: two concentric 64-gons collapse to their centre; both centres are nodes
    # (the top one a summit) and an arc joins them
    centre = (500.0, 700.0)
    res = skeleton([(ngon(64, 100.0, centre), True, 0.0), (ngon(64, 50.0, centre), True, 10.0)])
    low, top = res.layers
    assert [NODE_KINDS[k] for k in top.nodes.kind] == ["summit"]
    assert [NODE_KINDS[k] for k in low.nodes.kind] == ["end"]
    for lay in res.layers:
        assert np.hypot(*(lay.nodes.xy[0] + res.origin - centre)) < 1e-6
    assert len(res.arcs.upper) == 1
    assert res.arcs.upper_node[0] == 0 and res.arcs.lower_node[0] == 0
    assert np.hypot(*(res.arcs.upper[0] - res.arcs.lower[0])) < 1e-6




@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_hill_and_pit_rings(direction):
    # nested noisy circles, ascending (a hill) or descending (a pit) towards the centre
    rng = np.random.default_rng(4)
    centre = np.array([1000.0, -300.0])
    parts = [(circle(200, r, centre, rng, noise=0.003), True, direction * 10.0 * k)
             for k, r in enumerate((400.0, 300.0, 200.0, 100.0))]
    res = skeleton(parts)
    want = RIDGE if direction > 0 else VALLEY
    kind = SUMMIT if direction > 0 else PIT
    tops = []
    other = VALLEY if direction > 0 else RIDGE
    for lay in res.layers:
        k = lay.kept
        assert (k.cls == INTERNAL).sum() > 0
        # inside each ring the terrain rises (hill) or falls (pit): every internal branch says
        # so; outside the outermost ring it goes the other way
        assert (k.landform[k.cls == INTERNAL] == want).all(), lay.elevation
        outside = k.landform[k.cls == EXTERNAL]
        assert (outside == (other if lay.index == (0 if direction > 0 else 3) else want)).all()
        special = lay.nodes.kind[(lay.nodes.kind == SUMMIT) | (lay.nodes.kind == PIT)]
        tops.extend((lay.elevation, k) for k in special)
    top_level = res.layers[-1] if direction > 0 else res.layers[0]
    inner = top_level.nodes.xy[top_level.nodes.kind == kind] + res.origin
    assert tops == [(top_level.elevation, kind)]
    assert np.hypot(*(inner[0] - centre)) < 0.1 * 100.0
    # arcs from the innermost ring's node reach the level next to it
    node_id = int(np.flatnonzero(top_level.nodes.kind == kind)[0])
    if direction > 0:
        assert (res.arcs.upper_node[res.arcs.upper_layer == top_level.index] == node_id).sum() == 1
    else:
        # the pit node is a kept vertex of its level: the arcs from above may end there
        assert (top_level.kept_vertex_node == node_id).sum() == 1


def test_hill_in_pit():
    # 10 (outer) down to 5, down to 0, then up again to a small hill at 5 in the middle
    c = np.array([0.0, 0.0])
    rng = np.random.default_rng(11)
    parts = [(circle(240, 400.0, c, rng, 0.002), True, 10.0, 0),
             (circle(200, 300.0, c, rng, 0.002), True, 5.0, 1),
             (circle(160, 200.0, c, rng, 0.002), True, 0.0, 2),
             (circle(120, 100.0, c, rng, 0.002), True, 5.0, 3)]
    res = skeleton(parts, threshold=0.0)
    by_z = {lay.elevation: lay for lay in res.layers}
    # level 5: inside the outer 5-ring but outside the inner one the terrain is below 5
    # (a valley between the two rings), inside the inner ring above 5 (a hill with a summit)
    lay = by_z[5.0]
    ids = np.repeat(np.arange(len(lay.kept)), np.diff(lay.kept.offsets))
    r = np.hypot(*(lay.kept.coords + res.origin - c).T)
    lf = lay.kept.landform[ids]
    assert (lf[r < 95.0] == RIDGE).all() and (lf[(r > 105.0) & (r < 295.0)] == VALLEY).all()
    summits = lay.nodes.xy[lay.nodes.kind == SUMMIT] + res.origin
    assert len(summits) == 1 and np.hypot(*(summits[0] - c)) < 15.0
    # level 0: the ring's inside holds the hill (above 0); no pit, since a contour is inside
    k0 = by_z[0.0].kept
    assert (k0.landform[k0.cls == INTERNAL] == RIDGE).all()
    assert not np.isin(by_z[0.0].nodes.kind, [SUMMIT, PIT]).any()
    # level 10: the inside goes down (valley)
    k10 = by_z[10.0].kept
    assert (k10.landform[k10.cls == INTERNAL] == VALLEY).all()


def test_single_level_has_unknown_side():
    res = skeleton([(circle(100, 100.0), True, 0.0)], threshold=0.0)
    lay = res.layers[0]
    assert (lay.kept.landform == UNKNOWN).all()
    assert not np.isin(lay.nodes.kind, [SUMMIT, PIT]).any()


def _contoured(f, x, y, levels):
    """Contour lines of f on the grid x × y with contourpy (linear interpolation on a grid, as
    any contouring tool does), as skeleton() parts."""
    contourpy = pytest.importorskip("contourpy")
    gx, gy = np.meshgrid(x, y)
    gen = contourpy.contour_generator(x, y, f(gx, gy))
    parts = []
    for z in levels:
        for line in gen.lines(z):
            closed = np.allclose(line[0], line[-1])
            parts.append((line[:-1] if closed else line, closed, z))
    return parts


def _kept_landform(res, f):
    """Per level: kept vertices (world xy), their landform and the analytic f − level there."""
    for lay in res.layers:
        k = lay.kept
        xy = k.coords + res.origin
        lf = k.landform[np.repeat(np.arange(len(k)), np.diff(k.offsets))]
        yield xy, lf, f(xy[:, 0], xy[:, 1]) - lay.elevation


def test_analytic_ridges_and_valleys():
    """z = A cos(2πy/λ) + s·x: ridges on y = kλ, valleys on y = (k + ½)λ. Contoured with
    contourpy; the landform of kept vertices must agree with the sign of f − z and ridges must
    lie on the crest lines."""
    lam, amp, slope = 400.0, 50.0, 0.05

    def f(x, y):
        return amp * np.cos(2 * np.pi * y / lam) + slope * x

    parts = _contoured(f, np.linspace(0, 2000, 201), np.linspace(-600, 600, 121), np.arange(-45.0, 145.0, 10.0))
    frame = Domain.from_rings([[(0, -600), (2000, -600), (2000, 600), (0, 600)]])
    res = skeleton(parts, domain=frame)
    total = agree = 0
    ridge_d, valley_d = [], []
    for xy, lf, side in _kept_landform(res, f):
        total += len(lf)
        agree += int(((lf == RIDGE) & (side > 0)).sum() + ((lf == VALLEY) & (side < 0)).sum())
        ridge_d.append(np.abs((xy[lf == RIDGE, 1] + lam / 2) % lam - lam / 2))
        valley_d.append(np.abs(xy[lf == VALLEY, 1] % lam - lam / 2))
    assert total > 500
    assert agree / total >= 0.99
    ridge_d, valley_d = np.concatenate(ridge_d), np.concatenate(valley_d)
    assert len(ridge_d) > 50 and len(valley_d) > 50
    # kept ridge vertices on the crest lines (within 1 % of the wavelength); valleys likewise
    # for all but the external skeleton along the data frame
    assert np.percentile(ridge_d, 99) < 0.01 * lam


def test_side_beyond_the_hull_of_a_line_bent_both_ways():
    """z = y − A sin(2πx/λ): each level is one sinusoidal line across the data, on its own convex
    hull at its crests (the hull below it, the plane behind it above the level) and at its
    troughs (the plane behind it below). The plane behind an open line is two faces, one per
    side; taken as one (as for a ring's outside) it got the votes of both and 3.5 % of the kept
    vertices the wrong landform."""
    amp, lam = 150.0, 800.0

    def f(x, y):
        return y - amp * np.sin(2 * np.pi * x / lam)

    parts = _contoured(f, np.linspace(0, 2000, 201), np.linspace(-600, 600, 121), np.arange(-400.0, 401.0, 100.0))
    assert not any(closed for _, closed, _ in parts)
    res = skeleton(parts)
    total = agree = 0
    for _, lf, side in _kept_landform(res, f):
        m = np.abs(side) > 1e-6
        total += int(m.sum())
        agree += int((((lf == RIDGE) & (side > 0)) | ((lf == VALLEY) & (side < 0)))[m].sum())
    assert total > 1000
    assert agree / total >= 0.995


def test_small_ring_in_a_wide_plain_gets_its_pit():
    """Level 0: a 2 km square and a 10 m ring at its centre; above it (level 10) a small ring at
    (600, 600), so the plain inside the square lies above 0 and the small ring is a dimple: a
    pit at (0, 0). The domain is a 500 m box around the centre: every triangle of the plain has
    an empty disc beyond it, so each is a face of its own and none near the ring holds a vote.
    Unbounded triangles do not join faces, but the side passes through them (no contour
    between); the ring was left unknown without its pit."""
    def square(h, step):
        s = np.arange(-h, h, step)
        return np.vstack([np.column_stack([s, np.full_like(s, -h)]), np.column_stack([np.full_like(s, h), s]),
                          np.column_stack([-s, np.full_like(s, h)]), np.column_stack([np.full_like(s, -h), -s])])

    t = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    parts = [(square(1200, 100.0), True, -10.0), (square(1000, 100.0), True, 0.0),
             (np.column_stack([5 * np.cos(t), 5 * np.sin(t)]), True, 0.0),
             (np.column_stack([600 + 3 * np.cos(t), 600 + 3 * np.sin(t)]), True, 10.0)]
    box = Domain.from_rings([[(-250, -250), (250, -250), (250, 250), (-250, 250)]])
    res = skeleton(parts, domain=box)
    lay = [x for x in res.layers if x.elevation == 0.0][0]
    tops = np.isin(lay.nodes.kind, [PIT, SUMMIT])
    assert lay.nodes.kind[tops].tolist() == [PIT]
    assert np.hypot(*(lay.nodes.xy[tops][0] + res.origin)) < 0.5


# --- sparse shapes: the medial axis from few vertices (SPEC §14) ------------------------------

def test_four_corner_rectangle_gives_centre_line_and_corner_bisectors():
    w, h = 1000.0, 200.0
    origin = np.array([5000.0, 3000.0])
    rect = np.array([[0, 0], [w, 0], [w, h], [0, h]], dtype=float) + origin
    plain = skeleton([(rect, True, 0.0)], medial_sampling=False)
    assert len(plain.layers[0].kept) == 0          # 4 co-circular corners: one Voronoi vertex
    res = skeleton([(rect, True, 0.0)])
    lay = res.layers[0]
    assert lay.report.medial_samples > 0
    xy = lay.kept.coords + res.origin - origin
    truth = [((h / 2, h / 2), (w - h / 2, h / 2)), ((0, 0), (h / 2, h / 2)), ((0, h), (h / 2, h / 2)),
             ((w, 0), (w - h / 2, h / 2)), ((w, h), (w - h / 2, h / 2))]
    assert dist_to_segments(xy, truth).max() < 0.01 * h
    # and it covers the centre line
    probe = points_on_segments([truth[0]], 5.0)
    assert polyline_distance(probe, xy, lay.kept.offsets).max() < 0.01 * h


def test_sixteen_vertex_ellipse_gives_the_focal_segment():
    a, b = 2000.0, 1000.0
    t = np.arange(16) * 2 * np.pi / 16 + 0.05
    xy = np.column_stack([a * np.cos(t), b * np.sin(t)])
    step = np.hypot(*(np.roll(xy, -1, axis=0) - xy).T).mean()
    # features smaller than the sampling step are no features: prune below one step
    res = skeleton([(xy, True, 0.0)], threshold=step)
    kept = res.layers[0].kept
    c = (a * a - b * b) / a
    local = kept.coords + res.origin
    assert len(kept) > 0 and dist_to_segments(local, [((-c, 0.0), (c, 0.0))]).max() < 0.02 * b
    probe = points_on_segments([((-0.8 * c, 0.0), (0.8 * c, 0.0))], 5.0)
    assert polyline_distance(probe, local, kept.offsets).max() < 0.02 * b


def test_walk_the_3d_graph_with_networkx_from_the_geopackage(tmp_path):
    """A user's script: nodes, branches (from_node, to_node) and arcs (upper/lower node or
    branch) read from the GeoPackage alone make one graph; from the highest summit a path
    leads down level by level to the lowest level."""
    nx = pytest.importorskip("networkx")
    import pyogrio.raw

    from terrain_skeleton.core.cli.skeleton import main

    from paths import ROOT

    out = str(tmp_path / "g.gpkg")
    assert main([os.path.join(ROOT, "data", "baranja_contours_10m.gpkg"), "--elevation-field", "elev",
                 "-o", out, "--quiet"]) == 0
    meta, _, _, nv = pyogrio.raw.read(out, layer="nodes", read_geometry=False)
    nodes = dict(zip(meta["fields"], nv))
    meta, _, _, bv = pyogrio.raw.read(out, layer="skeleton", read_geometry=False)
    branches = dict(zip(meta["fields"], bv))
    meta, _, _, av = pyogrio.raw.read(out, layer="arcs", read_geometry=False)
    # NULL (no node at that end) as NaN
    arcs = {f: np.ma.filled(np.ma.asarray(v, dtype=float), np.nan) for f, v in zip(meta["fields"], av)}
    g = nx.Graph()
    for nid, kind, z in zip(nodes["node_id"], nodes["kind"], nodes["elevation"]):
        g.add_node(("n", int(nid)), kind=kind, z=float(z))
    for bid, a, b, z in zip(branches["branch_id"], branches["from_node"], branches["to_node"], branches["elevation"]):
        # a branch is a graph vertex joined to its two end nodes (arcs may land mid-branch)
        g.add_node(("b", int(bid)), z=float(z))
        assert ("n", int(a)) in g and ("n", int(b)) in g
        g.add_edge(("b", int(bid)), ("n", int(a)))
        g.add_edge(("b", int(bid)), ("n", int(b)))

    def end(node, branch):
        """An arc's end: its node, else the branch it lies on (NULL node)."""
        return ("n", int(node)) if np.isfinite(node) else ("b", int(branch))

    for un, ub, ln, lb in zip(arcs["upper_node"], arcs["upper_branch"], arcs["lower_node"], arcs["lower_branch"]):
        g.add_edge(end(un, ub), end(ln, lb))
    # one graph: the largest connected part holds nearly everything and spans every level
    main_part = max(nx.connected_components(g), key=len)
    assert len(main_part) >= 0.9 * len(g)
    levels = {d["z"] for _, d in g.nodes(data=True)}
    assert {g.nodes[n]["z"] for n in main_part} == levels
    summits = [n for n in main_part if g.nodes[n].get("kind") == "summit"]
    assert summits
    top = max(summits, key=lambda n: g.nodes[n]["z"])
    bottom = min(main_part, key=lambda n: g.nodes[n]["z"])
    path = nx.shortest_path(g, top, bottom)
    zs = [g.nodes[n]["z"] for n in path]
    assert zs[0] > zs[-1] == min(levels) and len(set(zs)) >= 3


# --- the kernels of the graph stage against brute force ---------------------------------------

def test_segment_grid_long_queries_against_all_pairs():
    """Queries of hundreds of grid pieces, crossing anywhere along them (near an end, in the
    middle, through a vertex) or nowhere: the same answers as all pairs."""
    from terrain_skeleton.core.geometry import SegmentGrid
    rng = np.random.default_rng(5)
    for trial in range(40):
        k, s = rng.integers(1, 120), rng.integers(1, 300)
        sc = rng.uniform(1.0, 1e4)
        sa = rng.uniform(size=(s, 2)) * sc + 1e5
        sb = sa + rng.normal(size=(s, 2)) * sc * 0.02
        a = rng.uniform(size=(k, 2)) * sc + 1e5
        b = rng.uniform(size=(k, 2)) * sc + 1e5
        m = min(4, k)
        if trial % 3 == 1:
            # through a segment's vertex, somewhere inside the query
            t = rng.uniform(0.05, 0.95, size=m)[:, None]
            v = sa[np.arange(m) % s]
            a[:m] = v - t * (b[:m] - a[:m])
            b[:m] = a[:m] + (v - a[:m]) / t
        grid = SegmentGrid(sa, sb, sc * rng.uniform(0.002, 0.05))
        want = crossing_truth(a, b, sa, sb)
        if trial % 3 == 1:
            assert want[:m].all()
        np.testing.assert_array_equal(grid.crosses(a, b), want)


def test_crosses_segments_against_all_pairs():
    from terrain_skeleton.core.geometry import crosses_segments
    rng = np.random.default_rng(2)
    for trial in range(120):
        k, s = rng.integers(1, 150), rng.integers(1, 200)
        sc = rng.uniform(0.1, 1e4)
        a = rng.uniform(size=(k, 2)) * sc + 1e5
        b = a + rng.normal(size=(k, 2)) * sc * rng.uniform(0.01, 1)
        sa = rng.uniform(size=(s, 2)) * sc + 1e5
        sb = sa + rng.normal(size=(s, 2)) * sc * rng.uniform(0.01, 0.5)
        if trial % 5 == 0:
            b[:3] = a[:3]                              # zero-length queries cross nothing
        m = min(5, k)
        if trial % 4 == 1:
            # queries through contour vertices (arcs along a grid line of grid-derived contours)
            a[:m, 0] = b[:m, 0] = sa[np.arange(m) % s, 0]
            a[:m, 1], b[:m, 1] = sa[np.arange(m) % s, 1] - 1.0, sa[np.arange(m) % s, 1] + 2.0
        want = crossing_truth(a, b, sa, sb)
        if trial % 4 == 1:
            assert want[:m].all()
        np.testing.assert_array_equal(crosses_segments(a, b, sa, sb), want)


def test_skeleton_edges_cross_gabriel_contours_only_at_suspect_vertices():
    """SPEC §2: with every contour segment Gabriel, no Voronoi edge crosses one; the skeleton
    edges a brute-force crossing test flags all start at a vertex crossing_suspects names (a
    flat triangle's centroid, a collapsed vertex, a clip point), so only those are tested.
    A straight, evenly sampled contour on the level's hull makes qhull emit flat triangles of
    collinear samples, whose edges run along the contour."""
    from terrain_skeleton.core.geometry import cross2, edge_keys
    from terrain_skeleton.core.model import ContourLayer
    from terrain_skeleton.core.skeleton.crust import triangulation
    from terrain_skeleton.core.skeleton.sampling import densify
    from terrain_skeleton.core.skeleton.skeleton import crossing_suspects, skeleton_graph
    rng = np.random.default_rng(1)
    crossings = 0
    for _ in range(12):
        start = np.array([31007.42123637, 29621.25])
        step = np.array([0.52550882, -11.25]) * rng.uniform(0.5, 2.0)
        line = start + np.arange(40)[:, None] * step
        centre = line.mean(axis=0) - [250.0, 0.0]
        parts = [circle(int(rng.integers(6, 40)), r=float(rng.uniform(20, 60)), centre=tuple(centre + [dx, dy]),
                        rng=rng, noise=0.05) for dx in (-75.0, 75.0) for dy in (-70.0, 70.0)]
        parts.append(line)
        xy = np.concatenate(parts)
        offsets = np.concatenate([[0], np.cumsum([len(p) for p in parts])])
        m = len(parts)
        layer = ContourLayer(0.0, 0, xy, offsets, np.arange(m) < m - 1, np.arange(m), np.zeros(m, dtype=np.int64))
        s = densify(layer, 1e-9, 1e-6)
        assert s.stats["non_gabriel"] == 0
        tri = triangulation(s.xy)
        n = len(s.xy)
        crust = np.isin(edge_keys(tri.p, tri.q, n), edge_keys(s.seg[:, 0], s.seg[:, 1], n))
        assert crust.sum() == len(s.seg)                   # every segment is a Delaunay edge
        extent = (s.xy.min(axis=0) + 20.0, s.xy.max(axis=0) - [0.0, 20.0])   # some edges clipped
        coords, n_tv, vtri, u, v, *_, tri_vertex = skeleton_graph(s, tri, crust, extent, 1e-9)
        a, b = coords[u][:, None], coords[v][:, None]
        c, d = s.xy[s.seg[:, 0]][None], s.xy[s.seg[:, 1]][None]
        o1, o2 = cross2(b - a, c - a), cross2(b - a, d - a)
        o3, o4 = cross2(d - c, a - c), cross2(d - c, b - c)
        touch = 1e-9 * np.hypot(*(b - a).transpose(2, 0, 1)) * np.hypot(*(d - c).transpose(2, 0, 1))
        crossing = ((o1 * o2 <= touch * touch) & (o3 * o4 <= touch * touch)).any(axis=1)
        suspect = crossing_suspects(tri.radii, vtri, tri_vertex, len(coords))
        assert not (crossing & ~(suspect[u] | suspect[v])).any()
        crossings += int(crossing.sum())
    assert crossings > 0                                   # the flat triangles were there


def test_point_location_walk_agrees_with_qhull():
    from terrain_skeleton.core.skeleton.crust import triangulation
    rng = np.random.default_rng(0)
    for _ in range(20):
        # random samples plus a straight run of equally spaced ones (cocircular, flat slivers)
        xy = np.concatenate([rng.uniform(size=(300, 2)), np.column_stack([np.linspace(0, 1, 40), np.zeros(40)])])
        tri = triangulation(xy * 1000 + 5e5)
        q = rng.uniform(-0.1, 1.1, size=(2000, 2)) * 1000 + 5e5
        got = tri.locate(q)
        want = tri.delaunay.find_simplex(q)
        assert ((got == want) | (got == -2)).all()
        assert (got == -2).mean() < 0.01 and ((want == -1) == (got == -1)).mean() > 0.999


def test_summit_of_a_sparse_ring_lies_inside_it():
    """An 8-vertex ring inside a 5-vertex one: medial sampling makes runs of nearly collinear
    samples, whose slivers have far circumcentres; the summit still lies inside the ring."""
    outer = np.array([[0, 0], [3000, 0], [3400, 1200], [1500, 1900], [0, 1400]], dtype=float) + 5e5
    inner = ngon(8, 150.0, (5e5 + 1500, 5e5 + 900))
    res = skeleton([(outer, True, 200.0), (inner, True, 210.0)], threshold=100.0)
    top = res.layers[1]
    kinds = [NODE_KINDS[k] for k in top.nodes.kind]
    assert kinds.count("summit") == 1
    xy = top.nodes.xy[kinds.index("summit")] + res.origin
    assert np.hypot(*(xy - (5e5 + 1500, 5e5 + 900))) < 150.0 * np.cos(np.pi / 8)


def test_no_summit_or_pit_beyond_the_domain():
    """A hill inside the domain and a pit outside it: only the summit is a node."""
    hill = [(ngon(48, r, (1000.0, 1000.0)), True, z) for r, z in ((300, 100.0), (200, 110.0), (100, 120.0))]
    pit = [(ngon(48, r, (4000.0, 1000.0)), True, z) for r, z in ((300, 100.0), (200, 90.0), (100, 80.0))]
    inside = Domain.from_rings([[(0, 0), (2000, 0), (2000, 2000), (0, 2000)]])
    full = skeleton(hill + pit)
    part = skeleton(hill + pit, domain=inside)
    def kinds(res):
        return sorted(NODE_KINDS[k] for lay in res.layers for k in lay.nodes.kind if NODE_KINDS[k] in ("summit", "pit"))
    assert kinds(full) == ["pit", "summit"]
    assert kinds(part) == ["summit"]


@pytest.mark.parametrize("slope", [0.2, 0.3, 0.6])
@pytest.mark.parametrize("factor", [3.0, 12.0])
def test_degenerate_spheres_on_a_cone_follow_the_analytic_rule(slope, factor):
    """A cone z = 1000 - k r contoured at r = 100 .. 500 (regular 96-gons): each ring's skeleton
    collapses to the centre, whose sphere passes through the ring (radius R at z) and the ring
    above (distance R - d, d = 100, at z + k d). Its centre lies t = k d / 2 + d / (2k) - R / k
    above z and its radius is hypot(R, t): on gentle slopes it is many R, a flat area by SPEC §15
    (radius > factor R). Worked out by hand, not by the code."""
    t = np.linspace(0, 2 * np.pi, 96, endpoint=False)
    radii = (100.0, 200.0, 300.0, 400.0, 500.0)
    parts = [(np.column_stack([r * np.cos(t), r * np.sin(t)]), True, 1000.0 - slope * r) for r in radii]
    res = skeleton(parts, sphere_factor=factor, threshold=0.0)
    d = 100.0
    ring_radii = np.array(radii[1:])                      # the top ring has no level above
    off = slope * d / 2 + d / (2 * slope) - ring_radii / slope
    expect_r = np.hypot(ring_radii, off)
    keep = expect_r <= factor * ring_radii
    got = res.spheres
    assert len(got.radius) == keep.sum() and res.degenerate_spheres == (~keep).sum()
    order = np.argsort(got.radius)
    assert np.allclose(got.radius[order], np.sort(expect_r[keep]), rtol=1e-6)
    z = 1000.0 - slope * ring_radii
    assert np.allclose(np.sort(got.centre[:, 2]), np.sort((z + off)[keep]), rtol=1e-9, atol=1e-6)
    assert np.allclose(got.centre[:, :2] + res.origin, 0.0, atol=1e-6)


def _brute_nearest(pts, a, b):
    """Distance to every segment, then the smallest (lowest index among ties): the definition."""
    d = b - a
    rel = pts[:, None, :] - a
    t = np.clip((rel * d).sum(axis=-1) / np.maximum((d * d).sum(axis=1), 1e-300), 0.0, 1.0)
    r = np.hypot(*(rel - t[..., None] * d).transpose(2, 0, 1))
    return r.min(axis=1), r.argmin(axis=1)


@pytest.mark.parametrize("seed", range(6))
def test_nearest_segment_and_clearance_equal_the_brute_force(seed):
    """The k-d tree of segment pieces gives the brute force's distances and indices to the bit
    (ties at shared vertices: the lowest index) and the same clearance answers, also for the
    centre of a round domain, where every segment is about as near."""
    from terrain_skeleton.core.domain import clear_of_segments, nearest_segment
    rng = np.random.default_rng(seed)
    h = int(rng.integers(65, 2500))
    t = np.sort(rng.uniform(0, 2 * np.pi, h))
    r0 = rng.uniform(1, 1e4)
    ring = np.column_stack([r0 * np.cos(t), r0 * np.sin(t)]) + rng.normal(0, 0.01 * r0 * (seed % 3), (h, 2))
    if seed % 2:
        ring = np.round(ring / (r0 / 40)) * (r0 / 40)          # repeated vertices, many ties
    a, b = ring, np.roll(ring, -1, axis=0)
    pts = np.vstack([rng.uniform(-1.5 * r0, 1.5 * r0, (2000, 2)), ring[:40], 0.5 * (a[:20] + b[:20]),
                     np.zeros((1, 2))])
    d, i = _brute_nearest(pts, a, b)
    got_d, got_i = nearest_segment(pts, a, b)
    assert np.array_equal(got_d, d) and np.array_equal(got_i, i)
    need = d * rng.choice([0.5, 1 - 1e-9, 1.0, 1 + 1e-9, 2.0], len(d))
    assert np.array_equal(clear_of_segments(pts, need, a, b), d >= need)


@pytest.mark.parametrize("segments", [24, 900])
def test_clearance_of_many_points_equals_the_brute_force(segments):
    """Past 64 x 64 points the clearance is first bounded cell by cell (a point is no nearer
    than its cell's centre less half a diagonal); the answers stay the brute force's, also
    for clearances asked within 1e-9 of the exact distance."""
    from terrain_skeleton.core.domain import clear_of_segments
    rng = np.random.default_rng(segments)
    t = np.sort(rng.uniform(0, 2 * np.pi, segments))
    ring = np.column_stack([3e4 * np.cos(t), 2e4 * np.sin(t)]) + 5e5
    a, b = ring, np.roll(ring, -1, axis=0)
    pts = 5e5 + rng.uniform(-1, 1, (20_000, 2)) * [2.2e4, 1.5e4]
    d, _ = _brute_nearest(pts, a, b)
    for need in (d * rng.choice([0.5, 1 - 1e-9, 1.0, 1 + 1e-9, 2.0], len(d)), rng.uniform(0, 50.0, len(d))):
        got = clear_of_segments(pts, need, a, b)
        assert np.array_equal(got, d >= need)
    assert got.mean() > 0.9                         # most of them far inside


def test_arcs_contour_face_filter_drops_only_crossing_candidates(monkeypatch):
    # level 10: two nested rings (r 100 and 40) of 48 sides; level 0: a ring of r 70 between them
    from terrain_skeleton.core.skeleton import arcs as arcs_module
    from terrain_skeleton.core.skeleton.arcs import apart, contour_face_of, contour_segments, layer_arcs

    rng = np.random.default_rng(3)
    res = skeleton([(ngon(48, 100.0), True, 10.0), (ngon(48, 40.0), True, 10.0),
                    (circle(40, r=70.0, rng=rng, noise=0.02), True, 0.0)])
    low, high = res.layers
    o = np.asarray(res.origin, dtype=float)
    # near the centre (inside the inner ring) and a point of the annulus: different faces of
    # level 10, and the segment between them crosses the inner ring (|x| = 40 on the way)
    f = contour_face_of(high.surface, np.array([[3.0, 2.0], [70.0, 3.0]]) - o)
    assert f.min() >= 0 and f[0] != f[1]
    # beyond the outer ring (outside the level's convex hull): no face, never filtered
    assert contour_face_of(high.surface, np.array([[130.0, 0.0]]) - o)[0] == -1
    # random candidates in and around the rings: every pair the faces call apart crosses a
    # contour segment of its level (brute force over all segments)
    pts = rng.uniform(-120.0, 120.0, (4000, 2)) - o
    u, v = pts[:2000], pts[2000:]
    for lay in (low, high):
        fu, fv = contour_face_of(lay.surface, u), contour_face_of(lay.surface, v)
        cut = apart(fu, fv)
        sa, sb = contour_segments(lay)
        truth = crossing_truth(u, v, sa, sb)
        assert truth[cut].all()
        if lay is high:            # the test can fail: many pairs apart, and crossings it misses
            assert cut.sum() > 100 and (truth & ~cut).sum() > 100 and (~truth).sum() > 100
    # and the arcs are those of the plain crossing test: the annulus's kept vertices find the
    # ring's below it across the inner ring only, the wide search's candidates the faces drop
    dropped = []
    monkeypatch.setattr(arcs_module, "apart", lambda fu, fv: dropped.append(apart(fu, fv).sum()) or apart(fu, fv))
    with_filter, lost = arcs_module.layer_arcs_counted(high, low)
    assert sum(dropped) > 0 and lost > 0
    monkeypatch.setattr(arcs_module, "contour_face_of", lambda surface, p: np.full(len(p), -1))
    plain = layer_arcs(high, low)
    assert len(plain.upper) > 0
    for name in ("upper", "lower", "upper_branch", "lower_branch", "upper_node", "lower_node"):
        assert np.array_equal(getattr(with_filter, name), getattr(plain, name))


def _widest_home_brute(tri, of_triangle, tri_in, part_in, ring_face):
    """Every candidate located; the widest home one per ring, of equal radii the last."""
    best = np.full(len(ring_face), -1, dtype=np.int64)
    at = tri.locate(tri.centres[tri_in])
    for k in range(len(tri_in)):
        face = of_triangle[at[k]] if at[k] >= 0 else -1
        if not (at[k] == -2 or face == ring_face[part_in[k]]):
            continue
        b = best[part_in[k]]
        if b < 0 or tri.radii[tri_in[k]] >= tri.radii[b]:
            best[part_in[k]] = tri_in[k]
    return best


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_widest_home_as_locating_every_candidate(seed):
    # random faces and candidates: the widest candidate is often not home, so every round of
    # widest_home runs; ties of radius from a regular ring's cocircular samples
    from terrain_skeleton.core.skeleton.crust import triangulation
    from terrain_skeleton.core.skeleton.graph import widest_home
    rng = np.random.default_rng(seed)
    ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    xy = np.vstack([rng.random((400, 2)) * 10.0, 5.0 + 2.0 * np.column_stack([np.cos(ang), np.sin(ang)])])
    tri = triangulation(xy)
    nt = len(tri.simplices)
    of_triangle = rng.integers(0, 4, nt)
    m = 30
    tri_in = rng.integers(0, nt, 600)
    part_in = rng.integers(0, m, 600)
    ring_face = rng.integers(0, 4, m)
    got = widest_home(tri, of_triangle, tri_in, part_in, ring_face)
    want = _widest_home_brute(tri, of_triangle, tri_in, part_in, ring_face)
    np.testing.assert_array_equal(got, want)
    # some rings' widest candidate was not home: the later rounds were asked
    widest = np.full(m, -1)
    for k in np.argsort(tri.radii[tri_in], kind="stable"):
        widest[part_in[k]] = tri_in[k]
    assert ((got >= 0) & (got != widest)).any()


def test_spatial_order_is_the_morton_order_and_locating_in_it_keeps_each_answer():
    from terrain_skeleton.core.skeleton.crust import triangulation
    from terrain_skeleton.core.skeleton.graph import in_spatial_order, spatial_order

    # a 4 x 4 grid given row by row: Z order (x the lower bit) by hand
    g = np.array([(x, y) for y in range(4) for x in range(4)], dtype=float) * 10.0 + 3.0
    want = [(0, 0), (1, 0), (0, 1), (1, 1), (2, 0), (3, 0), (2, 1), (3, 1),
            (0, 2), (1, 2), (0, 3), (1, 3), (2, 2), (3, 2), (2, 3), (3, 3)]
    assert [tuple(int(c) for c in (g[i] - 3.0) / 10.0) for i in spatial_order(g)] == want
    # each point's answer comes back to its own place, the same as locating in the given order
    rng = np.random.default_rng(5)
    tri = triangulation(rng.uniform(size=(400, 2)) * 1000 + 5e5)
    q = rng.uniform(-0.1, 1.1, size=(3000, 2)) * 1000 + 5e5
    got = in_spatial_order(tri.locate, q)
    assert np.array_equal(got, tri.locate(q)) and (got >= 0).sum() > 1500
    ids = np.arange(3000, dtype=float)
    assert np.array_equal(in_spatial_order(lambda p: p[:, 0].astype(np.int64), np.column_stack([ids, q[:, 1]])),
                          ids.astype(np.int64))


def test_bounded_edges_cell_grows_for_few_queries_only():
    from terrain_skeleton.core.skeleton.skeleton import bounded_edges_cell

    seg = np.ones(4)
    # one query against 4 segments over 60 x 10: 3·√4 = 6 cells of 100 m² each
    assert bounded_edges_cell(seg, 1, np.array([60.0, 10.0])) == pytest.approx(10.0)
    # a million queries: the median segment (1), not the 0.32 the rule gives
    assert bounded_edges_cell(seg, 10 ** 6, np.array([60.0, 10.0])) == 1.0
    assert bounded_edges_cell(seg, 5, np.array([0.0, 10.0])) == 1.0
