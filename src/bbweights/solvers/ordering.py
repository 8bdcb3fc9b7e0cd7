"""Fill-reducing orders made outside CHOLMOD: METIS's nested dissection, and when it pays.

CHOLMOD orders by AMD itself; for large 3-D matrices METIS's nested
dissection (pymetis) fills less and factors faster, which
:func:`prefers_nested_dissection` decides from the matrix's size and density.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from .symmetric import symmetric_from_upper, symmetric_nnz

# From this many rows on, and with more than NESTED_DISSECTION_MIN_ROW_NNZ non-zeros per row (3-D
# meshes: 15 for a Laplacian, 60 for the biharmonic energy), a nested-dissection order (METIS)
# replaces CHOLMOD's AMD. Measured on the 30-bone limb at 96,367 vertices (one thread): its full
# biharmonic matrix factors in 34 s (4.9 s of ordering) instead of 58 s, Laplacian blocks of 28,810
# and 48,018 rows in 1.5 and 3.0 s instead of 3.0 and 6.0 s, with solves a third faster; at 20,000
# rows the ordering costs what it saves. On a 2-D mesh of 48,885 vertices it does not pay: 2.20
# against 2.12 s for the biharmonic matrix, 0.64 against 0.31 s for the Laplacian (7 per row).
NESTED_DISSECTION_MIN_ROWS = 25_000
NESTED_DISSECTION_MIN_ROW_NNZ = 10


def prefers_nested_dissection(n: int, nnz: int) -> bool:
    """Whether ``n`` rows with ``nnz`` non-zeros (both triangles) are ordered by :func:`nested_dissection`."""
    return n >= NESTED_DISSECTION_MIN_ROWS and nnz > NESTED_DISSECTION_MIN_ROW_NNZ * n


def fill_order(A: sp.spmatrix, upper: bool = False) -> np.ndarray | None:
    """The fill-reducing order made here for factoring ``A (n, n)``, or None where CHOLMOD orders it itself.

    :func:`nested_dissection`'s order where :func:`prefers_nested_dissection`
    (large 3-D matrices), else None (CHOLMOD's AMD, inside its analysis).
    ``upper``: ``A`` holds only its upper triangle. The factorizations
    (:func:`~bbweights.solvers.factorization.factorize`) choose so when no
    order is given; a caller that factors the same matrix more than once can
    make the order once and pass it.
    """
    n = A.shape[0]
    nnz = symmetric_nnz(A, upper)
    if not prefers_nested_dissection(n, nnz):
        return None
    return nested_dissection(symmetric_from_upper(A) if upper else A)


def given_order(order, n: int, backend: str = "cholmod") -> np.ndarray | None:
    """``order`` as an ``(n,)`` int64 permutation of ``0..n-1`` (None stays None), for a solver's ``order`` argument.

    Raises
    ------
    InputError
        ``order`` not a permutation of ``n`` rows, or given for a ``backend``
        other than CHOLMOD (SuperLU orders by itself).
    """
    if order is None:
        return None
    if backend != "cholmod":
        raise InputError(f"order applies to the CHOLMOD backend only, not to linear_solver={backend!r}")
    p = np.asarray(order)
    if p.shape != (n,) or not np.issubdtype(p.dtype, np.integer) or not np.array_equal(np.sort(p), np.arange(n)):
        raise InputError(f"order must be a permutation of the matrix's {n:,} rows (an ({n},) int array), got "
                         f"{'shape ' + str(p.shape) if p.shape != (n,) else 'another array'}")
    return p.astype(np.int64, copy=False)


def nested_dissection(A: sp.spmatrix) -> np.ndarray:
    """METIS's nested-dissection order of the graph of ``A``'s off-diagonal pattern.

    Returns ``perm (n,)`` int: ``A[perm][:, perm]`` fills little when factored
    in its given order. ``A`` must be structurally symmetric.
    """
    import pymetis

    C = sp.coo_matrix(A)
    off = C.row != C.col
    G = sp.csr_matrix((np.ones(int(off.sum())), (C.row[off], C.col[off])), shape=A.shape)
    perm, _ = pymetis.nested_dissection(adjacency=pymetis.CSRAdjacency(adj_starts=G.indptr, adjacent=G.indices))
    return np.asarray(perm, dtype=np.int64)

