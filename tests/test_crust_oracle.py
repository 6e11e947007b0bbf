"""The one-step crust (SPEC §4) against the Amenta–Bern–Eppstein crust, computed here
independently: Delaunay edges between two samples in the triangulation of samples ∪ Voronoi
vertices."""
import numpy as np
import pytest
from scipy.spatial import Delaunay

from terrain_skeleton.core.skeleton import one_step_crust, triangulation


def abe_crust(samples):
    tri = Delaunay(samples)
    s = tri.simplices
    A, B, C = samples[s[:, 0]], samples[s[:, 1]], samples[s[:, 2]]
    # circumcentres by Cramer's rule on the perpendicular-bisector equations
    M = np.stack([B - A, C - A], axis=1) * 2.0
    rhs = np.stack([(B * B).sum(1) - (A * A).sum(1), (C * C).sum(1) - (A * A).sum(1)], axis=1)
    centres = np.linalg.solve(M, rhs[..., None])[..., 0]
    both = np.vstack([samples, centres])
    t2 = Delaunay(both).simplices
    n = len(samples)
    edges = set()
    for a, b in ((0, 1), (1, 2), (2, 0)):
        u, v = t2[:, a], t2[:, b]
        ok = (u < n) & (v < n)
        edges.update(zip(np.minimum(u[ok], v[ok]).tolist(), np.maximum(u[ok], v[ok]).tolist()))
    return edges


def random_curves(rng, n_curves, n_samples, closed_share=0.7):
    """Random smooth curves (by default 70 % closed), irregularly sampled: jittered parameter steps keep
    samples apart, so that both triangulations are well conditioned; curves side by side."""
    pts = []
    for k in range(n_curves):
        m = 5
        amp = rng.uniform(0, 0.25, m) / (1 + np.arange(m))
        ph = rng.uniform(0, 2 * np.pi, m)
        closed = rng.random() < closed_share
        span = 2 * np.pi if closed else rng.uniform(1.0, 4.0)
        t = (np.arange(n_samples) + rng.uniform(-0.4, 0.4, n_samples)) * span / n_samples
        r = 1 + sum(amp[i] * np.cos((i + 1) * t + ph[i]) for i in range(m))
        scale = rng.uniform(0.5, 2.0)
        c = np.array([7.0 * k, rng.uniform(-1, 1)])
        pts.append(np.column_stack([c[0] + scale * r * np.cos(t), c[1] + scale * r * np.sin(t)]))
    return np.concatenate(pts)


@pytest.mark.parametrize("seed", range(8))
def test_one_step_crust_equals_abe_crust(seed):
    rng = np.random.default_rng(seed)
    xy = random_curves(rng, n_curves=1 + seed % 4, n_samples=150 + 40 * seed)
    tri = triangulation(xy)
    crust = one_step_crust(xy, tri)
    mine = set(zip(np.minimum(tri.p, tri.q)[crust].tolist(), np.maximum(tri.p, tri.q)[crust].tolist()))
    oracle = abe_crust(xy)
    assert len(mine) > 0.5 * len(xy)        # a real crust, not an empty agreement
    assert mine == oracle


def test_crust_of_a_dense_circle_is_the_circle():
    t = np.sort(np.random.default_rng(1).uniform(0, 2 * np.pi, 300))
    t = np.unique(np.round(t, 6))
    xy = np.column_stack([np.cos(t) * (1 + 0.01 * np.sin(7 * t)), np.sin(t) * (1 + 0.01 * np.sin(7 * t))])
    tri = triangulation(xy)
    crust = one_step_crust(xy, tri)
    n = len(xy)
    expected = {(i, (i + 1) % n) for i in range(n)}
    got = {(min(a, b), max(a, b)) for a, b in zip(tri.p[crust], tri.q[crust])}
    assert got == {(min(a, b), max(a, b)) for a, b in expected}
