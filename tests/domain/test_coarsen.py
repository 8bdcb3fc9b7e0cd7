"""The coarse triangulation of a 2-D domain and its interpolation (the coarse start of bbw)."""
from __future__ import annotations

import numpy as np
import pytest

from bbweights.domain import triangulate_outline
from bbweights.domain.coarsen import coarse_triangulation
from bbweights.domain.transfer import locate_in_simplices
from bbweights.errors import MeshError


@pytest.fixture(scope="module")
def annulus():
    """A square with a square hole, finely triangulated by Triangle."""
    outer = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    inner = np.array([[0.4, 0.4], [0.6, 0.4], [0.6, 0.6], [0.4, 0.6]])
    segments = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4]])
    V, T = triangulate_outline(np.vstack([outer, inner]), segments=segments, max_area=2e-4)
    return V, T


def test_the_coarse_mesh_keeps_the_boundary_the_hole_and_the_kept_vertices(annulus):
    V, T = annulus
    keep = np.array([len(V) // 2, len(V) // 3])
    C = coarse_triangulation(V, T, keep, factor=16)
    assert len(C.vertices) < len(V) / 4
    np.testing.assert_array_equal(C.vertices[C.kept], V[keep])
    # Every coarse triangle lies in the fine mesh: its centroid in a fine triangle, none in the hole.
    centroids = C.vertices[C.triangles].mean(axis=1)
    inside, _ = locate_in_simplices(V, T, centroids)
    assert np.all(inside >= 0)
    in_hole = np.all((centroids > 0.4) & (centroids < 0.6), axis=1)
    assert not in_hole.any()
    # The same area: the boundary is kept, so the coarse triangles tile exactly the fine region.
    def area(P, F):
        a, b, c = P[F[:, 0]], P[F[:, 1]], P[F[:, 2]]
        return 0.5 * np.abs((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0]).sum()
    assert area(C.vertices, C.triangles) == pytest.approx(area(V, T), rel=1e-12)
    assert area(V, T) == pytest.approx(1.0 - 0.04, rel=1e-12)


def test_the_interpolation_reproduces_linear_functions(annulus):
    V, T = annulus
    C = coarse_triangulation(V, T, np.zeros(0, dtype=np.int64), factor=16)
    R = C.interpolation(V)
    assert R.shape == (len(V), len(C.vertices))
    assert R.min() >= 0
    np.testing.assert_allclose(np.asarray(R.sum(axis=1)).ravel(), 1.0, atol=1e-12)
    f = lambda P: 0.3 + 2.0 * P[:, 0] - 1.5 * P[:, 1]  # noqa: E731
    np.testing.assert_allclose(R @ f(C.vertices), f(V), atol=1e-9)


def test_tetrahedra_are_refused():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    with pytest.raises(MeshError, match="2-D"):
        coarse_triangulation(V, np.array([[0, 1, 2, 3]]), np.zeros(0, dtype=np.int64), factor=4)
