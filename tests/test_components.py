"""components (pointer jumping in numpy for small graphs, scipy for large) against a
breadth-first search written here and against scipy's numbering."""
import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from terrain_skeleton.core import components as cmod
from terrain_skeleton.core.components import components


def search_reference(a, b, n):
    """Components by a breadth-first search from each unseen vertex in ascending order:
    numbered in the order of their smallest vertex."""
    adj = [[] for _ in range(n)]
    for x, y in zip(a.tolist(), b.tolist()):
        adj[x].append(y)
        adj[y].append(x)
    labels = [-1] * n
    count = 0
    for s in range(n):
        if labels[s] >= 0:
            continue
        labels[s] = count
        queue = [s]
        while queue:
            x = queue.pop()
            for y in adj[x]:
                if labels[y] < 0:
                    labels[y] = count
                    queue.append(y)
        count += 1
    return count, np.array(labels, dtype=np.int64)


def test_hand_checked():
    # {0, 4}, {1, 3}, {2}; a self-loop and a repeated edge change nothing
    count, labels = components(np.array([3, 4, 2, 0]), np.array([1, 0, 2, 4]), 5)
    assert count == 3
    assert labels.tolist() == [0, 1, 2, 1, 0]


def test_no_edges_and_no_vertices():
    count, labels = components(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), 4)
    assert count == 4 and labels.tolist() == [0, 1, 2, 3]
    count, labels = components(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), 0)
    assert count == 0 and len(labels) == 0


@pytest.mark.parametrize("n, edges", [(50, 30), (400, 380), (3000, 2500), (5000, 6000)])
def test_random_graphs_as_a_search_and_scipy(n, edges):
    rng = np.random.default_rng(n)
    a, b = rng.integers(0, n, edges), rng.integers(0, n, edges)
    want_count, want = search_reference(a, b, n)
    count, labels = components(a, b, n)
    assert count == want_count
    np.testing.assert_array_equal(labels, want)
    sc_count, sc = connected_components(coo_matrix((np.ones(edges), (a, b)), shape=(n, n)), directed=False)
    assert sc_count == count
    np.testing.assert_array_equal(sc, labels)


def test_long_chain_shuffled_both_paths(monkeypatch):
    # a path through a random permutation of the vertices: one component, many hooking rounds
    rng = np.random.default_rng(7)
    n = 3000
    perm = rng.permutation(n)
    a, b = perm[:-1], perm[1:]
    for limit in (n, 0):                      # the numpy path, then scipy's
        monkeypatch.setattr(cmod, "SMALL_GRAPH", limit)
        count, labels = components(a, b, n)
        assert count == 1 and not labels.any()
