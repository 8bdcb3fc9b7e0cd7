"""Mesh graph helpers of bbweights.geometry, against scipy's graph routines and plain loops."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, shortest_path

from bbweights.fem import cotangent_laplacian
from bbweights.geometry import mesh_edges, neighbor_range, reached_vertices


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


@pytest.mark.parametrize("rings", [0, 1, 3])
def test_reached_vertices_within_rings_are_those_that_near_a_start(rings):
    rng = np.random.default_rng(rings)
    for trial in range(10):
        n = int(rng.integers(20, 300))
        A = _random_graph(rng, n, int(rng.integers(1, 2 * n)), 3, 2)
        start = rng.choice(n, int(rng.integers(1, 4)), replace=False)
        hops = shortest_path(A, directed=False, unweighted=True, indices=start).min(axis=0)
        np.testing.assert_array_equal(reached_vertices(A + A.T, start, rings=rings), hops <= rings)


def test_a_mesh_laplacian_reaches_its_connected_part():
    V = np.array([[0., 0], [1, 0], [0, 1], [1, 1], [5, 5], [6, 5], [5, 6]])
    T = np.array([[0, 1, 2], [1, 3, 2], [4, 5, 6]])
    L = cotangent_laplacian(V, T)
    assert reached_vertices(L, [3]).tolist() == [True] * 4 + [False] * 3
    assert reached_vertices(L, [3, 6]).all()


@pytest.mark.parametrize("m", [None, 1, 5, 19])  # 19: columns in three chunks, the last one short
def test_neighbor_range_is_each_vertexs_neighbours_min_and_max(m):
    """Against a loop over the vertices, on random graphs with isolated vertices and repeated edges."""
    rng = np.random.default_rng(7 if m is None else m)
    for trial in range(10):
        n = int(rng.integers(5, 200))
        E = rng.integers(0, n, (int(rng.integers(0, 3 * n)), 2))
        E = E[E[:, 0] != E[:, 1]]
        E = np.vstack([E, E[: len(E) // 4]])  # repeated edges change nothing
        W = rng.standard_normal(n if m is None else (n, m))
        lo, hi = neighbor_range(E, W)
        assert lo.shape == hi.shape == W.shape
        for v in range(n):
            nb = np.concatenate([E[E[:, 0] == v, 1], E[E[:, 1] == v, 0]])
            if len(nb):
                np.testing.assert_array_equal(lo[v], W[nb].min(axis=0))
                np.testing.assert_array_equal(hi[v], W[nb].max(axis=0))
            else:
                assert np.all(lo[v] == np.inf) and np.all(hi[v] == -np.inf)


@pytest.mark.parametrize("d", [2, 3])
def test_close_pairs_are_the_kd_trees(d):
    from scipy.spatial import cKDTree

    from bbweights.geometry import close_pairs

    rng = np.random.default_rng(d)
    for trial in range(30):
        A = rng.random((int(rng.integers(1, 80)), d)) * 10.0 ** rng.integers(-3, 4)
        B = np.vstack([rng.random((int(rng.integers(1, 80)), d)) * A.max(), A[: len(A) // 2]])  # some coincide
        B[:3] += 1e-9  # and some within a hair
        r = [0.0, 1e-8, 1e-3, 0.05, 0.3][trial % 5] * float(np.ptp(np.vstack([A, B])))
        i, j, dist = close_pairs(A, B, r)
        M = cKDTree(A).sparse_distance_matrix(cKDTree(B), r, output_type="coo_matrix")
        # The kd-tree drops pairs at distance exactly 0 from its sparse matrix: list them from an exact test.
        zero = np.argwhere(np.all(A[:, None, :] == B[None, :, :], axis=2))
        expected = sorted(set(zip(M.row.tolist(), M.col.tolist())) | set(map(tuple, zero.tolist())))
        assert list(zip(i.tolist(), j.tolist())) == expected
        np.testing.assert_allclose(dist, np.linalg.norm(A[i] - B[j], axis=1))
        assert np.all(dist <= r)


def test_close_pairs_of_empty_or_coincident_sets():
    from bbweights.geometry import close_pairs

    assert all(len(a) == 0 for a in close_pairs(np.zeros((0, 3)), np.ones((4, 3)), 1.0))
    i, j, dist = close_pairs(np.zeros((2, 3)), np.zeros((3, 3)), 0.0)  # every point at one place
    assert len(i) == 6 and np.all(dist == 0)
