"""Generic QP backends (Clarabel, OSQP) used as references and as fallbacks.

They solve one problem of the general form::

    minimize    1/2 x' P x + q' x
    subject to  A_eq x = b_eq,   A_ineq x <= b_ineq,   lo <= x <= hi

and return the same :class:`~bbweights.solvers.result.QPResult` as our own
solver, so tests can run one case table over every backend.
"""
from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from .._optional import require
from ..errors import SolverError
from .result import QPResult, QPStatus, box_kkt_residual, quadratic_objective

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


def _objective_scale(P: sp.csc_matrix, q: np.ndarray) -> float:
    """Size of the objective's unconstrained minimum ``|1/2 q' P^-1 q|``, to divide the objective by.

    Clarabel's gap tolerances are absolute as well as relative, and a triharmonic
    objective is of order 1e6 where the energy is 1e3: unscaled, it runs to its
    iteration cap. A singular ``P`` falls back to the minimum along ``q``.
    """
    from .linalg import factorize

    try:
        s = abs(0.5 * float(q @ factorize(P, refine=0).solve(q)))
    except SolverError:
        qPq = float(q @ (P @ q))
        s = (q @ q) ** 2 / (2.0 * qPq) if qPq > 0 else 1.0
    return s if np.isfinite(s) and s > 0 else 1.0


def solve_qp(P: sp.spmatrix, q: np.ndarray, lo=None, hi=None, A_eq=None, b_eq=None, A_ineq=None, b_ineq=None,
             backend: str = "clarabel", tol: float = 1e-10, max_iter: int | None = None) -> QPResult:
    """Solve one convex QP with a generic solver.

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

    Returns
    -------
    QPResult
        ``x`` of shape (n, 1); ``kkt_residual`` is the box residual when the
        problem has bounds only, else NaN.

    Raises
    ------
    MissingDependencyError
        When the backend's package is not installed.
    SolverError
        For an unknown backend.
    """
    if backend not in BACKENDS:
        raise SolverError(f"reference backend must be one of {BACKENDS}, got {backend!r}")
    t0 = time.perf_counter()
    P = sp.csc_matrix(P)
    n = P.shape[0]
    q = np.asarray(q, dtype=float).ravel()
    (Aeq, beq), (G, h) = _constraint_blocks(n, lo, hi, A_eq, b_eq, A_ineq, b_ineq)
    note = ""  # how the answer was reached, where it differs from the request
    if backend == "clarabel":
        clarabel = require("clarabel", feature="the Clarabel backend")
        scale = _objective_scale(P, q)
        A = sp.vstack([Aeq, G], format="csc")
        bvec = np.concatenate([beq, h])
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
        if "Almost" in name:
            # Near 1e-9 Clarabel can stall just short of the tolerance, depending on the last bits of its
            # arithmetic (on a triharmonic test problem, in some processes and not others); ten times
            # the tolerance then converges (21 iterations) to a lower objective than the stalled one.
            settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 10 * tol
            retry = clarabel.DefaultSolver(sp.triu(P / scale, format="csc"), q / scale, A, bvec, cones,
                                           settings).solve()
            if "Almost" not in str(retry.status):
                sol, name, note = retry, str(retry.status), f" at tolerance {10 * tol:.0e}"
        x = np.asarray(sol.x, dtype=float)
        status = (QPStatus.SOLVED if name in ("Solved", "SolverStatus.Solved") else
                  QPStatus.INFEASIBLE if "Infeasible" in name else
                  QPStatus.MAX_ITERATIONS if "MaxIter" in name or "Almost" in name else QPStatus.NUMERICAL_ERROR)
        iters = int(sol.iterations)
    else:
        osqp = require("osqp", extra="osqp", feature="the OSQP backend")
        A = sp.vstack([Aeq, G], format="csc")
        l = np.concatenate([beq, np.full(G.shape[0], -np.inf)])
        u = np.concatenate([beq, h])
        prob = osqp.OSQP()
        prob.setup(sp.triu(P, format="csc"), q, A, l, u, verbose=False, eps_abs=tol, eps_rel=tol,
                   max_iter=max_iter or 200000, polishing=True)
        res = prob.solve(raise_error=False)
        x = np.asarray(res.x, dtype=float)
        name = str(res.info.status)
        status = (QPStatus.SOLVED if name.lower().startswith("solved") else
                  QPStatus.INFEASIBLE if "infeasible" in name.lower() else
                  QPStatus.MAX_ITERATIONS if "maximum" in name.lower() else QPStatus.NUMERICAL_ERROR)
        iters = int(res.info.iter)
    ok = np.all(np.isfinite(x)) and len(x) == n
    if not ok:
        x = np.zeros(n)
        status = QPStatus.NUMERICAL_ERROR if status is QPStatus.SOLVED else status
    viol = [0.0]
    if Aeq.shape[0]:
        viol.append(float(np.abs(Aeq @ x - beq).max()))
    if G.shape[0]:
        viol.append(float(np.max(G @ x - h, initial=0.0)))
    only_box = A_eq is None and A_ineq is None
    kkt = (box_kkt_residual(P, q, x[:, None], -np.inf if lo is None else lo, np.inf if hi is None else hi)
           if only_box else np.array([np.nan]))
    return QPResult(x=x[:, None], status=status, message=f"{backend}: {name}{note}", solver=backend,
                    iterations=np.array([iters]), factorizations=iters,
                    objective=quadratic_objective(P, q[:, None], x[:, None]), max_violation=max(viol),
                    kkt_residual=kkt, seconds=time.perf_counter() - t0, fallbacks=np.zeros(1, bool))
