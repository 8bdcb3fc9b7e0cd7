r"""Our active-set solver for QPs with bounds, order constraints and a few general linear rows.

For one column at a time it solves::

    minimize    1/2 x' H x + f' x
    subject to  lo <= x <= hi                       (bounds)
                x[u] >= x[v]   for (u, v) in order   (order constraints)
                A_eq x  = b_eq                       (general equalities)
                A_in x <= b_in                       (general inequalities)

with ``H`` sparse symmetric positive definite. Monotonicity constraints of
controlled-extrema weights are order constraints; user constraints general rows.

Why this works fast: active order constraints (``x[u] = x[v]``) and bounds
(``x[i] = lo[i]``) glue the unknowns into groups, free or fixed at a bound.
A primal-dual active-set (PDAS) step is then an unconstrained problem in the
group values, ``Z' H Z y = -Z'(H x_fixed + f)`` (``Z`` the 0/1 aggregation
matrix), assembled from the free groups' rows alone (:class:`~.principal_blocks.PrincipalBlocks`)
in ``H``'s fill-reducing order, each merged group in the place of its last
member, and factored by CHOLMOD in that order; active general rows enter
through their Schur complement. The multipliers solve ``C_S' lambda = r`` on
the active graph: first its minimum-norm solution, ``(C_S' C_S) nu = r``,
``lambda = C_S nu``, in one fill-reducing order of the column's constraint graph.

Stopping tests, in this order at every step (test 1 also before the first, on
a warm start with its bounds' multipliers: :meth:`ConstrainedQP._start_certificate`):

1. **Certified gap.** The step's iterate, made feasible (:meth:`ConstrainedQP._feasible_point`:
   clipped, then raised or lowered along the order constraints), is within
   ``p(feasible) - L(x) + 1/2 r'H^-1 r`` of the optimum, with the step's
   multipliers (signs clipped; weak duality). The column stops with that
   point (constraints kept to ``tol``, order ones exactly) once that is at
   most ``gap_tol`` of its energy.
2. **Fixed point.** The active sets repeat: a KKT point (glued entries
   exactly equal, multipliers non-negative to ``tol`` in gradient units).
   ``gap_tol = 0`` stops only here.

Releasing: each step adds every violated constraint and, by the *sign rule*,
releases every active one with a negative multiplier. Where the active graph
has cycles (glued plateaus) the minimum-norm multipliers can be negative
though non-negative ones exist, and the sets churn. After ``CHURN_STEPS``
steps that each added back ``CHURN_FRACTION`` of what the step before had
released, or a cycle, the *flow rule* takes over where the gap can stop the
column: multipliers from a maximum flow, and where none exist, only the
minimum cut's constraints released (:mod:`~.multiplier_flow`). Its fixed
point, if not certified, goes back to the sign rule. A cycle after that
switches to the careful rule (only the most negative multiplier released per
step); a cycle again, or the iteration cap, hands the column to Clarabel.
A warm start test 1 does not stop is made feasible (:meth:`ConstrainedQP._warm_starts`); one mostly
at its lower bounds is solved on a neighbourhood first (:meth:`ConstrainedQP._local_column`).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Callable

import numpy as np
import scipy.sparse as sp

from ..errors import InfeasibleError, InputError, SolverError
from ..geometry import reached_vertices
from .active_set import ActiveSetStop
from .factorization import factorize
from .multiplier_flow import flow_multipliers
from .ordering import given_order
from .parallel import (STEP_REPORT_SECONDS, ColumnSteps, column_workers, factoring_message, longest_first,
                       map_columns, should_probe, starting_message)
from .principal_blocks import PrincipalBlocks
from .sparse_rows import SparseRows
from .restriction import RegionSolve, restrict
from .result import QPResult, QPStatus, quadratic_objective, total_gap

from ..progress import Progress

if TYPE_CHECKING:
    from .box_qp import BoxQP


# Rounds of the order closure (_order_closure) that makes a step's iterate feasible
# (ConstrainedQP._feasible_point) and a warm start's starts (ConstrainedQP._warm_starts): each round moves
# the values one constraint further along the chains; near the optimum a step's violations are local and
# settle in a few to a few tens of rounds, the shared cases' bounded weights in 2 to 38.
CLOSURE_ROUNDS = 64

# When the flow rule takes over from the sign rule (ConstrainedQP._column): after CHURN_STEPS steps that each
# added back at least CHURN_FRACTION of the constraints the step before released.
CHURN_FRACTION = 0.25
CHURN_STEPS = 3

# The local start (ConstrainedQP._local_column): rings of H's graph around the start's support, and the
# largest share of the unknowns its region may hold (a larger region spares little of a step's work).
LOCAL_RINGS = 1
LOCAL_FRACTION = 0.5


def _order_closure(y0: np.ndarray, order: np.ndarray, raising: bool) -> np.ndarray | None:
    """The least point above ``y0`` (``raising``) or the greatest below it with ``y[u] >= y[v]`` for every pair.

    Raising sets ``y[u] = max(y[u], y[v])``, lowering ``y[v] = min(y[v], y[u])``,
    on every broken pair ``(u, v)`` of ``order (p, 2)``, round after round;
    None where that does not settle within :data:`CLOSURE_ROUNDS` rounds.
    Bounds are not looked at: the caller checks them.
    """
    y = y0.copy()
    if not len(order):
        return y
    u, v = order[:, 0], order[:, 1]
    for _ in range(CLOSURE_ROUNDS):
        bad = np.flatnonzero(y[u] < y[v])
        if not bad.size:
            return y
        if raising:
            np.maximum.at(y, u[bad], y[v[bad]])
        else:
            np.minimum.at(y, v[bad], y[u[bad]])
    return y if not np.any(y[u] < y[v]) else None


def _graph_upper(a: np.ndarray, b: np.ndarray, diagonal: np.ndarray) -> sp.csr_matrix:
    """The upper triangle (CSR) of the symmetric matrix with ``diagonal`` and -1 per edge ``(a, b)`` (summed).

    A graph's Laplacian (``diagonal`` its degrees) or a matrix of its pattern,
    as CHOLMOD reads it (:class:`~.factorization.Factorization`'s ``upper``).
    """
    k = len(diagonal)
    d = np.arange(k)
    return sp.csr_matrix((np.concatenate([-np.ones(len(a)), diagonal]),
                          (np.concatenate([np.minimum(a, b), d]), np.concatenate([np.maximum(a, b), d]))),
                         shape=(k, k))


@dataclass(frozen=True)
class LinearConstraints:
    """The constraints of one column (see the module's formula).

    Attributes
    ----------
    lo, hi : (n,) float
        Bounds (``-inf`` / ``inf`` for none).
    order : (p, 2) int
        Rows ``(u, v)`` meaning ``x[u] >= x[v]``.
    A_eq : (e, n) sparse or None
    b_eq : (e,) float or None
    A_in : (r, n) sparse or None
    b_in : (r,) float or None
        ``A_in x <= b_in``.
    """

    lo: np.ndarray
    hi: np.ndarray
    order: np.ndarray = field(default=None)
    A_eq: sp.csr_matrix | None = None
    b_eq: np.ndarray | None = None
    A_in: sp.csr_matrix | None = None
    b_in: np.ndarray | None = None

    def __post_init__(self):
        lo = np.asarray(self.lo, dtype=float).ravel()
        hi = np.broadcast_to(np.asarray(self.hi, dtype=float), lo.shape).copy()
        n = len(lo)
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)):
            raise InputError("bounds must not be NaN")
        if np.any(lo > hi):
            i = int(np.flatnonzero(lo > hi)[0])
            raise InfeasibleError(f"bounds: at unknown {i} the lower bound {lo[i]:g} exceeds the upper {hi[i]:g}")
        order = np.zeros((0, 2), np.int64) if self.order is None else np.asarray(self.order, np.int64).reshape(-1, 2)
        if order.size and (order.min() < 0 or order.max() >= n):
            raise InputError(f"order constraints refer to unknowns outside 0..{n - 1}")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        object.__setattr__(self, "order", order)
        for A, bname in (("A_eq", "b_eq"), ("A_in", "b_in")):
            M = getattr(self, A)
            if M is None:
                object.__setattr__(self, A, sp.csr_matrix((0, n)))
                object.__setattr__(self, bname, np.zeros(0))
                continue
            M = sp.csr_matrix(M, dtype=float)
            rhs = np.asarray(getattr(self, bname), dtype=float).ravel()
            if M.shape[1] != n or len(rhs) != M.shape[0]:
                raise InputError(f"{A} must have shape (rows, {n}) with {bname} of length rows, "
                                 f"got {M.shape} and {rhs.shape}")
            object.__setattr__(self, A, M)
            object.__setattr__(self, bname, rhs)

    @property
    def n(self) -> int:
        return len(self.lo)

    def violation(self, x: np.ndarray) -> float:
        """Largest violation of any constraint at ``x (n,)``."""
        v = [np.max(self.lo - x, initial=0.0), np.max(x - self.hi, initial=0.0)]
        if len(self.order):
            v.append(np.max(x[self.order[:, 1]] - x[self.order[:, 0]], initial=0.0))
        if self.A_eq.shape[0]:
            v.append(np.abs(self.A_eq @ x - self.b_eq).max())
        if self.A_in.shape[0]:
            v.append(np.max(self.A_in @ x - self.b_in, initial=0.0))
        return float(max(v))

    def reference_rows(self):
        """The constraints as ``(A_eq, b_eq, A_ineq, b_ineq)`` for a generic backend (order rows included)."""
        n = self.n
        G = [self.A_in]
        h = [self.b_in]
        if len(self.order):
            p = len(self.order)
            rows = np.repeat(np.arange(p), 2)
            cols = self.order[:, ::-1].ravel()  # x[v] - x[u] <= 0
            G.append(sp.csr_matrix((np.tile([1.0, -1.0], p), (rows, cols)), shape=(p, n)))
            h.append(np.zeros(p))
        return self.A_eq, self.b_eq, sp.vstack(G, format="csr"), np.concatenate(h)


@dataclass(frozen=True)
class ConstrainedQPOptions:
    """Options of :class:`ConstrainedQP`.

    Attributes
    ----------
    max_iter : int
        Active-set iterations per column before the fallback takes over.
    tol : float
        Feasibility tolerance of inactive constraints, and of multiplier signs
        relative to the gradient's scale. The triharmonic gradient spans many
        orders of magnitude, so triharmonic problems need a tighter one:
        :func:`bbweights.methods.constraints.solve_columns` uses 1e-13 for
        k >= 3 (docs/solver-design.md says why not for k = 2).
    fallback : str or None
        Reference backend for columns that cycle or hit ``max_iter``
        ("clarabel", "osqp"; None: report the failure).
    linear_solver : str
        Factorization backend (see :mod:`bbweights.solvers.factorization`).
    workers : int or None
        Processes solving columns side by side; None uses every core when the
        problem is large enough to gain from it, 1 solves in this process.
    gap_tol : float
        A column stops at a feasible point whose certified duality gap is at
        most this times its energy ``|objective + offset|`` (stopping test 1
        of the module); the default is :class:`~.box_qp.BoxQPOptions`'.
        0 stops only at a KKT point (test 2).
    gap_bound : bool
        Spare the gap's solve with ``H`` where a lower bound of the gap
        already exceeds ``gap_tol``; the steps are the same either way.
    local : bool
        Solve a warm-started column first on a neighbourhood of its start's
        support where that is at most half the unknowns
        (:meth:`ConstrainedQP._local_column`); only with ``gap_tol > 0``,
        the test that certifies its answer for the whole problem.
    """

    max_iter: int = 300
    tol: float = 1e-11
    fallback: str | None = "clarabel"
    linear_solver: str = "cholmod"
    workers: int | None = None
    gap_tol: float = 5e-7
    gap_bound: bool = True
    local: bool = True

    def __post_init__(self):
        if not isinstance(self.local, bool):
            raise InputError(f"ConstrainedQPOptions.local must be a bool, got {self.local!r}")
        if int(self.max_iter) < 1:
            raise InputError(f"ConstrainedQPOptions.max_iter must be at least 1, got {self.max_iter!r}")
        if not self.gap_tol >= 0:
            raise InputError(f"ConstrainedQPOptions.gap_tol must be at least 0, got {self.gap_tol!r}")


@dataclass(frozen=True)
class _Step:
    """One step's solution ``x``, its multipliers, the edges to release, ``H @ x`` and the gradient's scale."""

    x: np.ndarray
    lam: np.ndarray
    mu_in: np.ndarray
    release: np.ndarray
    Hx: np.ndarray
    gscale: float


@dataclass(frozen=True)
class _Column:
    x: np.ndarray
    iterations: int
    factorizations: int
    converged: bool
    kkt: float
    fell_back: bool
    infeasible: bool = False
    gap: float = np.inf  # certified relative duality gap
    status: QPStatus = QPStatus.SOLVED  # where not converged: why
    # Where an active-set step gave the answer: that step's x, active edges and multipliers.
    duals: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


class ConstrainedQP:
    """Precomputed solver for ``H (n, n)``; :meth:`solve` takes one constraint set per column.

    Parameters
    ----------
    H : (n, n) sparse, symmetric positive definite
    options : ConstrainedQPOptions or None
    order : (n,) int or None
        A fill-reducing order of ``H`` made already, as
        :class:`~.box_qp.BoxQP` takes it: ``H`` is factored in it, not
        ordered again. CHOLMOD only.

    Raises
    ------
    InputError
        Options that are not :class:`ConstrainedQPOptions`; an ``order`` that
        is not a permutation of the ``n`` rows, or given with
        ``linear_solver="superlu"``.

    Examples
    --------
    Two unknowns pulled apart by ``f`` but ordered ``x0 >= x1``: they meet.

    >>> H = sp.identity(2, format="csr")
    >>> c = LinearConstraints(lo=[-5, -5], hi=[5, 5], order=[[0, 1]])
    >>> r = ConstrainedQP(H).solve(np.array([[1.0], [-1.0]]), [c])
    >>> np.round(r.x[:, 0], 12).tolist(), r.status.value
    ([0.0, 0.0], 'solved')
    """

    def __init__(self, H: sp.spmatrix, options: ConstrainedQPOptions | None = None,
                 order: np.ndarray | None = None):
        self.H = sp.csr_matrix(H)
        self.n = self.H.shape[0]
        self.options = options or ConstrainedQPOptions()
        if not isinstance(self.options, ConstrainedQPOptions):
            raise InputError(f"options: {type(self.options).__name__} do not apply to ConstrainedQP; use "
                             "ConstrainedQPOptions")
        self._order = given_order(order, self.n, self.options.linear_solver)
        self._absH = abs(self.H)
        self._rows = SparseRows(self.H)  # products with the rows of the entries off zero
        self._H_factor = None  # H's factorization, for the duality gap (made once)
        self._blocks = None  # the steps' systems (PrincipalBlocks), in H's order once it is factored

    def _full_factor(self):
        """H's factorization (made once), or False where H does not factor (no gap is certified then)."""
        if self._H_factor is None:
            try:
                # Unrefined: its solves only bound the gap, as the box solver's do. Its order is the steps'.
                self._H_factor = factorize(self.H, backend=self.options.linear_solver, refine=0, order=self._order)
                self._blocks = PrincipalBlocks(self.H, self._H_factor.rank())
            except SolverError:
                self._H_factor = False
                self._blocks = PrincipalBlocks(self.H, None)
        return self._H_factor

    def _share_factor(self, box: BoxQP) -> None:
        """Take ``box``'s factorization of ``H`` (its solves unrefined, as this solver's own) and principal blocks.

        Raises InputError where ``box`` solves another matrix.
        """
        same = (box.n == self.n and box.H.nnz == self.H.nnz and np.array_equal(box.H.indptr, self.H.indptr)
                and np.array_equal(box.H.indices, self.H.indices) and np.array_equal(box.H.data, self.H.data))
        if not same:
            raise InputError("box: the box solver must solve this solver's matrix H")
        if self._H_factor is None:
            self._H_factor = box.factorization().unrefined()
            self._blocks = box.blocks

    # ------------------------------------------------------------ one step
    def _edges(self, c: LinearConstraints):
        """All simple constraints as edges ``(up, down)`` over the unknowns and 2n fixed nodes.

        Node ``n + i`` holds ``lo[i]`` and ``2n + i`` holds ``hi[i]``; ``val``
        gives every node's value (0 for unknowns).
        """
        n = self.n
        il, ih = np.flatnonzero(np.isfinite(c.lo)), np.flatnonzero(np.isfinite(c.hi))
        E = np.concatenate([c.order, np.stack([il, n + il], 1), np.stack([2 * n + ih, ih], 1)]).astype(np.int64)
        val = np.concatenate([np.zeros(n), np.where(np.isfinite(c.lo), c.lo, 0.0),
                              np.where(np.isfinite(c.hi), c.hi, 0.0)])
        return E, val

    def _multiplier_order(self, E) -> np.ndarray:
        """The unknowns ``(n,)`` in a fill-reducing order of the column's whole constraint graph (edges ``E``).

        Every step's multiplier system (:meth:`_edge_multipliers`) is a
        principal block of the Laplacian of a subgraph (the active edges); in
        this order it fills no more than the whole graph's Laplacian does, so
        the steps factor it without ordering it anew. The order is CHOLMOD's
        (AMD) of that Laplacian plus the identity, made once per column.
        """
        n = self.n
        both = E[(E[:, 0] < n) & (E[:, 1] < n)]
        # Its pattern is all that orders it: any diagonal that keeps it positive definite.
        A = _graph_upper(both[:, 0], both[:, 1], np.full(n, len(both) + 1.0))
        perm = factorize(A, backend=self.options.linear_solver, refine=0, mode="simplicial",
                         upper=True).permutation()
        return np.arange(n) if perm is None else perm  # None: SuperLU, which orders each system itself

    def _aggregate(self, E, val, S):
        """Glue the unknowns along the active edges ``S``.

        Returns ``(group, xf, label, is_fixed, conflict)``: ``group (n,)`` the
        free group of each unknown (-1 where it is glued to a fixed node),
        ``xf (n,)`` the values of those glued to a fixed node,
        ``label``/``is_fixed`` the components; ``conflict`` is None, or the
        active edges of components that glue different fixed values.
        """
        n = self.n
        N = len(val)
        Es = E[S]
        # Imported here: scipy.sparse.csgraph imports scipy.sparse.linalg and scipy.linalg (60 ms), which
        # the box solver's runs do not need.
        from scipy.sparse.csgraph import connected_components

        G = sp.csr_matrix((np.ones(len(Es)), (Es[:, 0], Es[:, 1])), shape=(N, N))
        ncomp, label = connected_components(G, directed=False)
        fixed_node = np.arange(N) >= n
        lo_v = np.full(ncomp, np.inf)
        hi_v = np.full(ncomp, -np.inf)
        np.minimum.at(lo_v, label[fixed_node], val[fixed_node])
        np.maximum.at(hi_v, label[fixed_node], val[fixed_node])
        is_fixed = np.isfinite(lo_v)
        bad = is_fixed & (hi_v - lo_v > self.options.tol * max(1.0, np.abs(val[fixed_node]).max(initial=0.0)))
        if bad.any():
            return None, None, label, is_fixed, bad[label[E[:, 0]]] & S
        lab = label[:n]
        fixed_var = is_fixed[lab]
        xf = np.where(fixed_var, lo_v[lab], 0.0)
        group = np.full(n, -1, dtype=np.int64)
        group[~fixed_var] = np.unique(lab[~fixed_var], return_inverse=True)[1]
        return group, xf, label, is_fixed, None

    def _step(self, f, c: LinearConstraints, E, val, S, R_eq, R_in_act, flows: bool, order: np.ndarray):
        """Solve the subproblem of active sets ``S`` (edges) and ``R_in_act`` (rows).

        Returns ``(step, conflict)``: a :class:`_Step` (``release`` the edges
        to release, see :meth:`_edge_multipliers`; ``flows`` chooses the
        rule), or None with ``conflict``, a bool mask over the edges whose
        components glue fixed values that differ.
        """
        group, xf, label, is_fixed, conflict = self._aggregate(E, val, S)
        if conflict is not None:
            return None, conflict
        # The system's upper triangle (all that CHOLMOD reads), its rows in H's fill-reducing order (the
        # rank of H's factorization), so that CHOLMOD need not order it. Where no group is merged (Z the
        # identity), the free rows' block of H. Else Z'HZ from that block's upper triangle, each entry going
        # to its groups' entry (twice where it joins two members of one group: the lower triangle's twin),
        # each group in the place of its last member in that order: a merged group's row is denser, and
        # eliminated late it fills little.
        g = int(group.max(initial=-1)) + 1
        free = group >= 0
        idx, Hr = self._blocks.take(free, upper=True)
        col = np.arange(g)
        if g < len(idx):
            rank = self._blocks.rank
            pos = np.arange(g)
            if rank is not None:
                last = np.zeros(g, dtype=np.int64)
                np.maximum.at(last, group[idx], rank[idx])
                pos[np.argsort(last)] = np.arange(g)
            col = pos[group[idx]]
            member = np.repeat(np.arange(len(idx)), np.diff(Hr.indptr))
            gi, gj = col[member], col[Hr.indices]
            data = np.where((gi == gj) & (member != Hr.indices), 2.0 * Hr.data, Hr.data)
            Hr = sp.csr_matrix((data, (np.minimum(gi, gj), np.maximum(gi, gj))), shape=(g, g))
        nz = np.flatnonzero(xf)
        grad_fixed = f[idx] if nz.size == 0 else f[idx] + self._rows.transposed_product(nz, xf)[idx]
        fr = np.bincount(col, weights=grad_fixed, minlength=g)
        general = bool(R_eq.any() or R_in_act.any())  # active general rows
        if general:
            A_act = sp.vstack([c.A_eq[R_eq], c.A_in[R_in_act]], format="csr")
            b_act = np.concatenate([c.b_eq[R_eq], c.b_in[R_in_act]])
        y = np.zeros(g)
        mu = np.zeros(int(R_eq.sum() + R_in_act.sum()))
        if g:
            # Factored as it is (postordered): with merged groups the order is not quite postordered any
            # more, but CHOLMOD's postorder of it, a permuted copy, costs more than it saves.
            fac = factorize(Hr, backend=self.options.linear_solver, mode="supernodal", upper=True,
                            natural_order=self._blocks.rank is not None, postordered=True)
            y = fac.solve(-fr)
            if general:
                Z = sp.csr_matrix((np.ones(len(idx)), (np.arange(len(idx)), col)), shape=(len(idx), g))
                Ar = (A_act[:, idx] @ Z).toarray()
                br = b_act - A_act @ xf
                Y = fac.solve(Ar.T)
                Schur = Ar @ Y
                mu = np.linalg.lstsq(Schur, Ar @ y - br, rcond=None)[0]
                y = y - Y @ mu
        x = xf.copy()
        x[idx] = y[col]
        Hx = self.H @ x
        gscale = self._gradient_scale(f, x)
        r = Hx + f + (A_act.T @ mu if general else 0.0)
        lam, release = self._edge_multipliers(r, E, S, label, is_fixed, self.options.tol * gscale, flows, order)
        mu_in = np.zeros(c.A_in.shape[0])
        mu_in[np.flatnonzero(R_in_act)] = mu[int(R_eq.sum()):]
        return _Step(x, lam, mu_in, release, Hx, gscale), None

    def _edge_multipliers(self, r, E, S, label, is_fixed, threshold: float, flows: bool, order: np.ndarray):
        """Multipliers of the active edges ``S`` with ``C_S' lambda = r``, and the edges to release.

        First the minimum-norm solution (a graph-Laplacian system). Without
        ``flows`` the edges to release are those whose multiplier is below
        ``-threshold``. With ``flows``, the components of the active graph
        that hold such an edge take non-negative multipliers from a maximum
        flow instead (:mod:`~.multiplier_flow`), and release the minimum cut's
        edges where none exist. Returns ``(lam (p,), release (p,) bool)``.
        """
        n = self.n
        lam = np.zeros(len(E))
        idx = np.flatnonzero(S)
        if not len(idx):
            return lam, np.zeros(len(E), bool)
        up, down = E[idx, 0], E[idx, 1]
        # C_S' C_S over the unknowns: each active edge adds 1 to its unknown ends' diagonal and -1 between two
        # unknown ends (an end at a fixed node is grounded).
        degree = np.bincount(up[up < n], minlength=n) + np.bincount(down[down < n], minlength=n)
        involved = np.flatnonzero(degree)
        # Pin one unknown in every component of the active graph that holds no fixed value.
        comp = label[involved]
        free = ~is_fixed[comp]
        _, first = np.unique(comp[free], return_index=True)
        solve = degree > 0
        solve[involved[free][first]] = False
        # The unknowns solved for, in the column's order (_multiplier_order), and each one's row.
        at = order[solve[order]]
        row = np.full(n + 1, -1, dtype=np.int64)  # row[n]: fixed nodes, never a row
        row[at] = np.arange(len(at))
        ru, rd = row[np.minimum(up, n)], row[np.minimum(down, n)]
        pair = (ru >= 0) & (rd >= 0)
        k = len(at)
        nu = np.zeros(n + 1)  # nu[n] = 0 for every fixed node
        if k:
            upper = _graph_upper(ru[pair], rd[pair], degree[at].astype(float))
            nu[at] = factorize(upper, backend=self.options.linear_solver, natural_order=True, postordered=True,
                               mode="simplicial", upper=True, refine=0).solve(r[at])
        lam[idx] = nu[np.minimum(up, n)] - nu[np.minimum(down, n)]
        negative = S & (lam < -threshold)
        if not flows or not negative.any():
            return lam, negative
        # The components (of the active graph) holding a negative multiplier, through each edge's upper end.
        bad = np.zeros(len(is_fixed), bool)
        bad[label[E[negative, 0]]] = True
        use = S & bad[label[E[:, 0]]]
        free_group = np.where(is_fixed[label[:n]], -1, label[:n])  # the groups that touch no fixed value
        found = flow_multipliers(n, r, E, use, free_group)
        lam[use] = found.lam[use]
        return lam, found.release

    def _gradient_scale(self, f, x) -> float:
        """The gradient's scale at ``x``, the unit of the multipliers' sign tests: ``max(|f|, |H| |x|)``."""
        return max(float(np.abs(f).max(initial=0.0)), 1e-300, float((self._absH @ np.abs(x)).max(initial=0.0)))

    # ---------------------------------------------------------- one column
    def _column(self, f: np.ndarray, c: LinearConstraints, x0: np.ndarray | None, offset: float = 0.0) -> _Column:
        opt = self.options
        E, val = self._edges(c)
        tol_c = opt.tol * max(1.0, float(np.abs(val).max(initial=0.0)))
        factor = self._full_factor()
        # Stopping test 1 (the module's); the sets' own tests are test 2 and the careful rule below.
        stop = ActiveSetStop(opt.max_iter, opt.gap_tol, opt.gap_bound) if opt.gap_tol > 0 and factor else None
        local = None
        x_whole = x0
        if x0 is not None:
            if stop is not None:
                start = self._start_certificate(f, c, x0, E, val, tol_c, offset, stop, factor)
                if start is not None:
                    return start
            x_local, x_whole = self._warm_starts(x0, c, tol_c)
            if stop is not None:
                local = self._local_column(f, c, x_local, E, val, tol_c, offset, stop, factor)
                if local is not None and local.converged:
                    return local
        col = self._active_set_column(f, c, x_whole, offset, E, val, tol_c, stop)
        if local is None:
            return col
        return replace(col, iterations=col.iterations + local.iterations,
                       factorizations=col.factorizations + local.factorizations)

    def _active_set_column(self, f, c: LinearConstraints, x0, offset: float, E, val, tol_c: float,
                           stop: ActiveSetStop | None) -> _Column:
        """The active-set steps of one column from ``x0`` (None: no constraint active), with the fallback."""
        n, opt = self.n, self.options
        factor = self._full_factor()
        order = self._multiplier_order(E)
        R_eq = np.ones(c.A_eq.shape[0], bool)
        is_bound = np.arange(len(E)) >= len(c.order)  # _edges puts the order constraints first

        def cval(x):
            xe = np.concatenate([x, val[n:]])
            return xe[E[:, 0]] - xe[E[:, 1]]

        if x0 is None:
            S = np.zeros(len(E), bool)
            R_in = np.zeros(c.A_in.shape[0], bool)
        else:
            S = cval(x0) <= tol_c
            R_in = (c.A_in @ x0 - c.b_in) >= -tol_c if c.A_in.shape[0] else np.zeros(0, bool)
        seen = set()
        S_prev = np.zeros_like(S)
        nfac = 0
        x = lam = mu_in = None
        converged = False
        at_gap = None  # the feasible point where the gap met its tolerance
        careful = False
        # The flow rule (see _edge_multipliers) takes over from the sign rule once the sets churn: in
        # CHURN_STEPS steps, at least CHURN_FRACTION of the constraints released one step came back at the
        # next. It needs the certified gap to stop, as its multipliers are exact only to the flow's rounding.
        flows = False
        confirming = False  # a fixed point of the flow rule is being confirmed by the sign rule
        released = np.zeros(len(E), bool)  # the constraints the last step released
        churned = 0
        why = QPStatus.MAX_ITERATIONS
        it = 0
        for it in range(1, opt.max_iter + 1):
            for _ in range(len(E) + 1):  # resolve conflicting glued values by dropping edges
                step, conflict = self._step(f, c, E, val, S, R_eq, R_in, flows and not careful, order)
                if conflict is None:
                    break
                # Glued values that differ: a chain of order constraints joins a bound to another. Release
                # the bounds there (this step's additions first) and keep the chain; the energy then sets
                # its values, and a bound they break comes back at the next step. Undoing the step's
                # additions instead can return to the last sets, a cycle.
                bounds = conflict & is_bound
                new = bounds & ~S_prev
                S = S & ~(new if new.any() else bounds if bounds.any() else conflict)
            if step is None:
                why = QPStatus.NUMERICAL_ERROR  # the glued values kept conflicting
                break
            x, lam, mu_in, release, gscale = step.x, step.lam, step.mu_in, step.release, step.gscale
            nfac += 2
            if stop is not None:
                point = self._feasible_point(x, c, tol_c)
                if point is not None:
                    partial, r, energy = self._gap_terms(f, c, x, point, E, val, S, lam, mu_in, step.Hx)
                    if stop.gap_met(it, partial, r, max(abs(energy + offset), np.finfo(float).tiny), factor.solve):
                        at_gap = point
                        break
            cx = cval(x)
            drop = release
            if careful and drop.sum() > 1:
                # After a cycle: release only the most negative multiplier per step (adding every
                # violated constraint still), the primal active-set rule, which does not cycle back.
                worst = np.flatnonzero(drop)[np.argmin(lam[drop])]
                drop = np.zeros_like(drop)
                drop[worst] = True
            S_new = (S & ~drop) | (~S & (cx < -tol_c))
            back = np.count_nonzero(S_new & ~S & released)
            if stop is not None and back and back >= CHURN_FRACTION * np.count_nonzero(released):
                churned += 1
                flows = not confirming and (flows or churned >= CHURN_STEPS)
            released = drop & S
            if c.A_in.shape[0]:
                ax = c.A_in @ x - c.b_in
                R_new = (R_in & (mu_in >= -opt.tol * gscale)) | (~R_in & (ax > tol_c))
            else:
                R_new = R_in
            if np.array_equal(S_new, S) and np.array_equal(R_new, R_in):
                if flows and not careful:
                    # A fixed point of the flow rule that the certificate did not confirm: the sign rule
                    # decides from here.
                    flows, confirming = False, True
                    continue
                # A fixed point is optimal only if the general rows hold too: they cannot when the
                # active simple constraints fix every unknown of a row (the Schur system is singular).
                converged = c.violation(x) <= 100 * tol_c
                if not converged:
                    why = QPStatus.NUMERICAL_ERROR  # a fixed point that misses a general row
                break
            key = (S_new.tobytes(), R_new.tobytes())
            if key in seen:
                if careful:
                    why = QPStatus.CYCLED  # cycling even so: the reference backend takes over
                    break
                if stop is not None and not flows and not confirming:
                    flows = True  # a cycle of the sign rule: the flow rule first
                else:
                    careful = True
                seen.clear()
            seen.add(key)
            S_prev = S
            S, R_in = S_new, R_new
        if at_gap is not None:
            return _Column(at_gap, it, nfac, True, self._kkt(f, c, at_gap, E, val, S, lam, mu_in), False,
                           gap=stop.gap, duals=(x, S, lam))
        if converged:
            return _Column(x, it, nfac, True, self._kkt(f, c, x, E, val, S, lam, mu_in), False,
                           gap=self._gap(f, c, x, E, val, S, lam, mu_in, offset), duals=(x, S, lam))
        if opt.fallback is None:
            if x is None:
                return _Column(np.clip(np.zeros(n), c.lo, c.hi), it, nfac, False, np.inf, False, status=why)
            return _Column(x, it, nfac, False, np.inf, False, status=why,
                           gap=self._gap(f, c, x, E, val, S, lam, mu_in, offset))
        from .reference import solve_qp

        A_eq, b_eq, A_in, b_in = c.reference_rows()
        ref = solve_qp(self.H, f, lo=c.lo, hi=c.hi, A_eq=A_eq, b_eq=b_eq, A_ineq=A_in, b_ineq=b_in,
                       backend=opt.fallback, offset=offset)
        if ref.status is QPStatus.INFEASIBLE:
            return _Column(ref.x[:, 0], it, nfac, False, np.inf, True, infeasible=True, status=QPStatus.INFEASIBLE)
        # Polish: one more active-set pass from the reference point makes the active constraints exact.
        polished = ConstrainedQP(self.H, ConstrainedQPOptions(max_iter=opt.max_iter, tol=opt.tol, fallback=None,
                                                              linear_solver=opt.linear_solver))
        polished._H_factor, polished._blocks = self._H_factor, self._blocks
        p = polished._column(f, c, ref.x[:, 0], offset)
        total = it + p.iterations + ref.total_iterations
        if p.converged:
            return _Column(p.x, total, nfac + p.factorizations, True, p.kkt, True, gap=p.gap)
        # The reference's answer stands, with its own residual and gap.
        return _Column(ref.x[:, 0], total, nfac + ref.factorizations, ref.success, float(ref.kkt_residual[0]), True,
                       gap=float(ref.duality_gap[0]), status=ref.status)

    def _start_certificate(self, f, c: LinearConstraints, x0, E, val, tol_c: float, offset: float,
                           stop: ActiveSetStop, factor) -> _Column | None:
        """The column's answer before any step, where the start's bound multipliers certify its feasible point.

        At ``x0`` clipped to its bounds, with gradient ``g``, each bound it
        holds to ``tol_c`` with the right sign (``g >= 0`` at a lower bound,
        ``g <= 0`` at an upper one) gets ``|g|`` as its multiplier, every
        other constraint none: a dual point of the problem with the bounds
        alone (any non-negative multipliers are one; the gap's terms count
        what ``x0`` misses of their bounds), whose optimum is at most this
        one's, so ``L - 1/2 r'H^-1 r`` bounds this optimum from below as
        well. The feasible point of ``x0`` (:meth:`_feasible_point`) is
        returned with the certified gap of that bound where it is at most
        ``gap_tol`` (no step, no factorization); else None, the test having
        cost no solve where its known terms alone rule the stop out.
        ``stop`` keeps the test's solve for the steps' gap bounds.
        """
        n = self.n
        x = np.clip(np.asarray(x0, dtype=float), c.lo, c.hi)
        point = self._feasible_point(x, c, tol_c)
        if point is None:
            return None
        Hx = self.H @ x
        g = Hx + f
        lower, upper = E[:, 1] >= n, E[:, 0] >= n  # (i, n + i) holds lo[i]; (2n + i, i) holds hi[i]
        i_lo, i_hi = E[lower, 0], E[upper, 1]
        lam = np.zeros(len(E))
        lam[lower] = np.where((x[i_lo] <= c.lo[i_lo] + tol_c) & (g[i_lo] >= 0), g[i_lo], 0.0)
        lam[upper] = np.where((x[i_hi] >= c.hi[i_hi] - tol_c) & (g[i_hi] <= 0), -g[i_hi], 0.0)
        S = lam > 0
        mu_in = np.zeros(c.A_in.shape[0])
        partial, r, energy = self._gap_terms(f, c, x, point, E, val, S, lam, mu_in, Hx)
        if not stop.gap_met(0, partial, r, max(abs(energy + offset), np.finfo(float).tiny), factor.solve):
            return None
        return _Column(point, 0, 0, True, self._kkt(f, c, point, E, val, S, lam, mu_in), False, gap=stop.gap)

    def _local_column(self, f, c: LinearConstraints, x0, E, val, tol_c: float, offset: float,
                      stop: ActiveSetStop, factor) -> _Column | None:
        """The column solved first on a neighbourhood of ``x0``'s support, the rest held at ``x0``.

        The region is ``LOCAL_RINGS`` rings of ``H``'s graph around the
        entries of ``x0`` (clipped) off their lower bounds and those where
        ``f`` is not zero; the constraints that cross its boundary become
        bounds (:func:`~.restriction.restrict`). The region's steps take their
        blocks in ``H``'s fill-reducing order and measure their gap with
        ``H``'s own factorization (:class:`~.restriction.RegionSolve`), so the
        region's own matrix is never factored, and each step's work
        (the multipliers' graph, the glued groups, the gap's terms) scales
        with the region instead of ``n``. Its answer is then tested for the
        whole problem (test 1 of the module), where it keeps every
        constraint to ``tol_c`` (those between held entries too): the
        region's multipliers, each on the constraint it came from, and on
        every held entry at a bound the share of the gradient that bound can
        take.

        Returns None where it does not apply (``local`` off, general rows, a
        region of more than ``LOCAL_FRACTION`` of the unknowns, or held
        values that leave one of its unknowns no admissible value). Else a
        column with the region's steps and factorizations, converged where
        the whole problem's test passed; where not, its ``x`` is ``x0``
        clipped, and the whole problem's steps start from the caller's start
        for them (:meth:`_warm_starts`), as they would without the region.
        """
        n, opt = self.n, self.options
        if not opt.local or c.A_eq.shape[0] or c.A_in.shape[0]:
            return None
        x0 = np.clip(np.asarray(x0, dtype=float), c.lo, c.hi)
        region = reached_vertices(self._absH, np.flatnonzero((x0 > c.lo) | (f != 0)), rings=LOCAL_RINGS)
        k = int(np.count_nonzero(region))
        if not k or k > LOCAL_FRACTION * n:
            return None
        part = restrict(c.lo, c.hi, c.order, x0, region)
        if np.any(part.lo > part.hi):
            return None
        rows = part.rows
        held = np.flatnonzero(~region & (x0 != 0))  # the held values that enter the region's problem
        f_r = f[rows]
        off_r = offset
        if held.size:
            H_held = self.H[held]
            f_r = f_r + H_held[:, rows].T @ x0[held]
            off_r += float(0.5 * x0[held] @ (H_held[:, held] @ x0[held]) + f[held] @ x0[held])
        # The region's steps take their blocks in the whole matrix's order, and its gap is the whole
        # problem's (RegionSolve): no factorization of the region's own matrix.
        H_r = self.H[rows][:, rows]
        sub = ConstrainedQP(H_r, replace(opt, workers=1, fallback=None, local=False))
        sub._H_factor = RegionSolve(factor, rows, n)
        rank = self._blocks.rank
        if rank is not None:
            rank_r = np.empty(k, dtype=np.int64)
            rank_r[np.argsort(rank[rows])] = np.arange(k)
            rank = rank_r
        sub._blocks = PrincipalBlocks(H_r, rank)
        col = sub._column(f_r, LinearConstraints(part.lo, part.hi, part.order), x0[rows], off_r)
        nfac = col.factorizations

        def whole(y):
            out = x0.copy()
            out[rows] = y
            return out

        # Where the region's answer is not the whole problem's, the caller starts the whole problem's steps
        # from its own start, as without the region: started from that answer instead, they can cycle.
        handed_over = _Column(x0, col.iterations, nfac, False, np.inf, False, status=QPStatus.NUMERICAL_ERROR)
        if not col.converged or col.duals is None:
            return handed_over
        x_r, S_r, lam_r = col.duals
        # Each of the region's constraints as the whole problem's: _edges puts the order rows first, then
        # the finite lower bounds, then the finite upper ones, in the unknowns' order.
        p = len(c.order)
        lo_at = p + np.cumsum(np.isfinite(c.lo)) - 1
        hi_at = p + np.count_nonzero(np.isfinite(c.lo)) + np.cumsum(np.isfinite(c.hi)) - 1
        il, ih = np.flatnonzero(np.isfinite(part.lo)), np.flatnonzero(np.isfinite(part.hi))
        to_whole = np.concatenate([part.order_from,
                                   np.where(part.lo_from[il] >= 0, part.lo_from[il], lo_at[rows[il]]),
                                   np.where(part.hi_from[ih] >= 0, part.hi_from[ih], hi_at[rows[ih]])])
        lam = np.zeros(len(E))
        on = np.flatnonzero(S_r)
        np.add.at(lam, to_whole[on], np.maximum(lam_r[on], 0.0))
        x, point = whole(x_r), whole(col.x)
        if c.violation(point) > tol_c:  # the held entries break a constraint between them
            return handed_over
        Hx = self.H @ x
        mu_in = np.zeros(0)
        r, _ = self._lagrangian_gradient(f, c, x, E, lam > 0, lam, mu_in, Hx)
        # The held entries' bounds take what they can of the gradient: a lower bound its positive part.
        out = ~region
        at_lo = np.flatnonzero(out & (x0 <= c.lo) & np.isfinite(c.lo) & (r > 0))
        at_hi = np.flatnonzero(out & (x0 >= c.hi) & np.isfinite(c.hi) & (r < 0))
        lam[lo_at[at_lo]] += r[at_lo]
        lam[hi_at[at_hi]] -= r[at_hi]
        S = lam > 0
        partial, r, energy = self._gap_terms(f, c, x, point, E, val, S, lam, mu_in, Hx)
        if not stop.gap_met(col.iterations, partial, r, max(abs(energy + offset), np.finfo(float).tiny),
                            factor.solve):
            return handed_over
        return _Column(point, col.iterations, nfac, True, self._kkt(f, c, point, E, val, S, lam, mu_in), False,
                       gap=stop.gap, duals=(x, S, lam))

    def _lagrangian_gradient(self, f, c, x, E, S, lam, mu_in, Hx=None):
        """``H x + f`` plus the active edges' and rows' multipliers' terms: (gradient, equality multipliers).

        ``Hx``: ``H @ x`` where the caller has it.
        """
        n = self.n
        r = (self.H @ x if Hx is None else Hx) + f
        if c.A_in.shape[0]:
            r = r + c.A_in.T @ mu_in
        idx = np.flatnonzero(S)
        Es = E[idx]
        Cl = np.zeros(n)
        up, dn = Es[:, 0], Es[:, 1]
        np.add.at(Cl, up[up < n], lam[idx][up < n])
        np.add.at(Cl, dn[dn < n], -lam[idx][dn < n])
        res = r - Cl
        mu_eq = np.zeros(c.A_eq.shape[0])
        if c.A_eq.shape[0]:  # equality multipliers by least squares: the rows are few
            mu_eq = np.linalg.lstsq(c.A_eq.T.toarray(), -res, rcond=None)[0]
            res = res + c.A_eq.T @ mu_eq
        return res, mu_eq

    def _kkt(self, f, c, x, E, val, S, lam, mu_in) -> float:
        """Scale-free KKT residual: stationarity, multiplier signs and feasibility, in the units of each."""
        res, _ = self._lagrangian_gradient(f, c, x, E, S, lam, mu_in)
        scale = max(float((self._absH @ np.abs(x) + np.abs(f)).max(initial=0.0)), np.finfo(float).tiny)
        stationarity = np.abs(res).max(initial=0.0) / scale
        signs = max(-lam.min(initial=0.0), -mu_in.min(initial=0.0)) / scale
        return float(max(stationarity, signs, c.violation(x)))

    def _gap(self, f, c, x, E, val, S, lam, mu_in, offset: float) -> float:
        """Certified relative duality gap of ``clip(x)``, from the step's multipliers (their signs clipped).

        See :meth:`_gap_terms`; relative to ``|p(clip(x)) + offset|``.
        """
        factor = self._full_factor()
        if factor is False:
            return np.inf
        partial, r, energy = self._gap_terms(f, c, x, np.clip(x, c.lo, c.hi), E, val, S, lam, mu_in)
        return max(partial + 0.5 * float(r @ factor.solve(r)), 0.0) / max(abs(energy + offset), np.finfo(float).tiny)

    def _gap_terms(self, f, c, x, point, E, val, S, lam, mu_in, Hx=None):
        """``(partial, r, p(point))``: the gap of the feasible ``point`` is ``partial + 1/2 r' H^-1 r``.

        Each active edge ``(u, d)`` is the constraint ``x_d - x_u <= 0`` with
        multiplier ``lam_e >= 0`` (signs clipped), the rows ``A_in x <= b_in``
        have ``mu_in >= 0`` and the equalities their least-squares ``mu_eq``.
        With ``r`` the Lagrangian's gradient at the step's ``x``, its minimum
        is ``L(x) - 1/2 r' H^-1 r``, a lower bound of the optimum (weak
        duality), so for any feasible ``point``

            gap = p(point) - p(x) - (constraint terms of L at x) + 1/2 r' H^-1 r

        bounds ``p(point) - p*`` from above (``partial`` is all but the last term).
        """
        n = self.n
        lam = np.where(S, np.maximum(lam, 0.0), 0.0)
        mu_in = np.maximum(mu_in, 0.0)
        Hx = self.H @ x if Hx is None else Hx
        r, mu_eq = self._lagrangian_gradient(f, c, x, E, S, lam, mu_in, Hx)
        xe = np.concatenate([x, val[n:]])
        at = np.flatnonzero(S)  # the only edges with a multiplier
        terms = float(lam[at] @ (xe[E[at, 1]] - xe[E[at, 0]]))
        if c.A_in.shape[0]:
            terms += float(mu_in @ (c.A_in @ x - c.b_in))
        if c.A_eq.shape[0]:
            terms += float(mu_eq @ (c.A_eq @ x - c.b_eq))
        energy = float(0.5 * point @ (self.H @ point) + f @ point)
        primal = float(0.5 * x @ Hx + f @ x)
        return energy - primal - terms, r, energy

    @staticmethod
    def _feasible_point(x, c: LinearConstraints, tol: float) -> np.ndarray | None:
        """A point near ``x`` that satisfies ``c`` to ``tol`` (order constraints exactly), or None.

        ``x`` clipped to the bounds, then raised along the order constraints
        to the least point above it that satisfies them (the max-closure:
        ``x[u] = max(x[u], x[v])`` until every ``x[u] >= x[v]`` holds), or,
        where that leaves an upper bound, lowered to the greatest point below
        it. None where neither settles within ``CLOSURE_ROUNDS`` rounds or
        leaves a constraint broken by more than ``tol``.
        """
        y0 = np.clip(x, c.lo, c.hi)
        for raising in (True, False):
            y = _order_closure(y0, c.order, raising)
            if y is not None and c.violation(y) <= tol:
                return y
        return None

    @staticmethod
    def _warm_starts(x0, c: LinearConstraints, tol: float) -> tuple[np.ndarray, np.ndarray]:
        """The starts made from the warm start ``x0``: ``(for the region, for the whole problem)``.

        From ``x0`` clipped, the greatest point below it and the least point
        above it that keep the order constraints (:func:`_order_closure`).
        The region's start (:meth:`_local_column`) is the one below: where
        ``x0`` breaks the order constraints in tails that should have reached
        their lower bound, those entries start on it, so its support, which
        sets the region, is nearer the optimum's. The whole problem's start
        is the midpoint of the two (feasible: the constraints are convex),
        whose active constraints (:meth:`_active_set_column`: those it holds
        with equality) are those both points glue, not either one's
        plateaus. Either start is ``x0`` where its points do not settle or
        break a constraint (a bound, or a general row) by more than ``tol``.
        """
        y0 = np.clip(x0, c.lo, c.hi)
        below = _order_closure(y0, c.order, raising=False)
        above = _order_closure(y0, c.order, raising=True)
        if below is None or c.violation(below) > tol:
            return x0, x0
        if above is None or c.violation(above) > tol:
            return below, x0
        return below, 0.5 * (below + above)

    # ------------------------------------------------------------- public
    def solve(self, F: np.ndarray, constraints, x0: np.ndarray | None = None,
              progress: Progress | None = None, offset: np.ndarray | float = 0.0,
              box: BoxQP | None = None) -> QPResult:
        """Solve every column of ``F`` under its own constraints.

        Parameters
        ----------
        F : (n, m) or (n,) float
            Linear terms, one problem per column.
        constraints : LinearConstraints or sequence of m of them
            One constraint set for all columns, or one per column.
        x0 : (n, m) float or None
            Warm start: returned where test 1 certifies it; else made
            feasible (:meth:`_warm_starts`), and the constraints that point
            holds with equality start active. None starts with none active
            (the first step is the unconstrained minimizer).
        progress : callable(done, total, message) or None
        offset : float or (m,) float
            Constant added to each column's objective (the energy of the fixed
            values): the duality gaps are relative to ``|objective + offset|``.
        box : BoxQP or None
            A box solver on the same ``H``: each column is first solved with
            its bounds alone (:meth:`BoxQP.solve_column`, from ``x0`` where
            given, else from the unconstrained minimizer), in the process that
            then solves it under all its constraints from that answer (from
            ``x0`` where the box solve did not converge). The columns start
            longest first, in no more processes than both solvers' options
            and the box solver's memory plan allow, and ``H``'s factorization
            and principal blocks are the box solver's. The box steps within
            columns are reported to ``progress`` as :meth:`BoxQP.solve`
            reports them. Its active bounds are most of the final ones and
            its steps are cheaper; a column whose box answer keeps its other
            constraints is certified before any step.

        Returns
        -------
        QPResult
            ``x`` feasible to ``options.tol``; ``iterations`` each column's
            steps (0 where its warm start was certified before any step; the
            box solve's are not counted, its factorizations are);
            ``kkt_residual`` the scale-free
            residual of each column, ``duality_gap`` its certified gap
            (:meth:`_gap`; the reference's where its answer stands);
            ``status`` SOLVED when every column is optimal, INFEASIBLE when a
            column's constraints cannot hold, else the worst column's (CYCLED
            where it cycled in the careful rule too, MAX_ITERATIONS at the
            cap, NUMERICAL_ERROR where a fixed point misses a general row),
            where no fallback was asked for or the fallback failed.

        Raises
        ------
        InputError
            Constraint sets of the wrong size or count; a ``box`` solver on
            another matrix.
        ResourceError
            Where ``box``'s memory plan does not fit even one process.
        """
        t0 = time.perf_counter()
        F2 = np.asarray(F, dtype=float).reshape(self.n, -1)
        m = F2.shape[1]
        cons = [constraints] * m if isinstance(constraints, LinearConstraints) else list(constraints)
        if len(cons) != m:
            raise InputError(f"need one constraint set per column ({m}), got {len(cons)}")
        for c in cons:
            if c.n != self.n:
                raise InputError(f"constraints are for {c.n} unknowns, the problem has {self.n}")
        X = np.empty_like(F2)
        iters = np.zeros(m, np.int64)
        kkt = np.full(m, np.inf)
        gaps = np.full(m, np.inf)
        fell = np.zeros(m, bool)
        ok = np.zeros(m, bool)
        infeasible = np.zeros(m, bool)
        statuses = [QPStatus.SOLVED] * m
        X0 = None if x0 is None else np.asarray(x0, float).reshape(self.n, m)
        offsets = np.broadcast_to(np.asarray(offset, dtype=float), (m,))
        workers = column_workers(self.options.workers, m, self.H.nnz * m)
        order = range(m)
        if box is not None:
            self._share_factor(box)
            box_workers, note = box.plan_workers(m)
            workers = min(workers, box_workers)
            if progress is not None:  # one message: a reporter may show one a second and drop the rest
                progress(0, m, factoring_message(self.n, note))
            B0 = box.unconstrained(F2) if X0 is None else X0  # the box solves' starts (H is factored already)
            order = longest_first(B0)
        nfac = int(self._H_factor is None)
        nfac -= self._full_factor() is False  # made before the workers fork: they share it
        violation = 0.0
        probe = should_probe(self.options.workers, workers, self._H_factor.flops if self._H_factor else None, m)

        # With a box solver, its steps within each column are reported as the box solver's own are (the
        # forked workers' through shared memory, read between results); the constrained steps are not.
        done = 0

        def report():
            message = steps.message()
            if message and progress is not None:
                progress(done, m, f"columns solved: {message} (bounds alone)")
        steps = None if box is None else ColumnSteps(m, shared=workers > 1, report=report, every=STEP_REPORT_SECONDS)

        def task(j):
            start = None if X0 is None else X0[:, j]
            if box is None:
                return 0, 0, self._column(F2[:, j], cons[j], start, float(offsets[j]))
            first = box.solve_column(F2[:, j], cons[j].lo, cons[j].hi, B0[:, j], offsets[j],
                                     on_step=lambda it, free: steps.record(j, it, free))
            steps.record(j, 0, 0)  # its constrained steps are not reported
            col = self._column(F2[:, j], cons[j], first.x if first.converged else start, float(offsets[j]))
            return first.iterations, first.factorizations, col
        if box is not None and progress is not None:
            progress(0, m, starting_message(workers, probe))
        tick = report if box is not None else None
        for j, (box_steps, box_factors, col) in map_columns(task, order, workers, tick=tick, every=STEP_REPORT_SECONDS,
                                                            probe=probe):
            if steps is not None:
                steps.finished[j] = True
            nfac += box_factors
            violation = max(violation, cons[j].violation(col.x))
            X[:, j] = np.clip(col.x, cons[j].lo, cons[j].hi) + 0.0
            iters[j], kkt[j], fell[j], ok[j], infeasible[j] = (col.iterations, col.kkt, col.fell_back,
                                                              col.converged, col.infeasible)
            gaps[j], statuses[j] = col.gap, (QPStatus.SOLVED if col.converged else col.status)
            nfac += col.factorizations
            done += 1
            if progress is not None:
                if box is None:
                    summary = f"{col.iterations} iterations"
                else:
                    summary = f"{box_steps} steps with its bounds alone, " + (
                        "certified as they are" if col.iterations == 0 else f"then {col.iterations} constrained steps")
                progress(done, m, f"column {j + 1}/{m}: {summary}")
        if infeasible.any():
            status = QPStatus.INFEASIBLE
            message = f"columns {np.flatnonzero(infeasible).tolist()}: the constraints cannot all hold"
        elif ok.all():
            status, message = QPStatus.SOLVED, "all columns met the optimality test (gap or KKT point)"
        else:
            status = QPStatus.worst(statuses)
            message = "; ".join(f"columns {[j for j in range(m) if statuses[j] is s]} did not converge ({s.value})"
                                for s in QPStatus if s is not QPStatus.SOLVED and s in statuses)
        objective = quadratic_objective(self.H, F2, X)
        return QPResult(x=X, status=status, message=message, solver="pdas-constrained", iterations=iters,
                        factorizations=nfac, objective=objective, max_violation=violation,
                        kkt_residual=kkt, seconds=time.perf_counter() - t0, fallbacks=fell, duality_gap=gaps,
                        cg_iterations=np.zeros(m, np.int64), total_iterations=int(iters.sum()),
                        total_cg_iterations=0, total_duality_gap=total_gap(gaps, objective + offsets))


def solve_constrained_qp(H: sp.spmatrix, F: np.ndarray, constraints, x0: np.ndarray | None = None,
                         options: ConstrainedQPOptions | None = None, progress: Progress | None = None,
                         offset: np.ndarray | float = 0.0) -> QPResult:
    """One-shot :meth:`ConstrainedQP.solve`; see :class:`ConstrainedQP`."""
    return ConstrainedQP(H, options).solve(F, constraints, x0=x0, progress=progress, offset=offset)


__all__ = ["ConstrainedQP", "ConstrainedQPOptions", "LinearConstraints", "SolverError", "solve_constrained_qp"]
