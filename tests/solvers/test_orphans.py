"""Worker processes end with the process that forked them, however it ends (``kill -9`` included).

A child Python process runs a solve with two forked workers; its progress callback, called inside the
solve, prints the workers' process ids and waits there. The test then kills the child and checks that
the workers are gone within a few seconds: for the three kinds of children (the per-handle solver's pool,
the coupled solver's pipe workers and TetGen's child), for SIGKILL and SIGTERM, and with the kernel's
parent-death signal turned off (the watcher thread alone).
"""
from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import textwrap
import time

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc to find the workers")

CHILD = textwrap.dedent("""
    import os, sys, time
    import numpy as np, scipy.sparse as sp
    import bbweights.child_processes as child_processes
    from bbweights.solvers.box_qp import BoxQP, BoxQPOptions
    from bbweights.solvers.simplex_qp import SimplexQPOptions, solve_simplex_qp

    kind, pdeathsig = sys.argv[1], sys.argv[2] == "1"
    child_processes._USE_PDEATHSIG = pdeathsig

    def children():
        me, out = str(os.getpid()), []
        for d in os.listdir("/proc"):
            if d.isdigit():
                try:
                    with open(f"/proc/{d}/stat") as f:
                        state, ppid = f.read().rsplit(")", 1)[1].split()[:2]
                except OSError:
                    continue
                if ppid == me and state != "Z":
                    out.append(d)
        return out

    def hold(done, total, message):  # inside the solve, once both workers run: tell the test, then wait
        pids = children()
        if len(pids) >= 2:
            print(" ".join(pids), flush=True)
            time.sleep(600)

    k = 24
    L1 = sp.diags([-1.0, 2.0, -1.0], [-1, 0, 1], shape=(k, k))
    L = sp.kron(L1, sp.eye(k)) + sp.kron(sp.eye(k), L1)
    H = sp.csr_matrix(L @ L + 1e-2 * sp.eye(k * k))
    F = np.random.default_rng(0).normal(size=(k * k, 4))
    if kind == "pool":
        BoxQP(H, BoxQPOptions(workers=2)).solve(F, progress=hold)
    elif kind == "pipes":
        solve_simplex_qp(H, F, options=SimplexQPOptions(workers=3), progress=hold)  # this process, two forked groups
    else:  # TetGen's child, on far more tetrahedra than it makes before the test kills this process
        import threading
        from bbweights.domain.tetgen_call import run_tetgen
        from bbweights.examples import limb_3d

        def tell():
            while not children():
                time.sleep(0.05)
            print(" ".join(children()), flush=True)
        threading.Thread(target=tell, daemon=True).start()
        ex = limb_3d()
        run_tetgen(ex.vertices, ex.faces, "pq1.2a1e-9Q", "the limb")
    print("finished without holding", flush=True)
""")


def _alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (an ended process not yet reaped)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _workers_of_killed_parent(kind: str, sig: int, pdeathsig: bool) -> list[int]:
    """Start the child, read its workers' ids, send it ``sig``; returns the ids still alive 5 s later.

    Those are then killed, so that a failing test leaves nothing running.
    """
    proc = subprocess.Popen([sys.executable, "-c", CHILD, kind, "1" if pdeathsig else "0"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 120)
        line = proc.stdout.readline() if ready else ""
        assert line and line[0].isdigit(), f"no worker ids from the child: {line!r} {proc.stderr.read() if not ready else ''}"
        pids = [int(p) for p in line.split()]
        assert len(pids) == (1 if kind == "tetgen" else 2) and all(_alive(p) for p in pids)
        os.kill(proc.pid, sig)
        proc.wait(timeout=10)
        deadline = time.monotonic() + 5
        while any(_alive(p) for p in pids) and time.monotonic() < deadline:
            time.sleep(0.05)
        left = [p for p in pids if _alive(p)]
        for p in left:
            os.kill(p, signal.SIGKILL)
        return left
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize("kind", ["pool", "pipes", "tetgen"])
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_workers_end_when_their_parent_is_killed(kind, sig):
    assert _workers_of_killed_parent(kind, sig, pdeathsig=True) == []


@pytest.mark.parametrize("kind", ["pool", "pipes"])
def test_the_watcher_alone_ends_the_workers_of_a_killed_parent(kind):
    # Without the kernel's parent-death signal (as off Linux), the watcher thread sees the new parent id.
    assert _workers_of_killed_parent(kind, signal.SIGKILL, pdeathsig=False) == []


def test_a_worker_that_dies_is_an_error_here_not_a_hang():
    # Killed (as by the kernel for lack of memory): the solve raises SolverError instead of waiting.
    import numpy as np
    import scipy.sparse as sp

    from bbweights.errors import SolverError
    from bbweights.solvers.factorization import factorize
    from bbweights.solvers.principal_blocks import PrincipalBlocks
    from bbweights.solvers.parallel import map_columns
    from bbweights.solvers.simplex_qp import _SplitBlocks

    def task(j):
        if j == 0:
            os.kill(os.getpid(), signal.SIGKILL)
        return j
    with pytest.raises(SolverError, match="died"):
        list(map_columns(task, range(4), workers=2))
    H = sp.csr_matrix(sp.diags([-1.0, 4.0, -1.0], [-1, 0, 1], shape=(30, 30)))
    with _SplitBlocks(PrincipalBlocks(H, None), factorize(H), [np.arange(2), np.arange(2, 4)], "cholmod",
                      30) as blocks:
        blocks.factor(np.ones((30, 4), dtype=bool))
        os.kill(blocks.procs[0].pid, signal.SIGKILL)
        with pytest.raises(SolverError, match="died"):
            blocks.schur(np.ones(30))
