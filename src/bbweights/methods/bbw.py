"""Bounded biharmonic weights (Jacobson, Baran, Popovic, Sorkine 2011)."""
from __future__ import annotations

import time

import numpy as np

from ..errors import ConvergenceError, InputError
from ..solvers.box_qp import BoxQP, BoxQPOptions, Progress
from ..solvers.constrained_qp import ConstrainedQPOptions
from ..solvers.reference import ReferenceOptions, solve_qp
from ..solvers.result import moved_point, quadratic_objective, stack_columns
from ..solvers.simplex_qp import SimplexQPOptions, solve_simplex_qp
from .constraints import (WeightConstraints, check_fixed_rows_sum_to_one, check_options, column_constraints,
                          bool_option, checked_bool, normalize_option, solve_columns, solve_coupled, verify_weights)
from .problem import WeightProblem, renamed_order
from .registry import Method, MethodInput, register
from .result import WeightsResult, normalized_rows

SOLVERS = ("pdas", "clarabel", "osqp")

#: Triangle meshes from this many vertices on start from a coarser mesh's weights (``coarse_start``).
COARSE_START_MIN_VERTICES = 2_000
#: ... where the coarse mesh keeps at most this share of the vertices (every boundary and handle vertex stays
#: in it: a mesh that is mostly those gains too little; docs/solver-design.md gives the measurements).
COARSE_START_MAX_SHARE = 1.0 / 3.0
#: The coarse mesh's triangles are at most this many times the mesh's mean triangle area (a quarter of the
#: edge length; docs/solver-design.md gives the measurements behind it).
COARSE_START_FACTOR = 16.0
#: Interpolated start values below this start at zero (on the bound).
COARSE_START_ZERO = 1e-6


def bounded_biharmonic_weights(V: np.ndarray, T: np.ndarray, b: np.ndarray, bc: np.ndarray, *, order: int = 2,
                               k: int | None = None, partition_of_unity: bool = False, normalize: bool = True,
                               warm_start: np.ndarray | None = None, solver: str = "pdas",
                               options: BoxQPOptions | SimplexQPOptions | ConstrainedQPOptions | ReferenceOptions
                               | None = None, problem: WeightProblem | None = None,
                               constraints: WeightConstraints | None = None, support: np.ndarray | None = None,
                               coarse_start: bool = True, progress: Progress | None = None) -> WeightsResult:
    """Bounded k-harmonic weights: ``min 1/2 w_j' Q w_j`` with handle values and ``0 <= w <= 1``.

    Without ``partition_of_unity`` each handle is solved on its own and the
    rows are divided by their sums afterwards (``normalize``). With it, one
    coupled problem is solved with ``sum_j w_j = 1`` as a constraint, so no
    normalization is needed (or applied).

    User bounds and rows (``constraints``) hold in the weights returned.
    Normalizing per-handle solutions would break them, so with ``normalize``
    or ``partition_of_unity`` they are solved in the coupled problem::

        minimize    sum_j 1/2 w_j' Q w_j
        subject to  w[b] = bc,  0 <= w <= 1,  sum_j w_j = 1,  the user's bounds and rows,

    by the generic backend (:func:`~bbweights.methods.constraints.solve_coupled`),
    up to :data:`~bbweights.methods.constraints.COUPLED_MAX_UNKNOWNS` unknowns;
    ``normalize=False`` solves them per handle instead. Either way the weights
    are checked against every user constraint before they are returned.

    Parameters
    ----------
    V : (n, d) float
        Mesh vertices.
    T : (t, d+1) int
        Triangles (d = 2) or tetrahedra (d = 3).
    b : (k,) int
        Vertices on handles.
    bc : (k, m) float
        Their weights, one column per handle (rows summing to one).
    order : int
        Order of the energy ``Q`` (2: biharmonic, 3: triharmonic;
        :func:`~bbweights.fem.k_harmonic_energy`).
    k : int or None
        Deprecated: the old name of ``order`` (a DeprecationWarning; it goes
        in the next release).
    partition_of_unity : bool
        Solve the coupled problem with ``sum_j w_j = 1`` as a constraint.
    normalize : bool
        Divide the per-handle solutions' rows by their sums (ignored with
        ``partition_of_unity``, whose rows already sum to one). With user
        bounds or rows, solve the coupled problem above instead; False: the
        per-handle solutions, in which the user's constraints hold.
    warm_start : (n, m) float or None
        Previous weights on the same mesh, e.g. from an edited rig; the active
        sets start from its zero and one entries (OSQP: its starting point).
        None starts from the unconstrained solution. Clarabel, and with it the
        coupled solve with user constraints, takes none (InputError).
    solver : {"pdas", "clarabel", "osqp"}
        ``"pdas"`` is our active-set solver; the others are generic reference
        backends (slow, for checking).
    options : BoxQPOptions, SimplexQPOptions, ConstrainedQPOptions, ReferenceOptions or None
        Options of the solver the inputs choose, of its class (InputError
        otherwise, naming the class that applies): per handle
        :class:`~bbweights.solvers.box_qp.BoxQPOptions` (with user rows
        :class:`~bbweights.solvers.constrained_qp.ConstrainedQPOptions`,
        whose ``workers`` and ``linear_solver`` the box solve that starts it
        takes too); with ``partition_of_unity``
        :class:`~bbweights.solvers.simplex_qp.SimplexQPOptions`; with
        ``solver="clarabel"`` or ``"osqp"``, and for the coupled solve with
        user constraints, :class:`~bbweights.solvers.reference.ReferenceOptions`.
        None: the defaults.
    problem : WeightProblem or None
        A problem already assembled for these inputs.
    constraints : WeightConstraints or None
        User bounds and linear rows on top of ``0 <= w <= 1`` (fixed rows
        belong in ``b``/``bc`` as well: see :meth:`WeightConstraints.merge_fixed`),
        on the weights returned. Per handle (``normalize=False``), bounds
        alone keep the box solver and rows use
        :class:`~bbweights.solvers.constrained_qp.ConstrainedQP`; normalized,
        the coupled problem above.
    support : (n, m) bool or None
        With ``partition_of_unity``: the entries that may be non-zero (the
        others are held at zero, e.g. at most a few influences per vertex:
        see :func:`~bbweights.methods.influences.limit_influences`); rows of
        ``b`` must allow their ``bc`` values' non-zeros. None: all.
    coarse_start : bool
        On triangle meshes of at least :data:`COARSE_START_MIN_VERTICES`
        vertices (whose coarse mesh keeps at most :data:`COARSE_START_MAX_SHARE`
        of them) solved by ``"pdas"`` (per handle, or coupled by
        ``partition_of_unity`` without a ``support``) without a ``warm_start``,
        start from the weights of a coarser triangulation of the same shape
        (:func:`~bbweights.domain.coarsen.coarse_triangulation`, triangles
        :data:`COARSE_START_FACTOR` times as large, solved the same way and
        interpolated): a weight's support grows by about two rings of
        vertices per active-set step, and such a start is most of the way
        there. The answer is the same (it meets the same test); False starts
        from the unconstrained solution.
    progress : callable(done, total, message) or None
        Called as the handles are solved (the coupled solve with user
        constraints: before and after it).

    Returns
    -------
    WeightsResult
        ``raw`` holds the per-handle solutions, exactly within [0, 1];
        ``weights`` the normalized ones; ``solver`` the QP result. For a
        coupled problem (``info["partition_of_unity"]``) both are its solution.

    Raises
    ------
    ConvergenceError
        When a handle's solve does not meet the KKT test (the exception's
        ``result`` holds the solver result); no weights are returned then.
    InfeasibleError
        The user's constraints cannot hold (together with rows summing to one
        where the weights are normalized); the message starts with the family.
    SolverError
        The weights found miss a user constraint (or a row sum) by more than
        :data:`~bbweights.methods.constraints.CHECK_TOL`; none are returned.
    InputError
        For an unknown solver or a warm start of the wrong shape; options of
        a class the chosen solve does not use, or a warm start it cannot use;
        user constraints with a normalized problem larger than
        :data:`~bbweights.methods.constraints.COUPLED_MAX_UNKNOWNS`;
        ``coarse_start`` not a bool.

    Examples
    --------
    >>> V = np.array([[0., 0], [1, 0], [2, 0], [0, 1], [1, 1], [2, 1]])
    >>> T = np.array([[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]])
    >>> r = bounded_biharmonic_weights(V, T, [0, 2], [[1, 0], [0, 1]])
    >>> bool(r.raw.min() >= 0 and r.raw.max() <= 1), np.allclose(r.weights.sum(axis=1), 1)
    (True, True)
    """
    t0 = time.perf_counter()
    if solver not in SOLVERS:
        raise InputError(f"solver must be one of {SOLVERS}, got {solver!r}")
    coarse_start = checked_bool(coarse_start, "coarse_start")
    order = renamed_order(order, k, "bounded_biharmonic_weights", default=2)
    P = problem or WeightProblem.build(V, T, b, bc, order=order)
    X0 = None
    if warm_start is not None:
        W0 = np.asarray(warm_start, dtype=float)
        if W0.shape != (P.n, P.m):
            raise InputError(f"warm_start must have shape {(P.n, P.m)}, got {W0.shape}")
        X0 = W0[P.free]
    extra = constraints is not None and bool(constraints.bounds or constraints.has_rows)
    sums_to_one = partition_of_unity or normalize
    coupled = extra and sums_to_one  # normalizing per-handle solutions would break the user's bounds and rows
    if sums_to_one:
        check_fixed_rows_sum_to_one(constraints)
    if extra and solver != "pdas":
        raise InputError("user bounds and rows are solved by solver='pdas' only")
    free_support = None
    if support is not None:
        if not partition_of_unity or solver != "pdas" or extra:
            raise InputError("support applies to the coupled partition-of-unity problem solved by solver='pdas' "
                             "without user bounds or rows")
        support = np.asarray(support, dtype=bool)
        if support.shape != (P.n, P.m):
            raise InputError(f"support must have shape {(P.n, P.m)}, got {support.shape}")
        if np.any((P.bc != 0) & ~support[P.b]):
            raise InputError("support leaves out a non-zero boundary condition of a handle vertex")
        free_support = support[P.free]
    if X0 is not None and (coupled or solver == "clarabel"):
        raise InputError("warm_start: " + ("the coupled solve with user constraints (by Clarabel" if coupled else
                                           "solver='clarabel' (") + ", an interior-point method) takes none; leave "
                         "it out" + ("" if coupled else ", or use solver='pdas' or 'osqp'"))
    if coupled:
        opts = check_options(options, ReferenceOptions, "the coupled solve with user constraints (by Clarabel)")
        res = solve_coupled(P, column_constraints(P, constraints), constraints,
                            dim=3 if T is None else np.shape(T)[1] - 1, progress=progress, options=opts)
    elif extra and constraints.has_rows:
        opts = check_options(options, ConstrainedQPOptions, "the per-handle solve with user rows")
        # The box solution's active sets are most of the final ones: a warm start for the rows.
        res = solve_columns(P, column_constraints(P, constraints), constraints, options=opts, x0=X0,
                            progress=progress, box_start=True)
    elif extra:
        opts = check_options(options, BoxQPOptions, "the per-handle solve with user bounds")
        cons = column_constraints(P, constraints)
        LO = np.stack([c.lo for c in cons], 1)
        HI = np.stack([c.hi for c in cons], 1)
        res = BoxQP(P.H, opts, laplacian=P.laplacian, order=P.fill_order(opts)).solve(
            P.F, lo=LO, hi=HI, x0=X0, offset=P.fixed_energy, progress=progress)
    elif partition_of_unity and solver == "pdas":
        opts = check_options(options, SimplexQPOptions, "the coupled partition-of-unity solve")
        if X0 is None and coarse_start and free_support is None:
            X0 = coarse_start_weights(V, T, P, opts, progress, partition_of_unity=True)
        res = solve_simplex_qp(P.H, P.F, x0=X0, options=opts, offset=P.fixed_energy, support=free_support,
                               progress=progress, order=P.fill_order(opts))
    elif partition_of_unity:
        res = _coupled_reference(P, solver, check_options(options, ReferenceOptions, f"solver={solver!r}"), X0)
    elif solver == "pdas":
        opts = check_options(options, BoxQPOptions, "the per-handle solve")
        if X0 is None and coarse_start:
            X0 = coarse_start_weights(V, T, P, opts, progress)
        res = BoxQP(P.H, opts, laplacian=P.laplacian, order=P.fill_order(opts)).solve(
            P.F, lo=0.0, hi=1.0, x0=X0, offset=P.fixed_energy, progress=progress)
    else:
        res = _per_column_reference(P, solver, progress, check_options(options, ReferenceOptions,
                                                                       f"solver={solver!r}"), X0)
    if not res.success:
        raise ConvergenceError(f"bounded biharmonic weights did not converge: {res.message}", result=res)
    raw = P.assemble(res.x)
    W = raw if partition_of_unity or coupled or not normalize else normalized_rows(raw, res)
    verify_weights(W, constraints, res, sums_to_one=sums_to_one)
    return WeightsResult(weights=W, raw=raw, method="bbw", energy=P.energy(raw),
                         seconds=time.perf_counter() - t0, solver=res,
                         info={"partition_of_unity": partition_of_unity or coupled, "order": P.order})


def _per_column_reference(P: WeightProblem, solver: str, progress: Progress | None,
                          options: ReferenceOptions | None, X0: np.ndarray | None):
    """Each column with a generic backend; one QPResult for all."""
    kw = (options or ReferenceOptions()).solve_kw()
    cols = []
    for j in range(P.m):
        cols.append(solve_qp(P.H, P.F[:, j], lo=0.0, hi=1.0, backend=solver, x0=None if X0 is None else X0[:, j],
                             offset=P.fixed_energy[j], **kw))
        if progress is not None:
            progress(j + 1, P.m, f"column {j + 1}/{P.m}")
    ok = all(c.success for c in cols)
    return stack_columns(cols, np.hstack([c.x for c in cols]), P.fixed_energy,
                         f"{solver}: " + ("solved" if ok else "some columns failed"))


def coarse_start_weights(V: np.ndarray, T: np.ndarray, P: WeightProblem,
                         options: BoxQPOptions | SimplexQPOptions | None = None, progress: Progress | None = None,
                         partition_of_unity: bool = False) -> np.ndarray | None:
    """``(len(P.free), m)`` start from the raw weights of a coarser triangulation, or None where none applies.

    The coarse mesh is solved as the fine one is: per handle (with the box
    solver's ``options``), or with ``partition_of_unity`` coupled. It starts
    :func:`bounded_biharmonic_weights` (``coarse_start``) and the box phase of
    :func:`~bbweights.methods.monotonic.monotonic_weights`.

    None for tetrahedra, triangle surfaces in 3-D, meshes below
    :data:`COARSE_START_MIN_VERTICES`, a coarse mesh with more than
    :data:`COARSE_START_MAX_SHARE` of the vertices, or one that could not be
    made or solved (the solve then starts from the unconstrained solution).
    """
    from ..domain.coarsen import coarse_triangulation
    from ..errors import BBWError

    if T is None or np.shape(T)[1] != 3 or P.n < COARSE_START_MIN_VERTICES:
        return None
    try:  # a MeshError for a triangle surface in 3-D (not planar)
        coarse = coarse_triangulation(V, T, P.b, COARSE_START_FACTOR)
    except BBWError:
        return None
    if len(coarse.vertices) > COARSE_START_MAX_SHARE * P.n:
        return None
    say = None if progress is None else (lambda done, total, message: progress(
        0, total, f"coarse start on {len(coarse.vertices):,} vertices: {message}"))
    try:
        r = bounded_biharmonic_weights(coarse.vertices, coarse.triangles, coarse.kept, P.bc, order=P.order,
                                       normalize=False, partition_of_unity=partition_of_unity, options=options,
                                       progress=say)
    except BBWError:
        return None
    W0 = coarse.interpolation(np.asarray(V, dtype=float)[:, :2]) @ r.raw
    W0[W0 < COARSE_START_ZERO] = 0.0  # the interpolation's tails start on the bound
    return W0[P.free]


def _coupled_reference(P: WeightProblem, solver: str, options: ReferenceOptions | None, X0: np.ndarray | None):
    """The coupled partition-of-unity problem as one generic QP over all columns."""
    import scipy.sparse as sp

    n, m = P.F.shape
    big = sp.block_diag([P.H] * m, format="csc")
    A_eq = sp.hstack([sp.identity(n)] * m, format="csc")
    r = solve_qp(big, P.F.T.ravel(), lo=0.0, hi=1.0, A_eq=A_eq, b_eq=np.ones(n), backend=solver, x0=X0,
                 offset=P.fixed_energy, columns=m, **(options or ReferenceOptions()).solve_kw())
    X = r.x / r.x.sum(axis=1, keepdims=True)  # within [0, 1] already
    return moved_point(r, X, quadratic_objective(P.H, P.F, X), P.fixed_energy)


def _run(inp: MethodInput) -> WeightsResult:
    order = inp.order or 2
    c = inp.conditions
    return bounded_biharmonic_weights(inp.vertices, inp.elements, c.b, c.bc, order=order,
                                      partition_of_unity=inp.partition_of_unity,
                                      normalize=normalize_option(inp.options), solver=inp.solver,
                                      problem=inp.problem(order), constraints=inp.constraints,
                                      coarse_start=bool_option(inp.options, "coarse_start", True),
                                      progress=inp.progress)


register(Method("bbw", _run, "bounded biharmonic weights: smooth, in [0, 1], local (Jacobson et al. 2011)",
                orders=(2, 3), default_order=2, partition_of_unity=True, bounded=True, qp=True, normalizes=True,
                constraints=("fixed", "bounds", "equalities", "inequalities"), options=("normalize", "coarse_start")))
