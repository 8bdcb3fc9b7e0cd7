"""Columns in forked workers: the same results as in order, and no hang after a factorization here."""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np

from bbweights.solvers.parallel import MIN_PARALLEL_WORK, column_workers, map_columns


def test_map_columns_gives_every_column_what_a_serial_run_gives():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((40, 7))

    def task(j):
        return np.linalg.norm(A[:, : j + 1], axis=1)

    serial = dict(map_columns(task, range(7), workers=1))
    forked = dict(map_columns(task, [6, 0, 3, 1, 5, 2, 4], workers=2))
    assert sorted(forked) == list(range(7))
    for j in range(7):
        np.testing.assert_array_equal(forked[j], serial[j])


def test_a_probe_keeps_short_work_here_and_forks_long_work():
    """With ``probe`` the first columns run here for PROBE_SECONDS; the rest are forked only where, at
    their mean time, they would take FORK_MIN_SECONDS or more (the task returns the pid that ran it)."""
    import time

    from bbweights.solvers import parallel

    here = os.getpid()
    quick = dict(map_columns(lambda j: os.getpid(), range(6), workers=2, probe=True))
    assert sorted(quick) == list(range(6)) and set(quick.values()) == {here}

    def brief(j):  # the probe's time runs out after 3 of them, and the 3 left would take 0.06 s: here
        time.sleep(parallel.PROBE_SECONDS / 2.5)
        return os.getpid()

    assert 3 * parallel.PROBE_SECONDS / 2.5 < parallel.FORK_MIN_SECONDS
    short = dict(map_columns(brief, range(6), workers=2, probe=True))
    assert sorted(short) == list(range(6)) and set(short.values()) == {here}

    def slow(j):
        time.sleep(parallel.FORK_MIN_SECONDS / 2)
        return os.getpid()

    long = dict(map_columns(slow, range(6), workers=2, probe=True))
    assert sorted(long) == list(range(6))
    assert long[0] == here and set(long.values()) - {here}  # the first here, some of the rest forked


def test_only_small_automatic_solves_probe():
    from bbweights.solvers.parallel import PROBE_MAX_FLOPS, should_probe

    small, large = PROBE_MAX_FLOPS / 100, PROBE_MAX_FLOPS * 10   # a factorization's operations; 10 columns
    assert should_probe(None, 2, small, 10)
    assert not should_probe(None, 2, large, 10)  # surely long enough: forked at once
    assert not should_probe(None, 2, small, 1000)  # many columns of a small matrix: long enough too
    assert not should_probe(2, 2, small, 10)     # processes asked for: as asked
    assert not should_probe(None, 1, small, 10)  # one process anyway
    assert not should_probe(None, 2, None, 10)   # no operation count to tell by


def test_column_workers():
    assert column_workers(None, 20, MIN_PARALLEL_WORK) == 1                  # too little work to fork
    assert column_workers(None, 20, 10 * MIN_PARALLEL_WORK) == min(os.cpu_count() or 1, 20)
    assert column_workers(8, 3, 0) == 3 and column_workers(0, 3, 0) == 1


def test_workers_factorize_and_use_clarabel_after_this_process_did():
    # GNU OpenMP (under Debian's CHOLMOD) hangs a worker forked from a thread that has factorized, so the
    # factorizations run on a helper thread; Clarabel's thread pool does not survive a fork either, so it
    # runs on one thread. A child process with a time limit checks both.
    script = textwrap.dedent("""
        import numpy as np, scipy.sparse as sp, triangle
        from bbweights.fem import k_harmonic_energy
        from bbweights.solvers.factorization import factorize
        from bbweights.solvers.parallel import map_columns
        from bbweights.solvers.reference import solve_qp
        t = triangle.triangulate({"vertices": [[0, 0], [1, 0], [1, 1], [0, 1]]}, "qa0.0005")
        Q = sp.csr_matrix(k_harmonic_energy(t["vertices"], t["triangles"], order=2))
        H = Q[20:][:, 20:]
        factorize(H).solve(np.ones(H.shape[0]))                    # here first, before forking
        def task(j):
            A = H[j:][:, j:]
            return float(factorize(A).solve(np.ones(A.shape[0])).sum())
        print(sorted(dict(map_columns(task, range(4), workers=2))))
        factorize(H)
        print(sorted(dict(map_columns(task, range(4), workers=2))))  # and again after the pool
        f = np.linspace(-1, 1, H.shape[0])
        solve_qp(H, f, lo=0.0, hi=1.0)                              # Clarabel here first
        print(sorted(dict(map_columns(lambda j: solve_qp(H, f * (j + 1), lo=0.0, hi=1.0).status.value,
                                      range(2), workers=2))))
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split("\n")[:3] == ["[0, 1, 2, 3]", "[0, 1, 2, 3]", "[0, 1]"]


def test_no_workers_where_processes_cannot_be_forked(monkeypatch):
    import bbweights.solvers.parallel as parallel

    monkeypatch.setattr(parallel, "can_fork", lambda: False)
    assert parallel.column_workers(4, 20, 10 * MIN_PARALLEL_WORK) == 1
    assert parallel.column_workers(None, 20, 10 * MIN_PARALLEL_WORK) == 1


def test_executors_side_by_side_each_run_their_own_task():
    # The task reaches a pool's workers through the fork, as an argument of its initializer, not through
    # a global of this process: pools open at once, or started from two threads, keep to their own task.
    from concurrent.futures import ThreadPoolExecutor

    import bbweights.solvers.parallel as parallel
    from bbweights.solvers.parallel import ColumnExecutor

    with ColumnExecutor(lambda j: ("a", j), workers=2) as a, ColumnExecutor(lambda j: ("b", j), workers=2) as b:
        assert dict(a.map(range(4))) == {j: ("a", j) for j in range(4)}
        assert dict(b.map(range(4))) == {j: ("b", j) for j in range(4)}
        assert dict(a.map([5])) == {5: ("a", 5)}  # the first pool's workers still run its task

    def run(k):
        return dict(map_columns(lambda j: (k, j), range(6), workers=2))

    with ThreadPoolExecutor(2) as threads:
        one, two = threads.map(run, (1, 2))
    assert one == {j: (1, j) for j in range(6)} and two == {j: (2, j) for j in range(6)}
    assert parallel._worker_task is None  # set in the workers only
