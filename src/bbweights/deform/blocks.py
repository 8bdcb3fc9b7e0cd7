"""The sparse LBS product ``M @ T`` computed as small dense products over vertices that share handles.

With top-k weights every row of the LBS matrix ``M`` has ``k (d+1)`` entries,
in the columns of its ``k`` handles. Vertices with the same ``k`` handles (a
region of the shape: a few hundred sets for a whole character) form a block
whose rows are dense: ``M[block] @ T = D_block @ T[handles]``, a
``(rows, k (d+1)) @ (k (d+1), d)`` product that BLAS does with no index
arrays. The blocks are stored one after another; a final gather puts rows
back in the mesh's order. That reads about half the memory of scipy's CSR
product (no column indices) and runs several times faster. Where blocks are
too small to pay for a call each (noisy weights, many distinct sets), the
CSR product is used instead.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .._arrays import unique_rows
from .lbs_layout import lbs_matrix
from .workers import Workers, row_runs

#: Below this mean block size the CSR product is used.
MIN_MEAN_BLOCK_ROWS = 64
#: Rows of one dense product at most (a bigger block is split, so threads can share it).
PIECE_ROWS = 65_536


class BlockProduct:
    """``M @ T`` for an LBS matrix of top-k weights, precomputed.

    Parameters
    ----------
    V : (n, d) float
        Rest vertices.
    S : (n, m) csr_matrix
        Weights with exactly ``k`` stored entries per row, sorted indices (:func:`top_k_weights`).
    dtype : numpy dtype
        Of the stored blocks and the product.
    threads : int
        Python threads sharing the blocks (numpy releases the GIL in matmul
        and take; BLAS runs single-threaded inside, see :mod:`.workers`).
    """

    def __init__(self, V: np.ndarray, S: sp.csr_matrix, dtype, threads: int = 1):
        n, d = V.shape
        m = S.shape[1]
        k = int(S.indptr[1] - S.indptr[0]) if n else 0
        self.n, self.d, self.m, self.k, self.dtype = n, d, m, k, np.dtype(dtype)
        idx = S.indices.reshape(n, k)
        sets, inverse = unique_rows(idx, return_inverse=True)
        self.blocked = n > 0 and n / len(sets) >= MIN_MEAN_BLOCK_ROWS
        self.threads = max(1, int(threads))
        self._workers = Workers(self.threads)
        if not self.blocked:
            self._csr = lbs_matrix(V.astype(self.dtype), S)
            self._csr_parts = [(a, b, self._csr[a:b]) for a, b in row_runs(n, self.threads)]
            return
        order = np.argsort(inverse, kind="stable")
        self._sets = sets  # (g, k) handles of each block
        self._starts = np.searchsorted(inverse[order], np.arange(len(sets) + 1))
        self._to_mesh = np.empty(n, dtype=np.intp)  # block row of each mesh vertex
        self._to_mesh[order] = np.arange(n)
        Vh = np.hstack([V, np.ones((n, 1))])[order]
        vals = S.data.reshape(n, k)[order]
        self._D = (vals[:, :, None] * Vh[:, None, :]).reshape(n, k * (d + 1)).astype(self.dtype)
        self._blocked_out = np.empty((n, d), dtype=self.dtype)
        # Pieces of at most PIECE_ROWS rows of one block each, so that a big block splits across threads;
        # then `threads` runs of consecutive pieces with about equal rows.
        pieces = [(g, a, min(a + PIECE_ROWS, self._starts[g + 1]))
                  for g in range(len(sets)) for a in range(self._starts[g], self._starts[g + 1], PIECE_ROWS)]
        first_rows = np.array([a for _, a, _ in pieces])
        cuts = np.searchsorted(first_rows, np.linspace(0, n, self.threads + 1))
        cuts[0], cuts[-1] = 0, len(pieces)
        self._piece_runs = [pieces[a:b] for a, b in zip(cuts[:-1], cuts[1:]) if b > a]
        self._row_runs = row_runs(n, self.threads)

    @property
    def n_blocks(self) -> int:
        """Number of distinct handle sets (0 when the CSR product is used)."""
        return len(self._sets) if self.blocked else 0

    def apply(self, T: np.ndarray, out: np.ndarray) -> np.ndarray:
        """``out[:] = M @ T`` for ``T (m (d+1), d)`` stacked transforms (see :func:`.lbs_layout.stack_transforms`)."""
        d = self.d
        T = np.asarray(T, dtype=self.dtype)
        if not self.blocked:
            def csr_run(run):
                a, b, M = run
                out[a:b] = M @ T

            self._workers.run(csr_run, self._csr_parts)
            return out
        Tk = T.reshape(self.m, d + 1, d)[self._sets].reshape(len(self._sets), self.k * (d + 1), d)
        D, blocked = self._D, self._blocked_out

        def block_run(run):
            for g, a, b in run:
                np.matmul(D[a:b], Tk[g], out=blocked[a:b])

        def gather_run(run):
            a, b = run
            np.take(blocked, self._to_mesh[a:b], axis=0, out=out[a:b])

        self._workers.run(block_run, self._piece_runs)
        self._workers.run(gather_run, self._row_runs)
        return out

    def close(self) -> None:
        self._workers.close()
