"""Monotonic (controlled-extrema) weights against bounded and unconstrained biharmonic weights on the shared cases.

For each case of ../shared/data/cases.json, on the domain our pipeline builds, both methods solve the same
k = 2 problem with our own solvers; the table gives the solve time (method call only), the spurious extrema
of the raw per-handle solutions and of the normalized weights (a vertex off the handles above or below all
its neighbours by more than 1e-9), the total energy, the solver's largest scale-free KKT residual and its
largest certified relative duality gap (both solvers stop on it, at 5e-7 by default). ``ratio`` is each
method's time over the one before it: bbw's over the unconstrained solve's, monotonic's over bbw's.

Each method's time is the best of ``--repeat`` calls (default 3), made round by round (the three methods
in turn, ``--repeat`` times), so that the machine's slower spells fall on all three alike; the first call
in the process also pays one-off imports (``scipy.sparse.csgraph``, which the constrained solver uses,
about 60 ms).

    python benchmarks/monotonic_vs_bbw.py [--cases NAME ...] [--repeat N]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bbweights.analysis import spurious_extrema  # noqa: E402
from bbweights.methods import (WeightProblem, biharmonic_weights, bounded_biharmonic_weights,  # noqa: E402
                               monotonic_weights)
from tests.conftest import case_domain, case_names, shared_cases  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="*", default=None)
    ap.add_argument("--repeat", type=int, default=3, help="calls per method and case; the best time is kept")
    args = ap.parse_args()
    if args.repeat < 1:
        sys.exit("--repeat must be at least 1")
    if not shared_cases():
        sys.exit("../shared/data/cases.json is absent: nothing to measure")
    try:
        names = case_names(args.cases or None)  # --cases with no names: all of them, as before
    except ValueError as e:
        sys.exit(str(e))
    print(f"{'case':20s} {'verts':>6s} {'handles':>7s} {'method':10s} {'seconds':>8s} {'ratio':>6s} {'raw extrema':>11s} "
          f"{'normalized':>10s} {'energy':>10s} {'KKT':>8s} {'gap':>8s} {'fallbacks':>9s}")
    for name in names:
        domain, cond = case_domain(name)
        V, T = domain.vertices, domain.elements
        P = WeightProblem.build(V, T, cond.b, cond.bc, order=2)
        methods = (("biharmonic", biharmonic_weights), ("bbw", bounded_biharmonic_weights),
                   ("monotonic", monotonic_weights))
        best = {label: np.inf for label, _ in methods}
        results = {}
        # Round by round, each method once: a slow spell of the machine slows all three alike.
        for _ in range(args.repeat):
            for label, fn in methods:
                t = time.perf_counter()
                results[label] = fn(V, T, cond.b, cond.bc, problem=P)
                best[label] = min(best[label], time.perf_counter() - t)
        before = None  # the previous method's seconds
        for label, _ in methods:
            r, seconds = results[label], best[label]
            raw = int(spurious_extrema(T, r.raw, cond.b).sum())
            normalized = int(spurious_extrema(T, r.weights, cond.b).sum())
            kkt = f"{np.nanmax(r.solver.kkt_residual):8.1e}" if r.solver else f"{'-':>8s}"
            gap = f"{np.nanmax(r.solver.duality_gap):8.1e}" if r.solver else f"{'-':>8s}"
            fallbacks = int(np.sum(r.solver.fallbacks)) if r.solver else 0
            ratio = f"{seconds / before:6.1f}" if before else f"{'-':>6s}"
            before = seconds
            print(f"{name:20s} {len(V):6d} {P.m:7d} {label:10s} {seconds:8.2f} {ratio} {raw:11d} {normalized:10d} "
                  f"{r.energy.sum():10.4g} {kkt} {gap} {fallbacks:9d}", flush=True)


if __name__ == "__main__":
    main()
