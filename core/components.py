"""Connected components of an undirected graph given by its edges, numbered as
``scipy.sparse.csgraph.connected_components`` numbers them: in the order of each component's
smallest vertex.

Faces of a level's triangulation, merged samples and chains all ask for components, most of
them of small graphs (a level of a few rings has a few hundred triangles), where scipy's
validation of the sparse matrix costs far more than the search: there the components come from
pointer jumping in numpy; larger graphs go to scipy (docs/performance.md).
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

#: graphs of at most this many vertices are labelled in numpy, larger ones by scipy
SMALL_GRAPH = 4096


def components(a: np.ndarray, b: np.ndarray, n: int) -> tuple[int, np.ndarray]:
    """Connected components of the undirected graph with edges (a[i], b[i]) over vertices
    ``0..n-1``.

    Returns
    -------
    count : int, number of components (a vertex without edges is one)
    labels : (n,) int array, the component of each vertex, components numbered in the order
        of their smallest vertex (as scipy numbers them)

    Notes
    -----
    The numpy path hooks, in rounds, the larger root of every edge whose ends have different
    roots under the smaller one (any of them: roots only ever point to smaller vertices, so no
    cycle forms), then jumps pointers until every vertex points at its root. The smallest
    vertex of a component is never hooked, so it ends as the root of all of it. Triangle
    meshes and chains take a handful of rounds (each O(e + n)).
    """
    a = np.asarray(a, dtype=np.int64).ravel()
    b = np.asarray(b, dtype=np.int64).ravel()
    if n > SMALL_GRAPH:
        # the sparse matrix in scipy's own form (CSR, float data): from a COO matrix of int8
        # scipy's conversion and copy cost as much as the search
        order = np.argsort(a, kind="stable")
        index = np.int32 if n <= np.iinfo(np.int32).max else np.int64
        indptr = np.zeros(n + 1, dtype=index)
        np.cumsum(np.bincount(a, minlength=n), out=indptr[1:])
        graph = csr_matrix((np.ones(len(a)), b[order].astype(index), indptr), shape=(n, n))
        count, labels = connected_components(graph, directed=False)
        return int(count), labels
    root = np.arange(n, dtype=np.int64)
    while len(a):
        ra, rb = root[a], root[b]
        live = ra != rb
        if not live.any():
            break
        a, b, ra, rb = a[live], b[live], ra[live], rb[live]
        root[np.maximum(ra, rb)] = np.minimum(ra, rb)
        while True:
            jumped = root[root]
            if np.array_equal(jumped, root):
                break
            root = jumped
    first, labels = np.unique(root, return_inverse=True)
    return len(first), labels.astype(np.int32)
