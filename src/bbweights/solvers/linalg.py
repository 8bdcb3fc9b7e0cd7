"""Sparse symmetric positive definite factorizations behind one small interface.

The default backend is CHOLMOD. Two wrappers of it are supported:
``scikit-sparse`` (built against the system's SuiteSparse and BLAS; two to
three times faster factorizations of our 3-D biharmonic systems over OpenBLAS,
slower vector solves; used when it is installed: ``pip install -e '.[fast]'``
after ``apt-get install libsuitesparse-dev libopenblas0-pthread``) and
``cholespy`` (a self-contained wheel, always installed). scipy's SuperLU is
the last resort. All expose ``factor.solve(B)`` for a vector or an ``(n, k)``
block of right-hand sides. With scikit-sparse, sparse matrices (2-D meshes)
are factored simplicially and dense ones (3-D) supernodally, and a
principal submatrix can reuse the full matrix's fill-reducing order
(``natural_order``, :meth:`Factorization.permutation`).
"""
from __future__ import annotations

import importlib
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import SolverError

BACKENDS = ("cholmod", "scikit-sparse", "cholespy", "superlu")

# Above this many non-zeros per row scikit-sparse factors supernodally (see Factorization).
SIMPLICIAL_MAX_ROW_NNZ = 30


def _has_scikit_sparse() -> bool:
    try:
        importlib.import_module("sksparse.cholmod")  # installed, and built against a loadable CHOLMOD
    except ImportError:
        return False
    return True


HAS_SCIKIT_SPARSE = _has_scikit_sparse()


# Debian's CHOLMOD parallelizes with GNU OpenMP, whose thread pool belongs to the thread that started
# it and does not survive a fork: a worker forked from a thread that has run a factorization hangs in its
# own first one. So scikit-sparse runs on a helper thread of each process, never on the thread that
# forks the column workers; a forked child starts its own helper thread.
_CHOLMOD_THREAD: ThreadPoolExecutor | None = None


def _forget_cholmod_thread() -> None:
    global _CHOLMOD_THREAD
    _CHOLMOD_THREAD = None


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_cholmod_thread)


def _on_cholmod_thread(fn):
    """``fn()``, run on this process's CHOLMOD helper thread."""
    global _CHOLMOD_THREAD
    if _CHOLMOD_THREAD is None:
        _CHOLMOD_THREAD = ThreadPoolExecutor(max_workers=1, thread_name_prefix="bbweights-cholmod")
    return _CHOLMOD_THREAD.submit(fn).result()


def cholmod_wrapper() -> str:
    """The CHOLMOD wrapper that ``backend="cholmod"`` uses here: "scikit-sparse" or "cholespy"."""
    return "scikit-sparse" if HAS_SCIKIT_SPARSE else "cholespy"


class Factorization:
    """A factorization of a sparse SPD matrix ``A (n, n)``, solved with refinement.

    Parameters
    ----------
    A : (n, n) sparse, symmetric positive definite
        The matrix; only its values at factorization time matter.
    backend : {"cholmod", "scikit-sparse", "cholespy", "superlu"}
        ``"cholmod"`` is CHOLMOD's supernodal Cholesky through the fastest
        wrapper installed (:func:`cholmod_wrapper`); ``"scikit-sparse"`` and
        ``"cholespy"`` pick one; ``"superlu"`` is scipy's LU (slow in 3-D,
        always available).
    refine : int
        Steps of iterative refinement per solve. One step recovers the digits
        that a single-precision-sensitive factor loses on ill-conditioned
        biharmonic systems at the price of one sparse product.
    natural_order : bool
        Factor ``A`` in its given row order instead of computing a fill-reducing
        ordering (scikit-sparse only; other backends always order). For
        principal submatrices of a matrix whose fill-reducing order is known
        (:meth:`permutation`), taking their rows in that order fills about as
        little and saves the ordering: a quarter of each factorization of the
        active-set solvers' free blocks.

    Raises
    ------
    SolverError
        When the matrix is not positive definite or the backend fails.
    """

    def __init__(self, A: sp.spmatrix, backend: str = "cholmod", refine: int = 1, natural_order: bool = False):
        if backend not in BACKENDS:
            raise SolverError(f"linear-algebra backend must be one of {BACKENDS}, got {backend!r}")
        self.A = sp.csr_matrix(A)
        self.n = self.A.shape[0]
        self.backend = backend
        self.refine = refine
        self.mode = None  # scikit-sparse's "simplicial" or "supernodal"
        if self.n == 0:
            self._solve = lambda B: np.zeros_like(B)
            return
        if backend == "cholmod":
            backend = cholmod_wrapper()
        self.backend = backend
        if backend == "scikit-sparse":
            if not HAS_SCIKIT_SPARSE:
                raise SolverError("the 'scikit-sparse' backend needs scikit-sparse: apt-get install "
                                  "libsuitesparse-dev, then pip install -e '.[fast]'")
            from sksparse.cholmod import CholmodError, cholesky

            ordering = "natural" if natural_order else "default"
            # Sparse factors (2-D meshes, about 18 non-zeros per row) solve 1.6 times faster and factor
            # as fast simplicial; denser ones (3-D, about 50) factor twice as fast supernodal.
            mode = "simplicial" if self.A.nnz <= SIMPLICIAL_MAX_ROW_NNZ * self.n else "supernodal"
            self.mode = mode
            try:
                # A is symmetric, so its CSR arrays are already its CSC ones: A.T costs no copy.
                C = self.A.T
                self._sk = _on_cholmod_thread(lambda: cholesky(C, mode=mode, ordering_method=ordering))
                # Simplicial CHOLMOD computes LDL' and accepts indefinite matrices: check D.
                if mode == "simplicial" and not np.all(_on_cholmod_thread(self._sk.D) > 0):
                    raise CholmodError("a pivot of the LDL' factorization is not positive")
            except CholmodError as exc:
                raise SolverError(f"Cholesky factorization failed ({exc}); the matrix is not positive definite") from exc
            self._solve = self._scikit_sparse_solve
        elif backend == "cholespy":
            from cholespy import CholeskySolverD, MatrixType

            # CHOLMOD reads the lower triangle of a symmetric CSC matrix; give it the full one in COO.
            C = self.A.tocoo()
            try:
                self._chol = CholeskySolverD(self.n, C.row.astype(np.int32), C.col.astype(np.int32),
                                             C.data.astype(np.float64), MatrixType.COO)
            except Exception as exc:  # cholespy raises a bare RuntimeError/ValueError
                raise SolverError(f"Cholesky factorization failed ({exc}); the matrix is not positive definite") from exc
            self._solve = self._cholmod_solve
        else:
            try:
                self._lu = spla.splu(self.A.tocsc(), permc_spec="MMD_AT_PLUS_A")
            except RuntimeError as exc:
                raise SolverError(f"LU factorization failed ({exc}); the matrix is singular") from exc
            self._solve = self._lu.solve

    def permutation(self) -> np.ndarray | None:
        """The fill-reducing order of the rows, ``(n,)`` int, or None where the backend hides it."""
        return _on_cholmod_thread(self._sk.P) if self.backend == "scikit-sparse" and self.n else None

    def rank(self) -> np.ndarray | None:
        """Each row's position in :meth:`permutation`, ``(n,)`` int, or None.

        Sorting a principal submatrix's rows by it gives the submatrix an order
        to factor with ``natural_order=True``.
        """
        perm = self.permutation()
        if perm is None:
            return None
        rank = np.empty(self.n, dtype=np.int64)
        rank[perm] = np.arange(self.n)
        return rank

    def _scikit_sparse_solve(self, B: np.ndarray) -> np.ndarray:
        return _on_cholmod_thread(lambda: self._sk(B))

    def _cholmod_solve(self, B: np.ndarray) -> np.ndarray:
        B = np.ascontiguousarray(B, dtype=np.float64)
        X = np.zeros_like(B)
        self._chol.solve(B, X)
        return X

    def solve(self, B: np.ndarray, refine: int | None = None) -> np.ndarray:
        """Solve ``A X = B`` for ``B (n,)`` or ``(n, k)``; returns an array of B's shape.

        ``refine`` overrides the factorization's refinement steps for this
        solve (0 inside iterative methods that correct errors themselves).
        """
        B = np.asarray(B, dtype=np.float64)
        X = self._solve(B)
        for _ in range(self.refine if refine is None else refine):
            X = X + self._solve(B - self.A @ X)
        if not np.all(np.isfinite(X)):
            raise SolverError("the linear solve produced NaN or infinite values; the matrix is singular")
        return X


def principal_rows(mask: np.ndarray, rank: np.ndarray | None) -> np.ndarray:
    """The indices where ``mask (n,)`` holds, sorted by ``rank`` (:meth:`Factorization.rank`) when given.

    ``A[idx][:, idx]`` for these indices can be factored with ``natural_order=True``.
    """
    idx = np.flatnonzero(mask)
    return idx if rank is None else idx[np.argsort(rank[idx])]


def factorize(A: sp.spmatrix, backend: str = "cholmod", refine: int = 1,
              natural_order: bool = False) -> Factorization:
    """Factorize a sparse SPD matrix; see :class:`Factorization`."""
    return Factorization(A, backend=backend, refine=refine, natural_order=natural_order)
