"""libigl's layout of linear blend skinning: the LBS matrix ``M`` and the stacked transforms ``T``.

For rest vertex ``v_i`` with weights ``w_ij`` and handle transforms ``A_j`` (``(d, d+1)``)::

    v_i' = sum_j w_ij A_j [v_i; 1] = (M T)_i

where ``M (n, m (d+1))`` is the LBS matrix, ``M[i, j (d+1) + c] = w_ij [v_i; 1]_c``,
and ``T (m (d+1), d)`` stacks the transposed transforms: ``T[j (d+1):(j+1)(d+1)] = A_j.T``.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def stack_transforms(transforms: np.ndarray) -> np.ndarray:
    """(m, d, d+1) affine transforms as libigl's ``(m (d+1), d)`` LBS ``T`` (transposed blocks).

    Examples
    --------
    >>> stack_transforms(np.array([[[1., 0, 5], [0, 1, 6]]])).tolist()
    [[1.0, 0.0], [0.0, 1.0], [5.0, 6.0]]
    """
    m, d, _ = transforms.shape
    return np.ascontiguousarray(transforms.transpose(0, 2, 1).reshape(m * (d + 1), d))


def lbs_matrix(V, W) -> np.ndarray | sp.csr_matrix:
    """The LBS matrix ``M (n, m (d+1))``: ``M @ stack_transforms(A)`` deforms ``V``.

    Parameters
    ----------
    V : (n, d) float
        Rest vertices.
    W : (n, m) float or scipy.sparse matrix
        Weights; a sparse ``W`` gives a sparse ``M`` with ``d+1`` entries per weight.

    Returns
    -------
    (n, m (d+1)) ndarray or csr_matrix
        ``M[i, j (d+1) + c] = W[i, j] [V[i]; 1][c]`` (libigl's column order).

    Examples
    --------
    >>> lbs_matrix([[2., 3.]], [[0.5]]).tolist()
    [[1.0, 1.5, 0.5]]
    """
    if sp.issparse(W):
        W = W.tocsr()
        V = np.asarray(V, dtype=W.dtype)
        n, d = V.shape
        Vh = np.hstack([V, np.ones((n, 1), V.dtype)])
        rows = np.repeat(np.arange(n), np.diff(W.indptr))
        data = (W.data[:, None] * Vh[rows]).ravel()
        indices = (W.indices[:, None].astype(np.int64) * (d + 1) + np.arange(d + 1)).ravel()
        big = max(len(data), W.shape[1] * (d + 1)) >= 2**31
        return sp.csr_matrix((data, indices.astype(np.int64 if big else np.int32),
                              (W.indptr * (d + 1)).astype(np.int64 if big else np.int32)),
                             shape=(n, W.shape[1] * (d + 1)))
    V, W = np.asarray(V, dtype=float), np.asarray(W, dtype=float)
    n, d = V.shape
    Vh = np.hstack([V, np.ones((n, 1))])
    return (W[:, :, None] * Vh[:, None, :]).reshape(n, -1)
