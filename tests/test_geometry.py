"""Mesh graph helpers of bbweights.geometry, against scipy's graph routines."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from bbweights.fem import cotangent_laplacian
from bbweights.geometry import mesh_edges, reached_vertices


def _random_graph(rng, n, t, s, parts):
    """The edges of ``t`` random ``s``-cliques over ``n`` vertices, each inside one of ``parts`` ranges."""
    cut = np.linspace(0, n, parts + 1).astype(int)
    part = rng.integers(0, parts, t)
    lo, hi = cut[part], cut[part + 1]
    E = mesh_edges((lo[:, None] + rng.random((t, s)) * (hi - lo)[:, None]).astype(np.int64))
    return sp.coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(n, n))


@pytest.mark.parametrize("s", [2, 3, 4])
def test_reached_vertices_are_the_components_holding_a_start(s):
    rng = np.random.default_rng(s)
    for trial in range(20):
        n = int(rng.integers(20, 400))
        A = _random_graph(rng, n, int(rng.integers(1, 3 * n)), s, int(rng.integers(1, 6)))
        start = rng.choice(n, int(rng.integers(1, 4)), replace=False)
        _, label = connected_components(A, directed=False)
        expected = np.isin(label, label[start])  # isolated vertices are parts of their own
        np.testing.assert_array_equal(reached_vertices(A + A.T, start), expected)


def test_a_mesh_laplacian_reaches_its_connected_part():
    V = np.array([[0., 0], [1, 0], [0, 1], [1, 1], [5, 5], [6, 5], [5, 6]])
    T = np.array([[0, 1, 2], [1, 3, 2], [4, 5, 6]])
    L = cotangent_laplacian(V, T)
    assert reached_vertices(L, [3]).tolist() == [True] * 4 + [False] * 3
    assert reached_vertices(L, [3, 6]).all()
