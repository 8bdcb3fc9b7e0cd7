"""The active-set stopping rule shared by the per-handle and the coupled solvers, rule by rule."""
from __future__ import annotations

import numpy as np
import pytest

from bbweights.solvers.active_set import ActiveSetStop, Stop
from bbweights.solvers.result import QPStatus

H = np.diag([2.0, 4.0])


def solve(d):
    return np.linalg.solve(H, d)


def far(stop, it):
    """A gap test that cannot stop (gap 1 relative)."""
    return stop.gap_met(it, 1.0, np.zeros(2), 1.0, solve)


def test_the_gap_stops_and_is_certified_with_one_solve():
    stop = ActiveSetStop(max_iter=10, gap_tol=1e-3)
    delta = np.array([1e-2, 0.0])
    assert stop.gap_met(1, 0.0, delta, 1.0, solve)
    assert stop.reason is Stop.GAP and stop.reason.converged
    assert stop.gap == pytest.approx(0.5 * delta @ solve(delta))  # (partial + 1/2 delta' H^-1 delta) / scale
    assert stop.exact


def test_a_fixed_point_after_an_exact_step_stops():
    stop = ActiveSetStop(max_iter=10, gap_tol=1e-9)
    assert not far(stop, 1)
    assert stop.sets_met(1, "A", done=True, loose=False)
    assert stop.reason is Stop.FIXED_POINT and stop.reason.converged


def test_sets_met_again_after_exact_steps_are_a_cycle():
    stop = ActiveSetStop(max_iter=10, gap_tol=1e-9)
    for it, key in enumerate(["A", "B"], start=1):
        far(stop, it)
        assert not stop.sets_met(it, key, done=False, loose=False)
    far(stop, 3)
    assert stop.sets_met(3, "A", done=False, loose=False)
    assert stop.reason is Stop.CYCLED and not stop.reason.converged
    assert stop.reason.status is QPStatus.CYCLED


@pytest.mark.parametrize("done", [True, False])
def test_a_fixed_point_or_a_repeat_through_a_loose_step_makes_the_steps_tight(done):
    stop = ActiveSetStop(max_iter=10, gap_tol=1e-9, rtol=1e-12, rtol_loose=1e-2, rtol_gap=0.1)
    assert stop.inner_rtol() == 1e-2  # loose first (the gap is still unknown)
    far(stop, 1)
    assert not stop.sets_met(1, "A", done=False, loose=True)
    far(stop, 2)
    assert not stop.sets_met(2, "B" if done else "A", done=done, loose=True)  # no stop: confirm exactly
    assert stop.tight and stop.inner_rtol() == 1e-12
    far(stop, 3)
    if done:
        assert stop.sets_met(3, "B", done=True, loose=False) and stop.reason is Stop.FIXED_POINT
    else:  # sets met through loose steps only are no cycle: it takes two exact steps to meet them
        assert not stop.sets_met(3, "A", done=False, loose=False)
        far(stop, 4)
        assert stop.sets_met(4, "A", done=False, loose=False) and stop.reason is Stop.CYCLED


def test_the_inner_tolerance_follows_the_last_gap():
    stop = ActiveSetStop(max_iter=10, gap_tol=1e-12, rtol=1e-11, rtol_loose=1e-2, rtol_gap=0.1)
    stop.gap_met(1, 1e-6, np.zeros(2), 1.0, solve)
    assert stop.inner_rtol() == pytest.approx(1e-7)


def test_the_cap_stops_even_a_loose_fixed_point():
    stop = ActiveSetStop(max_iter=2, gap_tol=1e-9)
    far(stop, 1)
    assert not stop.sets_met(1, "A", done=False, loose=False)
    far(stop, 2)
    assert stop.sets_met(2, "A", done=True, loose=True)  # unconfirmed: no step left to confirm it
    assert stop.reason is Stop.MAX_ITERATIONS and stop.reason.status is QPStatus.MAX_ITERATIONS


def test_a_bound_spares_the_solve_and_a_stop_certifies_the_gap():
    solves = []

    def counted(d):
        solves.append(1)
        return solve(d)
    stop = ActiveSetStop(max_iter=5, gap_tol=1e-6)
    delta = np.array([1.0, 1.0])
    stop.gap_met(1, 0.0, delta, 1.0, counted)  # no probe yet: the bound is partial alone, which allows the stop
    assert len(solves) == 1 and stop.exact
    stop.gap_met(2, 0.0, delta, 1.0, counted)  # the probe's bound rules the stop out: no solve
    assert len(solves) == 1 and not stop.exact
    assert stop.gap == pytest.approx(0.5 * delta @ solve(delta))  # the bound is tight on the probe's own delta
    assert stop.sets_met(2, "A", done=True, loose=False)
    assert len(solves) == 2 and stop.exact  # the reported gap is certified, not the bound
    # Without the bound every gap is certified.
    plain = ActiveSetStop(max_iter=5, gap_tol=1e-6, gap_bound=False)
    solves.clear()
    for it in (1, 2, 3):
        plain.gap_met(it, 0.0, delta, 1.0, counted)
    assert len(solves) == 3


def test_probe_steps_refresh_the_solves():
    solves = []

    def counted(d):
        solves.append(1)
        return solve(d)
    stop = ActiveSetStop(max_iter=10, gap_tol=1e-6, probe_steps=3)
    delta = np.array([1.0, 1.0])
    for it in range(1, 8):
        stop.gap_met(it, 0.0, delta, 1.0, counted)
    assert len(solves) == 3  # steps 1, 4 and 7


def test_both_active_set_solvers_stop_by_the_shared_rule(monkeypatch):
    import bbweights.solvers.active_set as active_set
    from bbweights.solvers.box_qp import BoxQP, BoxQPOptions
    from bbweights.solvers.simplex_qp import solve_simplex_qp
    from tests.solvers.test_box_qp import grid_biharmonic

    calls = []
    real = active_set.ActiveSetStop.gap_met

    def spy(self, *args):
        calls.append(self)
        return real(self, *args)
    monkeypatch.setattr(active_set.ActiveSetStop, "gap_met", spy)
    H = grid_biharmonic(8, 6, 1e-2)
    F = np.random.default_rng(2).normal(size=(48, 3)) * 2
    box = BoxQP(H, BoxQPOptions(workers=1)).solve(F)
    assert len({id(s) for s in calls}) == 3 and len(calls) == box.total_iterations  # one rule per column
    calls.clear()
    coupled = solve_simplex_qp(H, F)
    assert len({id(s) for s in calls}) == 1 and len(calls) == coupled.total_iterations
    assert calls[0].probe_steps is not None  # the coupled solver refreshes its probe
