"""order_chains (list ranking, no graph search) against a plain walk written here."""
import numpy as np
import pytest

from terrain_skeleton.core.chains import order_chains
from terrain_skeleton.core.geometry import first_index, group_reduce


def walk_reference(u, v, n):
    """Chains of a degree <= 2 graph by walking it vertex by vertex: paths from their smallest
    end, cycles from their smallest vertex along its first-listed edge removed, chains ordered
    by their first vertex."""
    adj = {i: [] for i in range(n)}
    for k, (a, b) in enumerate(zip(u.tolist(), v.tolist())):
        adj[a].append((k, b))
        adj[b].append((k, a))
    seen, chains = set(), []
    comps = []
    for s in range(n):
        if s in seen or not adj[s]:
            continue
        comp, stack = [], [s]
        seen.add(s)
        while stack:
            x = stack.pop()
            comp.append(x)
            for _, y in adj[x]:
                if y not in seen:
                    seen.add(y)
                    stack.append(y)
        comps.append(comp)
    for comp in comps:
        ends = sorted(x for x in comp if len(adj[x]) == 1)
        cycle = not ends
        start = min(comp) if cycle else ends[0]
        cut = min(k for k, _ in adj[start]) if cycle else None
        walk, prev_edge, x = [start], cut, start
        while True:
            nxt = [(k, y) for k, y in adj[x] if k != prev_edge and k != cut]
            if not nxt or (len(walk) > 1 and nxt[0][1] == walk[-2] and len(nxt) == 1 and nxt[0][0] == prev_edge):
                break
            k, y = nxt[0]
            if y in walk:
                break
            walk.append(y)
            prev_edge, x = k, y
        chains.append((walk, cycle))
    chains.sort(key=lambda c: c[0][0])
    return chains


def random_chains(rng, n):
    perm = rng.permutation(n)
    u, v, i = [], [], 0
    while i < n:
        grp = perm[i:i + int(rng.integers(1, 15))]
        i += len(grp)
        u += list(grp[:-1])
        v += list(grp[1:])
        if len(grp) >= 3 and rng.random() < 0.4:
            u.append(grp[-1])
            v.append(grp[0])
    u, v = np.array(u, dtype=np.int64), np.array(v, dtype=np.int64)
    flip = rng.random(len(u)) < 0.5
    shuffle = rng.permutation(len(u))
    return np.where(flip, v, u)[shuffle], np.where(flip, u, v)[shuffle]


@pytest.mark.parametrize("seed", range(40))
def test_order_chains_matches_a_plain_walk(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 80))
    u, v = random_chains(rng, n)
    order, offsets, closed = order_chains(u, v, n + 2)
    ref = walk_reference(u, v, n + 2)
    assert len(closed) == len(ref)
    for k, (walk, cycle) in enumerate(ref):
        assert order[offsets[k]:offsets[k + 1]].tolist() == walk
        assert bool(closed[k]) == cycle


def test_one_long_path_and_a_long_cycle():
    n = 5000
    u = np.arange(n - 1)
    order, offsets, closed = order_chains(u[::-1], u[::-1] + 1, n)
    assert order.tolist() == list(range(n)) and not closed[0]
    ring = np.arange(n)
    order, offsets, closed = order_chains(ring, (ring + 1) % n, n)
    assert closed.tolist() == [True] and sorted(order.tolist()) == list(range(n)) and order[0] == 0


def test_group_reductions():
    labels = np.array([2, 0, 2, 2, 0])
    values = np.array([5.0, -1.0, 7.0, 3.0, 4.0])
    assert group_reduce(np.minimum, labels, values, 4, np.inf).tolist() == [-1.0, np.inf, 3.0, np.inf]
    assert group_reduce(np.maximum, labels, values, 3, -np.inf).tolist() == [4.0, -np.inf, 7.0]
    assert first_index(labels, 3, np.arange(5), 99).tolist() == [1, 99, 0]
