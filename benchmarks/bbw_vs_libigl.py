"""bbw weights against libigl's igl.bbw on every shared case, side by side in one run.

Each side runs as a whole process, as a user would run it:
  ours:   bbw weights MESH --handles RIG --raw -o W.dmat (timed: the command as the issue states it),
          then once more, untimed, with --json R.json --volume DOMAIN.mesh for the report and the mesh
          the weights were computed on
  libigl: a Python process that loads the same mesh (the tet mesh ours produced, for a surface that needs
          tetrahedralizing) and the same boundary conditions, and runs igl.bbw with default settings.
Both processes run with Python's default of caching bytecode (an environment that turns it off,
PYTHONDONTWRITEBYTECODE, would have ours compile its modules afresh at every start, about 0.1 s).
Both sides solve the identical problem (libigl's own igl.boundary_conditions differs from ours only at
joints that the mesh misses by a rounding error; see the README), and both weight sets are scored with
the same energy matrix.

    python benchmarks/bbw_vs_libigl.py [--cases NAME ...] [--repeat N]

Needs the benchmark extra (pip install -e '.[bench]') and ../shared/data.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"

LIBIGL_SCRIPT = r"""
import sys, numpy as np, igl
mesh, conditions, out = sys.argv[1:4]
if mesh.endswith('.mesh'):
    V, T, F = igl.readMESH(mesh)
    if T.size == 0:
        V, T = V[:, :2], F
else:
    V, T = igl.read_triangle_mesh(mesh)
    V = V[:, :2] if np.ptp(V[:, 2]) == 0 else V
bcs = np.load(conditions)
W = igl.bbw(V, T.astype(np.int64), bcs["b"].astype(np.int64), bcs["bc"])
np.save(out, W)
"""


ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def run(cmd: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV)
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="*", help="case names (default: all)")
    ap.add_argument("--repeat", type=int, default=1, help="runs per side; the best time is reported")
    args = ap.parse_args()
    if not (DATA / "cases.json").exists():
        sys.exit(f"shared data not found at {DATA}")
    from bbweights.io import read_matrix, read_mesh
    from bbweights.methods import WeightProblem
    from bbweights.rig import Rig, boundary_conditions

    cases = json.loads((DATA / "cases.json").read_text())
    names = args.cases or list(cases)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name in names:
            case = cases[name]
            mesh = DATA / case.get("mesh", case.get("surface"))
            rig = DATA / case["handles"]
            tet = case.get("tetgen", {})
            W_ours, report, domain = tmp / f"{name}.dmat", tmp / f"{name}.json", tmp / f"{name}-domain.mesh"
            cmd = ["bbw", "weights", str(mesh), "--handles", str(rig), "--raw", "-o", str(W_ours), "--quiet"]
            if tet:
                cmd += ["--tetgen", tet["switches"].replace("Q", ""), "--samples-per-bone", str(tet["samples_per_bone"])]
            ours = min(run(cmd) for _ in range(args.repeat))
            # The report and the volume mesh (TetGen's output, for a surface) cost writing time that the
            # issue's command does not ask for: a separate run, the same solve.
            run(cmd + ["--json", str(report), "--volume", str(domain)])
            rep = json.loads(report.read_text())
            dom = read_mesh(domain)
            dim = rep["dimension"]
            V = dom.vertices[:, :dim]
            T = dom.tetrahedra if dim == 3 else dom.triangles
            bcs = boundary_conditions(V, Rig.from_file(rig), warn_partial=False)
            conditions = tmp / f"{name}-bc.npz"
            np.savez(conditions, b=bcs.b, bc=bcs.bc)
            # libigl loads the mesh it is given; for a surface that is the tet mesh we produced.
            igl_mesh = domain if tet else mesh
            W_igl = tmp / f"{name}-igl.npy"
            theirs = min(run([sys.executable, "-c", LIBIGL_SCRIPT, str(igl_mesh), str(conditions), str(W_igl)])
                         for _ in range(args.repeat))
            P = WeightProblem.build(V, T, bcs.b, bcs.bc)
            raw = read_matrix(domain.with_suffix(".dmat"))
            Wi = np.load(W_igl)
            e_ours, e_igl = P.energy(raw), P.energy(Wi)
            rows.append(dict(case=name, vertices=len(V), handles=raw.shape[1], ours=ours, libigl=theirs,
                             ratio=theirs / ours, gap=float(np.max((e_ours - e_igl) / e_igl)),
                             wmin=float(raw.min()), wmax=float(raw.max()), igl_min=float(Wi.min()),
                             kkt=rep["solver"]["max_kkt_residual"],
                             dual=max(rep["solver"].get("duality_gap", [float("nan")]))))
            print(f"done {name}", file=sys.stderr, flush=True)
    head = (f"{'case':<20} {'vertices':>8} {'handles':>7} {'ours s':>8} {'libigl s':>9} {'ratio':>6} "
            f"{'energy gap':>11} {'min w':>6} {'max w':>6} {'igl min w':>10} {'KKT':>9} {'dual gap':>9}")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['case']:<20} {r['vertices']:>8} {r['handles']:>7} {r['ours']:>8.2f} {r['libigl']:>9.2f} "
              f"{r['ratio']:>6.2f} {r['gap']:>11.2e} {r['wmin']:>6.2f} {r['wmax']:>6.2f} {r['igl_min']:>10.2e} "
              f"{r['kkt']:>9.1e} {r['dual']:>9.1e}")
    print("\nenergy gap = max over handles of (E_ours - E_libigl) / E_libigl (negative: ours is lower)")


if __name__ == "__main__":
    main()
