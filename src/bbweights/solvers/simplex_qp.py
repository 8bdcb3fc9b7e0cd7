"""Coupled QP over the probability simplex: bounded weights with partition of unity.

Solves, for ``F (n, m)`` and one shared SPD matrix ``H (n, n)``::

    minimize    sum_j 1/2 x_j' H x_j + f_j' x_j
    subject to  X >= 0,   X 1 = 1          (each row of X sums to one)

(``X <= 1`` follows from the two.) A primal-dual active-set method fixes the
entries guessed to be zero; the remaining equality-constrained problem
couples the columns only through the row multipliers ``lam (n,)``::

    H_j x_j + f_j + lam = 0   on the free entries of column j,
    sum_j x_j = 1.

Eliminating ``x`` leaves ``S lam = r`` with ``S = sum_j E_j H_jj^{-1} E_j'``
(symmetric positive definite while every row keeps a free entry), solved by
conjugate gradients. The free blocks ``H_jj`` of a group of columns are
stacked into one block-diagonal matrix with one factorization, so each
product with ``S`` is a single back-substitution per group (without
refinement: conjugate gradients corrects its own errors) instead of one per
column. The columns are split into one group per core, each factored and
solved in its own forked process, the parts of each product summed here;
they are dealt out again at every step, by their free entries, and the
duality gap's solves with ``H`` are split the same way. The primal iterate
is followed through the conjugate gradients instead of being solved for
afterwards, so a step of ``k`` iterations costs ``k + 1`` solves per group.
While the workers live, every process's BLAS runs one thread.

The preconditioner is ``sum_j E_j W_j H_jj W_j E_j'``, where the diagonal
``W_j`` weigh each free entry by the last iterate's value of it (at least
``PRECONDITIONER_FLOOR``), divided by its row's sum of weights. With equal
weights (``1 / D``, ``D`` the free entries per row) it would be ``S^{-1}``
exactly when no entry is fixed, but S is far from that where supports end: a
column near the end of its support (small weight) adds little to ``S``
there, and the weights say how little.

Stopping rule: that of :mod:`~bbweights.solvers.active_set` (shared with
:class:`~bbweights.solvers.box_qp.BoxQP`) on the certified gap of the total
energy (:func:`coupled_gap_terms`), a step being loose where its inner solves
stopped above ``cg_rtol``. The gap's solves with ``H`` (one per column) are
spared while a lower bound of the gap from the last ones rules the stop out,
and made afresh at least every ``GAP_PROBE_STEPS`` steps, since the bound
also sets the inner tolerance. A row never loses its last free entry.

The measurements behind these choices, and the experiments that did not pay,
are in ``docs/solver-design.md``.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from .active_set import ActiveSetStop
from .box_qp import Progress
from .cg import conjugate_gradients
from .factorization import factorize
from .ordering import given_order
from .principal_blocks import PrincipalBlocks
from ..child_processes import die_with_parent
from .parallel import column_workers, one_blas_thread
from .result import QPResult, QPStatus, box_kkt_residual, quadratic_objective

# The duality gap's solves with H are made afresh at least every this many steps, even where the lower
# bound from the last ones rules the stop out: that bound also sets the inner solves' tolerance, and it
# loosens as the multipliers move on (on the 10,196-vertex 2-D character: within 0.96 to 0.99 of the gap
# one step later, 0.85 to 0.94 four steps later, 0.5 to 0.8 eight steps later).
GAP_PROBE_STEPS = 3

# The preconditioner's smallest weight of a free entry (the weights being the iterate's values, in [0, 1]).
# On woody-points-2d 1e-2 took 157 CG iterations, 1e-3 88, 1e-4 85 and 1e-6 86.
PRECONDITIONER_FLOOR = 1e-4


@dataclass(frozen=True)
class SimplexQPOptions:
    """Options of :func:`solve_simplex_qp`.

    Attributes
    ----------
    max_iter : int
        Active-set steps before giving up. The count grows with the
        resolution: the supports grow by about two rings per step.
    tol_x : float
        Set-test tolerance, in units of ``x``.
    kkt_tol : float
        Scale-free KKT residual that a fixed point of the active sets must reach.
    gap_tol : float
        Stop once the certified duality gap (:func:`coupled_gap_terms`) is at
        most this times the total energy ``|sum_j objective_j + offset_j|``.
    cg_rtol : float
        Tightest relative residual of the inner conjugate-gradient solves.
    cg_rtol_loose, cg_rtol_gap : float
        Far from the optimum a step needs only the next guess of the zero
        set: the inner solves stop at ``cg_rtol_gap`` times the last relative
        gap, clipped to ``[cg_rtol, cg_rtol_loose]``, and at a tenth of the
        warm start's residual at least; a fixed point or a repeat of the sets
        reached so is confirmed with solves to ``cg_rtol``
        (:mod:`~bbweights.solvers.active_set`).
    linear_solver : str
        Factorization backend (:mod:`bbweights.solvers.factorization`). A group's
        free blocks form one block-diagonal factorization, so each
        conjugate-gradient step is one solve per group whatever the wrapper.
    workers : int or None
        Processes sharing the columns' free blocks (each factors and solves
        its group's; the conjugate gradients sum their parts); None uses
        every core when the problem is large enough
        (:func:`~bbweights.solvers.parallel.column_workers`), 1 works in this
        process only.
    gap_bound : bool
        Spare the duality gap's solves with ``H`` (one per column) at steps
        where a lower bound of the gap, from the last solves, already exceeds
        ``gap_tol`` (made afresh every ``GAP_PROBE_STEPS`` steps even so).
    """

    max_iter: int = 300
    tol_x: float = 1e-9
    kkt_tol: float = 1e-8
    gap_tol: float = 1e-7
    cg_rtol: float = 1e-13
    cg_rtol_loose: float = 0.1
    cg_rtol_gap: float = 1.0
    linear_solver: str = "cholmod"
    workers: int | None = None
    gap_bound: bool = True

    def __post_init__(self):
        if int(self.max_iter) < 1:
            raise InputError(f"SimplexQPOptions.max_iter must be at least 1, got {self.max_iter!r}")


class _ColumnBlocks:
    """The free blocks ``H_jj`` of some columns, stacked into one block-diagonal factorization.

    ``columns`` are this group's columns of the ``(n, m)`` problem (they may
    change at each :meth:`factor`). After it, entry ``k`` of a stacked vector
    is entry ``(rows[k], cols[k])`` of the group's ``(n, len(columns))``
    array. Stacking makes each product with ``S`` one solve for the group
    instead of one per column. Within a block the rows follow
    ``principal.rank`` (the fill-reducing order of ``H``) when it is known,
    so the factorization needs no ordering of its own. ``H_factor``, the
    factorization of the whole ``H``, serves the duality gap's solves.

    A conjugate-gradient solve of ``S lam = r`` (:func:`_schur_solve`) keeps
    the group's part of the primal iterate ``X = -blockdiag(H_jj^{-1}) (F +
    E' lam)`` in step with ``lam``: :meth:`start` solves for the first
    ``lam``, each :meth:`schur` keeps its solve, and :meth:`advance` adds it
    in with the step length, so ``X`` needs no solve of its own.
    """

    def __init__(self, principal: PrincipalBlocks, H_factor, columns: np.ndarray, backend: str, n: int):
        self.principal, self.H_factor, self.backend, self.n = principal, H_factor, backend, n
        self.columns = np.asarray(columns)

    def factor(self, free: np.ndarray, columns: np.ndarray) -> int:
        """Factor the blocks of ``free (n, m)``'s ``columns``, now this group's; returns how many are non-empty."""
        self.columns = np.asarray(columns)
        self.rows, self.cols, A = self.principal.take_stacked(free[:, self.columns], upper=True)
        # Supernodal in 2-D too: with about 10 conjugate-gradient steps per factorization, the faster
        # factorization outweighs simplicial LDL' solves being faster (woody-cage-2d 1.59 to 1.64 s against
        # 1.69 to 1.76 s, woody-points-2d 1.23 to 1.24 against 1.31 to 1.33, alternating).
        self.factorization = factorize(A, backend=self.backend, natural_order=self.principal.rank is not None,
                                       postordered=True, mode="supernodal", upper=True)
        return int(np.unique(self.cols).size)

    def weigh(self, X: np.ndarray) -> np.ndarray:
        """Weigh the free entries by ``X (n, m)`` for :meth:`energy`; returns ``(n,)`` their row sums here.

        Each free entry's weight is its value in ``X``, at least ``PRECONDITIONER_FLOOR``.
        """
        self.weights = np.maximum(X[self.rows, self.columns[self.cols]], PRECONDITIONER_FLOOR)
        return np.bincount(self.rows, weights=self.weights, minlength=self.n)

    def start(self, F: np.ndarray, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Row sums ``(n,)`` of ``blockdiag(H_jj^{-1}) F`` and of ``S lam``'s part here, with one solve.

        The primal iterate starts at the sum of the two solves.
        """
        B = np.stack([np.take(F, self.rows * F.shape[1] + self.columns[self.cols]), lam[self.rows]], axis=1)
        Y = self.factorization.solve(B, refine=0)  # like the steps that follow, which it starts
        self.Y = Y.sum(axis=1)
        return (np.bincount(self.rows, weights=Y[:, 0], minlength=self.n),
                np.bincount(self.rows, weights=Y[:, 1], minlength=self.n))

    def schur(self, p: np.ndarray) -> np.ndarray:
        """``(n,)``: ``sum_j E_j H_jj^{-1} E_j' p`` over the group's columns (the solve is kept for :meth:`advance`)."""
        self.z = self.factorization.solve(p[self.rows], refine=0)
        return np.bincount(self.rows, weights=self.z, minlength=self.n)

    def advance(self, alpha: float) -> None:
        """The multipliers moved by ``alpha`` times the last :meth:`schur` vector: move the primal iterate too."""
        self.Y += alpha * self.z

    def primal(self) -> np.ndarray:
        """``(n, len(columns))``: this group's columns of the primal iterate, zero on fixed entries."""
        X = np.zeros((self.n, len(self.columns)))
        np.put(X, self.rows * len(self.columns) + self.cols, -self.Y)
        return X

    def energy(self, v: np.ndarray) -> np.ndarray:
        """``(n,)``: ``sum_j E_j W_j H_jj W_j E_j' v`` over the group's columns, ``W_j`` the weights of :meth:`weigh`."""
        w = self.weights
        return np.bincount(self.rows, weights=w * self.factorization.product(w * v[self.rows]), minlength=self.n)

    def inverse(self, D: np.ndarray) -> np.ndarray:
        """``H^{-1} d_j`` for the group's columns ``d_j`` of ``D (n, m)``: ``(n, len(columns))`` (the gap's solves)."""
        D = D[:, self.columns]
        if not D.size:
            return D
        # Unrefined, as in BoxQP's gap: the factor's error changes the term by about 1e-6 of itself
        # (cond(H) times the rounding), and the term is a part of the gap.
        return self.H_factor.solve(D, refine=0)


def _serve(conn, group: _ColumnBlocks, parent: int, others: list) -> None:
    """A forked worker's loop: run ``(method, args)`` requests on ``group`` until told to stop (None).

    It ends with ``parent`` however that ends (:func:`~bbweights.child_processes.die_with_parent`), and when its pipe
    closes. ``others`` are the parent's ends of this worker's pipe and of the earlier workers', inherited
    by the fork: closed here, so that each end lives in one process only.
    """
    die_with_parent(parent)
    for other in others:
        other.close()
    one_blas_thread()  # the processes share the cores (see _SplitBlocks)
    try:
        while True:
            msg = conn.recv()
            if msg is None:
                return
            try:
                out = None
                for name, args in msg:  # calls that return nothing, then the one whose result is asked for
                    out = getattr(group, name)(*args)
                reply = (True, out)
            except Exception as exc:  # handed to the parent, which raises it
                reply = (False, exc)
            conn.send(reply)
    except (EOFError, OSError):  # the parent's end closed: nobody to serve
        return


class _SplitBlocks:
    """Every column's free blocks, in groups spread over processes (the first group stays here).

    Each call goes to every group at once, the forked ones first, so the
    groups work side by side; sums over columns are summed over the groups.
    While the workers live, each process's BLAS (CHOLMOD's, numpy's) runs
    one thread: left at one per core in every process, they take turns on
    the cores. At each :meth:`factor` the columns are dealt out afresh, by
    their free entries (the supports change size as the solve goes on).
    The workers are forked once,
    after ``principal`` and ``H_factor`` exist, and live until :meth:`close`
    or until this process ends, however it ends; one that dies (killed for
    memory) raises SolverError here instead of leaving this process waiting.
    """

    def __init__(self, principal: PrincipalBlocks, H_factor, groups: list[np.ndarray], backend: str, n: int):
        self.groups = [_ColumnBlocks(principal, H_factor, g, backend, n) for g in groups]
        self.m = sum(len(g) for g in groups)
        self.links, self.procs = [], []
        self._queued = []  # calls for the workers that return nothing, sent with the next request
        ctx = mp.get_context("fork")
        parent = os.getpid()
        for group in self.groups[1:]:
            here, there = ctx.Pipe()
            proc = ctx.Process(target=_serve, args=(there, group, parent, [*self.links, here]), daemon=True)
            proc.start()
            there.close()  # the worker's end lives in the worker only: its death closes the pipe
            self.links.append(here)
            self.procs.append(proc)
        self._limits = one_blas_thread() if self.procs else None  # restored by close()

    def _each(self, name: str, args: list[tuple]) -> list:
        """``group.name(*args[k])`` on every group ``k``, side by side; the results in group order."""
        for link, proc, a in zip(self.links, self.procs, args[1:]):
            try:
                link.send(self._queued + [(name, a)])
            except OSError:
                raise _died(proc) from None
        self._queued = []
        out = [getattr(self.groups[0], name)(*args[0])]
        for link, proc in zip(self.links, self.procs):
            try:
                ok, value = link.recv()
            except (EOFError, OSError):  # the worker's end closed (or reset) when it died
                raise _died(proc) from None
            if not ok:
                raise value
            out.append(value)
        return out

    def _all(self, name: str, *args) -> list:
        return self._each(name, [args] * len(self.groups))

    def factor(self, free: np.ndarray) -> int:
        groups = _column_groups(free.sum(axis=0), len(self.groups))
        groups += [np.zeros(0, dtype=np.int64)] * (len(self.groups) - len(groups))
        for group, columns in zip(self.groups, groups):
            group.columns = columns  # this copy of a forked group must know its columns too
        return sum(self._each("factor", [(free, columns) for columns in groups]))

    def weigh(self, X: np.ndarray) -> np.ndarray:
        return sum(self._all("weigh", X))

    def start(self, F: np.ndarray, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        parts = self._all("start", F, lam)
        return sum(p[0] for p in parts), sum(p[1] for p in parts)

    def schur(self, p: np.ndarray) -> np.ndarray:
        return sum(self._all("schur", p))

    def advance(self, alpha: float) -> None:
        # No round trip of its own: the workers get it with the next request (bbbunny's 318
        # conjugate-gradient iterations spent 0.17 of 5.2 s on those round trips, profiled).
        self.groups[0].advance(alpha)
        self._queued.append(("advance", (alpha,)))

    def primal(self) -> np.ndarray:
        X = np.empty((self.groups[0].n, self.m))
        for group, part in zip(self.groups, self._all("primal")):
            X[:, group.columns] = part
        return X

    def energy(self, v: np.ndarray) -> np.ndarray:
        return sum(self._all("energy", v))

    def inverse(self, D: np.ndarray) -> np.ndarray:
        Y = np.empty_like(D)
        for group, part in zip(self.groups, self._all("inverse", D)):
            Y[:, group.columns] = part
        return Y

    def __enter__(self) -> "_SplitBlocks":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Stop the workers (after an interruption one may be stuck sending: it is terminated)."""
        for link in self.links:
            try:
                link.send(None)
            except OSError:
                pass
        for link, proc in zip(self.links, self.procs):
            proc.join(timeout=5)
            if proc.is_alive():
                proc.terminate()
                proc.join()
            link.close()
        self.links, self.procs = [], []
        if self._limits is not None:
            self._limits.restore_original_limits()
            self._limits = None


def _died(proc) -> Exception:
    """The SolverError for a worker that ended while it had work (its pipe closed)."""
    from ..errors import SolverError

    proc.join(timeout=5)
    return SolverError(f"a worker process of the coupled solve died (exit code {proc.exitcode}: killed, perhaps by "
                       "the system for lack of memory); solve with workers=1")


def _check_memory(H, m: int, rows: np.ndarray | None, backend: str, predicted, order: np.ndarray | None = None):
    """Refuse (ResourceError) a coupled solve whose estimated memory does not fit; returns H's predicted factor.

    With ``rows`` None: the factorization of ``H`` (in ``order``, where given) and the free blocks' order
    (copies of ``H``). With
    ``rows (m,)``, the free entries of each column: the stacked free blocks' factors, each estimated as
    the whole ``H``'s (``predicted``) scaled by its share of the rows (a principal block fills no more
    than the whole in the same order), with the blocks taken out of ``H``.
    """
    from ..resources import factor_memory, fits_in_memory, require_memory, sparse_bytes
    from .box_qp import MEMORY_CHECK_MIN_ROWS
    from .factorization import predicted_factor

    n = H.shape[0]
    if n < MEMORY_CHECK_MIN_ROWS and fits_in_memory(20.0 * n * n * (m + 1)):  # not even dense factors
        return None
    if predicted is None and rows is None:
        predicted = predicted_factor(H, backend=backend, order=order)
    if predicted is None:
        return None
    entries, mode = predicted.entries, predicted.mode
    h = sparse_bytes(H)
    if rows is None:
        need, what = factor_memory(entries, mode) + int(1.6 * h) + 6 * n * m * 8, "factoring its matrix"
    else:
        share = float(np.sum(rows)) / max(n, 1)
        need, what = int(share * (factor_memory(entries, "supernodal") + h)), "factoring its columns' free blocks"
    require_memory(need, f"the coupled partition-of-unity solve ({m} columns, {n:,} unknowns), {what},",
                   "solve each handle on its own (without partition of unity), whose blocks are factored a few at "
                   "a time, or a coarser mesh")
    return predicted


def _column_groups(sizes: np.ndarray, workers: int) -> list[np.ndarray]:
    """Columns split into ``workers`` groups of about equal total ``sizes`` (largest first, greedily)."""
    load = np.zeros(workers)
    groups = [[] for _ in range(workers)]
    for j in np.argsort(-sizes, kind="stable"):
        k = int(np.argmin(load))
        groups[k].append(j)
        load[k] += sizes[j]
    return [np.sort(np.array(g, dtype=np.int64)) for g in groups if g]


def _schur_solve(blocks: _SplitBlocks, F, X, lam0, rtol, maxiter):
    """PCG on ``S lam = r`` over the factored free blocks, preconditioned with the weights of ``X``.

    Returns (lam, X, cg_iterations), ``X`` the primal iterate of ``lam``; see the module docstring.
    Each iteration is one solve per group, and the start one more (``X`` is followed through the
    iterations, :class:`_ColumnBlocks`).
    """
    Ri = 1.0 / blocks.weigh(X)  # each row's weights are divided by their sum

    def precond(r):
        return Ri * blocks.energy(Ri * r)

    XF, S_lam0 = blocks.start(F, lam0)  # row sums of blockdiag(H_jj^{-1}) F and of S lam0
    rhs = -1.0 - XF
    lam, it, _ = conjugate_gradients(blocks.schur, rhs, lam0, precond, rtol, maxiter, reduce=0.1,
                                     r0=rhs - S_lam0, on_update=blocks.advance)
    return lam, blocks.primal(), it


def _onto_simplex(X: np.ndarray, support: np.ndarray | None = None) -> np.ndarray:
    """``X (n, m)`` clipped at zero (and to ``support``), each row divided by its sum: a feasible point.

    A row with no positive entry (possible after a loose inner solve) becomes
    1 at its largest entry (within ``support``).
    """
    Xf = np.clip(X, 0.0, None)
    if support is not None:
        Xf[~support] = 0.0
    empty = np.flatnonzero(~(Xf > 0).any(axis=1))
    Xe = X[empty] if support is None else np.where(support[empty], X[empty], -np.inf)
    Xf[empty, np.argmax(Xe, axis=1)] = 1.0
    return Xf / Xf.sum(axis=1, keepdims=True)


def coupled_gap_terms(H: sp.spmatrix, F: np.ndarray, X: np.ndarray, lam: np.ndarray,
                      support: np.ndarray | None = None) -> tuple[np.ndarray, float, float, np.ndarray, np.ndarray]:
    """A feasible point, its objective and the terms of a certified bound on its distance to the coupled optimum.

    As for the box problem (:meth:`~bbweights.solvers.box_qp.BoxQP.duality_gap`):
    with the row multipliers ``lam`` and ``G = H X + F + lam`` (the
    active-set test's gradient), the correctly signed multipliers of the zero
    entries form a dual point and the remainder ``delta_j`` of ``g_j`` is
    absorbed with one solve of ``H`` per column::

        d = sum_j (-1/2 x_j'H x_j + x_j'delta_j - 1/2 delta_j' H^-1 delta_j) - lam'1  <=  p*

    Entries outside ``support`` are held at zero (``x = 0`` as a constraint,
    whose multiplier may have either sign): they add nothing to ``delta``.

    Returns ``(Xf, primal, partial, delta, G)``: ``Xf`` is ``X`` made
    feasible (:func:`_onto_simplex`), ``primal`` its objective, and the gap
    ``primal - d`` is ``partial + 1/2 sum_j delta_j' H^-1 delta_j``.
    """
    HX = H @ X
    G = HX + F + lam[:, None]
    done = (X <= 0) & (G >= 0)
    if support is not None:
        done |= ~support
    delta = np.where(done, 0.0, G)
    Xf = _onto_simplex(X, support)
    primal = float(quadratic_objective(H, F, Xf).sum())
    partial = primal - (-0.5 * np.sum(X * HX) + np.sum(X * delta) - lam.sum())
    return Xf, primal, partial, delta, G


def _gap_shares(H, F, X, lam, delta, energies, support=None) -> np.ndarray:
    """(m,) each column's share of the certified gap of :func:`coupled_gap_terms` (absolute; they add up to it).

    With the feasible point ``Xf`` (rows summing to one), ``lam'1 = sum_j
    lam'xf_j``, so the gap is the sum over the columns of
    ``p_j(xf_j) + lam'xf_j - d_j``, ``d_j`` the minimum of column ``j``'s
    Lagrangian: each share is that column's own Lagrangian gap, at least
    zero. ``energies (m,)`` are ``delta_j' H^-1 delta_j``.
    """
    Xf = _onto_simplex(X, support)
    rest = -0.5 * np.einsum("ij,ij->j", X, H @ X) + np.einsum("ij,ij->j", X, delta) - lam @ Xf
    return np.maximum(quadratic_objective(H, F, Xf) - rest + 0.5 * energies, 0.0)


def solve_simplex_qp(H: sp.spmatrix, F: np.ndarray, x0: np.ndarray | None = None,
                     options: SimplexQPOptions | None = None, offset: np.ndarray | float = 0.0,
                     support: np.ndarray | None = None, progress: Progress | None = None,
                     order: np.ndarray | None = None) -> QPResult:
    """Solve the coupled partition-of-unity QP (see module docstring).

    Parameters
    ----------
    H : (n, n) sparse
        Symmetric positive definite.
    F : (n, m) float
        Linear terms, one column per handle.
    x0 : (n, m) float or None
        Warm start; its zero (or negative) entries are the initial fixed set.
        None starts from the per-column unconstrained solutions, normalized.
    options : SimplexQPOptions or None
        None means the defaults.
    offset : float or (m,) float
        Constant added to each column's objective (the energy of the fixed
        values); the stopping test's gap is relative to the total
        ``|sum_j objective_j + offset_j|``.
    support : (n, m) bool or None
        The entries that may be non-zero; the others are held at zero (``X``
        is then the best point with that support, e.g. at most a few
        influences per vertex). Every row needs one. None: all.
    progress : callable(done, total, message) or None
        Called after each active-set iteration (total is ``max_iter``).
    order : (n,) int or None
        A fill-reducing order of ``H`` made already (as :class:`~.box_qp.BoxQP`
        takes it): ``H`` is factored in it, not ordered again. CHOLMOD only.

    Returns
    -------
    QPResult
        ``x (n, m)`` with ``x >= 0`` and rows summing to one exactly (the last
        rounding is removed by dividing by the row sums), zero outside
        ``support``. The columns step together: ``total_iterations`` and
        ``total_cg_iterations`` are the run's, ``total_duality_gap`` the
        certified gap of the total energy (the stopping test); per column,
        ``iterations`` is the step after which its zero set no longer
        changed, ``cg_iterations`` the conjugate-gradient iterations up to
        that step, ``duality_gap`` its share of the total's certificate
        relative to its own energy. ``status`` CYCLED where the zero sets
        cycled, MAX_ITERATIONS at the cap, NUMERICAL_ERROR at a fixed point
        short of the KKT test.

    Raises
    ------
    InputError
        Options that are not :class:`SimplexQPOptions`, an ``offset`` of the
        wrong size, a ``support`` of the wrong shape, or with a row that
        allows no entry; an ``order`` that is not a permutation of the ``n``
        rows, or given with ``linear_solver="superlu"``.
    """
    t0 = time.perf_counter()
    o = SimplexQPOptions() if options is None else options
    if not isinstance(o, SimplexQPOptions):
        raise InputError(f"options: {type(o).__name__} do not apply to the coupled partition-of-unity solve; "
                         "use SimplexQPOptions")
    H = sp.csr_matrix(H)
    F = np.asarray(F, dtype=float)
    n, m = F.shape
    if np.size(offset) not in (1, m):
        raise InputError(f"offset must be a float or have {m} entries, got {np.size(offset)}")
    offsets = np.broadcast_to(np.asarray(offset, dtype=float).reshape(-1), (m,))
    total_offset = float(offsets.sum())
    if support is not None:
        support = np.asarray(support, dtype=bool)
        if support.shape != (n, m):
            raise InputError(f"support must have shape {(n, m)}, got {support.shape}")
        if not support.any(axis=1).all():
            raise InputError(f"support: row {int(np.flatnonzero(~support.any(axis=1))[0])} allows no entry, so it "
                             "cannot sum to one")
    order = given_order(order, n, o.linear_solver)
    d = H.diagonal()
    predicted = _check_memory(H, m, None, o.linear_solver, None, order)
    if progress is not None:
        progress(0, o.max_iter, f"active-set steps at most: none yet, factoring the {n:,}-row matrix")
    # For the starting point and the duality gap (in the order of the memory check's analysis, if made).
    H_factor = factorize(H, backend=o.linear_solver, order=order if predicted is None else predicted.order)
    principal = PrincipalBlocks(H, H_factor.rank())
    workers = column_workers(o.workers, m, H.nnz * m)
    if x0 is None:
        X0 = H_factor.solve(-F)
        X0 = np.clip(X0, 0, None)
        X0 /= np.maximum(X0.sum(axis=1, keepdims=True), 1e-300)
    else:
        X0 = np.asarray(x0, dtype=float)
    if support is not None:
        X0 = np.where(support, X0, 0.0)
    fixed = X0 <= 0
    # Every row needs a free entry: keep the largest one (within the support).
    fixed[np.arange(n), np.argmax(X0 if support is None else np.where(support, X0, -np.inf), axis=1)] = False
    _check_memory(H, m, (~fixed).sum(axis=0), o.linear_solver, predicted)
    # The columns' free blocks, split over the cores (workers forked once, stopped at the end).
    with _SplitBlocks(principal, H_factor, _column_groups((~fixed).sum(axis=0), workers), o.linear_solver,
                      n) as blocks:
        lam = np.zeros(n)
        nfac = 1  # H's
        X = X0
        stop = ActiveSetStop(o.max_iter, o.gap_tol, o.gap_bound, o.cg_rtol, o.cg_rtol_loose, o.cg_rtol_gap,
                             probe_steps=GAP_PROBE_STEPS)
        settled = np.ones(m, dtype=np.int64)  # the step after which each column's zero set stays as it is
        cg_steps = []  # conjugate-gradient iterations of each step
        for it in range(1, o.max_iter + 1):
            free = ~fixed
            nfac += blocks.factor(free)
            # Inexact Newton: far from the optimum the inner solve need not be tight (the gap is
            # certified on whatever iterate it returns); tighten it as the gap closes.
            rtol = stop.inner_rtol()
            lam, X, k = _schur_solve(blocks, F, X, lam, rtol, 10 * n)
            cg_steps.append(k)
            # The gap's solves with H are spared while a lower bound of the gap, from the last solves,
            # already exceeds the tolerance (as in BoxQP); the bound then sets the next inner tolerance.
            _, primal, partial, delta, G = coupled_gap_terms(H, F, X, lam, support)
            scale = max(abs(primal + total_offset), np.finfo(float).tiny)
            if stop.gap_met(it, partial, delta, scale, blocks.inverse):
                break
            G /= d[:, None]
            new_fixed = (free & (X < o.tol_x)) | (fixed & (G > -o.tol_x))  # within tol of 0 is at 0 (see BoxQP)
            if support is not None:
                new_fixed |= ~support
            # A row may not lose all its free entries; keep the one whose multiplier is most negative.
            full = new_fixed.all(axis=1)
            if full.any():
                rows = np.flatnonzero(full)
                pick = np.where(fixed[rows], G[rows], X[rows])
                if support is not None:
                    pick = np.where(support[rows], pick, np.inf)
                new_fixed[rows, np.argmin(pick, axis=1)] = False
            if progress is not None:
                progress(it, o.max_iter, f"active-set steps at most: {int((new_fixed != fixed).sum()):,} weight "
                                         "entries moved between zero and free")
            changed = (new_fixed != fixed).any(axis=0)
            if stop.sets_met(it, np.packbits(new_fixed).tobytes(), np.array_equal(new_fixed, fixed),
                             loose=rtol > o.cg_rtol):
                settled[changed] = it  # a cycle or the cap: these columns were still changing
                break
            settled[changed] = it + 1
            fixed = new_fixed
        gap = stop.gap
        shares = _gap_shares(H, F, X, lam, delta, stop.probe.energies, support)
    violation = float(max(np.max(-X, initial=0.0), np.abs(X.sum(axis=1) - 1).max(initial=0.0)))
    X = _onto_simplex(X, support)
    hi = np.inf if support is None else np.where(support, np.inf, 0.0)
    kkt = box_kkt_residual(H, F, X, 0.0, hi, multiplier_offset=np.repeat(lam[:, None], m, axis=1))
    ok = stop.reason.converged and (gap <= o.gap_tol or bool(np.all(kkt <= o.kkt_tol)))
    status = QPStatus.SOLVED if ok else stop.reason.status
    message = ("the optimality test holds" if ok else
               f"stopped after {it} active-set iterations: {stop.reason.value} (relative duality gap {gap:.3g}, "
               f"tolerance {o.gap_tol:.3g}; KKT residual {kkt.max():.3g})")
    objective = quadratic_objective(H, F, X)
    cg_until = np.cumsum([0] + cg_steps)
    return QPResult(x=X, status=status, message=message, solver="pdas-simplex",
                    iterations=settled, factorizations=nfac, objective=objective,
                    max_violation=violation, kkt_residual=kkt, seconds=time.perf_counter() - t0,
                    fallbacks=np.zeros(m, bool),
                    duality_gap=shares / np.maximum(np.abs(objective + offsets), np.finfo(float).tiny),
                    cg_iterations=cg_until[settled], total_iterations=it, total_cg_iterations=int(cg_until[-1]),
                    total_duality_gap=gap)
