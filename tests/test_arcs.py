"""The arcs' rule (SPEC §10, §15) against its definition: each kept vertex of a level joined to
the nearest of its 64 nearest kept vertices of the level below whose arc crosses no contour
segment of either level, by a brute-force crossing test over every segment."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from shapes import circle, crossing_truth, skeleton


def _plain_rule(upper, lower):
    """(upper vertex, chosen lower vertex) of each arc and the vertices left without one, by
    the rule's words: candidates in the k-d tree's order (its order among equal distances),
    the first whose arc crosses no segment of either level (all pairs, brute force)."""
    from terrain_skeleton.core.skeleton.arcs import ARC_CANDIDATES_WIDE, contour_segments
    uv, lv = upper.kept_vertices, lower.kept_vertices
    k = min(ARC_CANDIDATES_WIDE, len(lv))
    _, cand = cKDTree(lv).query(uv, k=k)
    cand = cand.reshape(len(uv), k)
    segs = [contour_segments(upper), contour_segments(lower)]
    sa, sb = np.concatenate([s[0] for s in segs]), np.concatenate([s[1] for s in segs])
    choice = np.full(len(uv), -1)
    left = np.arange(len(uv))
    for j in range(k):
        c = cand[left, j]
        clear = ~crossing_truth(uv[left], lv[c], sa, sb)
        choice[left[clear]] = c[clear]
        left = left[~clear]
    ok = np.flatnonzero(choice >= 0)
    return ok, choice[ok], len(uv) - len(ok), cand


def _wavy(n, r, waves, depth, phase, centre=(0.0, 0.0)):
    """A closed ring r (1 + depth sin(waves t + phase)): fingers that hide one level's kept
    vertices from the other's nearest ones."""
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    rad = r * (1.0 + depth * np.sin(waves * t + phase))
    return np.column_stack([centre[0] + rad * np.cos(t), centre[1] + rad * np.sin(t)])


def _check_against_plain_rule(res, monkeypatch):
    from terrain_skeleton.core.geometry import SegmentGrid
    from terrain_skeleton.core.skeleton.arcs import ARC_CANDIDATES, layer_arcs_counted
    remembered = []
    plain = SegmentGrid.crosses_segment

    def counted(self, a, b, seg):
        hit = plain(self, a, b, seg)
        remembered.append(int(hit.sum()))
        return hit

    monkeypatch.setattr(SegmentGrid, "crosses_segment", counted)
    wide = 0
    for upper, lower in zip(res.layers[1:], res.layers[:-1]):
        arcs, lost = layer_arcs_counted(upper, lower)
        ok, chosen, lost_plain, cand = _plain_rule(upper, lower)
        assert lost == lost_plain
        assert np.array_equal(arcs.upper, upper.kept_vertices[ok])
        assert np.array_equal(arcs.lower, lower.kept_vertices[chosen])
        rank = np.argmax(cand[ok] == chosen[:, None], axis=1)
        wide += int((rank >= ARC_CANDIDATES).sum())
    return wide, sum(remembered)


def test_arcs_on_nested_wavy_rings_are_the_plain_rule(monkeypatch):
    # level 20: a wavy ring (r 100, 6 fingers) holding a wavy ring (r 45, 5 fingers); level
    # 10: a wavy ring of r 72 between them, turned; level 0: a circle of r 130 around all.
    # The fingers hide many vertices' nearest candidates: the wide search and the remembered
    # segments decide arcs, which must be the rule's (the test can fail: both are counted)
    res = skeleton([(_wavy(240, 100.0, 6, 0.25, 0.0), True, 20.0), (_wavy(200, 45.0, 5, 0.3, 1.0), True, 20.0),
                    (_wavy(220, 72.0, 7, 0.2, 0.5), True, 10.0), (circle(160, r=130.0), True, 0.0)],
                   threshold=0.0)
    assert len(res.layers) == 3
    wide, remembered = _check_against_plain_rule(res, monkeypatch)
    assert wide > 0 and remembered > 0


@pytest.mark.parametrize("seed", range(4))
def test_arcs_on_random_wavy_levels_are_the_plain_rule(seed, monkeypatch):
    """Random wavy rings, two or three per level at random places, four levels."""
    rng = np.random.default_rng(seed)
    parts = []
    for z in (0.0, 10.0, 20.0, 30.0):
        for _ in range(int(rng.integers(2, 4))):
            parts.append((_wavy(int(rng.integers(80, 200)), float(rng.uniform(30.0, 90.0)), int(rng.integers(3, 8)),
                                float(rng.uniform(0.1, 0.35)), float(rng.uniform(0, 6.3)),
                                centre=tuple(rng.uniform(-60.0, 60.0, 2))), True, z))
    # rings of one level may cross each other: keep those of each level apart from the others
    keep, seen = [], {}
    import shapely
    for xy, closed, z in parts:
        ring = shapely.Polygon(xy)
        if any(ring.intersects(o) for o in seen.get(z, [])):
            continue
        seen.setdefault(z, []).append(ring)
        keep.append((xy, closed, z))
    res = skeleton(keep, threshold=0.0)
    wide, remembered = _check_against_plain_rule(res, monkeypatch)
    assert remembered > 0


def test_segment_grid_names_a_segment_each_crossing_query_crosses():
    """``crosses(..., blocker=)`` gives the same answers, and for each query that crosses the
    index of a segment it crosses (brute force on that pair); the others keep -1."""
    from terrain_skeleton.core.geometry import SegmentGrid
    rng = np.random.default_rng(11)
    for trial in range(20):
        s, k = int(rng.integers(1, 300)), int(rng.integers(1, 200))
        sa = rng.uniform(0, 100, (s, 2))
        sb = sa + rng.normal(0, 5 + 20 * (trial % 3), (s, 2))
        a = rng.uniform(0, 100, (k, 2))
        b = a + rng.normal(0, 30, (k, 2))
        grid = SegmentGrid(sa, sb, float(rng.uniform(1, 20)),
                           bounds=(np.minimum(np.minimum(sa, sb).min(0), np.minimum(a, b).min(0)),
                                   np.maximum(np.maximum(sa, sb).max(0), np.maximum(a, b).max(0))))
        seg = np.full(k, -1, dtype=np.int64)
        cut = grid.crosses(a, b, blocker=seg)
        assert np.array_equal(cut, grid.crosses(a, b))
        assert np.array_equal(cut, crossing_truth(a, b, sa, sb))
        assert (seg[~cut] == -1).all() and (seg[cut] >= 0).all()
        one = np.array([crossing_truth(a[i:i + 1], b[i:i + 1], sa[j:j + 1], sb[j:j + 1])[0]
                        for i, j in zip(np.flatnonzero(cut), seg[cut])], dtype=bool)
        assert one.all()
        assert grid.crosses_segment(a[cut], b[cut], seg[cut]).all()


def test_kept_vertices_own_faces_are_those_of_the_triangles_holding_them():
    """Each level's own contour face of its kept vertices (found by a walk from the triangle
    whose circumcentre each is) is the face of the triangle strictly containing it, by a
    barycentric test against every triangle; -1 only for few (near an edge, or outside)."""
    res = skeleton([(_wavy(240, 100.0, 6, 0.25, 0.0), True, 20.0), (_wavy(200, 45.0, 5, 0.3, 1.0), True, 20.0),
                    (_wavy(220, 72.0, 7, 0.2, 0.5), True, 10.0), (circle(160, r=130.0), True, 0.0)],
                   threshold=0.0)
    n_known = n_holds = 0
    for lay in res.layers:
        s = lay.surface
        p = lay.kept_vertices
        a, b, c = (s.points[s.simplices[:, i]] for i in range(3))
        ab, ac, ap = b - a, c - a, p[:, None, :] - a[None]
        den = ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0]
        l1 = (ap[..., 0] * ac[:, 1] - ap[..., 1] * ac[:, 0]) / den
        l2 = (ab[:, 0] * ap[..., 1] - ab[:, 1] * ap[..., 0]) / den
        inside = np.minimum(np.minimum(l1, l2), 1 - l1 - l2) > 1e-6
        holds = inside.any(axis=1)
        truth = np.where(holds, s.contour_face[np.argmax(inside, axis=1)], -1)
        got = lay.kept_vertex_face
        known = got >= 0
        assert np.array_equal(got[known], truth[known])
        n_known, n_holds = n_known + known.sum(), n_holds + holds.sum()
    assert n_known >= 0.9 * n_holds and n_holds > 50


def test_nearest_first_is_the_first_of_the_k_nearest_among_equal_distances():
    """The nearest candidate of each vertex is column 0 of the k-d tree's query of k, whose
    order among equally near points a query of 2 does not keep (on a lattice, queried at the
    centres of its cells and edges, more than a third differ)."""
    from terrain_skeleton.core.skeleton.arcs import nearest_first
    lattice = np.stack(np.meshgrid(np.arange(40.0), np.arange(30.0)), axis=-1).reshape(-1, 2)
    pts = np.concatenate([lattice[:500] + 0.5, lattice[:300] + [0.5, 0.0],
                          np.random.default_rng(1).uniform(0, 30, (300, 2))])
    tree = cKDTree(lattice)
    want = tree.query(pts, k=8)[1][:, 0]
    assert (tree.query(pts, k=2)[1][:, 0] != want).sum() > 300       # ties the rule must keep
    np.testing.assert_array_equal(nearest_first(tree, pts, 8), want)
    np.testing.assert_array_equal(nearest_first(tree, pts, 2), tree.query(pts, k=2)[1][:, 0])


def test_segment_grid_on_cell_lines_and_beyond_its_extent_against_all_pairs():
    """Segments lying on the grid's cell lines (their boxes flat on a cell border) and queries
    reaching beyond the segments' extent (no bounds given): the same answers as all pairs."""
    from terrain_skeleton.core.geometry import SegmentGrid
    rng = np.random.default_rng(7)
    for trial in range(30):
        s = int(rng.integers(1, 200))
        sa = rng.integers(0, 20, (s, 2)).astype(float)
        step = rng.integers(-3, 4, s).astype(float)
        along_x = rng.random(s) < 0.5
        sb = sa + np.column_stack([np.where(along_x, step, 0.0), np.where(along_x, 0.0, step)])
        keep = np.any(sa != sb, axis=1)
        sa, sb = sa[keep], sb[keep]
        k = int(rng.integers(1, 300))
        a = rng.uniform(-6, 26, (k, 2))
        b = a + rng.normal(0, 1 + 4 * (trial % 3), (k, 2))
        grid = SegmentGrid(sa, sb, 1.0)              # cells of 1: the segments on their borders
        np.testing.assert_array_equal(grid.crosses(a, b), crossing_truth(a, b, sa, sb))
