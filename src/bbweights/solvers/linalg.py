"""Sparse symmetric positive definite factorizations behind one small interface.

The default backend is CHOLMOD, through cvxopt's wheel, which bundles
SuiteSparse and OpenBLAS: ``pip install`` is all it takes. Measured on the
hand and the bunny with one BLAS thread (as in the column workers), it
factors the full biharmonic matrix 1.4 times faster than CHOLMOD built
against Debian's SuiteSparse 5.12 and OpenBLAS (through scikit-sparse, the
previous fast backend, which needed apt and a compiler) and 4 times faster
than the cholespy wheel (the previous default); its solves with 20
right-hand sides take 1.5 times longer. CHOLMOD is called directly in the
wheel's library where its structures check out (:mod:`.cholmod`: no
conversion of each matrix, and the GIL is released), through cvxopt's
wrappers otherwise. scipy's SuperLU is the fallback. Both expose
``factor.solve(B)`` for a vector or an ``(n, k)`` block of right-hand sides.
Sparse matrices (2-D meshes) are factored simplicially and dense ones (3-D)
supernodally, and a principal submatrix can reuse the full matrix's
fill-reducing order (``natural_order``, :meth:`Factorization.rank`).
"""
from __future__ import annotations

import os
import sys
from typing import Callable

import numpy as np
import scipy.sparse as sp

from ..errors import SolverError
from . import cholmod as direct  # CHOLMOD without cvxopt's wrappers, where its structures check out

BACKENDS = ("cholmod", "superlu")

# Above this many non-zeros per row CHOLMOD factors supernodally (see Factorization).
SIMPLICIAL_MAX_ROW_NNZ = 30

# From this many rows on, and with more than NESTED_DISSECTION_MIN_ROW_NNZ non-zeros per row (3-D
# meshes: 15 for a Laplacian, 60 for the biharmonic energy), a nested-dissection order (METIS)
# replaces CHOLMOD's AMD. Measured on the 30-bone limb at 96,367 vertices (one thread): its full
# biharmonic matrix factors in 34 s (4.9 s of ordering) instead of 58 s, Laplacian blocks of 28,810
# and 48,018 rows in 1.5 and 3.0 s instead of 3.0 and 6.0 s, with solves a third faster; at 20,000
# rows the ordering costs what it saves. On a 2-D mesh of 48,885 vertices it does not pay: 2.20
# against 2.12 s for the biharmonic matrix, 0.64 against 0.31 s for the Laplacian (7 per row).
NESTED_DISSECTION_MIN_ROWS = 25_000
NESTED_DISSECTION_MIN_ROW_NNZ = 10


# OpenBLAS kernel families by the CPU flags they need, best first (OpenBLAS's OPENBLAS_CORETYPE names).
_BLAS_CORES = (("SkylakeX", {"avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl"}),
               ("Haswell", {"avx2", "fma"}))


def _cpu_blas_core() -> str | None:
    """The OpenBLAS kernel family this CPU runs (from /proc/cpuinfo's flags), or None where unknown."""
    try:
        with open("/proc/cpuinfo") as fh:
            line = next((ln for ln in fh if ln.startswith("flags")), "")
    except OSError:
        return None
    flags = set(line.partition(":")[2].split())
    return next((core for core, need in _BLAS_CORES if need <= flags), None)


def _cvxopt():
    """cvxopt's ``(cholmod, matrix, spmatrix)``, its OpenBLAS told which kernels this CPU runs.

    cvxopt's wheel bundles OpenBLAS 0.3.15, whose CPU detection predates
    recent Intel processors: on this project's Xeon (Sapphire Rapids, AVX-512)
    it falls back to its Prescott (SSE3) kernels, and CHOLMOD's supernodal
    factorizations run on them. OpenBLAS reads ``OPENBLAS_CORETYPE`` once,
    when it loads, so it is set (unless the user set it) for the import and
    removed again. Measured with one thread: the bunny's 12 bbw columns in
    19.4 s instead of 27.1 s, the hand's 20 in 6.6 s instead of 7.7 s.
    """
    if "cvxopt" not in sys.modules and "OPENBLAS_CORETYPE" not in os.environ:
        core = _cpu_blas_core()
        if core is not None:
            os.environ["OPENBLAS_CORETYPE"] = core
            try:
                import cvxopt  # noqa: F401  (loads its OpenBLAS)
            except ImportError:
                pass
            finally:
                del os.environ["OPENBLAS_CORETYPE"]
    try:
        from cvxopt import cholmod, matrix, spmatrix
    except ImportError as exc:  # a dependency, so only a broken install gets here
        raise SolverError(f"the 'cholmod' backend needs cvxopt ({exc}): pip install cvxopt") from exc
    return cholmod, matrix, spmatrix


def loaded_library(*parts: str) -> str | None:
    """The path of a shared library loaded in this process whose path holds every one of ``parts``, or None.

    Read from ``/proc/self/maps`` (None where there is none, as off Linux).
    """
    try:
        with open("/proc/self/maps") as fh:
            return next((ln.split()[-1] for ln in fh if all(p in ln for p in parts)), None)
    except OSError:
        return None


def blas_core() -> str | None:
    """The kernel family (OpenBLAS's core name) that the CHOLMOD backend's BLAS runs, or None if unknown."""
    import ctypes

    _cvxopt()
    path = loaded_library("cvxopt", "libopenblas")
    if path is None:
        return None
    try:
        name = ctypes.CDLL(path).openblas_get_corename
    except (OSError, AttributeError):
        return None
    name.restype = ctypes.c_char_p
    return name().decode()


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


def _cholmod_factor(A: sp.csr_matrix, order: np.ndarray | None, simplicial: bool):
    """CHOLMOD's LL' (supernodal) or LDL' (simplicial) of ``A`` through cvxopt.

    ``order`` is the fill-reducing order to use, None to let CHOLMOD choose.
    Raises SolverError where ``A`` is not positive definite.
    """
    cholmod, matrix, spmatrix = _cvxopt()
    n = A.shape[0]
    # The entries of each CSR row on and right of the diagonal are the upper triangle (all that an
    # ``upper`` matrix holds), and, read as columns, the lower one. With sorted rows they are the lower
    # triangle in CCS order, which cvxopt converts a third faster (4.4 against 6.4 ms for a hand free
    # block of 78,000 entries).
    rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(A.indptr))
    up = A.indices >= rows
    V, R, C = matrix(A.data[up].astype(np.float64)), matrix(rows[up]), matrix(A.indices[up].astype(np.int64))
    uplo = "L" if A.has_sorted_indices else "U"
    S = spmatrix(V, C, R, size=(n, n)) if uplo == "L" else spmatrix(V, R, C, size=(n, n))
    saved = dict(cholmod.options)  # cvxopt's options are global: leave them as found
    # nmethods=1 takes the given order as it is; by default CHOLMOD also tries AMD, which on the hand's
    # free blocks triples the analysis time to save 8 % of the fill.
    cholmod.options.update(supernodal=0 if simplicial else 2, nmethods=1 if order is not None else 0)
    try:
        F = (cholmod.symbolic(S, uplo=uplo) if order is None
             else cholmod.symbolic(S, p=matrix(order.astype(np.int64)), uplo=uplo))
        cholmod.numeric(S, F)  # supernodal LL' raises ArithmeticError on a non-positive pivot
        if simplicial:  # LDL' accepts indefinite matrices: D^-1 applied to ones must be positive
            d = matrix(np.ones(n))
            cholmod.solve(F, d, sys=6)
            if not np.all(np.array(d) > 0):
                raise ArithmeticError("a pivot of the LDL' factorization is not positive")
    except ArithmeticError as exc:  # cvxopt's message is the failing column's index
        raise SolverError(f"Cholesky factorization failed ({exc}); the matrix is not positive definite") from exc
    finally:
        cholmod.options.clear()
        cholmod.options.update(saved)
    return F


class Factorization:
    """A factorization of a sparse SPD matrix ``A (n, n)``, solved with refinement.

    Parameters
    ----------
    A : (n, n) sparse, symmetric positive definite
        The matrix (or its upper triangle, see ``upper``); only its values at
        factorization time matter.
    backend : {"cholmod", "superlu"}
        ``"cholmod"`` is CHOLMOD's sparse Cholesky: simplicial LDL' for
        matrices with at most ``SIMPLICIAL_MAX_ROW_NNZ`` non-zeros per row
        (2-D meshes, woody: solves 1.4 to 1.7 times faster, factorizations
        1.3 times slower than supernodal, which pays where one factor
        serves many solves), supernodal LL' for denser ones (3-D: 2.7 times
        faster to factor than simplicial on the hand).
        ``"superlu"`` is scipy's LU (slow in 3-D).
    refine : int
        Steps of iterative refinement per solve. One step recovers the digits
        that a factor loses on ill-conditioned biharmonic systems at the
        price of one sparse product.
    natural_order : bool
        Factor ``A`` in its given row order (up to CHOLMOD's postordering of
        the elimination tree) instead of computing a fill-reducing ordering;
        CHOLMOD only. For principal submatrices of a matrix whose
        fill-reducing order is known (:meth:`rank`), taking their rows in that
        order fills about as little and saves the ordering: on the hand, the
        analysis of the active-set solvers' free blocks takes a third of the
        time. Otherwise CHOLMOD orders by AMD, or, for large 3-D matrices
        (``NESTED_DISSECTION_MIN_ROWS``, ``NESTED_DISSECTION_MIN_ROW_NNZ``),
        METIS does (:func:`nested_dissection`).
    postordered : bool
        With ``natural_order``: the rows are in a postordered fill-reducing
        order already, as principal blocks taken in the order of a CHOLMOD
        factorization (:meth:`rank`, which CHOLMOD postorders) are; then
        CHOLMOD, called directly, factors ``A`` as it is (``as_is`` of
        :class:`.cholmod.Factor`): a fifth less analysis. A block in an order
        that was not postordered (such as METIS's, :func:`nested_dissection`)
        keeps CHOLMOD's postorder: without it, the Laplacian blocks of the
        bunny's conjugate gradients made its bbw solve a quarter slower
        (one worker: 8.4 to 8.6 s against 6.7 to 7.1 s).
    mode : {"simplicial", "supernodal"} or None
        CHOLMOD's kind of factorization; None chooses by density as above.
        Solvers that factor once and solve many times keep the default; the
        box solver, which factors at every step and solves once, asks for
        "supernodal" (woody's 2-D free blocks: 1.7 times faster to factor).
    min_flops, max_flops : float or None
        Where CHOLMOD is called directly, raise :class:`.cholmod.Declined`
        instead of factoring when the analysis counts fewer operations than
        ``min_flops`` or at least ``max_flops`` (:func:`factorize` returns
        None then); ignored elsewhere.
    upper : bool
        ``A`` holds only the upper triangle of the symmetric matrix (its
        entries on and right of the diagonal), all that CHOLMOD reads (see
        :class:`.cholmod.Factor`): such blocks are taken, read and factored
        faster (bbbunny's 354 free blocks of the box solver: 1.8 s against
        2.4 s in all). SuperLU gets the whole matrix made from it;
        :meth:`product` multiplies by the whole matrix either way.

    Raises
    ------
    SolverError
        When the matrix is not positive definite or the backend fails.
    """

    def __init__(self, A: sp.spmatrix, backend: str = "cholmod", refine: int = 1, natural_order: bool = False,
                 mode: str | None = None, min_flops: float | None = None, max_flops: float | None = None,
                 postordered: bool = False, upper: bool = False):
        if backend not in BACKENDS:
            raise SolverError(f"linear-algebra backend must be one of {BACKENDS}, got {backend!r}")
        self.A = sp.csr_matrix(A)
        self.upper = upper
        self._diagonal = None  # A's, for products from the upper triangle (made on first use)
        self.n = self.A.shape[0]
        self.backend = backend
        self.refine = refine
        self.mode = None  # CHOLMOD's "simplicial" or "supernodal"
        # No bound method is kept on self: that would make a reference cycle, and a factor of tens of
        # MB would then wait for the cyclic garbage collector (at 20,000 3-D vertices a worker's peak
        # memory grew by 200 MB per column that way).
        self._cholmod = self._lu = None
        if self.n == 0:
            return
        if backend == "cholmod":
            nnz = 2 * self.A.nnz - self.n if upper else self.A.nnz  # both triangles (an SPD diagonal is stored)
            if mode is None:
                mode = "simplicial" if nnz <= SIMPLICIAL_MAX_ROW_NNZ * self.n else "supernodal"
            elif mode not in ("simplicial", "supernodal"):
                raise SolverError(f"CHOLMOD mode must be 'simplicial' or 'supernodal', got {mode!r}")
            self.mode = mode
            order = None
            if natural_order:
                order = np.arange(self.n)
            elif self.n >= NESTED_DISSECTION_MIN_ROWS and nnz > NESTED_DISSECTION_MIN_ROW_NNZ * self.n:
                order = nested_dissection(self.whole())
            simplicial = self.mode == "simplicial"
            self._cholmod = (direct.Factor(self.A, order, simplicial, min_flops, max_flops,
                                           as_is=natural_order and postordered)
                             if direct.available() else _cholmod_factor(self.A, order, simplicial))
        else:
            import scipy.sparse.linalg as spla  # here: with scipy.linalg, 60 ms that CHOLMOD's users skip

            try:
                self._lu = spla.splu(self.whole().tocsc(), permc_spec="MMD_AT_PLUS_A")
            except RuntimeError as exc:
                raise SolverError(f"LU factorization failed ({exc}); the matrix is singular") from exc

    def whole(self) -> sp.csr_matrix:
        """The symmetric matrix, both triangles (made from ``A`` where that holds the upper one)."""
        return symmetric_from_upper(self.A) if self.upper else self.A

    def product(self, X: np.ndarray) -> np.ndarray:
        """The symmetric matrix times ``X (n,)`` or ``(n, k)``."""
        if not self.upper:
            return self.A @ X
        if self._diagonal is None:
            self._diagonal = self.A.diagonal()
        return symmetric_product(self.A, X, self._diagonal)

    def permutation(self) -> np.ndarray | None:
        """The fill-reducing order of the rows, ``(n,)`` int, or None for SuperLU.

        The factor is of ``A[perm][:, perm]``.
        """
        if self.backend != "cholmod" or not self.n:
            return None
        if isinstance(self._cholmod, direct.Factor):
            return self._cholmod.permutation()
        cholmod, matrix, _ = _cvxopt()
        B = matrix(np.arange(self.n, dtype=np.float64))
        cholmod.solve(self._cholmod, B, sys=7)  # B := P B, so B[k] = perm[k]
        return np.rint(np.array(B)).astype(np.int64).ravel()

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

    def _solve(self, B: np.ndarray) -> np.ndarray:
        if isinstance(self._cholmod, direct.Factor):
            return self._cholmod.solve(B)
        if self._cholmod is not None:
            cholmod, matrix, _ = _cvxopt()
            X = matrix(np.asfortranarray(B, dtype=np.float64))  # a copy, solved in place
            cholmod.solve(self._cholmod, X)
            return np.array(X).reshape(B.shape)
        if self._lu is not None:
            return self._lu.solve(B)
        return np.zeros_like(B)  # the empty matrix

    def solve(self, B: np.ndarray, refine: int | None = None) -> np.ndarray:
        """Solve ``A X = B`` for ``B (n,)`` or ``(n, k)``; returns an array of B's shape.

        ``refine`` overrides the factorization's refinement steps for this
        solve (0 inside iterative methods that correct errors themselves).
        """
        B = np.asarray(B, dtype=np.float64)
        X = self._solve(B)
        for _ in range(self.refine if refine is None else refine):
            X = X + self._solve(B - self.product(X))
        if not np.all(np.isfinite(X)):
            raise SolverError("the linear solve produced NaN or infinite values; the matrix is singular")
        return X


def symmetric_from_upper(U: sp.spmatrix) -> sp.csr_matrix:
    """The symmetric matrix whose upper triangle (diagonal included) is ``U (n, n)``'s, rows sorted."""
    U = sp.csr_matrix(U)
    A = (U + sp.triu(U, 1, format="csr").T).tocsr()
    A.sort_indices()
    return A


def symmetric_product(U: sp.csr_matrix, X: np.ndarray, diagonal: np.ndarray | None = None) -> np.ndarray:
    """``A X`` for the symmetric ``A`` whose upper triangle is ``U (n, n)``'s, without forming ``A``.

    ``diagonal`` is ``U``'s, where the caller keeps it (it costs about a product to extract).
    """
    d = U.diagonal() if diagonal is None else diagonal
    return U @ X + U.T @ X - (d[:, None] * X if np.ndim(X) == 2 else d * X)


def conjugate_gradients(apply, b: np.ndarray, x0: np.ndarray, precondition, rtol: float,
                        max_iter: int, reduce: float = 1.0, r0: np.ndarray | None = None,
                        on_update: Callable[[float], None] | None = None) -> tuple[np.ndarray, int, bool]:
    """Preconditioned conjugate gradients for an SPD operator: ``(x, iterations, converged)``.

    ``apply(v)`` and ``precondition(r)`` map ``(n,)`` vectors to ``(n,)``
    vectors (``precondition`` SPD too); the iterations start from ``x0`` and
    stop once ``||b - A x|| <= rtol ||b||`` and ``<= reduce ||b - A x0||``
    (a loose ``rtol`` then still improves on a warm start), or after
    ``max_iter`` of them. The preconditioner is not applied after the last update.

    ``r0``, where the caller has it, is ``b - A x0`` (it saves one product).
    ``on_update(alpha)`` is called after each update ``x += alpha p``, ``p``
    being the vector of the last ``apply``: a caller whose ``apply`` computes
    more than ``A p`` can so follow ``x`` (the coupled solver keeps the
    primal iterate that belongs to it without another solve).
    """
    x = np.array(x0, dtype=float)
    r = b - apply(x) if r0 is None else np.array(r0, dtype=float)
    nb = max(float(np.linalg.norm(b)), 1e-300)
    # Never below what double precision reaches, so that a start that is already exact converges.
    stop = max(min(rtol * nb, reduce * float(np.linalg.norm(r))), 1e-14 * nb)
    if np.linalg.norm(r) <= stop:
        return x, 0, True
    z = precondition(r)
    p = z.copy()
    rz = r @ z
    for k in range(1, max_iter + 1):
        Ap = apply(p)
        alpha = rz / (p @ Ap)
        x += alpha * p
        if on_update is not None:
            on_update(alpha)
        r -= alpha * Ap
        if np.linalg.norm(r) <= stop:
            return x, k, True
        z = precondition(r)
        rz_new = r @ z
        p = z + (rz_new / rz) * p
        rz = rz_new
    return x, max_iter, False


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

    def take(self, mask: np.ndarray, upper: bool = False) -> tuple[np.ndarray, sp.csr_matrix]:
        """``(idx, A[idx][:, idx])`` for the rows where ``mask (n,)`` holds, ``idx`` sorted by ``rank``.

        The block has sorted rows (CHOLMOD reads them a third faster) and,
        with a rank, can be factored with ``natural_order=True``. With
        ``upper``, only the block's upper triangle (``upper`` of
        :class:`Factorization`): its rows come in the same order, so it is
        the upper triangle of a triangle's block, half the entries to take.
        """
        A = self._upper if upper else self._A
        if self.perm is None:
            idx = np.flatnonzero(mask)
            return idx, A[idx][:, idx]
        pos = np.sort(self.rank[np.asarray(mask, dtype=bool)])
        return self.perm[pos], A[pos][:, pos]  # increasing positions keep the rows sorted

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


def factorize(A: sp.spmatrix, backend: str = "cholmod", refine: int = 1, natural_order: bool = False,
              mode: str | None = None, min_flops: float | None = None,
              max_flops: float | None = None, postordered: bool = False,
              upper: bool = False) -> Factorization | None:
    """Factorize a sparse SPD matrix; see :class:`Factorization`.

    None where ``min_flops`` or ``max_flops`` declined the factorization (a cheaper method is at hand for such
    matrices).
    """
    try:
        return Factorization(A, backend=backend, refine=refine, natural_order=natural_order, mode=mode,
                             min_flops=min_flops, max_flops=max_flops, postordered=postordered, upper=upper)
    except direct.Declined:
        return None
