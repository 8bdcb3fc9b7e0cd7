"""Products of a sparse matrix with vectors that vanish outside a few rows, gathered from those rows alone."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .._arrays import concatenated_ranges

#: The rows' entries are gathered where they are at most this share of the matrix's; past it the whole
#: product, in scipy's C loop, costs less than gathering them with numpy.
GATHER_MAX_SHARE = 0.125


class SparseRows:
    """``A' v`` and ``v' A v`` for an ``(n, n)`` CSR matrix ``A`` and vectors ``v`` that vanish off given rows.

    An active-set step multiplies by the rows of the entries held away from
    zero, often a few dozen out of thousands, where the fixed cost of scipy's
    row indexing (``A[rows]``) exceeds the work (docs/solver-design.md). Here
    the rows' entries are gathered from the matrix's own arrays, and where they are
    many (more than :data:`GATHER_MAX_SHARE` of the matrix's) the whole
    product is taken instead.

    Parameters
    ----------
    A : (n, n) sparse
        The matrix (the solvers' ``H``).

    Examples
    --------
    >>> A = sp.csr_matrix(np.array([[2.0, -1, 0], [-1, 2, -1], [0, -1, 2]]))
    >>> v = np.array([0.0, 3.0, 0.0])
    >>> rows = SparseRows(A)
    >>> rows.transposed_product(np.array([1]), v).tolist(), rows.quadratic(np.array([1]), v)
    ([-3.0, 6.0, -3.0], 18.0)
    """

    def __init__(self, A: sp.spmatrix):
        self._A = sp.csr_matrix(A)
        self.n = self._A.shape[0]
        # The matrix's own arrays, not int64 copies: numpy indexes and counts with either.
        self._indptr, self._indices, self._data = self._A.indptr, self._A.indices, self._A.data

    def _entries(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(each row's entry count, the entries' offsets) of ``rows``, or None where the whole product is cheaper."""
        counts = self._indptr[rows + 1] - self._indptr[rows]
        if counts.sum() > GATHER_MAX_SHARE * self._A.nnz:
            return None
        return counts, concatenated_ranges(self._indptr[rows], counts)

    def transposed_product(self, rows: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``(n,)``: ``A' v``, for ``v (n,)`` zero off ``rows`` (int, distinct); ``A v`` for a symmetric ``A``."""
        rows = np.asarray(rows, dtype=np.int64)
        taken = self._entries(rows)
        if taken is None:
            return self._A.T @ v
        counts, offsets = taken
        return np.bincount(self._indices[offsets], self._data[offsets] * np.repeat(v[rows], counts),
                           minlength=self.n)

    def quadratic(self, rows: np.ndarray, v: np.ndarray) -> float:
        """``v' A v`` for ``v (n,)`` zero off ``rows`` (int, distinct)."""
        rows = np.asarray(rows, dtype=np.int64)
        taken = self._entries(rows)
        if taken is None:
            return float(np.einsum("i,i->", v, self._A @ v))
        counts, offsets = taken
        # einsum, not a BLAS dot: OpenBLAS runs long dot products on every core.
        return float(np.einsum("i,i->", np.repeat(v[rows], counts), self._data[offsets] * v[self._indices[offsets]]))
