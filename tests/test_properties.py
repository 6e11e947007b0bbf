"""Properties over random contour sets (hypothesis): topology, classes, heights, pruning,
arcs, invariance, and the crust oracle."""
import os

import numpy as np
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_crust_oracle import abe_crust, random_curves

from terrain_skeleton.core import BACKGROUND, EXTERNAL, INTERNAL
from terrain_skeleton.core.io.output import result_tables
from terrain_skeleton.core.skeleton.crust import one_step_crust, triangulation

from shapes import skeleton

SETTINGS = settings(max_examples=int(os.environ.get("TS_HYPOTHESIS_EXAMPLES", 60)), deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


@st.composite
def contour_sets(draw):
    """Random levels of nested star-shaped rings around a few centres, some cut open (lines
    ending at the data boundary); rings of one family are scaled copies, so they never cross.
    Coordinates on a 1/256 grid."""
    n_levels = draw(st.integers(1, 3))
    n_centres = draw(st.integers(1, 2))
    harmonics = draw(st.lists(st.floats(0.0, 0.18), min_size=4, max_size=4))
    phases = draw(st.lists(st.floats(0.0, 6.28), min_size=4, max_size=4))
    seed = draw(st.integers(0, 2 ** 31 - 1))
    rng = np.random.default_rng(seed)
    parts = []
    cid = 0
    for c in range(n_centres):
        centre = np.array([1000.0 * c, 40.0 * c])
        for lev in range(n_levels):
            # nested rings at least 20 % apart: the polylines themselves must not cross
            outer = rng.uniform(120, 250)
            scales = [outer, outer * rng.uniform(0.3, 0.8)][: draw(st.integers(1, 2))]
            for s in scales:
                s = s * (1 - 0.25 * lev)
                n = int(rng.integers(60, 160))
                t = (np.arange(n) + rng.uniform(-0.35, 0.35, n)) * 2 * np.pi / n
                r = 1 + sum(h / (k + 1) * np.cos((k + 1) * t + p) for k, (h, p) in enumerate(zip(harmonics, phases)))
                xy = centre + s * np.column_stack([r * np.cos(t), r * np.sin(t)])
                xy = np.round(xy * 256) / 256
                closed = rng.random() > 0.25
                if not closed:
                    cut = int(rng.integers(n // 4, n - 5))
                    xy = np.roll(xy, -cut, axis=0)[: n - int(rng.integers(3, n // 4))]
                if draw(st.booleans()):
                    xy = xy[::-1]                   # clockwise
                parts.append((xy, closed, 10.0 * lev, cid))
                cid += 1
                if closed and s == scales[0] and draw(st.booleans()):
                    small = touching_ring(xy, rng)
                    if small is not None:
                        parts.append((small, True, 10.0 * lev, cid))
                        cid += 1
    return parts


def touching_ring(ring, rng):
    """A small ring outside ``ring`` sharing one of its vertices (a saddle of one level), or None
    where it would cross ``ring`` elsewhere. Same 1/256 grid."""
    poly = shapely.Polygon(ring)
    n = len(ring)
    for k in rng.permutation(n)[:8]:
        v = ring[k]
        tangent = ring[(k + 1) % n] - ring[k - 1]
        normal = np.array([tangent[1], -tangent[0]]) / np.hypot(*tangent)
        if poly.contains(shapely.Point(v + 0.5 * normal)):
            normal = -normal
        rho = rng.uniform(6.0, 20.0)
        m = int(rng.integers(12, 30))
        t = np.pi + np.arange(m) * 2 * np.pi / m            # starts at v
        centre = v + rho * normal
        axis = np.arctan2(normal[1], normal[0])
        small = centre + rho * np.column_stack([np.cos(t + axis), np.sin(t + axis)])
        small = np.round(small * 256) / 256
        small[0] = v
        if len(np.unique(small, axis=0)) < m:
            continue
        touch = shapely.LinearRing(ring).intersection(shapely.LinearRing(small))
        if touch.geom_type == "Point" and touch.distance(shapely.Point(v)) < 1e-12 \
                and not poly.intersects(shapely.Polygon(small).buffer(-1e-3)):
            return small if rng.random() < 0.5 else small[::-1]
    return None


def branch_lines(br, origin):
    return np.array([shapely.LineString(br.coords[br.offsets[k]:br.offsets[k + 1]] + origin)
                     for k in range(len(br))], dtype=object)


@SETTINGS
@given(contour_sets())
def test_topology_classes_heights_arcs(parts):
    res = skeleton(parts, threshold=5.0)
    by_level = {}
    for xy, closed, z, cid in parts:
        by_level.setdefault(z, []).append((xy, closed, cid))
    levels = sorted(by_level)
    for lay in res.layers:
        contours = [shapely.LineString(np.vstack([xy, xy[:1]]) if closed else xy)
                    for xy, closed, _ in by_level[lay.elevation]]
        tree = shapely.STRtree(contours)
        rings = {cid: shapely.Polygon(xy) for xy, closed, cid in by_level[lay.elevation] if closed}
        # every skeleton vertex within the data's extent (SPEC §3: edges clipped to it)
        allxy = np.vstack([xy for xy, _, _, _ in parts])
        lo, hi = allxy.min(axis=0), allxy.max(axis=0)
        span = float(np.hypot(*(hi - lo)))
        for br in (lay.kept, lay.pruned):
            world = br.coords + res.origin
            assert ((world >= lo - 1e-9 * span) & (world <= hi + 1e-9 * span)).all()
            # one class and one contour per branch: residuals are finite on one part, infinite
            # between parts (background), never mixed (SPEC §6, §7, §9)
            bg = br.cls == BACKGROUND
            assert np.isinf(br.residual_min[bg]).all() and np.isfinite(br.residual_max[~bg]).all()
        for br in (lay.kept, lay.pruned):
            lines = branch_lines(br, res.origin)
            # no skeleton edge crosses a contour of its level
            assert tree.query(lines, predicate="intersects").size == 0
            for line, cls, cid in zip(lines, br.cls, br.contour_id):
                if cls == BACKGROUND:
                    assert cid == -1
                    continue
                if cid in rings:
                    # internal edges inside their ring, external ones outside
                    if cls == INTERNAL:
                        assert rings[cid].buffer(1e-6).contains(line)
                    else:
                        assert cls == EXTERNAL and not rings[cid].buffer(-1e-6).intersects(line)
                else:
                    assert cls == EXTERNAL           # an open part has no inside
        # pruning is idempotent: what is kept passes the threshold again, what is pruned never
        # (unbounded branches, SPEC §15, are pruned whatever their residual)
        assert (lay.kept.residual_min >= 5.0).all() and lay.kept.bounded.all()
        assert (lay.pruned.residual_max[lay.pruned.bounded] < 5.0).all()
    # every branch carries its level's Z
    tables = {t.name: t for t in result_tables(res)}
    for name in ("skeleton", "pruned", "crust"):
        t = tables[name]
        elevation = next(c.values for c in t.columns if c.name == "elevation")
        assert np.array_equal(t.coords[:, 2], elevation[t.ids])
    # arcs join consecutive levels only
    below = dict(zip(levels[1:], levels[:-1]))
    assert all(below[u] == lo for u, lo in zip(res.arcs.z_upper, res.arcs.z_lower))


@SETTINGS
@given(contour_sets(), st.floats(0.5, 40.0), st.floats(1.1, 4.0))
def test_pruning_monotone_and_length_preserving(parts, t1, factor):
    # without §14's medial sampling, whose shortest split follows the threshold too
    a = skeleton(parts, threshold=t1, medial_sampling=False)
    b = skeleton(parts, threshold=t1 * factor, medial_sampling=False)
    for la, lb in zip(a.layers, b.layers):
        assert lb.kept.length.sum() <= la.kept.length.sum() + 1e-9
        total_a = la.kept.length.sum() + la.pruned.length.sum()
        total_b = lb.kept.length.sum() + lb.pruned.length.sum()
        assert np.isclose(total_a, total_b)
        assert lb.report.kept_edges <= la.report.kept_edges


@SETTINGS
@given(contour_sets(), st.integers(0, 2 ** 31 - 1))
def test_invariant_under_translation_and_reordering(parts, seed):
    rng = np.random.default_rng(seed)
    base = skeleton(parts)
    shift = np.array([1e7, -3e6])
    moved = skeleton([(xy + shift, c, z, cid) for xy, c, z, cid in parts])
    for la, lb in zip(base.layers, moved.layers):
        assert np.array_equal(la.kept.coords, lb.kept.coords)
        assert np.array_equal(la.pruned.coords, lb.pruned.coords)
        assert np.array_equal(la.kept.contour_id, lb.kept.contour_id)
    order = rng.permutation(len(parts))
    shuffled = skeleton([parts[i] for i in order])

    def signature(res):
        out = []
        for lay in res.layers:
            for which, br in (("k", lay.kept), ("p", lay.pruned)):
                for k in range(len(br)):
                    pts = np.round(br.coords[br.offsets[k]:br.offsets[k + 1]] + res.origin, 5)
                    if np.array_equal(pts[0], pts[-1]):     # a cycle starts anywhere: its
                        low = tuple(min(map(tuple, pts)))      # lowest vertex stands for it
                        ends = [low, low]
                    else:
                        ends = sorted([tuple(pts[0]), tuple(pts[-1])])
                    out.append((lay.elevation, which, int(br.cls[k]), int(br.contour_id[k]),
                                round(float(br.length[k]), 5), tuple(ends)))
        return sorted(out)

    assert signature(base) == signature(shuffled)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2 ** 31 - 1), st.integers(1, 4), st.integers(80, 300))
def test_one_step_crust_equals_abe(seed, n_curves, n_samples):
    # closed curves: on the gap edge joining the two ends of an open curve the two crusts can
    # differ (seen in 9 of 300 random sets, always that edge): the one-step test looks at v
    # and w only, while another Voronoi vertex can fill every circle through the two ends
    xy = random_curves(np.random.default_rng(seed), n_curves, n_samples, closed_share=1.0)
    tri = triangulation(xy)
    crust = one_step_crust(xy, tri)
    mine = set(zip(np.minimum(tri.p, tri.q)[crust].tolist(), np.maximum(tri.p, tri.q)[crust].tolist()))
    assert mine == abe_crust(xy)
