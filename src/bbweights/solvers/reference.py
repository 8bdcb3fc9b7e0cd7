"""Generic QP backends (Clarabel, OSQP) used as references and as fallbacks.

They solve one problem of the general form::

    minimize    1/2 x' P x + q' x
    subject to  A_eq x = b_eq,   A_ineq x <= b_ineq,   lo <= x <= hi

and return the same :class:`~bbweights.solvers.result.QPResult` as our own
solver, so tests can run one case table over every backend.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .._optional import require
from ..errors import InputError, SolverError
from .result import QPResult, QPStatus, box_kkt_residual, total_gap

BACKENDS = ("clarabel", "osqp")


def _constraint_blocks(n, lo, hi, A_eq, b_eq, A_ineq, b_ineq):
    """Rows of equalities, then of inequalities ``G x <= h`` (bounds included)."""
    eq = (sp.csr_matrix((0, n)), np.zeros(0)) if A_eq is None else (sp.csr_matrix(A_eq), np.asarray(b_eq, float))
    G, h = [], []
    if A_ineq is not None:
        G.append(sp.csr_matrix(A_ineq)); h.append(np.asarray(b_ineq, float))
    I = sp.identity(n, format="csr")
    if lo is not None:
        lo = np.broadcast_to(np.asarray(lo, float), (n,))
        keep = np.isfinite(lo)
        G.append(-I[keep]); h.append(-lo[keep])
    if hi is not None:
        hi = np.broadcast_to(np.asarray(hi, float), (n,))
        keep = np.isfinite(hi)
        G.append(I[keep]); h.append(hi[keep])
    G = sp.vstack(G, format="csr") if G else sp.csr_matrix((0, n))
    h = np.concatenate(h) if h else np.zeros(0)
    return eq, (G, h)


def _objective_scale(P: sp.csc_matrix, q: np.ndarray):
    """``(scale, factor)``: the size ``|1/2 q' P^-1 q|`` of the objective's unconstrained minimum, and ``P``'s factor.

    Clarabel's gap tolerances are absolute as well as relative, and a triharmonic
    objective is of order 1e6 where the energy is 1e3: unscaled, it runs to its
    iteration cap. A singular ``P`` falls back to the minimum along ``q`` (and
    no factor: None). The factor serves the duality gap too.
    """
    from .factorization import factorize

    try:
        factor = factorize(P, refine=0)
        s = abs(0.5 * float(q @ factor.solve(q)))
    except SolverError:
        factor = None
        qPq = float(q @ (P @ q))
        s = (q @ q) ** 2 / (2.0 * qPq) if qPq > 0 else 1.0
    return (s if np.isfinite(s) and s > 0 else 1.0), factor


def _factor_or_none(P: sp.csc_matrix):
    """``P``'s factorization, or None where it has none (singular)."""
    from .factorization import factorize

    try:
        return factorize(P, refine=0)
    except SolverError:
        return None


@dataclass(frozen=True)
class ReferenceOptions:
    """Options of the reference backends where a method solves with them (``solver="clarabel"`` or ``"osqp"``).

    Attributes
    ----------
    tol : float or None
        Feasibility and gap tolerances handed to the backend (see
        :func:`solve_qp`); None: the method's default for that path.
    max_iter : int or None
        The backend's iteration cap; None: the method's default for that path.
    """

    tol: float | None = None
    max_iter: int | None = None

    def __post_init__(self):
        if self.tol is not None and not self.tol > 0:
            raise InputError(f"ReferenceOptions.tol must be positive, got {self.tol!r}")
        if self.max_iter is not None and int(self.max_iter) < 1:
            raise InputError(f"ReferenceOptions.max_iter must be at least 1, got {self.max_iter!r}")

    def solve_kw(self, tol: float = 1e-10, max_iter: int | None = None) -> dict:
        """``tol`` and ``max_iter`` for :func:`solve_qp`: these options', or the path's defaults given here."""
        return {"tol": tol if self.tol is None else self.tol,
                "max_iter": max_iter if self.max_iter is None else self.max_iter}


def solve_qp(P: sp.spmatrix, q: np.ndarray, lo=None, hi=None, A_eq=None, b_eq=None, A_ineq=None, b_ineq=None,
             backend: str = "clarabel", tol: float = 1e-10, max_iter: int | None = None,
             x0: np.ndarray | None = None, offset=0.0, columns: int = 1) -> QPResult:
    r"""Solve one convex QP with a generic solver.

    Parameters
    ----------
    P : (n, n) sparse
        Symmetric positive semi-definite.
    q : (n,) float
    lo, hi : float, (n,) float or None
        Bounds; None or infinite entries mean unbounded.
    A_eq, b_eq : (e, n) sparse, (e,) float, or None
    A_ineq, b_ineq : (k, n) sparse, (k,) float, or None
        ``A_ineq x <= b_ineq``.
    backend : {"clarabel", "osqp"}
    tol : float
        Feasibility and gap tolerances handed to the backend.
    max_iter : int or None
        Backend iteration cap (None: the backend's default, 200 for Clarabel).
    x0 : (n,) or (n / columns, columns) float or None
        Starting point for OSQP (its warm start). Clarabel, an interior-point
        method, starts from its own central point: it refuses one.
    offset : float or (columns,) float
        Constant added to each column's objective (the energy of the fixed
        values): the duality gaps are relative to ``|objective + offset|``.
    columns : int
        The unknowns are this many blocks of ``n / columns``, stacked column
        after column, with ``P`` block-diagonal over them (one problem whose
        columns are coupled by rows only): the result has one column per
        block, the objective and the certified gap split over them.

    Returns
    -------
    QPResult
        ``x`` of shape (n / columns, columns), clipped to the bounds (the
        backend's last iterate gives ``max_violation``). ``duality_gap`` from
        the backend's multipliers ``y`` (their inequality part clipped at
        zero) by the weak-duality bound of our solvers: with
        ``r = P x + q + A' y`` at the backend's ``x``,

        .. math::  p(\mathrm{clip}(x)) - \big(p(x) + y'(A x - b) - \tfrac12 r' P^{-1} r\big)
                   \ \ge\ p(\mathrm{clip}(x)) - p^*,

        split over the columns as each column's Lagrangian gap plus its share
        of ``y'(b - A\,\mathrm{clip}(x))``; 0 for a feasibility problem
        (``P = 0``, ``q = 0``) that is solved, ``inf`` where ``P`` is singular
        otherwise or nothing was solved. ``kkt_residual``: the box residual
        (:func:`~bbweights.solvers.result.box_kkt_residual`) when the problem
        has bounds only, else the largest of the scale-free stationarity, the
        rows' violations and their complementarity, all from ``y``.

    Raises
    ------
    MissingDependencyError
        When the backend's package is not installed.
    SolverError
        For an unknown backend.
    InputError
        A warm start for Clarabel or of the wrong size; ``columns`` that do
        not divide ``n`` or a ``P`` that is not block-diagonal over them.
    """
    if backend not in BACKENDS:
        raise SolverError(f"reference backend must be one of {BACKENDS}, got {backend!r}")
    t0 = time.perf_counter()
    P = sp.csc_matrix(P)
    n = P.shape[0]
    q = np.asarray(q, dtype=float).ravel()
    m = int(columns)
    if m < 1 or n % m:
        raise InputError(f"columns must divide the {n} unknowns, got {columns!r}")
    nb = n // m
    if m > 1:
        C = P.tocoo()
        if np.any(C.row // nb != C.col // nb):
            raise InputError(f"P must be block-diagonal over the {m} columns")
    offsets = np.broadcast_to(np.asarray(offset, dtype=float), (m,))
    if x0 is not None:
        if backend == "clarabel":
            raise InputError("x0: the Clarabel backend (an interior-point method) takes no warm start; use "
                             "backend='osqp' or leave it out")
        x0 = np.asarray(x0, dtype=float)
        x0 = (x0.T if x0.ndim == 2 else x0).ravel()
        if x0.shape != (n,):
            raise InputError(f"x0 must have {n} entries, got {x0.size}")
    (Aeq, beq), (G, h) = _constraint_blocks(n, lo, hi, A_eq, b_eq, A_ineq, b_ineq)
    A = sp.vstack([Aeq, G], format="csc")
    bvec = np.concatenate([beq, h])
    note = ""  # how the answer was reached, where it differs from the request
    factor = None
    if backend == "clarabel":
        clarabel = require("clarabel", feature="the Clarabel backend")
        scale, factor = _objective_scale(P, q)
        cones = []
        if Aeq.shape[0]:
            cones.append(clarabel.ZeroConeT(Aeq.shape[0]))
        if G.shape[0]:
            cones.append(clarabel.NonnegativeConeT(G.shape[0]))
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = tol
        settings.tol_ktratio = 1e-8
        settings.max_iter = max_iter or 200
        # One thread: Clarabel's thread pool (rayon) does not survive a fork, and our column workers fork;
        # a worker reaching Clarabel after this process had used it hung. The columns are the parallelism.
        settings.max_threads = 1
        solver = clarabel.DefaultSolver(sp.triu(P / scale, format="csc"), q / scale, A, bvec, cones, settings)
        sol = solver.solve()
        name = str(sol.status)
        iters = int(sol.iterations)
        if "Almost" in name:
            # Near 1e-9 Clarabel can stall just short of the tolerance, depending on the last bits of its
            # arithmetic (on a triharmonic test problem, in some processes and not others); ten times
            # the tolerance then converges (21 iterations) to a lower objective than the stalled one.
            settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 10 * tol
            retry = clarabel.DefaultSolver(sp.triu(P / scale, format="csc"), q / scale, A, bvec, cones,
                                           settings).solve()
            iters += int(retry.iterations)
            if "Almost" not in str(retry.status):
                sol, name, note = retry, str(retry.status), f" at tolerance {10 * tol:.0e}"
        x = np.asarray(sol.x, dtype=float)
        y = np.asarray(sol.z, dtype=float) * scale  # the multipliers of the unscaled problem
        status = (QPStatus.SOLVED if name in ("Solved", "SolverStatus.Solved") else
                  QPStatus.INFEASIBLE if "Infeasible" in name else
                  QPStatus.MAX_ITERATIONS if "MaxIter" in name or "Almost" in name else QPStatus.NUMERICAL_ERROR)
        nfac = iters + (factor is not None)  # one KKT factorization per iteration, and P's for the scale
    else:
        osqp = require("osqp", extra="osqp", feature="the OSQP backend")
        l = np.concatenate([beq, np.full(G.shape[0], -np.inf)])
        prob = osqp.OSQP()
        prob.setup(sp.triu(P, format="csc"), q, A, l, bvec, verbose=False, eps_abs=tol, eps_rel=tol,
                   max_iter=max_iter or 200000, polishing=True)
        if x0 is not None:
            prob.warm_start(x=x0)
        res = prob.solve(raise_error=False)
        x = np.asarray(res.x, dtype=float)
        y = np.asarray(res.y, dtype=float)
        name = str(res.info.status)
        status = (QPStatus.SOLVED if name.lower().startswith("solved") else
                  QPStatus.INFEASIBLE if "infeasible" in name.lower() else
                  QPStatus.MAX_ITERATIONS if "maximum" in name.lower() else QPStatus.NUMERICAL_ERROR)
        iters = int(res.info.iter)
        nfac = 2 + int(res.info.rho_updates)  # the KKT matrix's (again at each rho update) and the polish's
    ok = np.all(np.isfinite(x)) and len(x) == n
    if not ok:
        x = np.zeros(n)
        status = QPStatus.NUMERICAL_ERROR if status is QPStatus.SOLVED else status
    if not (np.all(np.isfinite(y)) and len(y) == A.shape[0]):
        y = np.zeros(A.shape[0])
    viol = [0.0]
    if Aeq.shape[0]:
        viol.append(float(np.abs(Aeq @ x - beq).max()))
    if G.shape[0]:
        viol.append(float(np.max(G @ x - h, initial=0.0)))
    lo_n = np.full(n, -np.inf) if lo is None else np.broadcast_to(np.asarray(lo, float), (n,))
    hi_n = np.full(n, np.inf) if hi is None else np.broadcast_to(np.asarray(hi, float), (n,))
    xc = np.clip(x, lo_n, hi_n) + 0.0
    Pxc = P @ xc
    objective = (0.5 * xc * Pxc + q * xc).reshape(m, nb).sum(axis=1)
    gaps = np.full(m, np.inf)
    if ok and status is not QPStatus.INFEASIBLE:
        if P.nnz == 0 and not q.any():
            gaps[:] = 0.0 if status is QPStatus.SOLVED else np.inf  # a feasibility problem: any feasible point
        else:
            if factor is None:
                factor = _factor_or_none(P)
                nfac += factor is not None
            if factor is not None:
                gaps = _gap_shares(P, q, x, xc, A, bvec, Aeq.shape[0], y, factor, m, nb)
        gaps = gaps / np.maximum(np.abs(objective + offsets), np.finfo(float).tiny)
    only_box = A_eq is None and A_ineq is None
    if only_box:
        kkt = np.array([box_kkt_residual(P[j * nb:(j + 1) * nb, j * nb:(j + 1) * nb], q[j * nb:(j + 1) * nb],
                                         xc[j * nb:(j + 1) * nb, None], lo_n[j * nb:(j + 1) * nb],
                                         hi_n[j * nb:(j + 1) * nb])[0] for j in range(m)])
    else:
        kkt = _rows_kkt_residual(P, q, xc, A, bvec, Aeq.shape[0], y, m, nb)
    return QPResult(x=xc.reshape(m, nb).T, status=status, message=f"{backend}: {name}{note}", solver=backend,
                    iterations=np.full(m, iters), factorizations=nfac, objective=objective, max_violation=max(viol),
                    kkt_residual=kkt, seconds=time.perf_counter() - t0, fallbacks=np.zeros(m, bool),
                    duality_gap=gaps, cg_iterations=np.zeros(m, np.int64), total_iterations=iters,
                    total_cg_iterations=0, total_duality_gap=total_gap(gaps, objective + offsets))


def _row_blocks(A: sp.csc_matrix, m: int, nb: int) -> sp.csr_matrix:
    """``(rows, m)``: each row's weight in every column block it touches (a row's weights add up to one)."""
    touch = sp.csr_matrix((abs(A) @ sp.csr_matrix((np.ones(m * nb), (np.arange(m * nb), np.arange(m * nb) // nb)),
                                                 shape=(m * nb, m))) > 0, dtype=float)
    count = np.asarray(touch.sum(axis=1)).ravel()
    return sp.diags(1.0 / np.maximum(count, 1.0)) @ touch


def _gap_shares(P, q, x, xc, A, b, n_eq, y, factor, m: int, nb: int) -> np.ndarray:
    """(m,) absolute certified gaps of ``xc``, one share per column block (see :func:`solve_qp`)."""
    y = y.copy()
    y[n_eq:] = np.maximum(y[n_eq:], 0.0)  # the inequalities' multipliers must be non-negative
    Aty = A.T @ y
    r = P @ x + q + Aty
    s = factor.solve(r, refine=0)
    # Column j's Lagrangian L_j(z) = p_j(z) + (A'y)_j' z is minimised at x_j - s_j, where it is
    # L_j(x_j) - 1/2 r_j' s_j; its gap at xc_j is L_j(xc_j) minus that.
    Pxc = P @ xc
    Px = P @ x
    per_entry = (0.5 * xc * Pxc + q * xc + Aty * xc) - (0.5 * x * Px + q * x + Aty * x) + 0.5 * r * s
    shares = per_entry.reshape(m, nb).sum(axis=1)
    rest = y * (b - A @ xc)  # y'(b - A xc): zero for the equalities, >= 0 for the inequalities at a feasible xc
    if len(rest):
        shares = shares + _row_blocks(A, m, nb).T @ rest
    return np.maximum(shares, 0.0)


def _rows_kkt_residual(P, q, x, A, b, n_eq, y, m: int, nb: int) -> np.ndarray:
    """(m,) scale-free KKT residuals of ``x`` with multipliers ``y`` for rows ``A x (=, <=) b``, per column block.

    The largest of: stationarity ``|P x + q + A'y|`` over the size of its
    terms; the inequality multipliers' wrong signs and the rows'
    complementarity ``y_i (b - A x)_i``, in the same gradient units (times
    the size of ``x``); and each row's violation over the size of its terms.
    """
    y = np.asarray(y, float)
    absA = abs(A)
    r = P @ x + q + A.T @ y
    scale = abs(P) @ np.abs(x) + np.abs(q) + absA.T @ np.abs(y)
    tiny = np.finfo(float).tiny
    gs = np.maximum(scale.reshape(m, nb).max(axis=1), tiny)
    stationarity = np.abs(r).reshape(m, nb).max(axis=1) / gs
    if not A.shape[0]:
        return stationarity
    slack = b - A @ x
    xs = max(1.0, float(np.abs(x).max(initial=0.0)))
    rowscale = np.maximum(absA @ np.abs(x) + np.abs(b), 1.0)
    violation = np.where(np.arange(len(b)) < n_eq, np.abs(slack), np.maximum(-slack, 0.0)) / rowscale
    ineq = np.arange(len(b)) >= n_eq
    sign = np.where(ineq, np.maximum(-y, 0.0), 0.0)
    compl = np.where(ineq, np.abs(y) * np.maximum(slack, 0.0) / xs, 0.0)
    W = _row_blocks(A, m, nb).tocsc()
    out = stationarity.copy()
    for j in range(m):
        rows = W[:, j].nonzero()[0]
        if len(rows):
            out[j] = max(out[j], float(violation[rows].max()), float((sign[rows] + compl[rows]).max()) / gs[j])
    return out
