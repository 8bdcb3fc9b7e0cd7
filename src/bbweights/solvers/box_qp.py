"""Our bound-constrained QP solver: a primal-dual active-set (semismooth Newton) method.

Solves, for each column ``f_j`` of ``F (n, m)`` with one shared matrix ``H``::

    minimize    1/2 x' H x + f_j' x
    subject to  lo <= x <= hi

``H`` is sparse symmetric positive definite (a k-harmonic energy restricted to
the unknown vertices). Each iteration fixes the entries guessed to sit on a
bound, solves the reduced linear system on the free entries (sparse
Cholesky; large 3-D blocks by conjugate gradients preconditioned with a
Laplacian splitting, see :class:`BoxQP`; steps with few entries on a bound
through the factorization of the whole ``H``, :mod:`.held_entries`), and
moves entries between the sets
where the solution leaves the box or a multiplier has the wrong sign. The set
tests are scale-free: an entry leaves the box when it is more than ``tol_x``
outside, a multiplier is wrong when the gradient divided by ``H``'s diagonal
(a change of ``x``) is more than ``tol_x`` of the wrong sign; an entry within
``tol_x`` of a bound goes onto it.

Stopping rule (:mod:`~bbweights.solvers.active_set`, shared with the coupled
solver): a column stops as soon as a certified bound on its energy's distance
to the optimum (a duality gap built from the iterate's gradient,
:meth:`BoxQP.duality_gap`) is at most ``gap_tol`` times the energy; at a
fixed point of the sets after an exact step, where its scale-free KKT
residual (:func:`~bbweights.solvers.result.box_kkt_residual`) must then be
at most ``kkt_tol``; or where the sets repeat after exact steps (a cycle) or
at ``max_iter``. Blocks solved by conjugate gradients far from the optimum
are solved only to a tolerance tied to the column's last gap
(``pcg_rtol_gap``, between ``pcg_rtol`` and ``pcg_rtol_loose``): a fixed
point or a repeat reached through such a loose step is confirmed by exact
steps, so the certificate never depends on how exactly a block was solved.

Invariants: the returned ``x`` is clipped to the box (bounds hold exactly);
the reported gap certifies that clipped ``x`` (it is never a lower bound);
the steps do not depend on ``gap_bound``, which only spares the gap's solves.

Active-set methods can cycle on matrices that are not M-matrices (the
biharmonic energy is not). A cycle or the iteration cap sends that column to
the reference interior-point backend (Clarabel), whose answer, snapped onto
the bounds it approaches (``FALLBACK_SNAP``), seeds a second active-set
pass; the result records which columns needed it.

Why a column takes tens of steps (a weight's support grows by about two
rings per step), the experiments that did not cut them and the measurements
behind the options are in ``docs/solver-design.md``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.sparse as sp

from ..errors import InputError, SolverError
from .cg import conjugate_gradients
from .factorization import SIMPLICIAL_MAX_ROW_NNZ, factorize, predicted_factor
from .held_entries import HeldEntries
from .ordering import given_order, nested_dissection
from .principal_blocks import PrincipalBlocks
from .sparse_rows import SparseRows
from .parallel import (STEP_REPORT_SECONDS, ColumnSteps, column_workers, factoring_message, longest_first,
                       map_columns, should_probe, starting_message)
from .active_set import ActiveSetStop, Stop
from .result import QPResult, QPStatus, box_kkt_residual, quadratic_objective, total_gap

from ..progress import Progress

# Entries of a fallback (interior-point) answer this close to a bound, relative to the box width, start
# on it. On a 50,000-vertex 2-D column, Clarabel's answer then needs 1 active-set step; snapped at 1e-8,
# 19; unsnapped (an empty active set), more than 100.
FALLBACK_SNAP = 1e-6

# The memory plan is told in the progress from this many bytes on.
MEMORY_NOTE_BYTES = 1e9

# A factorization's memory is not predicted below this many rows (a symbolic analysis to tell
# kilobytes apart), unless even a dense factor would not fit.
MEMORY_CHECK_MIN_ROWS = 20_000

# CHOLMOD counts 4 to 12 times, mostly 6 to 10 times, the operations for a biharmonic free block H_FF as
# for its Laplacian block L_FF (blocks of 1,700 to 7,000 rows of the hand, bbbunny, the bunny and the
# 11,000-vertex limb): L_FF's count, at hand where the conjugate gradients run, stands in for H_FF's there.
LAPLACIAN_FLOPS_RATIO = 8.0

@dataclass(frozen=True)
class BoxQPOptions:
    """Options of :class:`BoxQP`.

    Attributes
    ----------
    max_iter : int
        Active-set iterations per column before the fallback takes over (at
        least 1). The count grows with the resolution: the support grows by
        about two rings per step.
    tol_x : float
        Tolerance of the set tests, in units of ``x`` (see module docstring).
    gap_tol : float
        A column is solved when its certified duality gap (see
        :meth:`BoxQP.duality_gap`) is at most this times its energy
        ``|objective + offset|``: the energy is then within that relative
        distance of the optimum. The default is half of the 1e-6 by which
        bbw energies may exceed a converged reference (libigl's).
    kkt_tol : float
        A column whose active sets stop changing also counts as solved when its
        scale-free KKT residual is at most this.
    fallback : str or None
        Reference backend for columns that cycle or reach ``max_iter``
        ("clarabel", "osqp"), or None to report them as not converged
        (status CYCLED or MAX_ITERATIONS).
    linear_solver : str
        Factorization backend ("cholmod" or "superlu").
    workers : int or None
        Processes solving columns side by side; None uses every core when the
        problem is large enough to gain from it, 1 solves in this process.
    pcg_min_rows : int
        Where :class:`BoxQP` is given a Laplacian splitting and ``H`` has
        more than ``SIMPLICIAL_MAX_ROW_NNZ`` non-zeros per row (3-D), free
        blocks with at least this many rows may be solved by conjugate
        gradients instead of a factorization (see :class:`BoxQP` and
        ``pcg_min_flops``).
    pcg_min_flops : float
        Of those blocks, the ones whose factorization CHOLMOD counts at least
        this many operations (its analysis, where CHOLMOD is called directly;
        elsewhere there is no count and every block is factored) go to
        conjugate gradients. The factorization's time follows this count,
        which differs tenfold between blocks of the same size with their
        shape, while CG's does not.
    pcg_rtol : float
        Relative residual at which those conjugate gradients stop near the
        optimum, and in every step once a column's steps are exact.
    pcg_rtol_loose : float
        The loosest relative residual they stop at, far from the optimum:
        each block is solved to ``pcg_rtol_gap`` times the column's last
        relative duality gap, clipped to ``[pcg_rtol, pcg_rtol_loose]``, and
        to a tenth of the warm start's residual at least (a loose tolerance
        that the last step's answer already meets would stall the column).
        Set it to ``pcg_rtol`` to solve every block tightly.
    pcg_rtol_gap : float
        See ``pcg_rtol_loose``.
    pcg_max_iter : int
        Conjugate-gradient iterations before the block is factored after all.
    gap_bound : bool
        Spare the duality gap's solve with ``H`` at steps where a lower bound
        of the gap (from the previous solve) already exceeds ``gap_tol``; the
        steps are the same either way.
    """

    max_iter: int = 300
    tol_x: float = 1e-10
    gap_tol: float = 5e-7
    kkt_tol: float = 1e-9
    fallback: str | None = "clarabel"
    linear_solver: str = "cholmod"
    workers: int | None = None
    pcg_min_rows: int = 2000
    pcg_min_flops: float = 1.6e8
    pcg_rtol: float = 1e-11
    pcg_rtol_loose: float = 1e-2
    pcg_rtol_gap: float = 0.1
    pcg_max_iter: int = 200
    gap_bound: bool = True

    def __post_init__(self):
        if int(self.max_iter) < 1:
            raise InputError(f"BoxQPOptions.max_iter must be at least 1, got {self.max_iter!r}")
        if self.fallback is not None and self.fallback not in ("clarabel", "osqp"):
            raise InputError(f"BoxQPOptions.fallback must be 'clarabel', 'osqp' or None, got {self.fallback!r}")


@dataclass(frozen=True)
class BoxColumn:
    """One column's answer from :meth:`BoxQP.solve_column`.

    Attributes
    ----------
    x : (n,) float
        The column, clipped to its bounds.
    iterations : int
        Active-set steps (and the fallback's, where it ran).
    factorizations : int
        Free blocks factored.
    converged : bool
        Whether it met the optimality test (duality gap, or a fixed point of
        the active sets with a small KKT residual).
    gap : float
        Its certified relative duality gap (inf where none was certified).
    fell_back : bool
        Whether the fallback solved it.
    cg_iterations : int
        Conjugate-gradient iterations on its large free blocks.
    """

    x: np.ndarray
    iterations: int
    factorizations: int
    converged: bool
    gap: float
    fell_back: bool
    cg_iterations: int


def _as_columns(a, shape) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    return np.broadcast_to(a, shape)


class BoxQP:
    """Precomputed bound-constrained QP ``min 1/2 x'Hx + f'x, lo <= x <= hi`` for many ``f``.

    Parameters
    ----------
    H : (n, n) sparse
        Symmetric positive definite matrix.
    options : BoxQPOptions or None
        None means the defaults.
    laplacian : (L (n, n) sparse, m (n,) float) or None
        A splitting of a biharmonic ``H``: ``L`` the (positive semi-definite)
        Laplacian's rows and columns of the unknowns, ``m`` their lumped
        masses, where ``H`` is ``Lfull M^-1 Lfull`` restricted to the
        unknowns. Then ``H_FF >= L_FF M_F^-1 L_FF`` on every free block, the
        difference being a term of the block's boundary ring, and two
        solves with ``L_FF``, whose factor holds about a third of the
        entries of ``H_FF``'s, precondition conjugate gradients on large 3-D
        blocks (``pcg_min_flops``).
    order : (n,) int or None
        A fill-reducing order of ``H`` made already
        (:func:`~bbweights.solvers.ordering.fill_order`, made once for a
        matrix solved more than once): ``H`` is analysed and factored in it,
        not ordered again. None: ordered here. CHOLMOD only (the SuperLU
        backend orders by itself, and refuses one).

    Raises
    ------
    InputError
        ``laplacian`` of the wrong shapes or with masses that are not
        positive; ``order`` not a permutation of the ``n`` rows, or given
        with ``linear_solver="superlu"``.
    ValueError
        ``H`` with a diagonal entry that is not positive.

    Examples
    --------
    >>> import scipy.sparse as sp
    >>> H = sp.csr_matrix([[2.0, -1.0], [-1.0, 2.0]])
    >>> r = BoxQP(H).solve(np.array([[-4.0], [1.0]]), lo=0.0, hi=1.0)
    >>> r.status.value, r.x.ravel().round(6).tolist()
    ('solved', [1.0, 0.0])
    """

    def __init__(self, H: sp.spmatrix, options: BoxQPOptions | None = None,
                 laplacian: tuple[sp.spmatrix, np.ndarray] | None = None, order: np.ndarray | None = None):
        self.H = sp.csr_matrix(H)
        self.n = self.H.shape[0]
        self.options = options or BoxQPOptions()
        self._order = given_order(order, self.n, self.options.linear_solver)
        self.diagonal = self.H.diagonal()
        self._rows = SparseRows(self.H)  # products with the rows of the entries off zero
        if np.any(self.diagonal <= 0):
            raise ValueError("H must have a positive diagonal (it must be positive definite)")
        self._factor = None
        self._blocks = None  # PrincipalBlocks in the full factor's order
        self._absH = None  # abs(H), for the KKT residual's scale (made at the end of a solve, not held through it)
        self._laplacian = None
        if laplacian is not None:
            L, m = sp.csr_matrix(laplacian[0]), np.asarray(laplacian[1], dtype=float)
            if L.shape != self.H.shape or m.shape != (self.n,):
                raise InputError(f"laplacian must be an ({self.n}, {self.n}) matrix and ({self.n},) masses, "
                                 f"got {L.shape} and {m.shape}")
            if not np.all(m > 0):
                raise InputError("laplacian masses must be positive")
            self._laplacian = (L, m)
        self._laplacian_blocks = None  # PrincipalBlocks of L in its nested-dissection order
        self._on_step = None  # callable(step, free entries) while a column is solved (solve's progress)
        self._prediction = False  # predicted_factor of H, made on first use (False: not yet)

    def _full_factor(self):
        """The factorization of ``H`` (made once), and with it the free blocks' order (``_blocks``)."""
        if self._factor is None:
            # The order of the memory plan's analysis, where it made one (METIS's: 6 s at a million 2-D rows).
            order = self._prediction.order if self._prediction else self._order
            self._factor = factorize(self.H, backend=self.options.linear_solver, order=order)
            # Free blocks are factored in this order, not ordered anew.
            self._blocks = PrincipalBlocks(self.H, self._factor.rank())
        return self._factor

    def factorization(self):
        """``H``'s :class:`~.factorization.Factorization` (made once, here where not yet made).

        Its order is the free blocks' (:attr:`blocks`). A solver on the same
        ``H`` may share it instead of factoring ``H`` again (the constrained
        solver started from this one's answers does).
        """
        return self._full_factor()

    @property
    def blocks(self) -> PrincipalBlocks:
        """``H``'s principal blocks in :meth:`factorization`'s order (made with it)."""
        self._full_factor()
        return self._blocks

    def unconstrained(self, F: np.ndarray) -> np.ndarray:
        """(n, m) minimizers of ``1/2 x'Hx + f'x`` without bounds, one factorization for all columns.

        Solved without refinement: as the start of :meth:`solve` they only seed
        the active sets.
        """
        return self._full_factor().solve(-np.asarray(F, dtype=float), refine=0)

    # ---------------------------------------------------------------- one column
    def duality_gap(self, f, lo, hi, x, g=None) -> tuple[np.ndarray, float, float]:
        """Clipped iterate, its objective, and a certified upper bound on its distance to the optimum.

        From the gradient ``g = H x + f`` of any iterate (pass it when it is
        at hand), the multipliers of correctly signed active bounds form a
        dual point; the remainder ``delta`` of ``g`` (free entries, wrong
        signs) is absorbed exactly, at the price of one solve with ``H``::

            d = -1/2 x'Hx + x'delta - 1/2 delta' H^-1 delta + lam'lo - mu'hi  <=  p*

        so ``p(clip(x)) - d`` bounds ``p(clip(x)) - p*`` from above.
        """
        xc, primal, partial, delta = self._gap_terms(f, lo, hi, x, g)
        return xc, primal, max(partial + 0.5 * delta @ self._solve_full(delta), 0.0)

    def _gap_terms(self, f, lo, hi, x, g=None):
        """``(clip(x), primal, partial, delta)``: the duality gap is ``partial + 1/2 delta' H^-1 delta``."""
        if g is None:
            g = self.H @ x + f
        lam = np.where((x <= lo) & (g >= 0), g, 0.0)
        mu = np.where((x >= hi) & (g <= 0), -g, 0.0)
        delta = g - lam + mu
        xHx = x @ (g - f)
        xc = np.clip(x, lo, hi)
        moved = xc != x
        if moved.any():
            dx = xc - x
            m = np.flatnonzero(moved)  # few entries: dx'H dx from their rows of H alone
            primal = 0.5 * (xHx + 2 * dx @ (g - f) + self._rows.quadratic(m, dx)) + f @ xc
        else:
            primal = 0.5 * xHx + f @ xc
        dual_rest = (-0.5 * xHx + x @ delta + lam[np.isfinite(lo)] @ lo[np.isfinite(lo)]
                     - mu[np.isfinite(hi)] @ hi[np.isfinite(hi)])
        return xc, primal, primal - dual_rest, delta

    def _solve_full(self, b):
        # No refinement: a supernodal solve leaves a relative residual of about 1e-14 here, and skipping
        # the second solve and product changes no step on the shared cases.
        return self._full_factor().solve(b, refine=0)

    def _cg_candidate(self, rows: int) -> bool:
        """Whether a free block of ``rows`` rows may go to conjugate gradients (see :meth:`_solve_block`)."""
        return (self._laplacian is not None and rows >= self.options.pcg_min_rows
                and self.H.nnz > SIMPLICIAL_MAX_ROW_NNZ * self.n)

    def _solve_block(self, free, idx, rhs, guess, rtol, by_cg=False):
        """``H_FF x = rhs`` on the free block ``H[idx][:, idx]``: (x, factorizations, CG iterations, loose, by CG).

        ``free`` is the block's mask and ``idx`` its rows (:meth:`PrincipalBlocks.positions`).
        A block to be factored is taken by :meth:`PrincipalBlocks.factor`
        (its upper triangle, all that CHOLMOD reads); the conjugate gradients
        take the whole block.

        Large 3-D blocks with a Laplacian splitting whose factorization would
        cost at least ``pcg_min_flops`` go to :meth:`_pcg`, solved to
        ``rtol``; ``loose`` says whether that was looser than ``pcg_rtol``.
        The rest, and blocks where the conjugate gradients do not converge,
        are factored (exactly). The count comes from the analysis of the
        route tried first, ``by_cg`` (the column's last choice: its blocks
        change little from step to step): ``L_FF``'s, which CG needs, or
        ``H_FF``'s, which the factorization needs; the other analysis is paid
        only where the choice changes.
        """
        o = self.options
        cg = 0
        candidate = self._cg_candidate(len(idx))
        if candidate and by_cg:
            x, cg = self._pcg(idx, self._blocks.take(free)[1], rhs, guess, rtol,
                              min_flops=o.pcg_min_flops / LAPLACIAN_FLOPS_RATIO)
            if x is not None:
                return x, 1, cg, rtol > o.pcg_rtol, True
        # Supernodal even for sparse 2-D blocks: each is factored once and solved once. Refinement
        # changes no step on the shared cases (the certified gap sees any error that matters).
        _, factor = self._blocks.factor(free, o.linear_solver,
                                        max_flops=o.pcg_min_flops if candidate and not by_cg else None)
        if factor is None:  # the analysis counted at least pcg_min_flops
            x, cg = self._pcg(idx, self._blocks.take(free)[1], rhs, guess, rtol)
            if x is not None:
                return x, 1, cg, rtol > o.pcg_rtol, True
            _, factor = self._blocks.factor(free, o.linear_solver)
        return factor.solve(rhs), 1 + (cg > 0), cg, False, False

    def _laplacian_order(self) -> PrincipalBlocks:
        """``L``'s blocks in one nested-dissection order of the whole ``L`` (made once).

        Taken in it, ``L_FF`` needs no ordering of its own (faster to factor
        than in its own order; the biharmonic matrix's order would fill it more).
        """
        if self._laplacian_blocks is None:
            L = self._laplacian[0]
            rank = np.empty(self.n, dtype=np.int64)
            rank[nested_dissection(L)] = np.arange(self.n)
            self._laplacian_blocks = PrincipalBlocks(L, rank)
        return self._laplacian_blocks

    def _pcg(self, idx, A, rhs, guess, rtol, min_flops=None):
        """Conjugate gradients to ``rtol`` on ``A x = rhs`` (``A = H_FF``): (x or None, iterations).

        Preconditioned by ``(L_FF M_F^-1 L_FF)^-1``; None when ``L_FF`` does
        not factor, counts fewer than ``min_flops`` operations to factor
        (then ``H_FF`` factors cheaply enough), or the iterations run out.
        """
        o = self.options
        m = self._laplacian[1]
        mask = np.zeros(self.n, dtype=bool)
        mask[idx] = True
        idx_l, L_FF = self._laplacian_order().take(mask, upper=True)
        try:
            fL = factorize(L_FF, backend=o.linear_solver, natural_order=True, mode="supernodal", min_flops=min_flops,
                           upper=True)
        except SolverError:
            return None, 0
        if fL is None:
            return None, 0
        where = np.empty(self.n, dtype=np.int64)
        where[idx] = np.arange(len(idx))
        p = where[idx_l]  # L_FF's rows among A's
        mf = m[idx_l]

        def precondition(r):
            z = np.empty_like(r)
            z[p] = fL.solve(mf * fL.solve(r[p], refine=0), refine=0)
            return z

        x, k, ok = conjugate_gradients(lambda v: A @ v, rhs, guess, precondition, rtol, o.pcg_max_iter,
                                         reduce=0.1)
        return (x if ok else None), k

    def _active_set_column(self, f, lo, hi, x0, offset):
        """PDAS on one column: (x unclipped, iterations, Stop, relative gap, factorizations, CG iterations).

        The stopping rule is :class:`~.active_set.ActiveSetStop`'s; a step is
        loose where a block went to conjugate gradients looser than ``pcg_rtol``.
        """
        H, d, o = self.H, self.diagonal, self.options
        self._full_factor()  # sets the order of the free blocks
        width = hi - lo
        tol = o.tol_x * max(1.0, float(np.max(width[np.isfinite(width)], initial=0.0)))
        at_lo, at_hi = x0 <= lo, x0 >= hi
        stop = ActiveSetStop(o.max_iter, o.gap_tol, o.gap_bound, o.pcg_rtol, o.pcg_rtol_loose, o.pcg_rtol_gap)
        x = x0
        x_prev, nfac, cg = np.clip(x0, lo, hi), 0, 0  # x_prev: the conjugate gradients' warm start
        by_cg = False  # the route of the last large block (_solve_block)
        # Steps with few entries on a bound are solved with H's own factorization instead (held_entries).
        held = HeldEntries(self._factor, f)
        for it in range(1, o.max_iter + 1):
            loose_step = False
            free = ~(at_lo | at_hi)
            if self._on_step is not None:
                self._on_step(it, int(np.count_nonzero(free)))
            x = np.where(at_lo, lo, np.where(at_hi, hi, 0.0))
            any_free = bool(free.any())
            x_held = None
            if held.may_apply and any_free:
                bounded = np.flatnonzero(~free)
                x_held = held.solve(bounded, x[bounded])
            if x_held is not None:
                x = x_held
            elif any_free:
                idx, _ = self._blocks.positions(free)
                # x is zero on the free entries here and on most fixed ones (weights held at 0): the
                # product needs only H's rows (its columns: H is symmetric) where x is not zero.
                nz = np.flatnonzero(x)
                rhs = -f[idx] if nz.size == 0 else -(f[idx] + self._rows.transposed_product(nz, x)[idx])
                # Far from the optimum a step needs only the next guess of the sets, not an exact solve.
                rtol = stop.inner_rtol()
                x[idx], k_fac, k_cg, loose_step, by_cg = self._solve_block(free, idx, rhs, x_prev[idx], rtol, by_cg)
                nfac += k_fac
                cg += k_cg
            x_prev = x
            # Stop once the certified gap is small relative to the energy: the last iterations of an
            # active-set method only move entries whose values and multipliers are both near zero.
            grad = H @ x + f
            _, primal, partial, delta = self._gap_terms(f, lo, hi, x, grad)
            scale = max(abs(primal + offset), np.finfo(float).tiny)
            if stop.gap_met(it, partial, delta, scale, self._solve_full):
                break
            g = grad / d
            # An entry within tol of a bound goes onto it. Biharmonic weights decay to values of 1e-10
            # and below over much of the shape; left free, such entries sat in every factorization
            # without changing any energy (on the hand they made the sum of the squared free-block
            # sizes, a proxy for the factorization work, 1.8 times larger).
            new_lo = (free & (x < lo + tol)) | (at_lo & (g > -tol))
            new_hi = (free & (x > hi - tol)) | (at_hi & (g < tol))
            done = np.array_equal(new_lo, at_lo) and np.array_equal(new_hi, at_hi)
            key = (np.packbits(new_lo).tobytes(), np.packbits(new_hi).tobytes())
            if stop.sets_met(it, key, done, loose_step):
                break
            at_lo, at_hi = new_lo, new_hi
        return x, it, stop.reason, stop.gap, nfac, cg

    def solve_column(self, f: np.ndarray, lo: np.ndarray, hi: np.ndarray, x0: np.ndarray,
                     offset: float = 0.0, on_step: Callable[[int, int], None] | None = None) -> BoxColumn:
        """One column of :meth:`solve`, here: for a caller that spreads columns over processes itself.

        ``f``, ``lo``, ``hi`` and the warm start ``x0`` are ``(n,)``
        (``x0``'s entries on or outside a bound give the initial active sets,
        e.g. a column of :meth:`unconstrained`); ``offset`` as in
        :meth:`solve`. The stopping test and the fallback are :meth:`solve`'s.
        ``on_step(step, free entries)`` is called at each active-set step (a
        caller's progress). Make :meth:`factorization` before forking workers
        that call this, so that they share it.

        Raises
        ------
        ResourceError
            Where the column's fallback would not fit in memory.
        """
        lo = np.broadcast_to(np.asarray(lo, dtype=float), (self.n,))
        hi = np.broadcast_to(np.asarray(hi, dtype=float), (self.n,))
        f = np.asarray(f, dtype=float)
        self._on_step = on_step
        try:
            x, it, nfac, reason, gap, fell, cg = self._column(f, lo, hi, np.asarray(x0, dtype=float), float(offset))
        finally:
            self._on_step = None
        # solve's test: the gap, or (a fixed point of the sets) the KKT residual.
        ok = reason.converged and (gap <= self.options.gap_tol or
                                   box_kkt_residual(self.H, f, np.clip(x, lo, hi), lo, hi, absH=self._absH)[0]
                                   <= self.options.kkt_tol)
        return BoxColumn(x=np.clip(x, lo, hi) + 0.0, iterations=it, factorizations=nfac, converged=bool(ok), gap=gap,
                         fell_back=fell, cg_iterations=cg)

    def _column(self, f, lo, hi, x0, offset):
        """One column with its fallback: (x, iterations, factorizations, Stop, gap, fell_back, CG iterations)."""
        x, it, reason, gap, nfac, cg = self._active_set_column(f, lo, hi, x0, offset)
        iters, fell = it, False
        if not reason.converged and self.options.fallback:
            from ..resources import require_memory
            from .reference import solve_qp

            require_memory(self._fallback_memory(), f"the {self.options.fallback} fallback for a column that did "
                           f"not converge in {self.options.max_iter} active-set steps ({self.n:,} unknowns)",
                           "allow more steps (max_iter) or solve a coarser mesh")
            ref = solve_qp(self.H, f, lo=lo, hi=hi, backend=self.options.fallback)
            # An interior-point answer only approaches its active bounds (to 1e-8 .. 1e-6); started
            # from it as it is, the active set would start empty. Snapped, one step usually certifies it.
            width = hi - lo
            snap = FALLBACK_SNAP * np.where(np.isfinite(width), width, 1.0)
            x0 = np.where(ref.x[:, 0] <= lo + snap, lo, np.where(ref.x[:, 0] >= hi - snap, hi, ref.x[:, 0]))
            x, it, reason, gap, nfac2, cg2 = self._active_set_column(f, lo, hi, x0, offset)
            iters += it + ref.total_iterations
            nfac += nfac2 + ref.factorizations
            cg += cg2
            fell = True
        return x, iters, nfac, reason, gap, fell, cg

    def _columns(self, F, LO, HI, X0, offsets, workers, steps, report, probe=False):
        """Yield ``(j, column result)`` for every column, in ``workers`` processes.

        Each step of a column is recorded in ``steps`` (:class:`~.parallel.ColumnSteps`, which reports the
        steps of columns solved here); ``report()`` tells the caller's progress about those of forked
        workers, every ``STEP_REPORT_SECONDS``. With ``probe`` the first
        columns tell whether forking pays (:func:`~.parallel.map_columns`).
        """
        # The duality gap's factor, computed once for all workers. The Laplacian's order is left to the
        # workers that need it: each makes its own, side by side, and none where no block takes CG.
        if workers > 1:
            self._full_factor()
        order = longest_first(X0)  # so that no long column starts last

        def task(j):
            self._on_step = lambda it, free: steps.record(j, it, free)
            try:
                return self._column(F[:, j], LO[:, j], HI[:, j], X0[:, j], offsets[j])
            finally:
                self._on_step = None
        yield from map_columns(task, order, workers, tick=report, every=STEP_REPORT_SECONDS, probe=probe)

    # ---------------------------------------------------------------- memory
    def memory_needed(self, m: int, workers: int) -> int | None:
        """Estimated peak bytes that solving ``m`` columns in ``workers`` processes adds to this process's.

        The factorization of ``H`` (unless made already) from a symbolic
        analysis of it (:func:`~bbweights.solvers.factorization.predicted_factor`),
        the free blocks' order (a copy of ``H`` and of its upper triangle),
        a few ``(n, m)`` arrays, and for each process that factors free blocks
        (every worker; this one where ``workers`` is 1) a block's factor,
        bounded by that of the whole ``H`` in the same order (a principal
        block fills no more), with the block taken out of ``H`` and CHOLMOD's
        int64 copy of the upper triangle's indices that it takes blocks from
        (:class:`~.cholmod.BlockSource`). The workers
        are forked and share this process's pages; they are counted with
        what they add. None where the factor's size cannot be predicted
        (not CHOLMOD called directly).
        """
        from ..resources import factor_memory, sparse_bytes

        predicted = self._predicted_factor()
        if predicted is None:
            return None
        entries, mode = predicted.entries, predicted.mode
        h = sparse_bytes(self.H)
        need = 0 if self._factor is not None else factor_memory(entries, mode)
        need += 0 if self._blocks is not None else int(1.6 * h)
        need += 5 * self.n * m * 8
        # The upper triangle's indices and row pointers as int64 (its values are shared, not copied).
        upper_entries = (self.H.nnz + self.n) // 2
        per_process = factor_memory(entries, "supernodal") + h + 8 * (upper_entries + self.n + 1)
        if self._laplacian is not None and self._cg_candidate(self.n):
            per_process += 2 * sparse_bytes(self._laplacian[0])  # each process's nested-dissection copy of L
        return int(need + max(workers, 1) * per_process)

    def _predicted_factor(self):
        """``predicted_factor`` of ``H`` (its analysis made once)."""
        if self._prediction is False:
            self._prediction = predicted_factor(self.H, backend=self.options.linear_solver, order=self._order)
        return self._prediction

    def _fallback_memory(self) -> int:
        """Estimated bytes of the interior-point fallback on one column (its KKT system's LDL' factor)."""
        from ..resources import factor_memory, sparse_bytes

        predicted = self._predicted_factor()
        # Without a prediction, the KKT matrix [H, I; I, -D] itself with room for fill.
        entries = predicted.entries if predicted is not None else 10 * self.H.nnz
        # The KKT matrix holds H and the bounds' rows: its factor fills at least as much as H's.
        return 2 * factor_memory(entries, "simplicial") + 4 * sparse_bytes(self.H)

    def plan_workers(self, m: int) -> tuple[int, str]:
        """The processes to solve ``m`` columns with: the options' (or every core), fewer where memory is short.

        Returns them and a note for the progress ("" where there is nothing to say). Raises
        ResourceError where even one process's estimate does not fit.
        """
        from ..resources import MEMORY_HEADROOM, available_memory, format_bytes, require_memory

        workers = column_workers(self.options.workers, m, self.H.nnz * m)
        available = available_memory()
        dense = 20 * self.n ** 2 * max(workers, 1)  # no factor can be larger than dense ones
        if available is None or (self.n < MEMORY_CHECK_MIN_ROWS and dense <= MEMORY_HEADROOM * available):
            return workers, ""
        need = self.memory_needed(m, workers)
        if need is None:
            return workers, ""
        wanted = workers
        while workers > 1 and need > MEMORY_HEADROOM * available:
            workers -= 1
            need = self.memory_needed(m, workers)
        require_memory(need, f"the box-constrained solve of {m} column{'s' if m > 1 else ''} on {self.n:,} "
                             f"unknowns", "solve on a coarser mesh (fewer vertices)")
        processes = f"{workers} process{'es' if workers > 1 else ''}"
        if workers < wanted:
            return workers, (f"{processes} instead of {wanted}: {wanted} would need about "
                             f"{format_bytes(self.memory_needed(m, wanted))} of memory, {format_bytes(available)} "
                             "is available")
        if need >= MEMORY_NOTE_BYTES:
            return workers, f"about {format_bytes(need)} of memory for {processes}, {format_bytes(available)} available"
        return workers, ""

    # ---------------------------------------------------------------- public
    def solve(self, F: np.ndarray, lo=0.0, hi=1.0, x0: np.ndarray | None = None,
              offset: np.ndarray | float = 0.0, progress: Progress | None = None) -> QPResult:
        """Solve for every column of ``F``.

        Parameters
        ----------
        F : (n, m) or (n,) float
            Linear terms, one problem per column.
        lo, hi : float, (n,) or (n, m) float
            Bounds (``lo <= hi``).
        x0 : (n, m) float or None
            Warm start: its entries on or outside a bound give the initial
            active sets. None starts from the unconstrained minimizer.
        offset : float or (m,) float
            Constant added to each column's objective (the energy of the fixed
            values); the stopping test's gap is relative to ``objective + offset``.
        progress : callable(done, total, message) or None
            Called with ``done`` columns of ``total`` solved
            (:mod:`bbweights.progress`): as each column is solved, within
            columns about every ``STEP_REPORT_SECONDS`` with their
            active-set steps, and with ``done = 0`` before the factorization
            of ``H`` (with the memory it plans on, and where memory allows
            fewer processes than asked for) and as the columns start.

        Returns
        -------
        QPResult
            ``x`` clipped to the bounds; ``status`` SOLVED only if every column
            passed the optimality test (duality gap, or a fixed point of the
            active sets with a small KKT residual), else the worst column's:
            CYCLED or MAX_ITERATIONS where its active sets cycled or ran to
            ``max_iter`` (and no fallback was asked for), NUMERICAL_ERROR where
            they reached a fixed point short of the KKT test. Per column:
            ``iterations`` its active-set steps (and its fallback's),
            ``cg_iterations``; ``factorizations`` counts the run's, that of
            ``H`` included where this solve made it.

        Raises
        ------
        ResourceError
            Before any factorization, where the solve's estimated memory
            (:meth:`memory_needed`, with one process) exceeds what is
            available; and before the fallback of a column, where it would.
        InfeasibleError
            Some lower bound exceeds its upper bound.
        """
        t0 = time.perf_counter()
        F2 = np.asarray(F, dtype=float).reshape(self.n, -1)
        m = F2.shape[1]
        LO, HI = _as_columns(lo, F2.shape), _as_columns(hi, F2.shape)
        if np.any(LO > HI):
            from ..errors import InfeasibleError

            raise InfeasibleError("bounds: some lower bound exceeds its upper bound")
        say = progress or (lambda done, total, message: None)
        workers, note = self.plan_workers(m)
        # One message: a reporter may show one a second and drop the rest.
        if self._factor is None and (x0 is None or workers > 1):
            say(0, m, factoring_message(self.n, note))
        elif note:
            say(0, m, f"columns solved: none yet ({note})")
        nfac = int(self._factor is None)  # H's, for the start and the gaps
        X0 = self.unconstrained(F2) if x0 is None else np.asarray(x0, dtype=float).reshape(self.n, m)
        # Where the work may be too small to pay for forking, the first columns are solved here and tell
        # (H's factorization, which the workers would share, is made here for its operation count).
        probe = workers > 1 and should_probe(self.options.workers, workers, self._full_factor().flops, m)
        offsets = np.broadcast_to(np.asarray(offset, dtype=float), (m,))
        gaps = np.full(m, np.inf)
        X = np.empty_like(F2)
        iters = np.zeros(m, dtype=np.int64)
        fallbacks = np.zeros(m, dtype=bool)
        cg_iters = np.zeros(m, dtype=np.int64)
        ok = np.zeros(m, dtype=bool)
        reasons = [Stop.MAX_ITERATIONS] * m
        done = 0
        say(0, m, starting_message(workers, probe))

        def report():
            message = steps.message()
            if message:
                say(done, m, f"columns solved: {message}")
        steps = ColumnSteps(m, shared=workers > 1, report=report, every=STEP_REPORT_SECONDS)
        for j, (x, it, nf, reason, gap, fell, cg) in self._columns(F2, LO, HI, X0, offsets, workers, steps, report,
                                                                   probe):
            X[:, j] = x
            iters[j], gaps[j], ok[j], fallbacks[j], cg_iters[j] = it, gap, reason.converged, fell, cg
            reasons[j] = reason
            steps.finished[j] = True
            nfac += nf
            done += 1
            say(done, m, f"columns solved: column {j + 1} in {it} active-set steps")
        violation = float(max(np.max(LO - X, initial=0.0), np.max(X - HI, initial=0.0)))
        X = np.clip(X, LO, HI) + 0.0  # + 0.0 turns -0.0 into 0.0
        if self._absH is None:
            self._absH = abs(self.H)
        kkt = box_kkt_residual(self.H, F2, X, LO, HI, absH=self._absH)
        ok &= (kkt <= self.options.kkt_tol) | (gaps <= self.options.gap_tol)
        status = QPStatus.worst(QPStatus.SOLVED if ok[j] else reasons[j].status for j in range(m))
        bad = np.flatnonzero(~ok)
        why = "; ".join(f"{reason.value}: columns {[j for j in bad if reasons[j] is reason]}"
                        for reason in Stop if any(reasons[j] is reason for j in bad))
        message = ("all columns met the optimality test" if ok.all() else
                   f"columns {bad.tolist()} did not converge (relative duality gap {gaps[bad].max():.3g}, "
                   f"tolerance {self.options.gap_tol:.3g}; KKT residual {kkt[bad].max():.3g}; {why})")
        objective = quadratic_objective(self.H, F2, X)
        return QPResult(x=X, status=status, message=message, solver="pdas", iterations=iters,
                        factorizations=nfac, objective=objective,
                        max_violation=violation, kkt_residual=kkt, seconds=time.perf_counter() - t0,
                        fallbacks=fallbacks, duality_gap=gaps, cg_iterations=cg_iters,
                        total_iterations=int(iters.sum()), total_cg_iterations=int(cg_iters.sum()),
                        total_duality_gap=total_gap(gaps, objective + offsets))


def solve_box_qp(H: sp.spmatrix, F: np.ndarray, lo=0.0, hi=1.0, x0: np.ndarray | None = None,
                 options: BoxQPOptions | None = None, offset: np.ndarray | float = 0.0,
                 progress: Progress | None = None) -> QPResult:
    """One-shot :meth:`BoxQP.solve`; see :class:`BoxQP`."""
    return BoxQP(H, options).solve(F, lo=lo, hi=hi, x0=x0, offset=offset, progress=progress)
