"""Sparse symmetric positive definite factorizations behind one small interface.

The default backend is CHOLMOD. Two wrappers of it are supported:
``scikit-sparse`` (built against the system's SuiteSparse and BLAS; two to
three times faster factorizations of our 3-D biharmonic systems over OpenBLAS,
slower vector solves; used when it is installed: ``pip install -e '.[fast]'``
after ``apt-get install libsuitesparse-dev libopenblas0-pthread``) and
``cholespy`` (a self-contained wheel, always installed). scipy's SuperLU is
the last resort. All expose ``factor.solve(B)`` for a vector or an ``(n, k)``
block of right-hand sides.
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

    Raises
    ------
    SolverError
        When the matrix is not positive definite or the backend fails.
    """

    def __init__(self, A: sp.spmatrix, backend: str = "cholmod", refine: int = 1):
        if backend not in BACKENDS:
            raise SolverError(f"linear-algebra backend must be one of {BACKENDS}, got {backend!r}")
        self.A = sp.csr_matrix(A)
        self.n = self.A.shape[0]
        self.backend = backend
        self.refine = refine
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

            try:
                # LL' (supernodal) always: CHOLMOD's simplicial LDL' would accept an indefinite matrix.
                C = sp.csc_matrix(self.A)
                self._sk = _on_cholmod_thread(lambda: cholesky(C, mode="supernodal"))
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


def factorize(A: sp.spmatrix, backend: str = "cholmod", refine: int = 1) -> Factorization:
    """Factorize a sparse SPD matrix; see :class:`Factorization`."""
    return Factorization(A, backend=backend, refine=refine)
