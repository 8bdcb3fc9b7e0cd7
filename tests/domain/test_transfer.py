"""Point location in simplices (bbweights.domain.transfer), against a brute-force reading of its rule."""
from __future__ import annotations

import numpy as np
import pytest

from bbweights.domain.transfer import locate_in_simplices


def brute_force(V, T, X):
    """Every point against every simplex: each point's largest smallest barycentric coordinate."""
    P = V[T]
    M = np.transpose(P[:, 1:] - P[:, :1], (0, 2, 1))
    lam = np.linalg.solve(M[None], (X[:, None, :] - P[None, :, 0])[..., None])[..., 0]
    lam = np.concatenate([1.0 - lam.sum(axis=2, keepdims=True), lam], axis=2)  # (k, t, d + 1)
    return lam.min(axis=2).max(axis=1)


@pytest.mark.parametrize("dim", [2, 3])
def test_the_containing_simplex_is_the_best_one(dim):
    # A jittered grid cut into simplices, queried at random points, at the vertices, edge midpoints and
    # face centroids (shared by several simplices), next to those, and outside: each point gets a simplex whose smallest
    # barycentric coordinate is the largest any simplex gives it (to rounding), the coordinates rebuild
    # it, and coincident points (a shuffled copy) get the same answer. Triangles take their candidates
    # from a grid of their boxes, tetrahedra from a tree of the vertices.
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(dim)
    g = np.stack(np.meshgrid(*[np.arange(4.0)] * dim, indexing="ij"), axis=-1).reshape(-1, dim)
    V = g + rng.uniform(-0.2, 0.2, g.shape)
    T = Delaunay(V).simplices.astype(np.int64)
    face = V[T[:, :dim]].mean(axis=1)
    # Face centroids moved 5e-11 into their simplex (inside the neighbour across too, within the slack),
    # where their nearest vertex is one of its corners (its simplices are the first candidates): the
    # simplex they are inside of wins.
    nudged = face + 5e-11 * (V[T[:, dim]] - face)
    nearest = np.argmin(((nudged[:, None, :] - V[None]) ** 2).sum(axis=2), axis=1)
    nudged = nudged[(T == nearest[:, None]).any(axis=1)]
    assert len(nudged) > 5
    X = np.vstack([rng.uniform(V.min(0) - 0.3, V.max(0) + 0.3, (400, dim)), V, 0.5 * (V[T[:, 0]] + V[T[:, 1]]),
                   face, nudged])
    tet, bary = locate_in_simplices(V, T, X)
    best = brute_force(V, T, X)
    inside = tet >= 0
    clear = np.abs(best) > 1e-9  # away from the hull's boundary, where "inside" is rounding
    np.testing.assert_array_equal(inside[clear], best[clear] >= 0)
    assert inside.sum() > 300 and (~inside).sum() > 10
    np.testing.assert_allclose(bary[inside].min(axis=1), best[inside], atol=1e-13)
    np.testing.assert_allclose(np.einsum("ki,kij->kj", bary[inside], V[T[tet[inside]]]), X[inside], atol=1e-12)
    assert not bary[~inside].any()
    perm = rng.permutation(len(X))
    again, _ = locate_in_simplices(V, T, np.vstack([X, X[perm]]))
    np.testing.assert_array_equal(again[len(X):], tet[perm])


@pytest.mark.parametrize("dim", [2, 3])
def test_points_within_the_slack_outside_a_simplex_are_in_it(dim):
    # A long right simplex whose face opposite corner 1 lies on its bounding box (x = 0): points outside
    # that face by half the slack in corner 1's coordinate (x = -0.5 tol * 40, outside the box) are located
    # in it, points outside by twice the slack are not.
    V = np.vstack([np.zeros(dim), np.diag([40.0] + [0.01] * (dim - 1))])
    T = np.arange(dim + 1)[None]
    face = np.delete(V, 1, axis=0).mean(axis=0)
    tol = 1e-10
    X = np.array([face - np.r_[s * tol * 40.0, np.zeros(dim - 1)] for s in (0.5, 2.0, -0.5)])
    tet, bary = locate_in_simplices(V, T, X, tol=tol)
    assert tet.tolist() == [0, -1, 0]
    np.testing.assert_allclose(bary[[0, 2], 1], [-0.5 * tol, 0.5 * tol], rtol=1e-6)
