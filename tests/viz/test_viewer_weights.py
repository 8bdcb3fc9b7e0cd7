"""The viewer's weights (bbweights.viz.viewer_weights), without a server: the methods offered for a rig,
and computations in a spawned process that never fork this one."""
from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest

from bbweights.domain import triangulate_outline
from bbweights.errors import InputError, RigError
from bbweights.examples import character_2d
from bbweights.io import MeshData
from bbweights.methods import get_method
from bbweights.pipeline import compute_weights
from bbweights.rig import Rig
from bbweights.viz.viewer_weights import (START_METHOD, MethodWeights, WeightsJob, applicable_methods,
                                          check_method)

SQUARE = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])


@pytest.fixture(scope="module")
def character():
    """(mesh, rig) of the built-in 2-D character: ten bones and a point handle."""
    ex = character_2d()
    V, F = triangulate_outline(ex.outline, rig=ex.rig)
    return MeshData(vertices=V, triangles=F), ex.rig


@pytest.fixture(scope="module")
def square():
    """(mesh, rig) of a square with two point handles."""
    rig = Rig(joints=[[-0.5, 0.0], [0.5, 0.0]])
    V, F = triangulate_outline(SQUARE, rig=rig, max_area=0.02)
    return MeshData(vertices=V, triangles=F), rig


class _Forks:
    """os.fork replaced by a refusal that counts the calls (multiprocessing's fork start method uses it)."""

    def __init__(self, monkeypatch):
        self.calls = 0
        monkeypatch.setattr(os, "fork", self)
        # Column workers wherever the solvers would use them, however many cores this machine has.
        monkeypatch.setattr(os, "cpu_count", lambda: 4)

    def __call__(self):
        self.calls += 1
        raise RuntimeError("forked")


# ------------------------------------------------------------------ the methods offered

def test_a_bone_rig_is_offered_no_cage_or_point_only_method(character):
    _, rig = character
    bones = Rig(joints=rig.joints, bones=rig.bones)
    offered = applicable_methods(bones)
    assert "bbw" in offered and "harmonic" in offered
    assert "mvc" not in offered and "natural-neighbors" not in offered
    for name in ("mvc", "natural-neighbors"):  # the registry's own reason
        with pytest.raises(RigError, match=f"method '{name}' supports"):
            check_method(name, bones)


def test_the_methods_offered_are_those_the_registry_accepts():
    cage = Rig(joints=SQUARE * 0.8, cage_edges=[[0, 1], [1, 2], [2, 3], [3, 0]])
    points = Rig(joints=[[0.0, 0.0], [0.5, 0.0]])
    assert "mvc" in applicable_methods(cage)
    assert "natural-neighbors" in applicable_methods(points) and "mvc" not in applicable_methods(points)
    # The settings the check looks at count too: only methods with an energy order 3 take order=3.
    third = applicable_methods(points, {"order": 3, "domain": "auto"})
    assert "bbw" in third and all(3 in get_method(n).orders for n in third)
    with pytest.raises(InputError, match="method 'nosuch'|must be one of"):
        check_method("nosuch", points)


# ------------------------------------------------------------------ computing in a spawned process

def test_a_job_computes_in_a_spawned_process_what_this_one_would(square):
    mesh, rig = square
    stages, reports = [], []
    job = WeightsJob(mesh, rig, "bbw")
    W = job.run(progress=lambda done, total, message="": reports.append((done, total)), stage=stages.append)
    assert job.start_method == START_METHOD == "spawn"
    np.testing.assert_allclose(W, compute_weights(mesh, rig, method="bbw").weights, atol=1e-12)
    assert any("solving bbw" in s for s in stages), stages   # the child's stages and progress reach here
    assert reports and reports[-1][1] == rig.n_handles


def test_a_job_never_forks_this_process(character, monkeypatch):
    """The demo character's bbw solve forks column workers here; in a job, only its own child forks."""
    import bbweights.solvers.parallel as parallel

    mesh, rig = character
    want = compute_weights(mesh, rig, method="bbw").weights
    monkeypatch.setattr(parallel, "PROBE_MAX_FLOPS", 0.0)  # fork at once, however small the solve
    forks = _Forks(monkeypatch)
    try:  # the same computation here: the solver forks (and fails, or falls back to one process)
        compute_weights(mesh, rig, method="bbw")
    except Exception:
        pass
    assert forks.calls > 0, "the check is void: computing here does not fork"
    forks.calls = 0
    W = WeightsJob(mesh, rig, "bbw").run()
    assert forks.calls == 0
    np.testing.assert_allclose(W, want, atol=1e-10)


def test_a_job_raises_the_childs_error(character):
    mesh, rig = character
    with pytest.raises(RigError, match="method 'mvc' supports cages handles only"):
        WeightsJob(mesh, rig, "mvc").run()


def test_a_cancelled_job_ends_its_process_and_returns_none(square):
    mesh, rig = square
    job = WeightsJob(mesh, rig, "bbw")
    job.cancel()
    assert job.run() is None  # cancelled before it started: no process

    job = WeightsJob(mesh, rig, "bbw")
    out = []
    t = threading.Thread(target=lambda: out.append(job.run()))
    t.start()
    end = time.monotonic() + 30
    while job._process is None and time.monotonic() < end:
        time.sleep(0.005)
    job.cancel()  # while the child still starts up
    t.join(30)
    assert not t.is_alive() and out == [None]
    assert job._process.exitcode is not None


def test_a_killed_child_is_a_solver_error(square):
    import signal

    from bbweights.errors import SolverError

    mesh, rig = square
    job = WeightsJob(mesh, rig, "bbw")
    out = []

    def run():
        try:
            out.append(job.run())
        except SolverError as exc:
            out.append(exc)

    t = threading.Thread(target=run)
    t.start()
    end = time.monotonic() + 30
    while job._process is None and time.monotonic() < end:
        time.sleep(0.005)
    os.kill(job._process.pid, signal.SIGKILL)  # as the system does when memory runs out
    t.join(30)
    assert len(out) == 1 and isinstance(out[0], SolverError), out
    assert "killed by signal 9" in str(out[0])


def test_method_weights_in_the_background_call_back_and_keep_them(square, monkeypatch):
    mesh, rig = square
    store = MethodWeights(mesh, rig)
    forks = _Forks(monkeypatch)
    got, errors = {}, []
    store.start("harmonic", done=lambda m, W: got.update({m: W}), failed=lambda m, e: errors.append(e))
    assert store.busy and store.computing == "harmonic"
    with pytest.raises(InputError, match="one method at a time"):
        store.start("bbw", done=None, failed=None)
    assert store.join(60) and not store.busy
    assert not errors and "harmonic" in store and got["harmonic"] is store["harmonic"]
    np.testing.assert_allclose(got["harmonic"], compute_weights(mesh, rig, method="harmonic").weights, atol=1e-12)
    store.start("mvc", done=lambda m, W: got.update({m: W}), failed=lambda m, e: errors.append(e))
    assert store.join(60)
    assert len(errors) == 1 and isinstance(errors[0], RigError) and "mvc" not in store
    assert forks.calls == 0


def test_method_weights_on_a_threaded_process_compute_in_a_job(character, monkeypatch):
    """With another thread running, even the foreground computation goes to a spawned process."""
    import bbweights.solvers.parallel as parallel

    mesh, rig = character
    want = compute_weights(mesh, rig, method="bbw").weights
    monkeypatch.setattr(parallel, "PROBE_MAX_FLOPS", 0.0)  # fork at once, however small the solve
    forks = _Forks(monkeypatch)
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        W = MethodWeights(mesh, rig).compute("bbw")
    finally:
        stop.set()
        other.join()
    assert forks.calls == 0
    np.testing.assert_allclose(W, want, atol=1e-10)
