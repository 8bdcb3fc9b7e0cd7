"""A symmetric sparse matrix kept as its upper triangle: the whole matrix, and products, made from it."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def symmetric_from_upper(U: sp.spmatrix) -> sp.csr_matrix:
    """The symmetric matrix whose upper triangle (diagonal included) is ``U (n, n)``'s, rows sorted."""
    U = sp.csr_matrix(U)
    A = (U + sp.triu(U, 1, format="csr").T).tocsr()
    A.sort_indices()
    return A


def symmetric_nnz(A: sp.spmatrix, upper: bool) -> int:
    """Non-zeros of both triangles of the symmetric matrix that ``A (n, n)`` holds (its upper triangle where
    ``upper``, the diagonal stored, as an SPD matrix's is), without forming it."""
    return 2 * A.nnz - A.shape[0] if upper else A.nnz


def symmetric_product(U: sp.csr_matrix, X: np.ndarray, diagonal: np.ndarray | None = None) -> np.ndarray:
    """``A X`` for the symmetric ``A`` whose upper triangle is ``U (n, n)``'s, without forming ``A``.

    ``diagonal`` is ``U``'s, where the caller keeps it (it costs about a product to extract).
    """
    d = U.diagonal() if diagonal is None else diagonal
    return U @ X + U.T @ X - (d[:, None] * X if np.ndim(X) == 2 else d * X)

