"""Fill-reducing orders made outside CHOLMOD: METIS's nested dissection, and when it pays.

CHOLMOD orders by AMD itself; for large 3-D matrices METIS's nested
dissection (pymetis) fills less and factors faster, which
:func:`prefers_nested_dissection` decides from the matrix's size and density.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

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

