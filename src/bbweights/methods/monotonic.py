"""Weights with controlled extrema (Jacobson, Weinkauf, Sorkine 2012).

Bounded k-harmonic weights may have spurious local extrema. Following the
paper, each handle's weight copies the monotonicity of a harmonic
*representative* ``u_j``: for every vertex ``v`` that is not on a handle we
take its steepest way up in ``u_j`` (the neighbour ``a`` maximising
``(u_a - u_v) / |x_a - x_v|``) and its steepest way down, and require
``w_a >= w_v`` and ``w_v >= w_down``. Since ``u_j`` itself has no interior
extrema, following the ways up from any vertex ends on a handle, so every
vertex keeps a neighbour at least as high and one at least as low: the
weights have no strict local extremum away from the handles.

The representative is harmonic for the cotangent Laplacian with its negative
weights (obtuse angles, non-Delaunay edges) set to zero. That Laplacian is an
M-matrix, so the discrete maximum principle holds exactly; the plain
cotangent Laplacian can itself produce extrema on poor meshes.

The constraints are linear once ``u`` is known: bounds, ``w_a >= w_v`` order
constraints, and (next to handles) tighter bounds. Our active-set solver
:class:`~bbweights.solvers.constrained_qp.ConstrainedQP` solves them exactly.
"""
from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from .._arrays import runs, unique_rows
from ..errors import ConvergenceError, InfeasibleError, InputError
from ..fem import cotangent_laplacian
from ..geometry import mesh_edges, neighbor_range
from ..solvers.constrained_qp import ConstrainedQPOptions
from ..solvers.factorization import factorize
from ..solvers.reference import ReferenceOptions
from ..solvers.result import QPStatus, stack_columns
from .bbw import coarse_start_weights
from .constraints import (WeightConstraints, bool_option, box_options, check_fixed_rows_sum_to_one, check_options,
                          checked_bool, column_constraints, normalize_option, solve_columns, solve_coupled,
                          verify_weights)
from .problem import WeightProblem
from .registry import Method, MethodInput, Progress, register
from .result import WeightsResult, normalized_rows

SOLVERS = ("pdas", "clarabel", "osqp")


def harmonic_representative(V: np.ndarray, T: np.ndarray, b: np.ndarray, bc: np.ndarray) -> np.ndarray:
    """(n, m) harmonic functions with values ``bc`` at ``b``, for the non-negative cotangent weights.

    Parameters
    ----------
    V : (n, d) float
    T : (t, d+1) int
    b : (k,) int
        Handle vertices.
    bc : (k, m) float
        Their values.

    Returns
    -------
    (n, m) float
        Each interior value a convex combination of its neighbours' values,
        so no interior extremum (discrete maximum principle).

    Examples
    --------
    >>> V = np.array([[0., 0], [1, 0], [2, 0], [0, 1], [1, 1], [2, 1]])
    >>> T = np.array([[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]])
    >>> u = harmonic_representative(V, T, [0, 3, 2, 5], [[1.], [1.], [0.], [0.]])
    >>> np.round(u[[1, 4], 0], 6).tolist()
    [0.5, 0.5]
    """
    L = sp.csr_matrix(cotangent_laplacian(V, T))
    off = L - sp.diags(L.diagonal())
    off.data = np.maximum(off.data, 0.0)
    off.eliminate_zeros()
    K = (sp.diags(np.asarray(off.sum(axis=1)).ravel()) - off).tocsr()  # -L with clamped weights
    n = K.shape[0]
    b = np.asarray(b, np.int64)
    bc = np.asarray(bc, float).reshape(len(b), -1)
    mask = np.ones(n, bool)
    mask[b] = False
    free = np.flatnonzero(mask)
    U = np.empty((n, bc.shape[1]))
    U[b] = bc
    Kf = K[free]
    U[free] = factorize(Kf[:, free]).solve(-(Kf[:, b] @ bc))
    return U


def monotonicity_pairs(V: np.ndarray, T: np.ndarray, u: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(p, 2) vertex pairs ``(a, c)`` meaning ``w_a >= w_c``: each vertex's steepest way up and down in ``u``.

    Parameters
    ----------
    V : (n, d) float
    T : (t, d+1) int
    u : (n,) float
        The representative of one handle.
    b : (k,) int
        Handle vertices (no constraint starts at them).

    Returns
    -------
    (p, 2) int
        Unique pairs; a vertex whose neighbours all tie with it gets none.
    """
    return steepest_pairs(V, mesh_edges(T), np.asarray(u, dtype=float)[:, None], b)[0]


# Handles whose steepest pairs steepest_pairs finds at once: its work arrays hold (2 edges, this many).
PAIR_COLUMNS = 8


def steepest_pairs(V: np.ndarray, E: np.ndarray, U: np.ndarray, b: np.ndarray) -> list[np.ndarray]:
    """:func:`monotonicity_pairs` for every column of ``U (n, m)`` on the mesh edges ``E (e, 2)``.

    Each vertex off ``b`` pairs with its neighbour of steepest ascent (if the
    slope is positive) and of steepest descent (if negative), the slope being
    the difference of ``U`` over the edge's length. Ties go to the edge met
    last (ascent) or first (descent) in ``E``'s order. Returns ``m`` arrays of
    unique ``(p_j, 2)`` pairs.
    """
    E = np.asarray(E, dtype=np.int64)
    src = np.concatenate([E[:, 0], E[:, 1]])
    dst = np.concatenate([E[:, 1], E[:, 0]])
    keep = np.ones(len(V), bool)
    keep[np.asarray(b, np.int64)] = False
    on = keep[src]
    order = np.argsort(src[on], kind="stable")  # the edges of each vertex together, in E's order
    src, dst = src[on][order], dst[on][order]
    if not len(src):
        return [np.zeros((0, 2), np.int64) for _ in range(U.shape[1])]
    length = np.linalg.norm(V[dst] - V[src], axis=1)
    starts, segment = runs(src)
    at = np.arange(len(src))[:, None]
    out = []
    for j0 in range(0, U.shape[1], PAIR_COLUMNS):
        slope = (U[dst, j0:j0 + PAIR_COLUMNS] - U[src, j0:j0 + PAIR_COLUMNS]) / length[:, None]
        top = np.maximum.reduceat(slope, starts, axis=0)
        low = np.minimum.reduceat(slope, starts, axis=0)
        up_at = np.maximum.reduceat(np.where(slope == top[segment], at, -1), starts, axis=0)
        down_at = np.minimum.reduceat(np.where(slope == low[segment], at, len(src)), starts, axis=0)
        for k in range(slope.shape[1]):
            u, d = up_at[top[:, k] > 0, k], down_at[low[:, k] < 0, k]
            out.append(unique_rows(np.concatenate([np.stack([dst[u], src[u]], 1), np.stack([src[d], dst[d]], 1)])))
    return out


def _column_pieces(P: WeightProblem, pairs: np.ndarray, j: int):
    """Column ``j``'s bounds ``(lo, hi)`` and order constraints on the problem's unknowns.

    A pair with a handle vertex at one end becomes a bound on the other end.
    """
    n = P.n
    pos = np.full(n, -1, np.int64)
    pos[P.free] = np.arange(len(P.free))
    value = np.full(n, np.nan)
    value[P.b] = P.bc[:, j]
    lo = np.zeros(len(P.free))
    hi = np.ones(len(P.free))
    a, c = pairs[:, 0], pairs[:, 1]
    fa, fc = pos[a] >= 0, pos[c] >= 0
    both = fa & fc
    # A handle above a free vertex caps it; a handle below it lifts it.
    np.minimum.at(hi, pos[c[~fa & fc]], value[a[~fa & fc]])
    np.maximum.at(lo, pos[a[fa & ~fc]], value[c[fa & ~fc]])
    if np.any(lo > hi):
        i = int(P.free[np.flatnonzero(lo > hi)[0]])
        raise InfeasibleError(f"monotonicity: handle {j}'s values around vertex {i} leave it no admissible weight "
                              "(a fixed value above it is lower than one below it)")
    return lo, hi, np.stack([pos[a[both]], pos[c[both]]], 1)


def repair_extrema(W: np.ndarray, T: np.ndarray, b: np.ndarray, lo: np.ndarray | float = 0.0,
                   hi: np.ndarray | float = 1.0, tol: float = 1e-9, max_rounds: int = 50, *,
                   edges: np.ndarray | None = None) -> tuple[np.ndarray, dict]:
    """Move weight between columns at a vertex until no column has a spurious extremum.

    Dividing monotone columns by their row sums can leave a vertex slightly
    above (or below) all its neighbours in one column. Such an entry is set
    to its highest (lowest) neighbour's value, and the difference goes to the
    column at the same vertex with the most room: one whose value can rise
    (fall) by that much and stay at most its own highest (at least its lowest)
    neighbour's value and within its bounds. Row sums are kept exactly,
    handle rows are not touched, and the rounds repeat until no spurious
    extremum is left or none can be moved.

    Parameters
    ----------
    W : (n, m) float
        Normalized weights.
    T : (t, d+1) int
        Triangles or tetrahedra.
    b : (k,) int
        Handle vertices (never changed).
    lo, hi : float or (n, m) float
        Bounds every entry must keep.
    tol : float
        The margin of :func:`bbweights.analysis.spurious_extrema`.
    max_rounds : int
    edges : (e, 2) int or None
        The mesh's edges, :func:`~bbweights.geometry.mesh_edges` of ``T``,
        where the caller has them already; None makes them from ``T``.

    Returns
    -------
    W : (n, m) float
        The repaired weights (a copy).
    info : dict
        ``moved`` (excesses moved), ``largest_move`` (the largest change of
        any entry), ``left`` (spurious extrema that could not be repaired).

    Examples
    --------
    >>> T = np.array([[0, 1, 2], [1, 3, 2]])
    >>> W = np.array([[1.0, 0.0], [0.3, 0.7], [0.5, 0.5], [0.4, 0.6]])  # vertex 1: a minimum of column 0
    >>> R, info = repair_extrema(W, T, b=[0, 3])
    >>> R[1].round(12).tolist(), info["left"]
    ([0.4, 0.6], 0)
    """
    W0 = np.asarray(W, dtype=float)
    W = W0.copy()
    n = len(W)
    LO = np.broadcast_to(np.asarray(lo, dtype=float), W.shape)
    HI = np.broadcast_to(np.asarray(hi, dtype=float), W.shape)
    E = mesh_edges(T) if edges is None else np.asarray(edges, dtype=np.int64)
    movable = np.ones(n, bool)
    movable[np.asarray(b, dtype=np.int64)] = False
    moved, left = 0, 0
    check = np.ones(n, bool)  # the vertices whose status can have changed since the last round
    for _ in range(max_rounds):
        nlo, nhi = neighbor_range(E if check.all() else E[check[E[:, 0]] | check[E[:, 1]]], W)
        ok = np.isfinite(nhi) & (movable & check)[:, None]
        over, under = ok & (W > nhi + tol), ok & (W < nlo - tol)
        bad = over | under
        left = int(bad.sum())
        if not left:
            break
        excess = np.where(over, W - nhi, 0.0) - np.where(under, nlo - W, 0.0)  # > 0: take away, < 0: add
        rows = np.flatnonzero(bad.any(axis=1))
        at = np.arange(len(rows))
        j = np.argmax(np.abs(excess[rows]), axis=1)  # one entry per vertex and round
        d = excess[rows, j]
        Wr = W[rows]
        room = np.where(d[:, None] > 0, np.minimum(nhi[rows], HI[rows]) - Wr, Wr - np.maximum(nlo[rows], LO[rows]))
        room[at, j] = -np.inf
        k = np.argmax(room, axis=1)
        can = room[at, k] >= np.abs(d)
        if not can.any():
            break
        W[rows[can], j[can]] -= d[can]
        W[rows[can], k[can]] += d[can]
        # Next round: the vertices still bad, and those moved with their neighbours.
        changed = np.zeros(n, bool)
        changed[rows[can]] = True
        check = changed.copy()
        check[rows] = True
        check[E[changed[E[:, 0]], 1]] = True
        check[E[changed[E[:, 1]], 0]] = True
        moved += int(can.sum())
    return W, {"moved": moved, "largest_move": float(np.abs(W - W0).max(initial=0.0)), "left": left}


def monotonic_weights(V: np.ndarray, T: np.ndarray, b: np.ndarray, bc: np.ndarray, *, order: int = 2,
                      normalize: bool = True, solver: str = "pdas",
                      options: ConstrainedQPOptions | ReferenceOptions | None = None,
                      problem: WeightProblem | None = None, constraints: WeightConstraints | None = None,
                      coarse_start: bool = True, progress: Progress | None = None) -> WeightsResult:
    """Bounded k-harmonic weights with no spurious local extrema.

    Minimizes ``1/2 w_j' Q w_j`` (``Q`` of order ``order``) per handle subject to the handle values,
    ``0 <= w_j <= 1`` and the monotonicity constraints of
    :func:`monotonicity_pairs` on the representative
    :func:`harmonic_representative`; then divides the rows by their sums.

    The raw columns have no spurious extremum by construction. Dividing by
    the row sums can bring a few back (a column flat or nearly flat where the
    sums vary); :func:`repair_extrema` then moves each such excess to another
    column at the same vertex, keeping the row sums, so the normalized weights
    have none either unless ``info["repair"]["left"]`` says otherwise.

    User bounds and rows (``constraints``) hold in the weights returned.
    Normalizing per-handle solutions would break them, so with ``normalize``
    the columns are solved together instead, with rows summing to one and the
    monotonicity constraints on the normalized weights themselves
    (:func:`~bbweights.methods.constraints.solve_coupled`, by the generic
    backend, up to :data:`~bbweights.methods.constraints.COUPLED_MAX_UNKNOWNS`
    unknowns); no repair is needed then. ``normalize=False`` solves them per
    handle. Either way the weights are checked against every user constraint.

    Parameters
    ----------
    V : (n, d) float
        Mesh vertices.
    T : (t, d+1) int
        Triangles (d = 2) or tetrahedra (d = 3).
    b : (k,) int
        Vertices on handles.
    bc : (k, m) float
        Their weights, one column per handle.
    order : int
        Order of the energy (2 biharmonic or 3 triharmonic).
    normalize : bool
        Divide the rows by their sums (the raw columns are in ``raw``); with
        user bounds or rows, solve the coupled problem instead. False: the
        per-handle solutions, in which the user's constraints hold.
    solver : {"pdas", "clarabel", "osqp"}
        ``"pdas"`` is our active-set solver; the others generic references
        (the coupled problem with user constraints: Clarabel for ``"pdas"``).
    options : ConstrainedQPOptions, ReferenceOptions or None
        Options of the solver the inputs choose, of its class (InputError
        otherwise): :class:`~bbweights.solvers.constrained_qp.ConstrainedQPOptions`
        per handle with ``solver="pdas"``;
        :class:`~bbweights.solvers.reference.ReferenceOptions` with the generic
        backends and for the coupled solve with user constraints. None: the defaults.
    problem : WeightProblem or None
        The problem already assembled for these inputs.
    constraints : WeightConstraints or None
        User bounds and linear rows on top (fixed rows belong in ``b``/``bc``
        as well), on the weights returned.
    coarse_start : bool
        With ``solver="pdas"`` per handle, start the bounds-alone solve that
        starts the constrained one from a coarser triangulation's bounded
        biharmonic weights where :func:`~bbweights.methods.bbw.bounded_biharmonic_weights`
        would (:func:`~bbweights.methods.bbw.coarse_start_weights`: triangle
        meshes large enough); the answer meets the same test. False: from
        the unconstrained solution.
    progress : callable(done, total, message) or None

    Returns
    -------
    WeightsResult
        ``raw`` in [0, 1] with no spurious extremum; ``info["constraints"]``
        the number of monotonicity constraints per handle, ``info["repair"]``
        what :func:`repair_extrema` moved after normalizing (nothing for a
        coupled solve, whose ``raw`` is ``weights``; ``left`` still counts),
        ``info["partition_of_unity"]`` whether it was one.

    Raises
    ------
    ConvergenceError, InfeasibleError
    SolverError
        The weights found miss a user constraint (or a row sum) by more than
        :data:`~bbweights.methods.constraints.CHECK_TOL`.
    InputError
        User constraints with a normalized problem larger than
        :data:`~bbweights.methods.constraints.COUPLED_MAX_UNKNOWNS`;
        ``coarse_start`` not a bool.

    Examples
    --------
    >>> V = np.array([[0., 0], [1, 0], [2, 0], [0, 1], [1, 1], [2, 1]])
    >>> T = np.array([[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]])
    >>> r = monotonic_weights(V, T, [0, 2], [[1, 0], [0, 1]])
    >>> bool(r.raw.min() >= 0), np.allclose(r.weights.sum(axis=1), 1)
    (True, True)
    """
    t0 = time.perf_counter()
    if solver not in SOLVERS:
        raise InputError(f"solver must be one of {SOLVERS}, got {solver!r}")
    coarse_start = checked_bool(coarse_start, "coarse_start")
    P = problem or WeightProblem.build(V, T, b, bc, order=order)
    coupled = normalize and constraints is not None and bool(constraints.bounds or constraints.has_rows)
    if normalize:
        check_fixed_rows_sum_to_one(constraints)
    U = harmonic_representative(V, T, P.b, P.bc)
    E = mesh_edges(T)
    pieces = [_column_pieces(P, pairs, j) for j, pairs in enumerate(steepest_pairs(V, E, U, P.b))]
    counts = [len(p[2]) for p in pieces]
    cons = column_constraints(P, constraints, lo=np.stack([p[0] for p in pieces], 1),
                              hi=np.stack([p[1] for p in pieces], 1), order=[p[2] for p in pieces])
    if coupled:
        res = solve_coupled(P, cons, constraints, dim=np.shape(T)[1] - 1,
                            backend="clarabel" if solver == "pdas" else solver, progress=progress,
                            options=check_options(options, ReferenceOptions,
                                                  "the coupled solve with user constraints (by a generic backend)"))
    elif solver == "pdas":
        # Started from the bounded biharmonic solution with the same bounds (box_start), itself from a coarser
        # mesh's weights where that pays.
        opts = check_options(options, ConstrainedQPOptions, "the per-handle solve")
        X0 = coarse_start_weights(V, T, P, box_options(opts), progress) if coarse_start else None
        res = solve_columns(P, cons, constraints, x0=X0, progress=progress, box_start=True, options=opts)
    else:
        res = _reference(P, cons, solver, progress,
                         check_options(options, ReferenceOptions, f"solver={solver!r}"))
        if res.status is QPStatus.INFEASIBLE:
            raise InfeasibleError(f"monotonic weights: {res.message}", result=res)
    if not res.success:
        raise ConvergenceError(f"monotonic weights did not converge: {res.message}", result=res)
    raw = P.assemble(res.x)
    repair = {"moved": 0, "largest_move": 0.0, "left": 0}
    W = raw
    if coupled:
        repair["left"] = _spurious_entries(W, E, P.b)
    elif normalize:
        W, repair = repair_extrema(normalized_rows(raw, res, error=InfeasibleError), T, P.b, edges=E)
    verify_weights(W, constraints, res, sums_to_one=normalize)
    return WeightsResult(weights=W, raw=raw, method="monotonic", energy=P.energy(raw),
                         seconds=time.perf_counter() - t0, solver=res,
                         info={"order": P.order, "constraints": counts, "repair": repair,
                               "representative": "harmonic (clamped cotangent)", "partition_of_unity": coupled})


def _spurious_entries(W: np.ndarray, E: np.ndarray, b: np.ndarray, tol: float = 1e-9) -> int:
    """How many entries of ``W (n, m)`` off the handles ``b`` lie above or below all their neighbours' by ``tol``.

    ``E`` are the mesh's edges (:func:`~bbweights.geometry.mesh_edges`).
    """
    nlo, nhi = neighbor_range(E, W)
    movable = np.ones(len(W), bool)
    movable[np.asarray(b, dtype=np.int64)] = False
    ok = np.isfinite(nhi) & movable[:, None]
    return int((ok & ((W > nhi + tol) | (W < nlo - tol))).sum())


def _reference(P: WeightProblem, cons, backend: str, progress: Progress | None, options: ReferenceOptions | None):
    """Each column with a generic backend, as one QPResult."""
    from ..solvers.reference import solve_qp

    kw = (options or ReferenceOptions()).solve_kw(tol=1e-9, max_iter=1000)
    results = []
    for j, c in enumerate(cons):
        A_eq, b_eq, A_in, b_in = c.reference_rows()
        results.append(solve_qp(P.H, P.F[:, j], lo=c.lo, hi=c.hi, A_eq=A_eq, b_eq=b_eq, A_ineq=A_in, b_ineq=b_in,
                                backend=backend, offset=P.fixed_energy[j], **kw))
        if progress is not None:
            progress(j + 1, len(cons), f"column {j + 1}/{len(cons)}")
    X = np.concatenate([r.x for r in results], axis=1)  # within the bounds already
    status = QPStatus.worst(r.status for r in results)
    return stack_columns(results, X, P.fixed_energy, f"{backend}: {status.value}",
                         max_violation=max(c.violation(X[:, j]) for j, c in enumerate(cons)))


def _run(inp: MethodInput) -> WeightsResult:
    order = inp.order or 2
    c = inp.conditions
    return monotonic_weights(inp.vertices, inp.elements, c.b, c.bc, order=order,
                             normalize=normalize_option(inp.options), solver=inp.solver, problem=inp.problem(order),
                             constraints=inp.constraints, coarse_start=bool_option(inp.options, "coarse_start", True),
                             progress=inp.progress)


register(Method("monotonic", _run, "weights with controlled extrema: bbw plus monotonicity, no spurious extrema "
                "(Jacobson et al. 2012)", orders=(2, 3), default_order=2, bounded=True, qp=True, normalizes=True,
                constraints=("fixed", "bounds", "equalities", "inequalities"), options=("normalize", "coarse_start")))
