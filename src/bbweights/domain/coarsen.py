"""A coarser triangulation of a 2-D domain, and the interpolation from it back to the domain's vertices.

The bounded biharmonic weights of a fine mesh start best from the weights of
a coarser mesh of the same shape (:mod:`bbweights.methods.bbw`'s coarse
start): a weight's support grows by about two rings of vertices per
active-set step, so a start whose zero set is already close to the final one
saves most of the steps. The coarser mesh keeps the domain's boundary (every
boundary vertex and edge, so holes stay holes) and the vertices that carry
boundary conditions, and fills the rest with Triangle's quality
triangles of a given larger area.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import MeshError
from ..geometry import simplex_signed_volumes
from .transfer import locate_in_simplices, rows_matrix
from .validate import boundary_edges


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

    Parameters
    ----------
    V : (n, 2) float
        Vertices.
    T : (t, 3) int
        Triangles of a mesh whose boundary edges form closed loops.
    keep : (k,) int
        Vertices that must be vertices of the coarse mesh too (those with
        boundary conditions); boundary vertices always are.
    factor : float
        The coarse triangles' largest area, relative to the mesh's mean
        triangle area (> 1).

    Returns
    -------
    CoarseMesh
        Triangle's quality triangulation (angles of at least 30 degrees) of
        the boundary loops with the kept vertices inside; triangles of the
        loops' holes are left out (those whose centroid lies in no triangle
        of ``T``).

    Raises
    ------
    MeshError
        Triangle could not triangulate the boundary (e.g. boundary loops that
        cross), or nothing was left.

    Examples
    --------
    >>> x = np.linspace(0, 1, 9)
    >>> V = np.column_stack([np.tile(x, 9), np.repeat(x, 9)])
    >>> i = np.arange(81).reshape(9, 9)
    >>> a, b, c, d = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, 1:].ravel(), i[1:, :-1].ravel()
    >>> T = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    >>> C = coarse_triangulation(V, T, keep=np.array([40]), factor=4)
    >>> len(C.vertices) < len(V), C.vertices[C.kept].tolist()
    (True, [[0.5, 0.5]])
    """
    import triangle

    V = np.asarray(V, dtype=float)
    T = np.asarray(T, dtype=np.int64)
    if V.shape[1] != 2:
        raise MeshError(f"a coarse triangulation needs a 2-D mesh, got vertices of {V.shape[1]} coordinates")
    E = boundary_edges(T)
    ring = np.unique(E)
    keep = np.asarray(keep, dtype=np.int64)
    inner = np.setdiff1d(np.unique(keep), ring)
    points = np.concatenate([ring, inner])
    where = np.full(len(V), -1, dtype=np.int64)
    where[points] = np.arange(len(points))
    area = float(factor) * float(np.abs(simplex_signed_volumes(V, T)).mean())
    try:
        out = triangle.triangulate({"vertices": V[points], "segments": where[E]}, f"pq30a{area:.17g}Q")
    except Exception as err:  # Triangle raises bare RuntimeErrors
        raise MeshError(f"Triangle could not triangulate the mesh's boundary for a coarse start: {err}") from err
    Vc, Tc = np.asarray(out["vertices"], dtype=float), np.asarray(out["triangles"], dtype=np.int64)
    # Triangle fills the holes that the segments bound: keep the triangles whose centroid is in the mesh.
    inside, _ = locate_in_simplices(V, T, Vc[Tc].mean(axis=1), tol=1e-9)
    Tc = Tc[inside >= 0]
    if not len(Tc):
        raise MeshError("the coarse triangulation of the mesh's boundary left no triangle inside the mesh")
    return CoarseMesh(vertices=Vc, triangles=Tc, kept=where[keep])


__all__ = ["CoarseMesh", "coarse_triangulation"]
