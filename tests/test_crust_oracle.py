"""The one-step crust (SPEC §4) against the Amenta–Bern–Eppstein crust, computed here
independently and from its definition: Delaunay edge pq is crust iff some circle through p
and q holds no sample and no Voronoi vertex strictly inside."""
import numpy as np
import pytest
from scipy.spatial import Delaunay

from terrain_skeleton.core.skeleton.crust import one_step_crust, triangulation


def abe_crust(samples, chunk=256):
    """ABE crust by its definition, as a feasibility test per Delaunay edge.

    The circles through p and q that hold no sample are those centred on pq's Voronoi edge,
    c(t) = v + t·d for t in [0, 1] (d = w - v), or t >= 0 along the outward ray of a hull edge.
    A Voronoi vertex u is not strictly inside circle(c) iff |c - u|² >= |c - p|², which is
    linear in t: A + B·t >= 0 with A = |u|² - |p|² - 2 v·(u - p), B = -2 d·(u - p). The edge is
    crust iff these half-lines, for every u, leave some t. (Computed in coordinates relative to
    p; the triangulation of samples ∪ Voronoi vertices is not needed.)
    """
    tri = Delaunay(samples)
    s, nb = tri.simplices, tri.neighbors
    ta, tb, tc = samples[s[:, 0]], samples[s[:, 1]], samples[s[:, 2]]
    m2 = np.stack([tb - ta, tc - ta], axis=1) * 2.0
    rhs = np.stack([(tb * tb).sum(1) - (ta * ta).sum(1), (tc * tc).sum(1) - (ta * ta).sum(1)], axis=1)
    centres = np.linalg.solve(m2, rhs[..., None])[..., 0]
    t = np.repeat(np.arange(len(s)), 3)
    k = np.tile(np.arange(3), len(s))
    other = nb.ravel()
    keep = (other == -1) | (t < other)
    t, k, other = t[keep], k[keep], other[keep]
    p, q, apex = s[t, (k + 1) % 3], s[t, (k + 2) % 3], s[t, k]
    v = centres[t]
    hull = other < 0
    d = np.where(hull[:, None], 0.0, centres[np.maximum(other, 0)] - v)
    pq = samples[q] - samples[p]
    normal = np.column_stack([-pq[:, 1], pq[:, 0]])
    away = ((samples[apex] - samples[p]) * normal).sum(1) > 0
    normal[away] *= -1
    d[hull] = normal[hull]
    tmax = np.where(hull, np.inf, 1.0)
    edges = set()
    for i in range(0, len(p), chunk):
        sl = slice(i, i + chunk)
        p_xy = samples[p[sl]][:, None, :]
        u_rel = centres[None, :, :] - p_xy                    # Voronoi vertices relative to p
        v_rel = (v[sl] - samples[p[sl]])[:, None, :]
        qa = (u_rel * u_rel).sum(-1) - 2.0 * (v_rel * u_rel).sum(-1)
        qb = -2.0 * (d[sl][:, None, :] * u_rel).sum(-1)
        scale = (u_rel * u_rel).sum(-1).max(axis=1) + 1.0
        eps = 1e-9 * scale[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            r = -qa / qb
        lo = np.max(np.where(qb > 0, r, -np.inf), axis=1, initial=-np.inf)
        hi = np.min(np.where(qb < 0, r, np.inf), axis=1, initial=np.inf)
        flat_ok = np.all(np.where(qb == 0, qa >= -eps, True), axis=1)
        lo = np.maximum(lo, 0.0)
        hi = np.minimum(hi, tmax[sl])
        ok = flat_ok & (lo <= hi + 1e-9)
        for a, b in zip(p[sl][ok].tolist(), q[sl][ok].tolist()):
            edges.add((min(a, b), max(a, b)))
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
