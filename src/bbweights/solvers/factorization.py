"""Sparse symmetric positive definite factorizations behind one small interface.

The default backend is CHOLMOD, through cvxopt's wheel, which bundles
SuiteSparse and OpenBLAS: ``pip install`` is all it takes (the backends
measured against it are in docs/solver-design.md). CHOLMOD is called directly in the
wheel's library where its structures check out (:mod:`.cholmod`: no
conversion of each matrix, and the GIL is released), through cvxopt's
wrappers otherwise. scipy's SuperLU is the fallback. Both expose
``factor.solve(B)`` for a vector or an ``(n, k)`` block of right-hand sides.
Sparse matrices (2-D meshes) are factored simplicially and dense ones (3-D)
supernodally, and a principal submatrix can reuse the full matrix's
fill-reducing order (``natural_order``, :meth:`Factorization.rank`).
"""
from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.sparse as sp

from .. import runtime
from ..errors import SolverError
from . import cholmod as direct  # CHOLMOD without cvxopt's wrappers, where its structures check out
from . import ordering
from .libraries import cvxopt_cholmod
from .symmetric import symmetric_from_upper, symmetric_nnz, symmetric_product

BACKENDS = ("cholmod", "superlu")

# Above this many non-zeros per row CHOLMOD factors supernodally (see Factorization).
SIMPLICIAL_MAX_ROW_NNZ = 30

# Above this many rows too, whatever the density. Supernodal LL' against simplicial LDL' of 2-D
# biharmonic grids (one thread): 90,000 rows 1.6 against 4.5 s, 120 against 158 MB; 250,000 rows 3.5
# against 13.4 s, 332 against 478 MB; a million rows 11.6 against 105 s, 1.26 against 1.94 GB; two
# million 32 to 67 s against 247 s, 2.7 against 4.3 GB; solves within 10 % of each other from 22,500 on.
SIMPLICIAL_MAX_ROWS = 50_000


def _cvxopt_factor(A: sp.csr_matrix, order: np.ndarray | None, simplicial: bool):
    """CHOLMOD's LL' (supernodal) or LDL' (simplicial) of ``A`` through cvxopt.

    ``order`` is the fill-reducing order to use, None to let CHOLMOD choose.
    Raises SolverError where ``A`` is not positive definite.
    """
    cholmod, matrix, spmatrix = cvxopt_cholmod()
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
    # nmethods=1 takes the given order as it is (see bbweights.runtime.CVXOPT_CHOLMOD_OPTIONS).
    options = dict(supernodal=0 if simplicial else 2, nmethods=1 if order is not None else 0)
    try:
        with runtime.cvxopt_cholmod_options(cholmod, **options):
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
        and at most ``SIMPLICIAL_MAX_ROWS`` rows (2-D meshes: faster solves,
        which pays where one factor serves many), supernodal LL' for denser
        (3-D) and larger ones (faster to factor and smaller; the figures are
        in docs/solver-design.md).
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
        order fills about as little and saves the ordering. Otherwise CHOLMOD orders by AMD, or, for large 3-D matrices
        (:func:`.ordering.prefers_nested_dissection`), METIS does
        (:func:`.ordering.nested_dissection`).
    postordered : bool
        With ``natural_order``: the rows are in a postordered fill-reducing
        order already, as principal blocks taken in the order of a CHOLMOD
        factorization (:meth:`rank`, which CHOLMOD postorders) are; then
        CHOLMOD, called directly, factors ``A`` as it is (``as_is`` of
        :class:`.cholmod.Factor`): a fifth less analysis. A block in an order
        that was not postordered (such as METIS's, :func:`.ordering.nested_dissection`)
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
    order : (n,) int or None
        A fill-reducing order made already (:func:`predicted_factor`'s),
        used as given instead of one computed here; CHOLMOD only, ignored
        with ``natural_order``.

    Raises
    ------
    SolverError
        When the matrix is not positive definite or the backend fails.
    """

    def __init__(self, A: sp.spmatrix, backend: str = "cholmod", refine: int = 1, natural_order: bool = False,
                 mode: str | None = None, min_flops: float | None = None, max_flops: float | None = None,
                 postordered: bool = False, upper: bool = False, order: np.ndarray | None = None):
        if backend not in BACKENDS:
            raise SolverError(f"linear-algebra backend must be one of {BACKENDS}, got {backend!r}")
        self._A = sp.csr_matrix(A)
        self._matrix = None  # makes _A on first use, for a factor made without it (of_block)
        self.upper = upper
        self._diagonal = None  # A's, for products from the upper triangle (made on first use)
        self.n = self._A.shape[0]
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
            self.mode, order = _cholmod_plan(self.A, natural_order, mode, upper, order)
            simplicial = self.mode == "simplicial"
            self._cholmod = (direct.Factor(self.A, order, simplicial, min_flops, max_flops,
                                           as_is=natural_order and postordered)
                             if direct.available() else _cvxopt_factor(self.A, order, simplicial))
        else:
            import scipy.sparse.linalg as spla  # here: with scipy.linalg, 60 ms that CHOLMOD's users skip

            try:
                self._lu = spla.splu(self.whole().tocsc(), permc_spec="MMD_AT_PLUS_A")
            except RuntimeError as exc:
                raise SolverError(f"LU factorization failed ({exc}); the matrix is singular") from exc

    @classmethod
    def of_block(cls, source: direct.BlockSource, positions: np.ndarray, matrix: Callable[[], sp.csr_matrix],
                 max_flops: float | None = None) -> Factorization | None:
        """The supernodal factorization of a principal block that CHOLMOD takes from ``source`` itself.

        For CHOLMOD called directly (:func:`.cholmod.available`): the block
        at the sorted ``positions`` of ``source``'s matrix, factored in that
        order (``natural_order`` and ``postordered``), its solves unrefined.
        No scipy block is made for it; ``matrix()`` makes the block's upper
        triangle where :attr:`A` is asked for (a product or refinement).
        None where ``max_flops`` declines it, as :func:`factorize`.
        """
        self = cls.__new__(cls)
        self._A, self._matrix = None, matrix
        self.upper, self._diagonal, self.n = True, None, len(positions)
        self.backend, self.refine, self.mode, self._lu = "cholmod", 0, "supernodal" if self.n else None, None
        try:
            self._cholmod = source.factor(positions, max_flops=max_flops) if self.n else None
        except direct.Declined:
            return None
        return self

    @property
    def A(self) -> sp.csr_matrix:
        """The matrix factored (its upper triangle where ``upper``)."""
        if self._A is None:
            self._A, self._matrix = sp.csr_matrix(self._matrix()), None
        return self._A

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

    @property
    def flops(self) -> float | None:
        """CHOLMOD's count of the factorization's floating-point operations, or None where it is not told.

        Told where CHOLMOD is called directly (:class:`.cholmod.Factor`); None
        through cvxopt's interface and for SuperLU.
        """
        return self._cholmod.flops if isinstance(self._cholmod, direct.Factor) else None

    @property
    def entries(self) -> float | None:
        """CHOLMOD's count of the factor's entries, or None where it is not told (as :attr:`flops`)."""
        return self._cholmod.entries if isinstance(self._cholmod, direct.Factor) else None

    def permutation(self) -> np.ndarray | None:
        """The fill-reducing order of the rows, ``(n,)`` int, or None for SuperLU.

        The factor is of ``A[perm][:, perm]``.
        """
        if self.backend != "cholmod" or not self.n:
            return None
        if isinstance(self._cholmod, direct.Factor):
            return self._cholmod.permutation()
        cholmod, matrix, _ = cvxopt_cholmod()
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

    def unrefined(self) -> Factorization:
        """This factorization with solves unrefined unless a solve asks (the factor shared, not copied)."""
        view = copy.copy(self)
        view.refine = 0
        return view

    def _solve(self, B: np.ndarray) -> np.ndarray:
        if isinstance(self._cholmod, direct.Factor):
            return self._cholmod.solve(B)
        if self._cholmod is not None:
            cholmod, matrix, _ = cvxopt_cholmod()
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


def _cholmod_plan(A: sp.csr_matrix, natural_order: bool, mode: str | None, upper: bool,
                  order: np.ndarray | None = None) -> tuple[str, np.ndarray | None]:
    """CHOLMOD's ``(mode, order)`` for ``A`` as :class:`Factorization` takes it (see its parameters)."""
    n = A.shape[0]
    nnz = symmetric_nnz(A, upper)
    if mode is None:
        mode = ("simplicial" if nnz <= SIMPLICIAL_MAX_ROW_NNZ * n and n <= SIMPLICIAL_MAX_ROWS
                else "supernodal")
    elif mode not in ("simplicial", "supernodal"):
        raise SolverError(f"CHOLMOD mode must be 'simplicial' or 'supernodal', got {mode!r}")
    if natural_order:
        order = np.arange(n)
    elif order is not None:
        order = np.asarray(order, dtype=np.int64)
    else:
        order = ordering.fill_order(A, upper)
    return mode, order


@dataclass(frozen=True)
class PredictedFactor:
    """What :func:`predicted_factor` tells of a factorization before it is made.

    Attributes
    ----------
    entries : float
        CHOLMOD's count of the factor's non-zeros (with
        :func:`bbweights.resources.factor_memory`, the factorization's memory).
    mode : str
        "simplicial" or "supernodal".
    order : (n,) int or None
        The fill-reducing order analysed (METIS's, for large matrices), to
        pass to :func:`factorize` so that it is not made twice; None where
        CHOLMOD orders by itself.
    """

    entries: float
    mode: str
    order: np.ndarray | None


def predicted_factor(A: sp.spmatrix, backend: str = "cholmod", natural_order: bool = False,
                     mode: str | None = None, postordered: bool = False,
                     upper: bool = False, order: np.ndarray | None = None) -> PredictedFactor | None:
    """The factor that :func:`factorize` would make of ``A (n, n)``, from a symbolic analysis alone.

    The arguments are :class:`Factorization`'s. Nothing is factored: the
    analysis and the fill-reducing order (unless ``order`` gives it) are
    all it costs, and the order is returned for the factorization to take
    as it is.

    Returns
    -------
    PredictedFactor or None
        None where it cannot be told (SuperLU, or CHOLMOD only through
        cvxopt's wrappers).
    """
    A = sp.csr_matrix(A)
    if backend != "cholmod" or not direct.available():
        return None
    mode, order = _cholmod_plan(A, natural_order, mode, upper, order)
    if A.shape[0] == 0:
        return PredictedFactor(0.0, mode, order)
    entries, _ = direct.analyze(A, order, mode == "simplicial", as_is=natural_order and postordered)
    return PredictedFactor(entries, mode, None if natural_order else order)


def factorize(A: sp.spmatrix, backend: str = "cholmod", refine: int = 1, natural_order: bool = False,
              mode: str | None = None, min_flops: float | None = None,
              max_flops: float | None = None, postordered: bool = False,
              upper: bool = False, order: np.ndarray | None = None) -> Factorization | None:
    """Factorize a sparse SPD matrix; see :class:`Factorization`.

    None where ``min_flops`` or ``max_flops`` declined the factorization (a cheaper method is at hand for such
    matrices).
    """
    try:
        return Factorization(A, backend=backend, refine=refine, natural_order=natural_order, mode=mode,
                             min_flops=min_flops, max_flops=max_flops, postordered=postordered, upper=upper,
                             order=order)
    except direct.Declined:
        return None
