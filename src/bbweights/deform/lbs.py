"""Linear blend skinning: every vertex moved by the weighted average of its handles' transforms.

For rest vertex ``v_i`` with weights ``w_ij`` and handle transforms ``A_j`` (``(d, d+1)``)::

    v_i' = sum_j w_ij A_j [v_i; 1] = (M T)_i

where ``M (n, m (d+1))`` is the LBS matrix, ``M[i, j (d+1) + c] = w_ij [v_i; 1]_c``
(libigl's ``lbs_matrix`` layout), and ``T (m (d+1), d)`` stacks the transposed
transforms: ``T[j (d+1):(j+1)(d+1)] = A_j.T``. Precomputing ``M`` makes each pose
one matrix product; with ``top_k`` it is sparse.
"""
from __future__ import annotations

import os
import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from .blocks import BlockProduct
from .lbs_layout import lbs_matrix, stack_transforms
from .mesh_weights import check_mesh_weights
from .transforms import as_transforms
from .workers import Workers, row_runs
from .truncation import TruncationError, top_k_weights


class LinearBlendSkinning:
    """Linear blend skinning of one mesh with fixed weights, precomputed for many poses.

    Parameters
    ----------
    V : (n, d) float
        Rest vertices (d = 2 or 3).
    W : (n, m) float
        Weights, one column per handle (see :mod:`bbweights.rig` for the order).
    top_k : int or None
        Keep only the ``top_k`` largest weights of each vertex, rescaled to the
        row's sum (:func:`top_k_weights`), and precompute the sparse LBS
        matrix ``M`` (``top_k (d+1)`` entries per row): a pose is then one
        sparse product ``M @ T``, done as dense blocks of the vertices that
        share their handles (:mod:`bbweights.deform.blocks`). None (or
        ``top_k >= m``) keeps every weight: a pose blends the transforms per
        vertex (``W @ A``) and applies them, which needs ``W`` only, not the
        ``m (d+1)``-column ``M``.
    dtype : numpy dtype
        float64 or float32 for the precomputed arrays and the output; float32
        halves the memory each pose reads (about 1e-7 relative rounding).
    threads : int or None
        Threads sharing the rows of each product (numpy releases the GIL);
        None uses every core. BLAS is kept to one thread meanwhile
        (:mod:`bbweights.deform.workers`).

    Attributes
    ----------
    vertices : (n, d) float64
        The rest vertices.
    full_weights : (n, m) float64
        The weights as given (kept for :meth:`truncation_error`).
    weights : (n, m) ndarray or csr_matrix of ``dtype``
        The weights used: all of them, or the top-k ones.
    threads : int
        Threads actually used (1 below ``THREAD_MIN_ROWS`` vertices).

    Notes
    -----
    One object runs one :meth:`deform` at a time (it reuses internal buffers);
    use one object per thread to deform concurrently.

    Raises
    ------
    InputError
        Shapes that do not match, NaN or infinite values, ``top_k < 1``, another dtype.

    See Also
    --------
    linear_blend_skinning : one pose, full weights; DualQuaternionSkinning.

    Examples
    --------
    Two handles, the second moved by +1 in x; a vertex weighted half-half moves by 0.5:

    >>> V = np.array([[0., 0], [1, 0], [2, 0]])
    >>> W = np.array([[1., 0], [0.5, 0.5], [0, 1]])
    >>> A = np.array([[[1., 0, 0], [0, 1, 0]], [[1., 0, 1], [0, 1, 0]]])
    >>> LinearBlendSkinning(V, W).deform(A).tolist()
    [[0.0, 0.0], [1.5, 0.0], [3.0, 0.0]]
    >>> lbs = LinearBlendSkinning(V, W, top_k=1)  # each vertex follows one handle
    >>> lbs.deform(A).tolist(), lbs.truncation_error(A).max
    ([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]], 0.5)
    """

    #: Below this many vertices a product is not split across threads.
    THREAD_MIN_ROWS = 50_000
    #: Rows per piece of the dense blend, so its (rows, d (d+1)) temporary stays in cache.
    DENSE_CHUNK_ROWS = 32_768

    def __init__(self, V, W, top_k: int | None = None, *, dtype=np.float64, threads: int | None = None):
        V, W = check_mesh_weights(V, W)
        self.vertices = V
        self.full_weights = W
        self.dtype = np.dtype(dtype)
        if self.dtype not in (np.float32, np.float64):
            raise InputError(f"dtype must be float32 or float64, got {self.dtype}")
        n, m = W.shape
        if top_k is not None:
            top_k_weights(W[:0], top_k)  # validates top_k
        self.top_k = None if top_k is None or top_k >= m else int(top_k)
        wanted = max(1, int(threads if threads is not None else (os.cpu_count() or 1)))
        self.threads = wanted if n >= self.THREAD_MIN_ROWS else 1
        if self.top_k is None:
            self.weights = np.ascontiguousarray(W, dtype=self.dtype)
            self._Vh = np.hstack([V, np.ones((n, 1))]).astype(self.dtype)
            self._product = None
            self._workers = Workers(self.threads)
            self._runs = row_runs(n, max(self.threads, -(-n // self.DENSE_CHUNK_ROWS)))
        else:
            self.weights = top_k_weights(W, self.top_k, dtype=self.dtype)
            self._workers = None
            self._product = BlockProduct(V, self.weights, self.dtype, self.threads)

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_handles(self) -> int:
        return int(self.full_weights.shape[1])

    @property
    def dim(self) -> int:
        return int(self.vertices.shape[1])

    @property
    def matrix(self) -> np.ndarray | sp.csr_matrix:
        """(n, m (d+1)) LBS matrix in libigl's layout (:func:`lbs_matrix`), built on each access:
        sparse with top-k, else dense (``n m (d+1)`` values)."""
        return lbs_matrix(self.vertices.astype(self.dtype), self.weights)

    def deform(self, transforms, out: np.ndarray | None = None) -> np.ndarray:
        """Deformed vertices for one pose.

        Parameters
        ----------
        transforms : (m, d, d+1) or (m, d+1, d+1) float
            One affine transform per weight column (e.g. :func:`handle_transforms`).
        out : (n, d) ndarray or None
            Where to write the result (C-contiguous, of this object's dtype); None allocates.

        Returns
        -------
        (n, d) ndarray of ``dtype``

        Raises
        ------
        InputError
            Transforms of the wrong shape or non-finite; an unfit ``out``.
        """
        n, d, m = self.n_vertices, self.dim, self.n_handles
        A = as_transforms(transforms, m, d)
        if out is None:
            out = np.empty((n, d), dtype=self.dtype)
        elif out.shape != (n, d) or out.dtype != self.dtype or not out.flags.c_contiguous:
            raise InputError(f"out must be a C-contiguous ({n}, {d}) {self.dtype} array, "
                             f"got {out.shape} {out.dtype}")
        if self._product is None:
            # Blend each vertex's transform, then apply it: W @ A needs no (n, m (d+1)) matrix.
            Af = A.reshape(m, d * (d + 1)).astype(self.dtype)

            def blend(run):
                a, b = run
                B = (self.weights[a:b] @ Af).reshape(b - a, d, d + 1)
                np.einsum("nij,nj->ni", B, self._Vh[a:b], out=out[a:b])

            self._workers.run(blend, self._runs)
            return out
        return self._product.apply(stack_transforms(A), out)

    def truncation_error(self, transforms) -> TruncationError:
        """How far this object's output is from full-weight float64 LBS, for one pose.

        Includes the rounding of a float32 ``dtype``; zero up to rounding without ``top_k``.

        Parameters
        ----------
        transforms : (m, d, d+1) or (m, d+1, d+1) float

        Returns
        -------
        TruncationError
            Max and mean displacement and the rest shape's bounding-box diagonal.
        """
        V = self.vertices
        full = linear_blend_skinning(V, self.full_weights, transforms)
        moved = np.linalg.norm(self.deform(transforms).astype(float) - full, axis=1)
        diagonal = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0))) if len(V) else 0.0
        return TruncationError(max=float(moved.max(initial=0)), mean=float(moved.mean()) if len(moved) else 0.0,
                               diagonal=diagonal)

    def __del__(self):
        for worker in (getattr(self, "_product", None), getattr(self, "_workers", None)):
            if worker is not None:
                worker.close()


def linear_blend_skinning(V, W, transforms) -> np.ndarray:
    """Linear blend skinning of ``V`` for one pose (full weights, float64).

    Parameters
    ----------
    V : (n, d) float
        Rest vertices.
    W : (n, m) float
        Weights.
    transforms : (m, d, d+1) or (m, d+1, d+1) float
        One affine transform per weight column.

    Returns
    -------
    (n, d) float
        ``V'_i = sum_j W[i, j] (A_j[:, :d] @ V_i + A_j[:, d])``.

    See Also
    --------
    LinearBlendSkinning : the precomputed version, for many poses.

    Examples
    --------
    >>> linear_blend_skinning([[1., 0]], [[1.0]], [[[0., -1, 0], [1, 0, 0]]]).tolist()
    [[0.0, 1.0]]
    """
    V, W = check_mesh_weights(V, W)
    A = as_transforms(transforms, W.shape[1], V.shape[1])
    # Blend the transforms first: (n, m) @ (m, d (d+1)), then apply each vertex's own.
    n, d = V.shape
    B = (W @ A.reshape(len(A), -1)).reshape(n, d, d + 1)
    return np.einsum("nij,nj->ni", B[:, :, :d], V) + B[:, :, d]
