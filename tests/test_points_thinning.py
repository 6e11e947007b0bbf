"""Points-mode cleaning: length outliers (SPEC §5.1) and thinning (§5.2), which equals the
one-at-a-time process, written here plainly."""
import heapq
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from terrain_skeleton.core import ContourLayer, Params
from terrain_skeleton.core.geometry import cluster
from terrain_skeleton.core.io.vector import read_xyz
from terrain_skeleton.core.levels import build_layers, extent_of
from terrain_skeleton.core.skeleton.crust import (
    one_step_crust,
    points_crust,
    remove_length_outliers,
    thin_crust,
    triangulation,
)

from paths import shared_file


def thin_one_at_a_time(xy, p, q, crust):
    """SPEC §5.2 literally: while a sample has more than two crust edges, take the lowest-index
    one, keep its straightest pair (largest angle; ties: first pair by edge index), disconnect
    one other edge (the lowest-index one), recount."""
    crust = crust.copy()
    at = {}
    for e in np.flatnonzero(crust):
        at.setdefault(int(p[e]), set()).add(int(e))
        at.setdefault(int(q[e]), set()).add(int(e))
    heap = [v for v, es in at.items() if len(es) > 2]
    heapq.heapify(heap)
    cut = 0
    while heap:
        v = heap[0]
        es = sorted(at[v])
        if len(es) <= 2:
            heapq.heappop(heap)
            continue
        direction = {}
        for e in es:
            w = int(q[e]) if int(p[e]) == v else int(p[e])
            direction[e] = math.atan2(xy[w, 1] - xy[v, 1], xy[w, 0] - xy[v, 0])
        best, pair = -1.0, None
        for i in range(len(es)):
            for j in range(i + 1, len(es)):
                d = abs(direction[es[i]] - direction[es[j]])
                d = 2 * math.pi - d if d > math.pi else d
                if d > best:
                    best, pair = d, (es[i], es[j])
        victim = min(e for e in es if e not in pair)
        crust[victim] = False
        at[int(p[victim])].discard(victim)
        at[int(q[victim])].discard(victim)
        cut += 1
    return crust, cut


def crust_of(xy, sigma=6.0):
    tri = triangulation(xy)
    crust = one_step_crust(xy, tri)
    crust, _ = remove_length_outliers(xy, tri.p, tri.q, crust, sigma)
    return tri.p, tri.q, crust


def degrees(n, p, q, crust):
    return np.bincount(p[crust], minlength=n) + np.bincount(q[crust], minlength=n)


@pytest.mark.parametrize("gap", [40, 90, 120])
def test_gap_of_an_open_curve_is_a_length_outlier(gap):
    # samples every 2 degrees on a circle with a gap: the one-step crust closes the gap with a
    # chord 35-85 times longer than the other edges; mean + 6 sigma drops it: one open chain
    t = np.radians(np.arange(0, 360 - gap + 0.01, 2.0))
    xy = 100 * np.column_stack([np.cos(t), np.sin(t)])
    n = len(xy)
    layer = ContourLayer(0.0, 0, xy, np.arange(n + 1), np.zeros(n, dtype=bool),
                         np.full(n, -1, dtype=np.int64), np.zeros(n, dtype=np.int64))
    tri = triangulation(xy)
    crust = one_step_crust(xy, tri)
    assert crust.sum() == n                      # the ring closed by the chord
    chains = points_crust(layer, Params(mode="points"), 1e-9)[4]
    order, offsets, closed = chains
    assert closed.tolist() == [False] and len(order) == n
    ends = {int(order[0]), int(order[-1])}
    assert ends == {0, n - 1}                    # the chain runs from one end of the arc to the other
    # with a limit no edge reaches, the chord stays and the chain is a ring
    assert points_crust(layer, Params(mode="points", outlier_sigma=1e6), 1e-9)[4][2].tolist() == [True]


def test_star_keeps_the_straightest_pair():
    # a sample with five crust edges: the pair at 170 degrees stays, whatever the edge order
    angles = np.radians([0.0, 170.0, 60.0, 100.0, 250.0])
    xy = np.vstack([[0.0, 0.0], np.column_stack([np.cos(angles), np.sin(angles)])])
    p = np.zeros(5, dtype=np.int64)
    q = np.arange(1, 6)
    for perm in ([0, 1, 2, 3, 4], [4, 3, 2, 1, 0], [2, 0, 4, 1, 3]):
        pp, qq = p[perm], q[perm]
        out, cut = thin_crust(xy, pp, qq, np.ones(5, dtype=bool))
        assert cut == 3 and set(qq[out]) == {1, 2}


def test_one_cut_relieves_both_samples():
    # sample 0 cuts its edge to sample 1 (not in its straightest pair, 2-0-3); that leaves
    # sample 1 two edges, so nothing more is cut; deciding both at once also cut 1-5, in
    # sample 1's straightest pair 0-1-4's stead, leaving sample 1 one edge
    xy = np.array([[0.0, 0.0], [0.2, 1.0], [-1.0, 0.0], [1.0, 0.05], [0.2, 2.0], [1.2, 1.1]])
    p = np.array([0, 0, 0, 1, 1])
    q = np.array([1, 2, 3, 4, 5])
    crust = np.ones(5, dtype=bool)
    ref, ref_cut = thin_one_at_a_time(xy, p, q, crust)
    out, cut = thin_crust(xy, p, q, crust)
    assert ref.tolist() == [False, True, True, True, True] and ref_cut == 1
    assert out.tolist() == ref.tolist() and cut == 1


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2 ** 31 - 1), st.integers(30, 400), st.sampled_from(["uniform", "curves", "grid"]))
def test_random_point_sets_equal_one_at_a_time(seed, n, kind):
    rng = np.random.default_rng(seed)
    if kind == "uniform":
        xy = rng.uniform(0, 100, (n, 2))
    elif kind == "curves":        # noisy nested curves: the over-full samples of real crusts
        t = rng.uniform(0, 2 * np.pi, n)
        r = rng.choice([20.0, 26.0, 31.0], n) * (1 + 0.08 * rng.standard_normal(n))
        xy = np.column_stack([r * np.cos(t), r * np.sin(t)])
    else:                         # grid points: exact ties of angles
        xy = rng.integers(0, 12, (n, 2)).astype(float)
    xy = xy[np.unique(cluster(xy, 1e-9))]
    if len(xy) < 3 or np.linalg.matrix_rank(xy - xy[0]) < 2:
        return
    # the one-step crust of random points has many over-full samples; thin it even at sigma 1
    p, q, crust = crust_of(xy, sigma=rng.choice([1.0, 6.0]))
    crust = crust | (rng.random(len(p)) < 0.2)
    ref, ref_cut = thin_one_at_a_time(xy, p, q, crust)
    out, cut = thin_crust(xy, p, q, crust)
    assert cut == ref_cut and (out == ref).all()
    assert degrees(len(xy), p, q, out).max() <= 2


def test_olinda_points_equal_one_at_a_time():
    c = read_xyz(shared_file("contours", "olinda_5m_points.xyz"), log=lambda m: None)
    layers, _ = build_layers(c.xy, c.offsets, c.closed, c.elevation, c.contour_id, c.part_index)
    _, tol, _ = extent_of(layers)
    total = total_ref = 0
    for lay in layers:
        xy = lay.xy[np.unique(cluster(lay.xy, tol))]
        if len(xy) < 3:
            continue
        p, q, crust = crust_of(xy)
        ref, ref_cut = thin_one_at_a_time(xy, p, q, crust)
        out, cut = thin_crust(xy, p, q, crust)
        assert (out == ref).all(), lay.elevation
        total += cut
        total_ref += ref_cut
    assert total == total_ref
    assert total < 998          # what deciding every over-full sample at once cut
