"""Preconditioned conjugate gradients: a dense solve's answer, and warm starts improved as asked."""
from __future__ import annotations

import numpy as np

from bbweights.solvers.cg import conjugate_gradients


def spd_system(seed: int, n: int, shift: float):
    """A dense SPD ``(A, b, diag(A))`` for the conjugate-gradient tests."""
    rng = np.random.default_rng(seed)
    R = rng.standard_normal((n, n))
    A = R @ R.T + shift * np.eye(n)
    return A, rng.standard_normal(n), np.diag(A)


def test_conjugate_gradients_match_a_dense_solve():
    A, b, d = spd_system(5, 40, 40.0)
    x, its, ok = conjugate_gradients(lambda v: A @ v, b, np.zeros(40), lambda r: r / d, 1e-12, 200)
    assert ok and 0 < its <= 40
    np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-9)
    _, its1, ok1 = conjugate_gradients(lambda v: A @ v, b, np.zeros(40), lambda r: r / d, 1e-12, 1)
    assert its1 == 1 and not ok1
    x0 = np.linalg.solve(A, b)  # an exact start needs no iteration
    _, its0, ok0 = conjugate_gradients(lambda v: A @ v, b, x0, lambda r: r / d, 1e-10, 200)
    assert its0 == 0 and ok0
    _, its0, ok0 = conjugate_gradients(lambda v: A @ v, b, x0, lambda r: r / d, 1e-10, 200, reduce=0.1)
    assert its0 == 0 and ok0  # ... even when asked to improve on it (double precision's floor)


def test_conjugate_gradients_improve_on_a_warm_start_that_already_meets_a_loose_tolerance():
    A, b, d = spd_system(6, 60, 5.0)
    x0 = np.linalg.solve(A, b) + 1e-5 * np.random.default_rng(7).standard_normal(60)
    r0 = np.linalg.norm(b - A @ x0)
    assert r0 < 1e-2 * np.linalg.norm(b)  # the start meets rtol = 1e-2 already
    _, its, ok = conjugate_gradients(lambda v: A @ v, b, x0, lambda r: r / d, 1e-2, 200)
    assert its == 0 and ok
    x, its, ok = conjugate_gradients(lambda v: A @ v, b, x0, lambda r: r / d, 1e-2, 200, reduce=0.1)
    assert ok and its > 0
    assert np.linalg.norm(b - A @ x) <= 0.1 * r0
