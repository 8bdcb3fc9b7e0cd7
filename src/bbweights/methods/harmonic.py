"""Unconstrained k-harmonic weights: harmonic (order 1) and biharmonic (order 2) coordinates."""
from __future__ import annotations

import time

import numpy as np

from ..solvers.factorization import factorize
from .problem import WeightProblem
from .registry import Method, MethodInput, register
from .result import WeightsResult

_NAMES = {1: "harmonic", 2: "biharmonic", 3: "triharmonic"}


def k_harmonic_weights(V: np.ndarray, T: np.ndarray, b: np.ndarray, bc: np.ndarray, order: int = 2,
                       problem: WeightProblem | None = None, linear_solver: str = "cholmod") -> WeightsResult:
    """Minimize ``1/2 w_j' Q w_j`` (``Q`` of order ``order``) per handle subject to ``w_j[b] = bc[:, j]`` only.

    One factorization of ``Q_II`` serves every handle. The columns sum to one
    wherever the rows of ``bc`` do (constants are in ``Q``'s kernel); no
    bounds are imposed.

    Parameters
    ----------
    V : (n, d) float
        Mesh vertices.
    T : (t, d+1) int
        Triangles (d = 2) or tetrahedra (d = 3).
    b : (k,) int
        Constrained vertices.
    bc : (k, m) float
        Their values, one column per handle.
    order : int
        Order of the energy (:func:`~bbweights.fem.k_harmonic_energy`): 1
        harmonic, 2 biharmonic, 3 triharmonic.
    problem : WeightProblem or None
        A problem already assembled for these inputs (None: assemble it).
    linear_solver : str
        Factorization backend ("cholmod" or "superlu").

    Returns
    -------
    WeightsResult
        ``weights == raw`` of shape (n, m).

    Examples
    --------
    >>> V = np.array([[0., 0], [1, 0], [2, 0], [0, 1], [1, 1], [2, 1]])
    >>> T = np.array([[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]])
    >>> r = k_harmonic_weights(V, T, [0, 3, 2, 5], [[1, 0], [1, 0], [0, 1], [0, 1]], order=1)
    >>> np.round(r.weights[[1, 4]], 6).tolist()
    [[0.5, 0.5], [0.5, 0.5]]
    """
    t0 = time.perf_counter()
    P = problem or WeightProblem.build(V, T, b, bc, order=order)
    X = factorize(P.H, backend=linear_solver).solve(-P.F)
    W = P.assemble(X)
    return WeightsResult(weights=W, raw=W, method=_NAMES.get(P.order, f"{P.order}-harmonic"), energy=P.energy(W),
                         seconds=time.perf_counter() - t0)


def harmonic_weights(V: np.ndarray, T: np.ndarray, b: np.ndarray, bc: np.ndarray, **kw) -> WeightsResult:
    """Harmonic coordinates: :func:`k_harmonic_weights` of order 1."""
    return k_harmonic_weights(V, T, b, bc, order=1, **kw)


def biharmonic_weights(V: np.ndarray, T: np.ndarray, b: np.ndarray, bc: np.ndarray, **kw) -> WeightsResult:
    """Unconstrained biharmonic weights: :func:`k_harmonic_weights` of order 2."""
    return k_harmonic_weights(V, T, b, bc, order=2, **kw)


def _runner(order: int):
    def run(inp: MethodInput) -> WeightsResult:
        c = inp.conditions
        return k_harmonic_weights(inp.vertices, inp.elements, c.b, c.bc, order=order, problem=inp.problem(order))
    return run


register(Method("harmonic", _runner(1), "harmonic coordinates: Laplace's equation, no spurious extrema",
                constraints=("fixed",)))
register(Method("biharmonic", _runner(2), "unconstrained biharmonic weights: smooth, but negative in places",
                constraints=("fixed",)))
