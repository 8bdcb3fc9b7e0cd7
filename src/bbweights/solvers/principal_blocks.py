"""Principal submatrices of one sparse matrix, taken with their rows in a fixed fill-reducing order."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from . import cholmod as direct
from .factorization import Factorization, factorize


class PrincipalBlocks:
    """Principal submatrices ``A[idx][:, idx]`` of one sparse matrix, rows in a fixed fill-reducing order.

    Parameters
    ----------
    A : (n, n) sparse
        The matrix (the active-set solvers' ``H``).
    rank : (n,) int or None
        Each row's position in the order (:meth:`Factorization.rank` of
        ``A``'s factorization); None keeps the rows in index order.

    Examples
    --------
    >>> A = sp.csr_matrix(np.array([[4.0, 1, 0], [1, 4, 1], [0, 1, 4]]))
    >>> idx, sub = PrincipalBlocks(A, np.array([2, 0, 1])).take(np.array([True, True, False]))
    >>> idx.tolist(), sub.toarray().tolist()
    ([1, 0], [[4.0, 1.0], [1.0, 4.0]])
    """

    def __init__(self, A: sp.spmatrix, rank: np.ndarray | None):
        self.rank = None if rank is None else np.asarray(rank, dtype=np.int64)
        A = sp.csr_matrix(A)
        if self.rank is None:
            self.perm = None
            self._A = A
        else:  # A in the order itself, rows sorted: every block is then sorted as taken
            self.perm = np.argsort(self.rank)
            self._A = sp.csr_matrix(A[self.perm][:, self.perm])
        self._A.sort_indices()
        # Made here, before the solvers fork their workers, which then share it instead of each making its own.
        self._upper = sp.triu(self._A, format="csr")
        self._upper.sort_indices()
        self._source = None  # CHOLMOD's view of it, for the blocks CHOLMOD takes itself (factor): made on first use

    def take(self, mask: np.ndarray, upper: bool = False) -> tuple[np.ndarray, sp.csr_matrix]:
        """``(idx, A[idx][:, idx])`` for the rows where ``mask (n,)`` holds, ``idx`` sorted by ``rank``.

        The block has sorted rows (CHOLMOD reads them a third faster) and,
        with a rank, can be factored with ``natural_order=True``. With
        ``upper``, only the block's upper triangle (``upper`` of
        :class:`Factorization`): its rows come in the same order, so it is
        the upper triangle of a triangle's block, half the entries to take.
        """
        A = self._upper if upper else self._A
        idx, pos = self.positions(mask)
        return idx, A[pos][:, pos]

    def positions(self, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(idx, pos)`` of the rows where ``mask (n,)`` holds: :meth:`take`'s ``idx``, and their places in the order."""
        if self.perm is None:
            idx = np.flatnonzero(mask)
            return idx, idx
        pos = np.flatnonzero(np.asarray(mask, dtype=bool)[self.perm])  # increasing positions: rows sorted
        return self.perm[pos], pos

    def factor(self, mask: np.ndarray, backend: str = "cholmod",
               max_flops: float | None = None) -> tuple[np.ndarray, Factorization | None]:
        """``(idx, factorization)`` of the block :meth:`take` would give: supernodal, solves unrefined.

        The block is factored in its rows' order (with a rank, that order's:
        not ordered anew). Where CHOLMOD is called directly and a rank is
        given, CHOLMOD takes the block itself (:class:`.cholmod.BlockSource`),
        with no scipy matrix made for it; elsewhere it is taken as
        :meth:`take` takes its upper triangle. The factorization is None where
        ``max_flops`` declines it (:func:`~.factorization.factorize`).
        """
        idx, pos = self.positions(mask)
        upper = self._upper

        def block() -> sp.csr_matrix:  # take's upper triangle of the block
            return upper[pos][:, pos]

        if self.rank is not None and backend == "cholmod" and direct.available():
            if self._source is None:
                self._source = direct.BlockSource(self._upper)
            return idx, Factorization.of_block(self._source, pos, block, max_flops=max_flops)
        return idx, factorize(block(), backend=backend, natural_order=self.rank is not None, postordered=True,
                              mode="supernodal", refine=0, upper=True, max_flops=max_flops)

    def take_stacked(self, masks: np.ndarray,
                     upper: bool = False) -> tuple[np.ndarray, np.ndarray, sp.csr_matrix]:
        """The blocks of every column of ``masks (n, k)`` in one block-diagonal matrix: ``(rows, cols, B)``.

        Block ``c`` is :meth:`take` of ``masks[:, c]`` (and ``upper``); row ``s`` of ``B`` is
        row ``rows[s]`` of ``A`` in block ``cols[s]``. The blocks' arrays are
        joined as they are (sorted, canonical): on the hand's coupled solve
        about half the time of ``scipy.sparse.block_diag``, which converts
        them to triplets and sorts them again.
        """
        taken = [self.take(masks[:, c], upper) for c in range(masks.shape[1])]
        if not taken:
            return np.zeros(0, np.int64), np.zeros(0, np.int64), sp.csr_matrix((0, 0))
        sizes = np.array([idx.size for idx, _ in taken], dtype=np.int64)
        nnz = np.array([sub.nnz for _, sub in taken], dtype=np.int64)
        n = int(sizes.sum())
        first_row, first_entry = np.cumsum(sizes) - sizes, np.cumsum(nnz) - nnz
        indptr = np.concatenate([sub.indptr[:-1] + e for (_, sub), e in zip(taken, first_entry)] + [[nnz.sum()]])
        indices = np.concatenate([sub.indices + r for (_, sub), r in zip(taken, first_row)])
        data = np.concatenate([sub.data for _, sub in taken])
        B = sp.csr_matrix((data, indices, indptr.astype(indices.dtype, copy=False)), shape=(n, n), copy=False)
        B.has_sorted_indices = True
        B.has_canonical_format = True
        return (np.concatenate([idx for idx, _ in taken]), np.repeat(np.arange(len(taken)), sizes), B)
