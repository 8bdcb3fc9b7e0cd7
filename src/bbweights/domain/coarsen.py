"""A coarser triangulation of a 2-D domain, and the interpolation from it back to the domain's vertices.

The bounded biharmonic weights of a fine mesh start best from the weights of
a coarser mesh of the same shape (:mod:`bbweights.methods.bbw`'s coarse
start): a weight's support grows by about two rings of vertices per
active-set step, so a start whose zero set is already close to the final one
saves most of the steps. The coarser mesh keeps the domain's boundary (every
boundary vertex and edge, so holes stay holes) and the vertices that carry
boundary conditions, and fills the rest with Triangle's quality triangles of
a given larger area (:func:`~.triangulate.retriangulate_boundary`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import MeshError
from ..geometry import simplex_signed_volumes
from .transfer import locate_in_simplices, rows_matrix
from .triangulate import retriangulate_boundary


@dataclass(frozen=True, eq=False)
class CoarseMesh:
    """A coarser triangulation of a 2-D domain (see :func:`coarse_triangulation`).

    Attributes
    ----------
    vertices : (nc, 2) float
        Its vertices: the domain's boundary vertices first, then the kept
        vertices, then Triangle's.
    triangles : (tc, 3) int
        Its triangles, inside the domain.
    kept : (k,) int
        The coarse vertex of each kept domain vertex, in the order given.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    kept: np.ndarray

    def interpolation(self, X: np.ndarray) -> sp.csr_matrix:
        """``(len(X), nc)`` rows interpolating coarse vertex values at the points ``X (k, 2)``.

        Each row holds the point's barycentric coordinates in the coarse
        triangle containing it, or a 1 at the nearest coarse vertex for a
        point in none (on a curved stretch of boundary that the coarse edges
        cut off): non-negative rows summing to one.
        """
        X = np.asarray(X, dtype=float)
        tri, bary = locate_in_simplices(self.vertices, self.triangles, X, tol=1e-9)
        cols = self.triangles[np.maximum(tri, 0)]
        out = tri < 0
        if out.any():
            from scipy.spatial import cKDTree

            _, nearest = cKDTree(self.vertices).query(X[out])
            cols[out] = nearest[:, None]
            bary[out] = np.array([1.0, 0.0, 0.0])
        return rows_matrix(cols, np.clip(bary, 0.0, None), len(self.vertices))


def coarse_triangulation(V: np.ndarray, T: np.ndarray, keep: np.ndarray, factor: float) -> CoarseMesh:
    """Triangulate the region of the 2-D mesh ``(V, T)`` again, with triangles ``factor`` times as large.

    :func:`~.triangulate.retriangulate_boundary` with a largest area of
    ``factor`` times the mesh's mean triangle area: Triangle's quality
    triangles (angles of at least 30 degrees) inside the boundary loops (holes
    stay holes), with the kept vertices.

    Parameters
    ----------
    V : (n, 2) or (n, 3) float
        Vertices (a third column must be constant).
    T : (t, 3) int
        Triangles.
    keep : (k,) int
        Vertices that must be vertices of the coarse mesh too (those with
        boundary conditions); boundary vertices always are.
    factor : float
        The coarse triangles' largest area, relative to the mesh's mean
        triangle area (> 1).

    Returns
    -------
    CoarseMesh

    Raises
    ------
    MeshError
        Not a planar triangle mesh, or Triangle could not mesh its boundary.

    Examples
    --------
    >>> from bbweights.domain import triangulate_outline
    >>> V, T = triangulate_outline(np.array([[0., 0], [1, 0], [1, 1], [0, 1]]), max_area=1e-3)
    >>> C = coarse_triangulation(V, T, keep=np.array([len(V) - 1]), factor=16)
    >>> len(C.vertices) < len(V) / 2, bool(np.all(C.vertices[C.kept] == V[-1]))
    (True, True)
    """
    V = np.asarray(V, dtype=float)
    T = np.asarray(T, dtype=np.int64)
    if V.ndim != 2 or V.shape[1] not in (2, 3) or T.ndim != 2 or T.shape[1] != 3:
        raise MeshError(f"a coarse triangulation needs a 2-D triangle mesh, got vertices of shape {V.shape} and "
                        f"elements of shape {T.shape}")
    area = float(factor) * float(np.abs(simplex_signed_volumes(V[:, :2], T)).mean())
    Vc, Tc, kept = retriangulate_boundary(V, T, keep, max_area=area)
    return CoarseMesh(vertices=Vc, triangles=Tc, kept=kept)


__all__ = ["CoarseMesh", "coarse_triangulation"]
