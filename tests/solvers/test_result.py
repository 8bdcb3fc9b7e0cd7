"""The solvers' shared certificate pieces against dense linear algebra."""
from __future__ import annotations

import numpy as np
import pytest

from bbweights.solvers.result import GapProbe


def test_the_gap_probe_bounds_each_columns_term_from_below():
    rng = np.random.default_rng(11)
    A = rng.normal(size=(30, 30))
    H = A @ A.T + 30 * np.eye(30)
    delta0 = rng.normal(size=(30, 4))
    probe = GapProbe(delta0, np.linalg.solve(H, delta0), step=1)
    term = lambda D: float(np.sum(D * np.linalg.solve(H, D)))  # noqa: E731
    assert probe.energy == pytest.approx(term(delta0), rel=1e-12)
    assert probe.bound(delta0) == pytest.approx(term(delta0), rel=1e-12)  # tight on the probe itself
    for scale in (1e-3, 1e-1, 1.0, 10.0):
        delta = delta0 + scale * rng.normal(size=delta0.shape)
        assert probe.bound(delta) <= term(delta) * (1 + 1e-12)
    near = delta0 + 1e-3 * rng.normal(size=delta0.shape)
    assert probe.bound(near) >= 0.99 * term(near)
    # One problem as a vector (the per-handle solver's use): the same bound as its single column.
    v, w = delta0[:, 0], near[:, 0]
    one = GapProbe(v, np.linalg.solve(H, v))
    assert one.energy == pytest.approx(term(v[:, None]), rel=1e-12)
    assert one.bound(w) <= term(w[:, None]) * (1 + 1e-12) and one.bound(w) >= 0.99 * term(w[:, None])
