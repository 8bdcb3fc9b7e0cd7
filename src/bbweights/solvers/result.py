"""The result object every QP backend returns, and the optimality measures it reports."""
from __future__ import annotations

import enum
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp


class QPStatus(enum.Enum):
    """How a solve ended (a run's status is its most severe column's: see :meth:`worst`)."""

    SOLVED = "solved"                    # the optimality test holds to the requested tolerance
    MAX_ITERATIONS = "max_iterations"    # stopped at the iteration cap
    CYCLED = "cycled"                    # an active set met again after exact steps
    INFEASIBLE = "infeasible"            # the constraints cannot all hold
    NUMERICAL_ERROR = "numerical_error"  # a factorization or backend failed, or the iterates stopped short of the test

    @staticmethod
    def worst(statuses) -> "QPStatus":
        """The most severe of ``statuses`` (INFEASIBLE, NUMERICAL_ERROR, CYCLED, MAX_ITERATIONS, SOLVED)."""
        return max(statuses, key=_SEVERITY.index, default=QPStatus.SOLVED)


_SEVERITY = [QPStatus.SOLVED, QPStatus.MAX_ITERATIONS, QPStatus.CYCLED, QPStatus.NUMERICAL_ERROR, QPStatus.INFEASIBLE]

# The per-column fields of QPResult and their dtypes.
_COLUMN_FIELDS = {"iterations": np.int64, "objective": float, "kkt_residual": float, "fallbacks": bool,
                  "duality_gap": float, "cg_iterations": np.int64}


@dataclass(frozen=True)
class QPResult:
    """Outcome of a quadratic program with one or several right-hand-side columns.

    Every backend fills every field; the arrays are read-only. Per-column
    fields hold what belongs to one column; the ``total_`` fields and
    ``factorizations`` are the run's, which for columns solved together
    (the coupled partition-of-unity problem) is not the sum of the columns'.

    Attributes
    ----------
    x : (n, m) float
        Solution, one column per right-hand side, bounds enforced exactly.
    status : QPStatus
        ``SOLVED`` only when every column met the optimality test; otherwise
        the most severe column's (``CYCLED`` where an active set cycled).
    message : str
        Human-readable summary.
    solver : str
        Backend name ("pdas", "pdas-simplex", "pdas-constrained", "clarabel", "osqp").
    iterations : (m,) int
        Iterations that column ``j`` needed: its active-set steps (with its
        fallback's iterations, where it fell back); a backend's iterations;
        for columns solved together, the step after which the column's active
        set no longer changed (an interior-point backend: all its iterations).
    factorizations : int
        Sparse factorizations in the whole run (the shared ones of ``H``
        included; the coupled solver counts each column's free block).
    objective : (m,) float
        ``1/2 x_j' H x_j + f_j' x_j`` per column.
    max_violation : float
        Largest constraint violation (bounds and rows) of the last iterate,
        before the final projection that makes ``x`` feasible.
    kkt_residual : (m,) float
        Scale-free KKT residual per column: :func:`box_kkt_residual` for
        bounds alone; with rows, the largest of stationarity, the multipliers'
        signs, complementarity and feasibility, each in its own units.
    seconds : float
        Wall-clock time of the solve.
    fallbacks : (m,) bool
        Columns where the main method gave up and the reference backend took over.
    duality_gap : (m,) float
        Certified upper bound on each column's distance to its optimal
        energy, relative to its energy ``|objective_j + offset_j|``; for
        columns solved together, the column's share of the total's certified
        gap (the shares add up to it). ``inf`` where nothing is certified.
    cg_iterations : (m,) int
        Conjugate-gradient iterations spent on the column (0 where none ran;
        for columns solved together, those of the steps in its ``iterations``).
    total_iterations : int
        The run's iterations: the sum of the columns' for columns solved one
        by one, the steps taken together for columns solved together.
    total_cg_iterations : int
        The run's conjugate-gradient iterations.
    total_duality_gap : float
        Certified upper bound on the distance of the total energy
        ``sum_j (objective_j + offset_j)`` to its optimum, relative to it (the
        coupled solver's stopping test).
    """

    x: np.ndarray
    status: QPStatus
    message: str
    solver: str
    iterations: np.ndarray
    factorizations: int
    objective: np.ndarray
    max_violation: float
    kkt_residual: np.ndarray
    seconds: float
    fallbacks: np.ndarray
    duality_gap: np.ndarray
    cg_iterations: np.ndarray
    total_iterations: int
    total_cg_iterations: int
    total_duality_gap: float

    def __post_init__(self):
        x = np.asarray(self.x, dtype=float)
        x = x.reshape(len(x), -1).view()  # a read-only view: no copy of a large solution
        x.flags.writeable = False
        object.__setattr__(self, "x", x)
        m = x.shape[1]
        for name, dtype in _COLUMN_FIELDS.items():
            value = getattr(self, name)
            if value is None:
                raise TypeError(f"QPResult.{name} must be given (every backend fills every field)")
            a = np.array(np.broadcast_to(np.asarray(value), (m,)) if np.ndim(value) == 0 else value, dtype=dtype)
            if a.shape != (m,):
                raise ValueError(f"QPResult.{name} must have shape ({m},), got {a.shape}")
            a.flags.writeable = False
            object.__setattr__(self, name, a)
        for name in ("factorizations", "total_iterations", "total_cg_iterations"):
            object.__setattr__(self, name, int(getattr(self, name)))
        for name in ("max_violation", "seconds", "total_duality_gap"):
            object.__setattr__(self, name, float(getattr(self, name)))

    @property
    def success(self) -> bool:
        """True when the status is ``SOLVED``."""
        return self.status is QPStatus.SOLVED


def total_gap(gaps: np.ndarray, energies: np.ndarray) -> float:
    """The relative gap of the total energy from columns' relative ``gaps (m,)`` of their ``energies (m,)``.

    ``sum_j gaps_j |energies_j| / |sum_j energies_j|``: the columns' certified
    bounds add up to one of the sum. ``inf`` where any column's is.
    """
    gaps, energies = np.asarray(gaps, float), np.asarray(energies, float)
    tiny = np.finfo(float).tiny
    if not len(gaps):
        return 0.0
    if not np.all(np.isfinite(gaps)):
        return float("inf")
    return float(np.sum(gaps * np.maximum(np.abs(energies), tiny)) / max(abs(float(np.sum(energies))), tiny))


def stack_columns(results: list, x: np.ndarray, offsets, message: str, **changes) -> QPResult:
    """One :class:`QPResult` of columns solved one by one (each result one or more columns) as ``x (n, m)``.

    Per-column fields are concatenated, the run's counts summed, the status is
    the worst; ``offsets (m,)`` (each column's constant energy) give the total
    gap. ``changes`` replace any field.
    """
    cat = {name: np.concatenate([getattr(r, name) for r in results]) for name in _COLUMN_FIELDS}
    energies = cat["objective"] + np.broadcast_to(np.asarray(offsets, float), cat["objective"].shape)
    fields = dict(x=x, status=QPStatus.worst(r.status for r in results), message=message, solver=results[0].solver,
                  factorizations=sum(r.factorizations for r in results),
                  max_violation=max(r.max_violation for r in results), seconds=sum(r.seconds for r in results),
                  total_iterations=sum(r.total_iterations for r in results),
                  total_cg_iterations=sum(r.total_cg_iterations for r in results),
                  total_duality_gap=total_gap(cat["duality_gap"], energies), **cat)
    fields.update(changes)
    return QPResult(**fields)


def moved_point(result: QPResult, x: np.ndarray, objective: np.ndarray, offsets, **changes) -> QPResult:
    """``result`` for a point ``x`` moved a little after the solve (clipped, rows divided by their sums).

    The dual bound behind a certified gap does not depend on the point, so
    each column's gap grows by its objective's change (``objective (m,)`` at
    ``x``); ``offsets (m,)`` are the columns' constant energies.
    """
    objective = np.asarray(objective, float)
    offsets = np.broadcast_to(np.asarray(offsets, float), objective.shape)
    tiny = np.finfo(float).tiny
    before = result.objective + offsets
    absolute = result.duality_gap * np.maximum(np.abs(before), tiny) + (objective - result.objective)
    gaps = np.maximum(absolute, 0.0) / np.maximum(np.abs(objective + offsets), tiny)
    gaps = np.where(np.isfinite(result.duality_gap), gaps, np.inf)
    fields = dict(x=x, objective=objective, duality_gap=gaps, total_duality_gap=total_gap(gaps, objective + offsets))
    fields.update(changes)
    return replace(result, **fields)


class GapProbe:
    """The solves ``s_j = H^-1 delta_j`` of one duality gap, for lower bounds of later gaps' terms.

    By Cauchy-Schwarz in the ``H`` inner product, ``d' H^-1 d >= (d's)^2 / (s'Hs)`` for any ``s``, and
    ``s_j'H s_j = delta_j's_j``: with the last solves as ``s``, a later gap's term is bounded from below
    without a solve. The active-set solvers spare the gap's solves with it where the bound already
    rules their stop out.

    Parameters
    ----------
    delta : (n,) or (n, m) float
        The gap's remainders, one column per problem.
    S : same shape as ``delta``
        ``H^-1 delta``.
    step : int or None
        The iteration the solves were made at (for callers that refresh them).
    """

    def __init__(self, delta: np.ndarray, S: np.ndarray, step: int | None = None):
        self.S, self.step = S.reshape(len(S), -1), step
        self.energies = np.einsum("ij,ij->j", delta.reshape(len(delta), -1), self.S)  # delta_j' H^-1 delta_j
        self.energy = float(self.energies.sum())

    def bound(self, delta: np.ndarray) -> float:
        """A lower bound of ``sum_j delta_j' H^-1 delta_j`` for ``delta`` of the probe's shape."""
        dots = np.einsum("ij,ij->j", delta.reshape(len(delta), -1), self.S)
        use = self.energies > 0
        with np.errstate(over="ignore"):
            return float(np.sum(dots[use] ** 2 / self.energies[use]))


def quadratic_objective(H: sp.spmatrix, f: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(m,) values of ``1/2 x_j' H x_j + f_j' x_j`` for the columns of ``x (n, m)``."""
    x2 = x.reshape(len(x), -1)
    f2 = f.reshape(len(f), -1)
    return 0.5 * np.einsum("ij,ij->j", x2, H @ x2) + np.einsum("ij,ij->j", f2, x2)


def box_kkt_residual(H: sp.spmatrix, f: np.ndarray, x: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                     multiplier_offset: np.ndarray | None = None, absH: sp.spmatrix | None = None) -> np.ndarray:
    r"""Scale-free KKT residual of ``min 1/2 x'Hx + f'x  s.t.  lo <= x <= hi``, per column.

    With the gradient ``g = H x + f (+ offset)`` the optimality conditions are
    ``g_i = 0`` where ``lo_i < x_i < hi_i``, ``g_i >= 0`` where ``x_i = lo_i`` and
    ``g_i <= 0`` where ``x_i = hi_i``. The residual is

    .. math::  \frac{\max_i |\min(x_i - lo_i,\ \max(x_i - hi_i,\ g_i))|\ \text{in gradient units}}
                    {\max_i (|H||x| + |f|)_i}

    i.e. the natural residual of the complementarity problem measured on the
    gradient, divided by the size of the terms that make up the gradient, so
    it does not change when ``H`` and ``f`` are scaled. It covers stationarity
    (free entries), dual feasibility (multiplier signs) and complementarity
    (entries off their bounds must have a zero gradient); an entry with
    ``lo_i == hi_i`` is fixed and adds nothing.
    ``multiplier_offset (n, m)`` adds an equality multiplier's term to ``g``
    (the coupled partition-of-unity problem). ``absH`` is ``abs(H)`` when the
    caller has it already.
    """
    x2 = x.reshape(len(x), -1)
    f2 = f.reshape(len(f), -1)
    g = H @ x2 + f2
    if multiplier_offset is not None:
        g = g + multiplier_offset
    lo2 = np.broadcast_to(np.asarray(lo, float).reshape(-1, 1) if np.ndim(lo) == 1 else lo, x2.shape)
    hi2 = np.broadcast_to(np.asarray(hi, float).reshape(-1, 1) if np.ndim(hi) == 1 else hi, x2.shape)
    at_lo = x2 <= lo2
    at_hi = x2 >= hi2
    r = np.where(at_lo, np.minimum(g, 0.0), np.where(at_hi, np.maximum(g, 0.0), g))
    r[at_lo & at_hi] = 0.0  # an entry fixed by lo == hi: its multiplier may have either sign
    absH = abs(H) if absH is None else absH
    scale = (absH @ np.abs(x2) + np.abs(f2))
    if multiplier_offset is not None:
        scale = scale + np.abs(multiplier_offset)
    s = np.maximum(scale.max(axis=0), np.finfo(float).tiny)
    return np.abs(r).max(axis=0) / s if len(x2) else np.zeros(x2.shape[1])
