"""Our bound-constrained QP solver: a primal-dual active-set (semismooth Newton) method.

Solves, for each column ``f_j`` of ``F (n, m)`` with one shared matrix ``H``::

    minimize    1/2 x' H x + f_j' x
    subject to  lo <= x <= hi

``H`` is sparse symmetric positive definite (a k-harmonic energy restricted to
the unknown vertices). Each iteration fixes the entries guessed to sit on a
bound, solves the reduced linear system on the free entries exactly (sparse
Cholesky), and moves entries between the sets where the solution leaves the
box or a multiplier has the wrong sign. The set tests are scale-free: an
entry leaves the box when it is more than ``tol_x`` outside, a multiplier is
wrong when the gradient divided by ``H``'s diagonal (a change of ``x``) is
more than ``tol_x`` of the wrong sign. The method stops as soon as a
certified bound on the energy's distance to the optimum (a duality gap built
from the iterate's gradient, :meth:`BoxQP.duality_gap`) is below ``gap_tol``
times the energy, or at a fixed point of the sets; the answer is then clipped
to the box and its scale-free KKT residual
(:func:`~bbweights.solvers.result.box_kkt_residual`) reported beside the gap.

Active-set methods can cycle on matrices that are not M-matrices (the
biharmonic energy is not). A repeated active set or the iteration cap sends
that column to the reference interior-point backend (Clarabel), whose
solution seeds a second active-set pass; the result records which columns
needed it.

Why each column still takes 8 to 24 steps (measured on the hand, 20 bones):
the support of a weight grows by about two rings of vertices per step,
because a vertex held at 0 is freed only when its multiplier, which sees
two rings of the biharmonic stencil, turns negative. A better start does
not help: started from the exact final support, grown or shrunk by a
single ring, the method needs as many steps as from the unconstrained
solution (254 and 383 in all, against 28 from the exact support), since
the first solve on a slightly wrong free set dips below zero far inside
the true support and the removal overshoots. Bertsekas' projected Newton
method with a line search needed as many. Coarse-to-fine starts would
therefore not pay either. Also measured on the hand (gap 1e-6, 213 steps
from the unconstrained start): a start that is right on every entry of the
optimum above 1e-2 still needs 177 steps (above 1e-4: 52); freeing the
neighbours of freed entries as well adds steps (237); larger set-test
tolerances make columns cycle; ADMM over one shared factorization, as a
cheap source of that start, still had 253 to 9,689 entries on the wrong
side of 1e-4 after 400 iterations (5 to 6 s). CHOLMOD rank updates cost
0.4 to 0.6 ms per changed entry on the hand and the bunny, more than
refactoring the free block where, as on the bunny, 300 to 1,800 entries
change per step. What does pay is making each step cheaper (the set test
and the reused ordering in :meth:`BoxQP._active_set_column`).

More that did not pay, measured on the hand's columns 4, 1 and 0 (47 steps,
2.9 s on one core) unless said otherwise:

- The contact is strong. Freeing one more ring of vertices around the exact
  support lowers the energy by 1.3 % and sends the first solve down to
  -0.57; 40 to 50 % of the entries freed at a step are fixed again at the
  next. Removing only entries next to the active set changes nothing (all
  of them are). Fixing only entries below -3e-5 .. -3e-4 (below a multiple
  of the gap: no change) takes, over all columns, 197 to 448 steps on the
  hand against 221, and longer even at 197 (larger free blocks), and 292 to
  299 on woody-points-2d against 172.
- Thresholding the unconstrained start at +-1e-4 .. 1e-2 of its maximum: 64
  to 72 steps on five columns, against 64.
- Inexact steps: conjugate gradients on the new free block, preconditioned by
  the previous step's factor, gain a digit per 10 iterations (1.6 ms each,
  against about 50 ms for a new factorization). Stopping them at 1e-4 or
  1e-6 and refactoring only when they need over 25 iterations takes 72 to 78
  steps and is no faster (2.9 to 3.9 s).
- A nested-dissection order (METIS) instead of CHOLMOD's AMD: 4 bunny
  columns in 10.6 s against 10.7 to 11.1 s.

What pays on large 3-D meshes: conjugate gradients on the free block
``H_FF = (L M^-1 L)_FF``, preconditioned by ``L_FF M_F^-1 L_FF`` (two solves
with a factor of the Laplacian block, which fills about a third as much),
converge in 23 to 33 iterations to 1e-11 at every size measured. Solved that
tightly they paid only from 8,000 rows (on the 30-bone limb at 20,000
vertices a block of 11,672 rows took 0.21 s against 0.76 s; on three hand
columns 3.36 s against 3.10 s factored). But a step far from the optimum only
needs the next guess of the active sets, so each block is solved to a
tolerance tied to the column's last duality gap (``pcg_rtol_gap``, between
``pcg_rtol_loose`` and ``pcg_rtol``), and a fixed point or a repeat of the
sets reached through such a loose solve is confirmed by solves to
``pcg_rtol`` before the column stops or falls back. On the limb at 52,458
vertices (two workers) that took 80 s instead of 119 s: 2,926 CG iterations
instead of 8,754, for 430 steps instead of 428. Which blocks pay is told by
the operations their factorization would take (``pcg_min_flops``), not by
their size. Blocks take that route when the caller passes the splitting
(``laplacian``), as ``bbw`` does.

Measured on bbbunny's slowest columns (5, 4 and 9: 37, 31 and 28 steps),
what a start needs and what did not give one: started with the optimum's
entries above 1e-5 free, column 5 takes 2 steps (above 1e-4: 8, above
1e-3: 16); with its support grown by one ring 27, shrunk by one ring 25
(that also drops entries up to 0.98 in the ears). From the unconstrained
start the true relative distance to the optimum falls by about 0.8 per
step (1e-4 after 5 steps, 1e-6 after 24): the front of the support is
slow, not the certificate. None of these moved it faster:

- Freeing fixed entries where the full solve ``x - H^-1 delta`` from the
  wrong-signed multipliers is positive (above 1e-3 to 1e-1): the columns
  cycle or take 40 to 300 steps.
- Freeing only multipliers below a tolerance tied to the gap (down to
  ``tol_x`` once the sets repeat): 194 to 227 steps on the three columns
  against 96, the tail of the support is grown late.
- Extrapolating the front (also freeing entries whose multiplier turns
  negative once the newly freed ones take a Jacobi value): 218 to 361.
- A penalty on the bounds (1e2 to 1e4 times ``H``'s diagonal) solved by
  semismooth Newton on the whole mesh: its sets are as local, 41 to 50
  full-size factorizations per column (the active-set method then needs
  one step from them).
- A coarser TetGen mesh as a start ('pY' instead of 'pq2Y': 4,300 of 5,725
  vertices, the surface's): 802 steps there, and 398 to 402 on the fine
  mesh from its harmonic extension, against 354.
- Starting with the entries free where the harmonic weight (one Laplacian
  solve) exceeds 1e-2 .. 1e-4, or those and the unconstrained start's
  positive ones: bbbunny 327 to 352 steps against 354, but the hand 232 to
  243 against 219 and woody-points 175 to 181 against 171.
- Fixing a free entry that went negative only if its gradient at the
  clipped iterate also says so (``g + H (clip(x) - x)``): bbbunny 329 steps
  against 354 but slower (larger blocks: 2.10 against 1.97 s), the hand 216
  against 219; with the
  same test for the fixed entries' multipliers too, bbbunny's columns cycle
  (3,300 steps with the fallback).

Where the churn is (bbbunny's column 5, against its final weights): at
each of its first 20 steps 560 to 1,380 entries change sides, about as many
fixed as freed, while the free set grows from 1,671 to 3,856. Those fixed are not
only at the support's edge: at step 10, 56 % of them weigh 1e-4 to 1e-2 at
the optimum and 42 % lie three or more rings inside the support, driven
negative by a solve whose free set is wrong elsewhere (the biharmonic
solution oscillates).

Where the certified gap is loose: late in a column it is about ten times the
true distance to the optimum (the hand's widest column: 1.1e-5 against
8.4e-7 at step 17 of 22), and the slack is all in the dual, the wrong-signed
multipliers absorbed through ``H^-1``; a tighter certificate would save about
4 of those 22 steps. Stopping at ``gap_tol = 9e-7`` instead of ``5e-7`` saves
only 1 to 4 % of the steps on the 3-D cases.

On bbbunny's column 5 it is a hundred times the true distance (8.0e-5
against 7.6e-7 at step 25 of 37), which falls below ``gap_tol`` at step 27,
ten steps before the certificate does. Projected dual ascent from the
certificate's multipliers (exact line searches, one solve with ``H`` each)
does not close it: 40 such steps took the certificate at step 29 from
1.6e-5 to 5.0e-6, the true distance being 2.5e-7.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.sparse as sp

from ..errors import InputError, SolverError
from .linalg import (SIMPLICIAL_MAX_ROW_NNZ, PrincipalBlocks, conjugate_gradients, factorize, nested_dissection,
                     symmetric_from_upper)
from .parallel import column_workers, map_columns
from .result import GapProbe, QPResult, QPStatus, box_kkt_residual, quadratic_objective

Progress = Callable[[int, int, str], None]

# Entries of a fallback (interior-point) answer this close to a bound, relative to the box width, start
# on it. On a 50,000-vertex 2-D column, Clarabel's answer then needs 1 active-set step; snapped at 1e-8,
# 19; unsnapped (an empty active set), more than 100.
FALLBACK_SNAP = 1e-6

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
        Active-set iterations per column before the fallback takes over. The
        count grows with the resolution (the support grows by about two rings
        per step): up to 37 on the shared cases, about 125 for the widest
        columns of a 50,000-vertex 2-D mesh.
    tol_x : float
        Tolerance of the set tests, in units of ``x`` (see module docstring).
    gap_tol : float
        A column is solved when its certified duality gap (see
        :meth:`BoxQP.duality_gap`) is at most this times its energy
        ``|objective + offset|``: the energy is then within that relative
        distance of the optimum. The default is half of the 1e-6 by which
        bbw energies may exceed a converged reference (libigl's); tightening
        it to 1e-7 costs a fifth more iterations on the hand.
    kkt_tol : float
        A column whose active sets stop changing also counts as solved when its
        scale-free KKT residual is at most this.
    fallback : str or None
        Reference backend for columns that cycle ("clarabel", "osqp") or None
        to report them as not converged.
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
        Earlier measurements by rows alone: on the 30-bone limb at 20,000
        vertices 0.21 s against 0.76 s for a block of 11,672 rows, 0.23
        against 0.36 s for 9,575 rows; at 52,458 vertices (OpenBLAS on
        AVX-512 kernels, from a cold start) 0.11 to 0.17 s against 0.14 to
        0.21 s at 6,030 to 8,863 rows, 0.31 to 0.79 s against 0.37 to 0.90 s
        at 11,567 to 26,339.
    pcg_min_flops : float
        Of those blocks, the ones whose factorization CHOLMOD counts at least
        this many operations (its analysis, where CHOLMOD is called directly;
        elsewhere there is no count and every block is factored) go to
        conjugate gradients. The factorization's time follows this count,
        which differs tenfold between blocks of the same size with their
        shape, while CG's does not. Measured per block (one worker; factored
        against CG): the hand at 1.0e8 operations 11.3 against 14.8 ms, at
        1.5e8 16.9 against 17.5 ms and 16.8 against 15.8 ms; bbbunny (all
        below 9e7) 7 to 12 against 11 to 25 ms; the bunny at 1.9e8 15.4
        against 11.2 ms, at 4e8 to 9e8 24 to 48 against 17 to 34 ms; the
        10-bone limb at 11,258 vertices from 1.7e8 operations (2,900 rows)
        11.3 against 8.3 ms. With it, against the row threshold of 4,000
        that it replaced (two workers, two runs each): bbbunny 1.70 and 1.72
        s against 1.90 and 1.91 s, the bunny 3.37 and 3.41 against 3.44 and
        3.66 s, the limb 1.32 and 1.35 against 1.34 and 1.37 s, the hand
        1.34 and 1.39 against 1.37 and 1.40 s.
    pcg_rtol : float
        Relative residual at which those conjugate gradients stop near the
        optimum (a factor with one refinement step reaches about 1e-12 on
        these blocks).
    pcg_rtol_loose : float
        The loosest relative residual they stop at, far from the optimum:
        each block is solved to ``pcg_rtol_gap`` times the column's last
        relative duality gap, clipped to ``[pcg_rtol, pcg_rtol_loose]``, and
        to a tenth of the warm start's residual at least (a loose tolerance
        that the last step's answer already meets would stall the column).
        Set it to ``pcg_rtol`` to solve every block tightly. On the 30-bone
        limb at 52,458 vertices (two workers): 1e-11 (tight) 119 s, 1e-3
        with ``pcg_rtol_gap`` 1e-2 91 s, 1e-2 with 0.1 80 s, 0.1 or 1e-2 with
        1.0 89 to 91 s (the steps 426 to 430 in every case).
    pcg_rtol_gap : float
        See ``pcg_rtol_loose``.
    pcg_max_iter : int
        Conjugate-gradient iterations before the block is factored after all
        (they take 23 to 33 on the shared cases and the limb).
    gap_bound : bool
        Spare the duality gap's solve with ``H`` at steps where a lower bound
        of the gap (from the previous solve) already exceeds ``gap_tol``; the
        steps are the same either way. It solves 59 times instead of 219 on
        the hand, 32 instead of 241 on the bunny.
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
        blocks (``pcg_min_flops``): 23 to 33 iterations reach 1e-11.

    Examples
    --------
    >>> import scipy.sparse as sp
    >>> H = sp.csr_matrix([[2.0, -1.0], [-1.0, 2.0]])
    >>> r = BoxQP(H).solve(np.array([[-4.0], [1.0]]), lo=0.0, hi=1.0)
    >>> r.status.value, r.x.ravel().round(6).tolist()
    ('solved', [1.0, 0.0])
    """

    def __init__(self, H: sp.spmatrix, options: BoxQPOptions | None = None,
                 laplacian: tuple[sp.spmatrix, np.ndarray] | None = None):
        self.H = sp.csr_matrix(H)
        self.n = self.H.shape[0]
        self.options = options or BoxQPOptions()
        self.diagonal = self.H.diagonal()
        if np.any(self.diagonal <= 0):
            raise ValueError("H must have a positive diagonal (it must be positive definite)")
        self._factor = None
        self._blocks = None  # PrincipalBlocks in the full factor's order
        self._absH = abs(self.H)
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

    def _full_factor(self):
        """The factorization of ``H`` (made once), and with it the free blocks' order (``_blocks``)."""
        if self._factor is None:
            self._factor = factorize(self.H, backend=self.options.linear_solver)
            # Free blocks are factored in this order, not ordered anew.
            self._blocks = PrincipalBlocks(self.H, self._factor.rank())
        return self._factor

    def unconstrained(self, F: np.ndarray) -> np.ndarray:
        """(n, m) minimizers of ``1/2 x'Hx + f'x`` without bounds, one factorization for all columns.

        Solved without refinement: as the start of :meth:`solve` they only seed
        the active sets (at 95,146 unknowns and 30 columns that halves the 9.5
        s of the solves, and the start moves by 1.3e-12).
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
            primal = 0.5 * (xHx + 2 * dx @ (g - f) + dx[m] @ (self.H[m] @ dx)) + f @ xc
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

    def _solve_block(self, idx, A, rhs, guess, rtol, by_cg=False, upper=False):
        """``H_FF x = rhs`` on the free block ``H[idx][:, idx]``: (x, factorizations, CG iterations, loose, by CG).

        ``A`` is ``H_FF``, or with ``upper`` its upper triangle, all that
        CHOLMOD reads: half the entries to take and read, and bbbunny's 354
        factorizations take 1.8 s instead of 2.4 s in all. The conjugate
        gradients multiply by the whole block, which is taken for blocks
        that are expected to go to them (``by_cg``).

        Large 3-D blocks with a Laplacian splitting whose factorization would
        cost at least ``pcg_min_flops`` go to :meth:`_pcg`, solved to
        ``rtol``; ``loose`` says whether that was looser than ``pcg_rtol``.
        The rest, and blocks where the conjugate gradients do not converge,
        are factored (exactly). The count comes from the analysis of the
        route tried first, ``by_cg`` (the column's last choice: its blocks
        change little from step to step): ``L_FF``'s, which CG needs, or
        ``A``'s, which the factorization needs; the other analysis is paid
        only where the choice changes.
        """
        o = self.options
        cg = 0
        candidate = self._cg_candidate(len(idx))
        whole = (lambda: symmetric_from_upper(A)) if upper else (lambda: A)
        if candidate and by_cg:
            x, cg = self._pcg(idx, whole(), rhs, guess, rtol, min_flops=o.pcg_min_flops / LAPLACIAN_FLOPS_RATIO)
            if x is not None:
                return x, 1, cg, rtol > o.pcg_rtol, True
        # Supernodal even for sparse 2-D blocks: each is factored once and solved once. Refinement
        # changes no step on the shared cases (the certified gap sees any error that matters).
        kw = dict(backend=o.linear_solver, natural_order=self._blocks.rank is not None, postordered=True,
                  mode="supernodal", refine=0, upper=upper)
        factor = factorize(A, **kw, max_flops=o.pcg_min_flops if candidate and not by_cg else None)
        if factor is None:  # the analysis counted at least pcg_min_flops
            x, cg = self._pcg(idx, whole(), rhs, guess, rtol)
            if x is not None:
                return x, 1, cg, rtol > o.pcg_rtol, True
            factor = factorize(A, **kw)
        return factor.solve(rhs), 1 + (cg > 0), cg, False, False

    def _laplacian_order(self) -> PrincipalBlocks:
        """``L``'s blocks in one nested-dissection order of the whole ``L`` (made once).

        Taken in it, ``L_FF`` needs no ordering of its own: on the 30-bone limb
        at 52,458 vertices, blocks of 7,740 to 25,563 rows factor 1.2 to 3
        times faster than in their own AMD or METIS order, and solve as fast.
        (The biharmonic matrix's order would fill them by 60 % more.)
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
        """PDAS on one column: (x unclipped, iterations, converged, relative gap, factorizations, CG iterations)."""
        H, d, o = self.H, self.diagonal, self.options
        self._full_factor()  # sets the order of the free blocks
        width = hi - lo
        tol = o.tol_x * max(1.0, float(np.max(width[np.isfinite(width)], initial=0.0)))
        at_lo, at_hi = x0 <= lo, x0 >= hi
        seen, loose_seen = set(), set()
        x, gap = x0, np.inf
        x_prev, nfac, cg = np.clip(x0, lo, hi), 0, 0  # x_prev: the conjugate gradients' warm start
        probe = None  # the last gap's solve, for lower bounds of the gaps that follow (GapProbe)

        def certified(partial, delta, scale):
            nonlocal probe
            probe = GapProbe(delta, self._solve_full(delta))
            return max(partial + 0.5 * probe.energy, 0.0) / scale
        tight = False  # every solve to pcg_rtol from now on: the sets met a fixed point or a repeat
        by_cg = False  # the route of the last large block (_solve_block)
        for it in range(1, o.max_iter + 1):
            loose_step = False
            free = ~(at_lo | at_hi)
            x = np.where(at_lo, lo, np.where(at_hi, hi, 0.0))
            if free.any():
                # The whole block for the conjugate gradients, its upper triangle for a factorization.
                upper = not (by_cg and self._cg_candidate(int(np.count_nonzero(free))))
                idx, A = self._blocks.take(free, upper=upper)
                # x is zero on the free entries here and on most fixed ones (weights held at 0): the
                # product needs only H's rows (its columns: H is symmetric) where x is not zero.
                nz = np.flatnonzero(x)
                rhs = -f[idx] if nz.size == 0 else -(f[idx] + (H[nz].T @ x[nz])[idx])
                # Far from the optimum a step needs only the next guess of the sets, not an exact solve.
                rtol = o.pcg_rtol if tight else float(np.clip(o.pcg_rtol_gap * gap, o.pcg_rtol, o.pcg_rtol_loose))
                x[idx], k_fac, k_cg, loose_step, by_cg = self._solve_block(idx, A, rhs, x_prev[idx], rtol, by_cg,
                                                                           upper)
                nfac += k_fac
                cg += k_cg
            x_prev = x
            # Stop once the certified gap is small relative to the energy: the last iterations of an
            # active-set method only move entries whose values and multipliers are both near zero.
            # The gap's solve with H is spared while a lower bound of the gap, from the last solve's
            # answer (Cauchy-Schwarz), already exceeds the tolerance: on the 30-bone limb at 52,458
            # vertices each solve takes 80 ms, and the bound rules out most steps' stop.
            grad = H @ x + f
            _, primal, partial, delta = self._gap_terms(f, lo, hi, x, grad)
            scale = max(abs(primal + offset), np.finfo(float).tiny)
            lower = partial if probe is None else partial + 0.5 * probe.bound(delta)
            exact = not o.gap_bound or lower <= o.gap_tol * scale
            with np.errstate(over="ignore"):
                gap = certified(partial, delta, scale) if exact else lower / scale
            if gap <= o.gap_tol:
                return x, it, True, gap, nfac, cg
            g = grad / d
            # An entry within tol of a bound goes onto it. Biharmonic weights decay to values of 1e-10
            # and below over much of the shape; left free, such entries sat in every factorization
            # without changing any energy (on the hand they made the sum of the squared free-block
            # sizes, a proxy for the factorization work, 1.8 times larger).
            new_lo = (free & (x < lo + tol)) | (at_lo & (g > -tol))
            new_hi = (free & (x > hi - tol)) | (at_hi & (g < tol))
            done = np.array_equal(new_lo, at_lo) and np.array_equal(new_hi, at_hi)
            key = (np.packbits(new_lo).tobytes(), np.packbits(new_hi).tobytes())
            if loose_step and (done or key in seen or key in loose_seen) and it < o.max_iter:
                tight = True  # a fixed point or a repeat seen through a loose solve: confirm it exactly
            elif done or key in seen or it == o.max_iter:
                if not exact:  # report a certified gap, not the bound
                    gap = certified(partial, delta, scale)
                return x, it, done, gap, nfac, cg
            (loose_seen if loose_step else seen).add(key)
            at_lo, at_hi = new_lo, new_hi
        return x, o.max_iter, False, gap, nfac, cg

    def _column(self, f, lo, hi, x0, offset):
        """One column with its fallback: (x, iterations, factorizations, converged, gap, fell_back, CG iterations)."""
        x, it, conv, gap, nfac, cg = self._active_set_column(f, lo, hi, x0, offset)
        iters, fell = it, False
        if not conv and self.options.fallback:
            from .reference import solve_qp

            ref = solve_qp(self.H, f, lo=lo, hi=hi, backend=self.options.fallback)
            # An interior-point answer only approaches its active bounds (to 1e-8 .. 1e-6); started
            # from it as it is, the active set would start empty. Snapped, one step usually certifies it.
            width = hi - lo
            snap = FALLBACK_SNAP * np.where(np.isfinite(width), width, 1.0)
            x0 = np.where(ref.x[:, 0] <= lo + snap, lo, np.where(ref.x[:, 0] >= hi - snap, hi, ref.x[:, 0]))
            x, it, conv, gap, nfac2, cg2 = self._active_set_column(f, lo, hi, x0, offset)
            iters += it + int(ref.iterations[0])
            nfac += nfac2 + int(ref.iterations[0])
            cg += cg2
            fell = True
        return x, iters, nfac, conv, gap, fell, cg

    def _columns(self, F, LO, HI, X0, offsets):
        """Yield ``(j, column result)`` for every column, in worker processes when that pays."""
        m = F.shape[1]
        workers = column_workers(self.options.workers, m, self.H.nnz * m)
        # The duality gap's factor, computed once for all workers. The Laplacian's order is left to the
        # workers that need it: each makes its own, side by side, and none where no block takes CG.
        if workers > 1:
            self._full_factor()
        # Longest first, so that no long column starts last. A column's time follows the mass of its
        # start, sum |x0| (Spearman's rank correlation 0.47 to 0.90 over the shared cases), better than its
        # support's size (-0.27 on the bunny, -0.10 on bbbunny, where the cheapest columns started first).
        order = np.argsort(-np.abs(X0).sum(axis=0), kind="stable")
        yield from map_columns(lambda j: self._column(F[:, j], LO[:, j], HI[:, j], X0[:, j], offsets[j]),
                               order, workers)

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
            Called after each column.

        Returns
        -------
        QPResult
            ``x`` clipped to the bounds; ``status`` SOLVED only if every column
            passed the optimality test (duality gap, or a fixed point of the
            active sets with a small KKT residual).
        """
        t0 = time.perf_counter()
        F2 = np.asarray(F, dtype=float).reshape(self.n, -1)
        m = F2.shape[1]
        LO, HI = _as_columns(lo, F2.shape), _as_columns(hi, F2.shape)
        if np.any(LO > HI):
            from ..errors import InfeasibleError

            raise InfeasibleError("bounds: some lower bound exceeds its upper bound")
        X0 = self.unconstrained(F2) if x0 is None else np.asarray(x0, dtype=float).reshape(self.n, m)
        offsets = np.broadcast_to(np.asarray(offset, dtype=float), (m,))
        gaps = np.full(m, np.inf)
        X = np.empty_like(F2)
        iters = np.zeros(m, dtype=np.int64)
        fallbacks = np.zeros(m, dtype=bool)
        cg_iters = np.zeros(m, dtype=np.int64)
        nfac = 1 if x0 is None else 0
        ok = np.zeros(m, dtype=bool)
        done = 0
        for j, (x, it, nf, conv, gap, fell, cg) in self._columns(F2, LO, HI, X0, offsets):
            X[:, j] = x
            iters[j], gaps[j], ok[j], fallbacks[j], cg_iters[j] = it, gap, conv, fell, cg
            nfac += nf
            done += 1
            if progress is not None:
                progress(done, m, f"column {j + 1}/{m}: {it} iterations")
        violation = float(max(np.max(LO - X, initial=0.0), np.max(X - HI, initial=0.0)))
        X = np.clip(X, LO, HI) + 0.0  # + 0.0 turns -0.0 into 0.0
        kkt = box_kkt_residual(self.H, F2, X, LO, HI, absH=self._absH)
        ok &= (kkt <= self.options.kkt_tol) | (gaps <= self.options.gap_tol)
        status = QPStatus.SOLVED if ok.all() else QPStatus.MAX_ITERATIONS
        bad = np.flatnonzero(~ok)
        message = ("all columns met the optimality test" if ok.all() else
                   f"columns {bad.tolist()} did not converge (relative duality gap {gaps[bad].max():.3g}, "
                   f"tolerance {self.options.gap_tol:.3g}; KKT residual {kkt[bad].max():.3g})")
        return QPResult(x=X, status=status, message=message, solver="pdas", iterations=iters,
                        factorizations=nfac, objective=quadratic_objective(self.H, F2, X),
                        max_violation=violation, kkt_residual=kkt, seconds=time.perf_counter() - t0,
                        fallbacks=fallbacks, duality_gap=gaps,
                        cg_iterations=cg_iters if self._laplacian is not None else None)


def solve_box_qp(H: sp.spmatrix, F: np.ndarray, lo=0.0, hi=1.0, x0: np.ndarray | None = None,
                 options: BoxQPOptions | None = None, offset: np.ndarray | float = 0.0,
                 progress: Progress | None = None) -> QPResult:
    """One-shot :meth:`BoxQP.solve`; see :class:`BoxQP`."""
    return BoxQP(H, options).solve(F, lo=lo, hi=hi, x0=x0, offset=offset, progress=progress)
