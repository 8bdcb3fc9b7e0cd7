"""bbw weights against libigl's igl.bbw on the shared cases and two generated ones, side by side in one run.

Each side runs as a whole process, as a user would run it:
  ours:   bbw weights MESH --handles RIG --raw -o W.dmat (timed: the command as a user runs it),
          then, untimed, with --json R.json --volume DOMAIN.mesh for the report and the mesh the weights
          were computed on
  libigl: a Python process that loads the same mesh (the tet mesh ours produced, for a surface that needs
          tetrahedralizing) and the same boundary conditions, and runs igl.bbw with default settings.
Both processes run with Python's default of caching bytecode (an environment that turns it off,
PYTHONDONTWRITEBYTECODE, would have ours compile its modules afresh at every start, about 0.1 s).
Both sides solve the identical problem (libigl's own igl.boundary_conditions differs from ours only at
joints that the mesh misses by a rounding error; see the README), and both weight sets are scored with
the same energy matrix.

Times, each the best of --repeat runs, made round by round (each side once per round, so that the
machine's slower spells fall on both alike), after one untimed run of ours that writes libigl's inputs:
  ours s          the whole ``bbw weights`` process (start-up, reading, TetGen for a surface, solve, writing)
  libigl s        the whole libigl process (start-up, imports, reading the mesh and conditions, igl.bbw, saving)
  ratio           libigl s / ours s
  ours solve s    the weight method alone inside ours: ``timings.solve`` of the --json report (the run
                  with --json is repeated --repeat times for it); energy assembly included, reading,
                  meshing and the boundary conditions not
  igl.bbw call s  the ``igl.bbw(...)`` call alone inside the libigl process (time.perf_counter around it)
  call / solve    igl.bbw call s / ours solve s

Cases: every case of ../shared/data/cases.json, and two generated ones with few handles whose weights
each cover a large part of the shape (inputs written to the run's temporary folder):
  limb-3bones-3d   the built-in 3-D limb (bbweights.examples.limb_3d: 1,986 surface vertices, bones
                   upper arm, forearm, hand), its surface and rig written as .obj and .tgf; bbw weights
                   tetrahedralizes it with --tetgen pq2a<V> (no 'Y': TetGen refines the surface too, as
                   benchmarks/scaling.py does), V = the enclosed volume / 15,000: about 6,800 volume
                   vertices. libigl gets the tet mesh ours wrote. Needs no shared data.
  hand-4points-3d  the shared hand tet mesh (hand.mesh, 7,234 vertices) with 4 point handles in place of
                   its skeleton: farthest-point sampling (Euclidean) of its vertices, starting from the
                   vertex with the smallest x, written as a point-only .tgf. Skipped, with the reason
                   printed, where ../shared/data is absent.
The default runs all of them; where ../shared/data is absent, only the cases that need none.

    python benchmarks/bbw_vs_libigl.py [--cases NAME ...] [--repeat N]

Needs the benchmark extra (pip install -e '.[bench]'); the shared cases need ../shared/data.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
GENERATED = ("limb-3bones-3d", "hand-4points-3d")
# The limb's TetGen volume bound: its enclosed volume over this (about 6,800 volume vertices).
LIMB_VOLUME_DIVISOR = 15_000
HAND_POINTS = 4

LIBIGL_SCRIPT = r"""
import json, sys, time, numpy as np, igl
mesh, conditions, out, timing = sys.argv[1:5]
if mesh.endswith('.mesh'):
    V, T, F = igl.readMESH(mesh)
    if T.size == 0:
        V, T = V[:, :2], F
else:
    V, T = igl.read_triangle_mesh(mesh)
    V = V[:, :2] if np.ptp(V[:, 2]) == 0 else V
bcs = np.load(conditions)
T, b, bc = T.astype(np.int64), bcs["b"].astype(np.int64), bcs["bc"]
t = time.perf_counter()
W = igl.bbw(V, T, b, bc)
seconds = time.perf_counter() - t
np.save(out, W)
with open(timing, "w") as f:
    json.dump({"seconds": seconds}, f)
"""


ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


@dataclass(frozen=True)
class Case:
    """One benchmark case: a mesh (tet mesh, 2-D mesh or closed surface) and its rig, as files."""

    name: str
    mesh: Path
    handles: Path
    switches: str | None = None  # TetGen switches for a surface (None: MESH is the domain itself)
    samples_per_bone: int = 10


class Unavailable(Exception):
    """A case whose inputs cannot be made here; the message says why."""


def bbw_command() -> str:
    """The ``bbw`` script beside this interpreter (a venv's python run without activating it), else on PATH."""
    beside = Path(sys.executable).with_name("bbw")
    found = str(beside) if beside.exists() else shutil.which("bbw")
    if found is None:
        sys.exit("the bbw command is not installed (pip install -e '.[bench]')")
    return found


def run(cmd: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV)
    return time.perf_counter() - t


def shared_cases() -> dict[str, Case]:
    """The cases of ../shared/data/cases.json (none where it is absent)."""
    if not (DATA / "cases.json").exists():
        return {}
    cases = {}
    for name, c in json.loads((DATA / "cases.json").read_text()).items():
        tet = c.get("tetgen", {})
        cases[name] = Case(name=name, mesh=DATA / c.get("mesh", c.get("surface")), handles=DATA / c["handles"],
                           switches=tet["switches"].replace("Q", "") if tet else None,
                           samples_per_bone=tet.get("samples_per_bone", 10))
    return cases


def limb_case(tmp: Path) -> Case:
    """``limb-3bones-3d``: the built-in limb surface and its 3 bones, written to ``tmp``."""
    from bbweights.examples import limb_3d
    from bbweights.io import write_mesh

    ex = limb_3d()
    V, F = ex.vertices, ex.faces
    enclosed = float(np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6.0)
    bound = np.format_float_positional(enclosed / LIMB_VOLUME_DIVISOR, precision=4, unique=False, fractional=False,
                                       trim="-")
    mesh, rig = tmp / "limb.obj", tmp / "limb.tgf"
    write_mesh(mesh, V, F=F)
    ex.rig.to_file(rig)
    return Case(name="limb-3bones-3d", mesh=mesh, handles=rig, switches=f"pq2a{bound}")


def farthest_points(X: np.ndarray, k: int, start: int) -> np.ndarray:
    """Indices of ``k`` rows of ``X`` by farthest-point sampling from row ``start`` (ties: the first)."""
    chosen = [start]
    dist = np.linalg.norm(X - X[start], axis=1)
    while len(chosen) < k:
        chosen.append(int(np.argmax(dist)))
        dist = np.minimum(dist, np.linalg.norm(X - X[chosen[-1]], axis=1))
    return np.asarray(chosen)


def hand_points_case(tmp: Path) -> Case:
    """``hand-4points-3d``: the shared hand tet mesh with 4 far-apart vertices as point handles."""
    mesh = DATA / "hand.mesh"
    if not mesh.exists():
        raise Unavailable(f"needs {mesh} (the shared data), which is absent")
    from bbweights.io import read_mesh, write_tgf

    V = read_mesh(mesh).vertices
    picked = farthest_points(V, HAND_POINTS, int(np.argmin(V[:, 0])))
    rig = tmp / "hand-4points.tgf"
    write_tgf(rig, V[picked])
    return Case(name="hand-4points-3d", mesh=mesh, handles=rig)


def generated_case(name: str, tmp: Path) -> Case:
    """The generated case ``name`` (one of GENERATED), its inputs written to ``tmp``. Raises Unavailable."""
    return limb_case(tmp) if name == "limb-3bones-3d" else hand_points_case(tmp)


def compare(case: Case, tmp: Path, repeat: int, bbw: str) -> dict:
    """Run both sides on ``case`` (best of ``repeat`` runs each; ``bbw``: the command) and return the table row."""
    from bbweights.io import read_matrix, read_mesh
    from bbweights.methods import WeightProblem
    from bbweights.rig import Rig, boundary_conditions

    name = case.name
    W_ours, report, domain = tmp / f"{name}.dmat", tmp / f"{name}.json", tmp / f"{name}-domain.mesh"
    cmd = [bbw, "weights", str(case.mesh), "--handles", str(case.handles), "--raw", "-o", str(W_ours), "--quiet"]
    if case.switches is not None:
        cmd += ["--tetgen", case.switches, "--samples-per-bone", str(case.samples_per_bone)]
    # A first run with the report and the volume mesh (TetGen's output, for a surface) makes libigl's
    # inputs; it is not timed. Then round by round, each side once (a slow spell of the machine slows both
    # alike): ours as the command, ours again with the report for its solve time (writing the
    # report and the volume costs time the command does not ask for: a separate run, the same solve), libigl.
    extra = ["--json", str(report), "--volume", str(domain)]
    run(cmd + extra)
    rep = json.loads(report.read_text())
    dom = read_mesh(domain)
    dim = rep["dimension"]
    V = dom.vertices[:, :dim]
    T = dom.tetrahedra if dim == 3 else dom.triangles
    bcs = boundary_conditions(V, Rig.from_file(case.handles), warn_partial=False)
    conditions = tmp / f"{name}-bc.npz"
    np.savez(conditions, b=bcs.b, bc=bcs.bc)
    # libigl loads the mesh it is given; for a surface that is the tet mesh we produced.
    igl_mesh = domain if case.switches is not None else case.mesh
    W_igl, timing = tmp / f"{name}-igl.npy", tmp / f"{name}-igl-call.json"
    ours, solves, theirs, calls = [], [], [], []
    for _ in range(repeat):
        ours.append(run(cmd))
        run(cmd + extra)
        rep = json.loads(report.read_text())
        solves.append(rep["timings"]["solve"])
        theirs.append(run([sys.executable, "-c", LIBIGL_SCRIPT, str(igl_mesh), str(conditions), str(W_igl),
                           str(timing)]))
        calls.append(json.loads(timing.read_text())["seconds"])
    ours = min(ours)
    P = WeightProblem.build(V, T, bcs.b, bcs.bc)
    raw = read_matrix(domain.with_suffix(".dmat"))
    Wi = np.load(W_igl)
    e_ours, e_igl = P.energy(raw), P.energy(Wi)
    return dict(case=name, vertices=len(V), handles=raw.shape[1], ours=ours, libigl=min(theirs),
                ratio=min(theirs) / ours, solve=min(solves), call=min(calls), call_ratio=min(calls) / min(solves),
                gap=float(np.max((e_ours - e_igl) / e_igl)),
                wmin=float(raw.min()), wmax=float(raw.max()), igl_min=float(Wi.min()),
                kkt=rep["solver"]["max_kkt_residual"],
                dual=max(rep["solver"].get("duality_gap", [float("nan")])))


def print_table(rows: list[dict]) -> None:
    head = (f"{'case':<20} {'vertices':>8} {'handles':>7} {'ours s':>8} {'libigl s':>9} {'ratio':>6} "
            f"{'ours solve s':>12} {'igl.bbw call s':>14} {'call / solve':>12} "
            f"{'energy gap':>11} {'min w':>6} {'max w':>6} {'igl min w':>10} {'KKT':>9} {'dual gap':>9}")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['case']:<20} {r['vertices']:>8} {r['handles']:>7} {r['ours']:>8.2f} {r['libigl']:>9.2f} "
              f"{r['ratio']:>6.2f} {r['solve']:>12.2f} {r['call']:>14.2f} {r['call_ratio']:>12.2f} "
              f"{r['gap']:>11.2e} {r['wmin']:>6.2f} {r['wmax']:>6.2f} {r['igl_min']:>10.2e} "
              f"{r['kkt']:>9.1e} {r['dual']:>9.1e}")
    print("\nratio = libigl s / ours s (whole processes); call / solve = igl.bbw call s / ours solve s")
    print("energy gap = max over handles of (E_ours - E_libigl) / E_libigl (negative: ours is lower)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="*",
                    help=f"case names (default: all; generated: {', '.join(GENERATED)})")
    ap.add_argument("--repeat", type=int, default=1, help="runs per side; the best time is reported")
    args = ap.parse_args()
    if args.repeat < 1:
        ap.error("--repeat must be at least 1")
    shared = shared_cases()
    if not shared:
        print(f"shared data not found at {DATA}: only the generated cases that need none can run",
              file=sys.stderr)
    names = args.cases or [*shared, *GENERATED]
    unknown = [n for n in names if n not in shared and n not in GENERATED]
    if unknown:
        known = ", ".join([*shared, *GENERATED])
        sys.exit(f"unknown case{'s' if len(unknown) > 1 else ''} {', '.join(unknown)}"
                 f"{' (the shared data is absent)' if not shared else ''}; known: {known}")
    bbw = bbw_command()
    rows, skipped = [], []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name in names:
            try:
                case = shared[name] if name in shared else generated_case(name, tmp)
            except Unavailable as exc:
                skipped.append(f"skipped {name}: {exc}")
                print(skipped[-1], file=sys.stderr, flush=True)
                continue
            rows.append(compare(case, tmp, args.repeat, bbw))
            print(f"done {name}", file=sys.stderr, flush=True)
    if rows:
        print_table(rows)
    else:
        print("no case ran")
    for line in skipped:
        print(line)


if __name__ == "__main__":
    main()
