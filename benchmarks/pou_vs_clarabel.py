"""The coupled (partition-of-unity) bbw solve against Clarabel on the same problem, and against our per-handle solve.

For each case of ../shared/data/cases.json, on the domain our pipeline builds, three solves of the same
k = 2 problem (method call only, seconds of wall clock):

  per-handle  bounded_biharmonic_weights(...)                                   one box QP per handle
  coupled     bounded_biharmonic_weights(..., partition_of_unity=True)           ours (solvers/simplex_qp)
  clarabel    bounded_biharmonic_weights(..., partition_of_unity=True, solver="clarabel")

Clarabel runs in a child process under ``--timeout`` seconds, so a case it cannot finish in time is
reported as such instead of stalling the run. The table gives the times, the ratios the issue asks for
(Clarabel / coupled, at least 20; coupled / per-handle, at most 3), the relative energy gap of ours
against Clarabel's (negative: ours is lower) and the largest row-sum error of our coupled weights.

    python benchmarks/pou_vs_clarabel.py [--cases NAME ...] [--timeout S]
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bbweights.methods import WeightProblem, bounded_biharmonic_weights  # noqa: E402
from tests.conftest import case_domain, case_names, shared_cases  # noqa: E402

CHILD = r"""
import json, sys, time
import numpy as np
sys.path.insert(0, sys.argv[1])
from bbweights.methods import bounded_biharmonic_weights
from tests.conftest import case_domain
domain, cond = case_domain(sys.argv[2])
t = time.perf_counter()
r = bounded_biharmonic_weights(domain.vertices, domain.elements, cond.b, cond.bc, partition_of_unity=True,
                               solver="clarabel")
seconds = time.perf_counter() - t
json.dump({"seconds": seconds, "energy": float(r.energy.sum()), "success": bool(r.solver.success)},
          open(sys.argv[3], "w"))
"""


def clarabel(name: str, timeout: float) -> dict | None:
    """Clarabel's coupled solve of case ``name`` in a child process; None when it ran out of time."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "r.json"
        try:
            subprocess.run([sys.executable, "-c", CHILD, str(ROOT), name, str(out)], check=True,
                           timeout=timeout, stdout=subprocess.DEVNULL)
        except subprocess.TimeoutExpired:
            return None
        return json.loads(out.read_text())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="*", default=None)
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds allowed to each Clarabel solve")
    args = ap.parse_args()
    if not shared_cases():
        sys.exit("../shared/data/cases.json is absent: nothing to measure")
    try:
        names = case_names(args.cases or None)  # --cases with no names: all of them, as before
    except ValueError as e:
        sys.exit(str(e))
    print(f"{'case':20s} {'verts':>6s} {'handles':>7s} {'per-handle s':>12s} {'coupled s':>9s} {'clarabel s':>10s} "
          f"{'clarabel/coupled':>16s} {'coupled/per-handle':>18s} {'energy gap':>10s} {'row-sum err':>11s}")
    for name in names:
        domain, cond = case_domain(name)
        V, T = domain.vertices, domain.elements
        P = WeightProblem.build(V, T, cond.b, cond.bc, order=2)
        t = time.perf_counter()
        bounded_biharmonic_weights(V, T, cond.b, cond.bc, problem=P)
        sep = time.perf_counter() - t
        t = time.perf_counter()
        ours = bounded_biharmonic_weights(V, T, cond.b, cond.bc, problem=P, partition_of_unity=True)
        coupled = time.perf_counter() - t
        if not ours.solver.success:
            print(f"{name}: our coupled solve did not converge: {ours.solver.message}", file=sys.stderr)
        row_err = float(np.abs(ours.weights.sum(axis=1) - 1).max())
        ref = clarabel(name, args.timeout)
        if ref is None:
            ref_s, ratio, gap = f"> {args.timeout:g}", f"> {args.timeout / coupled:.1f}", "-"
        else:
            ref_s, ratio = f"{ref['seconds']:.2f}", f"{ref['seconds'] / coupled:.1f}"
            gap = f"{(ours.energy.sum() - ref['energy']) / abs(ref['energy']):.1e}"
            if not ref["success"]:
                ref_s += " (not converged)"
        print(f"{name:20s} {len(V):6d} {P.m:7d} {sep:12.2f} {coupled:9.2f} {ref_s:>10s} {ratio:>16s} "
              f"{coupled / sep:18.1f} {gap:>10s} {row_err:11.1e}", flush=True)


if __name__ == "__main__":
    main()
