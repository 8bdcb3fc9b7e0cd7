"""At most N influences per vertex, as part of the optimization: the best weights with a chosen support.

Game engines take 4 or 8 weights per vertex. Keeping each vertex's largest
weights and renormalizing (truncation) drops the rest and breaks the
energy's optimality. Instead, with ``W`` the weights of a rig on a domain and
``R`` the rows that carry the domain's weights to the mesh's vertices
(:meth:`~bbweights.domain.Domain.on_input`):

1. each mesh vertex ``i`` keeps the columns ``S_i`` of its ``N`` largest weights
   in ``R W``;
2. a domain vertex ``k`` may be non-zero only in the columns every mesh
   vertex it serves keeps: ``A_k = ∩ {S_i : R_ik > 0}``, so that
   ``(R W')_i`` is zero outside ``S_i`` exactly; a domain vertex that serves
   none (inside the volume) keeps the columns its weights before the limit
   use (all columns where those are not given); handle vertices also keep
   their boundary values' columns, and a domain vertex left with no column
   (its mesh vertices disagree) keeps its own ``N`` largest;
3. the coupled partition-of-unity problem (:func:`~bbweights.solvers.simplex_qp.solve_simplex_qp`)
   is solved with every entry outside ``A`` held at zero: ``W'`` is the
   minimum of the k-harmonic energy with rows summing to one, ``0 <= W' <= 1``
   and that support;
4. mesh rows that still have more than ``N`` non-zeros (where step 2 had to
   give way) are truncated, and counted.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from .problem import WeightProblem
from .result import WeightsResult


@dataclass(frozen=True)
class InfluenceLimit:
    """Weights with at most ``influences`` non-zeros per mesh vertex, and what the limit cost.

    Attributes
    ----------
    weights : (n, m) float
        Mesh-vertex weights, every rig column (zero columns included), at
        most ``influences`` non-zeros per row, rows summing to one.
    domain_weights : (N, s) float
        The re-solved weights on the domain, in the solved columns.
    influences : int
    energy : float
        Total k-harmonic energy of the re-solved domain weights.
    energy_unrestricted : float
        That of the weights before the limit (the method's own optimum).
    energy_truncated : float
        That of the weights before the limit truncated to the same support and renormalized.
    dropped_max, dropped_mean : float
        Largest and mean share of a mesh vertex's weight that truncating the
        unrestricted weights to their ``influences`` largest would drop.
    truncated_rows : int
        Mesh vertices still truncated after the re-solve (see the module docstring, step 4).
    method : str
        ``"re-solved"``, or ``"truncated"`` for weights no energy describes.
    result : WeightsResult or None
        The re-solve's result.
    seconds : float
    """

    weights: np.ndarray
    domain_weights: np.ndarray
    influences: int
    energy: float
    energy_unrestricted: float
    energy_truncated: float
    dropped_max: float
    dropped_mean: float
    truncated_rows: int
    method: str
    result: WeightsResult | None = None
    seconds: float = 0.0
    info: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        """The figures, for a JSON report."""
        e0 = self.energy_unrestricted
        rel = (lambda e: float(e / e0 - 1.0)) if e0 > 0 else (lambda e: float("nan"))
        return {"influences": self.influences, "method": self.method, "energy": self.energy,
                "energy_unrestricted": e0, "energy_truncated": self.energy_truncated,
                "energy_increase": rel(self.energy), "truncation_energy_increase": rel(self.energy_truncated),
                "truncation_would_drop_max": self.dropped_max, "truncation_would_drop_mean": self.dropped_mean,
                "rows_truncated_after": self.truncated_rows, "seconds": self.seconds}


def top_support(W: np.ndarray, n: int) -> np.ndarray:
    """(rows, m) bool: each row's ``n`` largest positive entries (the lower column first among equal ones).

    >>> top_support(np.array([[0.5, 0.2, 0.3], [1.0, 0.0, 0.0]]), 2).tolist()
    [[True, False, True], [True, False, False]]
    """
    W = np.asarray(W, dtype=float)
    k = min(int(n), W.shape[1])
    order = np.argsort(-W, axis=1, kind="stable")[:, :k]
    S = np.zeros(W.shape, dtype=bool)
    np.put_along_axis(S, order, True, axis=1)
    return S & (W > 0)


def _dropped(W: np.ndarray, n: int) -> tuple[float, float]:
    """(max, mean) share of each row's weight outside its ``n`` largest."""
    W = np.clip(W, 0.0, None)
    total = W.sum(axis=1)
    kept = np.where(top_support(W, n), W, 0.0).sum(axis=1)
    share = np.where(total > 0, 1.0 - kept / np.maximum(total, 1e-300), 0.0)
    share[share < 1e-12] = 0.0
    return float(share.max(initial=0.0)), float(share.mean()) if len(share) else 0.0


def _renormalized(W: np.ndarray, support: np.ndarray) -> np.ndarray:
    """``W`` zero outside ``support``, rows renormalized (a row with nothing left: 1 at its support's first entry)."""
    T = np.where(support, np.clip(W, 0.0, None), 0.0)
    s = T.sum(axis=1)
    empty = np.flatnonzero(s <= 0)
    T[empty, np.argmax(support[empty], axis=1)] = 1.0
    return T / T.sum(axis=1, keepdims=True)


def limit_influences(rw, influences: int = 4, allowed: np.ndarray | None = None, progress=None) -> InfluenceLimit:
    """At most ``influences`` weights per mesh vertex, re-solved as the best weights with that support.

    Parameters
    ----------
    rw : RigWeights
        Weights of a rig on a domain (:func:`bbweights.pipeline.compute_weights`).
        For ``"bbw"`` the coupled problem is solved with its energy order; other
        methods' weights are truncated (``method="truncated"``).
    influences : int
        Non-zero weights allowed per mesh vertex (>= 1).
    allowed : (n, m) bool or None
        Columns each mesh vertex may use at all (e.g. the joints of its
        part's skin), in the rig's columns; None: all.
    progress : callable(done, total, message) or None
        The solver's progress.

    Returns
    -------
    InfluenceLimit

    Raises
    ------
    InputError
        ``influences`` not a positive integer, ``allowed`` of the wrong shape.
    ConvergenceError
        The re-solve did not converge.
    """
    res = rw.result
    order = int(res.info.get("order", 2)) if res.method == "bbw" else None
    if allowed is not None:
        allowed = np.asarray(allowed, dtype=bool)
        if allowed.shape != (rw.domain.n_input, rw.rig.n_handles):
            raise InputError(f"allowed must have shape {(rw.domain.n_input, rw.rig.n_handles)}, got {allowed.shape}")
        if rw.columns is not None:
            allowed = allowed[:, rw.columns]
    problem = rw.problem if rw.problem is not None and rw.problem.order == order else None
    return limit_support(rw.domain, rw.conditions, influences, domain_weights=res.weights, order=order, allowed=allowed,
                         columns=rw.columns, n_columns=rw.rig.n_handles, progress=progress, problem=problem)


def limit_support(domain, conditions, influences: int, *, mesh_weights: np.ndarray | None = None,
                  domain_weights: np.ndarray | None = None, order: int | None = 2, allowed: np.ndarray | None = None,
                  columns: np.ndarray | None = None, n_columns: int | None = None, progress=None,
                  problem: WeightProblem | None = None) -> InfluenceLimit:
    """:func:`limit_influences` on a domain and its conditions, from weights on the domain or on the mesh.

    Parameters
    ----------
    domain : Domain
    conditions : BoundaryConditions
        The handles' constraints on the domain, ``s`` columns.
    influences : int
    mesh_weights : (n, s) float or None
        The weights of the mesh's vertices whose largest entries choose the
        support (default: ``domain_weights`` carried to the mesh).
    domain_weights : (N, s) float or None
        The weights before the limit on the domain (the re-solve's start, the
        energies' reference, and the columns of the domain vertices that
        serve no mesh vertex); None: the re-solve starts cold, those vertices
        may take every column and the energies before the limit are NaN.
    order : int or None
        The energy's order; None truncates instead (weights no energy describes).
    allowed : (n, s) bool or None
        Columns each mesh vertex may use at all.
    columns, n_columns
        The rig's column of each of the ``s`` columns, and how many the rig
        has (the result spreads over them); None: the ``s`` columns are all.
    progress : callable(done, total, message) or None
        The solver's progress.
    problem : WeightProblem or None
        The problem of ``order`` on this domain with these conditions,
        assembled already (:attr:`~bbweights.pipeline.RigWeights.problem`):
        the re-solve takes it, and the fill-reducing order it keeps, instead
        of making them again. None: assembled here.

    Returns
    -------
    InfluenceLimit

    Raises
    ------
    InputError
        ``influences`` not a positive integer; neither ``mesh_weights`` nor
        ``domain_weights``; a ``problem`` with ``order`` None, or of another
        order, domain size, handle vertices or values.
    """
    from .bbw import bounded_biharmonic_weights

    if isinstance(influences, bool) or not isinstance(influences, (int, np.integer)) or influences < 1:
        raise InputError(f"influences must be an integer >= 1, got {influences!r}")
    if mesh_weights is None and domain_weights is None:
        raise InputError("limit_support needs mesh_weights or domain_weights")
    t0 = time.perf_counter()
    n_in = domain.n_input
    N = len(domain.vertices)
    if problem is not None and order is None:
        raise InputError("problem: with order=None the weights are truncated and no problem is solved; leave it out")
    if problem is not None and (problem.order != order or problem.n != N or not np.array_equal(problem.b, conditions.b)
                                or not np.array_equal(problem.bc, conditions.bc)):
        raise InputError(f"problem: it is not the order-{order} problem of this domain ({N:,} vertices) and these "
                         "conditions; leave it out to assemble that one")
    R = sp.csr_matrix(domain.transfer) if domain.transfer is not None else \
        sp.csr_matrix((np.ones(n_in), (np.arange(n_in), np.arange(n_in))), shape=(n_in, N))
    Wr = np.asarray(R @ domain_weights) if mesh_weights is None else np.asarray(mesh_weights, dtype=float)
    s = Wr.shape[1]
    dropped_max, dropped_mean = _dropped(Wr, influences)
    if allowed is not None:
        Wr = np.where(allowed, Wr, 0.0)
    S = top_support(Wr, influences)
    if allowed is not None:
        # A vertex whose weights all lie outside its allowed columns keeps its first allowed column.
        empty = np.flatnonzero(~S.any(axis=1))
        S[empty] = top_support(allowed[empty].astype(float), 1)
    used = (R > 0).astype(np.float64)
    count = np.asarray(used.sum(axis=0)).ravel()
    agree = np.asarray(used.T @ S.astype(np.float64))
    # Inside the volume, the columns the weights before the limit use (docs/rebinding.md says why), or
    # every column where they are not given or use none.
    inner = np.ones((N, s), bool) if domain_weights is None else np.asarray(domain_weights) > 0
    inner[~inner.any(axis=1)] = True
    A = np.where(count[:, None] > 0, agree >= count[:, None] - 0.5, inner)
    conflicts = np.flatnonzero(~A.any(axis=1))
    if len(conflicts):
        base = domain_weights[conflicts] if domain_weights is not None else \
            np.asarray(used[:, conflicts].T @ S.astype(np.float64))
        A[conflicts] = top_support(base, influences)
    b, bc = conditions.b, conditions.bc
    A[b] |= bc != 0
    energy = e0 = et = float("nan")
    result = None
    if order is None or s == 1:
        start = domain_weights if domain_weights is not None else np.asarray(R.T @ Wr)
        Wn = _renormalized(start, A)
        how = "truncated"
    else:
        P = problem if problem is not None else WeightProblem.build(domain.vertices, domain.elements, b, bc,
                                                                    order=order)
        x0 = None if domain_weights is None else _renormalized(domain_weights, A)
        result = bounded_biharmonic_weights(domain.vertices, domain.elements, b, bc, order=order,
                                            partition_of_unity=True, problem=P, support=A, warm_start=x0,
                                            progress=progress)
        Wn = result.weights
        how = "re-solved"
        energy = float(P.energy(Wn).sum())
        if domain_weights is not None:
            e0 = float(P.energy(domain_weights).sum())
            et = float(P.energy(x0).sum())
    out = np.asarray(R @ Wn)
    over = (out > 0).sum(axis=1) > influences
    if over.any():
        out[over] = _renormalized(out[over], top_support(out[over], influences))
    m = s if n_columns is None else int(n_columns)
    full = np.zeros((n_in, m))
    full[:, slice(None) if columns is None else columns] = out
    return InfluenceLimit(weights=full, domain_weights=Wn, influences=int(influences), energy=energy,
                          energy_unrestricted=e0, energy_truncated=et, dropped_max=dropped_max,
                          dropped_mean=dropped_mean, truncated_rows=int(over.sum()), method=how, result=result,
                          seconds=time.perf_counter() - t0, info={"conflicting_domain_vertices": int(len(conflicts))})
