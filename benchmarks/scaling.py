"""Solve time and peak memory of our weight solves against the number of vertices.

Domains come from the built-in examples, meshed ever finer with their own rigs embedded:

  2-D: ``character_2d()`` (11 handles) through ``triangulate_outline(..., max_area=a)`` (Triangle,
       30 degree minimum angle); vertex counts follow about ``0.8 area / a`` once that outgrows the 400 outline points.
  3-D: ``limb_3d()`` (3 bones) through ``tetrahedralize_surface(..., switches="pq2", max_volume=v)``.
       ``--bones N`` re-rigs the limb with a chain of N equal bones along its 3-bone skeleton (a
       tentacle-like rig: each weight then covers a short stretch of the limb).
       The limb surface has 1,986 vertices. With the pipeline's default 'pq2Y' TetGen may not split the
       surface, so refinement only fills the interior (2,503 vertices unbounded, 24,641 at volume / 1e5,
       surface still 1,986): real growth, but ever more graded towards a fixed, coarse boundary. Without
       'Y' TetGen splits surface triangles too (input vertices keep their place and index), so the mesh
       refines uniformly: 3,047 vertices unbounded (2,439 on the surface), 11,304 at volume / 3e4 (4,152),
       33,531 at volume / 1e5 (8,241), 95,230 at volume / 3e5. That is what this script uses.

Target sizes follow 1k, 2k, 5k, 10k, 20k, ... up to ``--max-vertices`` (plus the limit itself when the
series stops below 2/3 of it); the mesh bound for each target is found by a few secant steps in log-log
space, and a size closer than 15 % to the previous one (the coarsest 3-D mesh has ~3k vertices) is
dropped. Each solve runs in a fresh Python process on the saved mesh and boundary conditions:

  bbw         bounded_biharmonic_weights(V, T, b, bc)          one box-constrained QP per handle
  bbw-pou     bounded_biharmonic_weights(..., partition_of_unity=True)   one coupled QP
  biharmonic  k_harmonic_weights(V, T, b, bc, order=2)         unconstrained, one factorization

"seconds" is the wall time of that call alone inside the child (energy assembly included, meshing
and process start-up not); "peak MB" is the child's own peak resident set (ru_maxrss, MiB), which
includes the interpreter, numpy/scipy and the loaded inputs -- "base MB" is that peak just before the
call. The per-handle "bbw" solve forks worker processes (one per core, at most one per handle) once
``H.nnz * handles`` exceeds ``bbweights.solvers.parallel.MIN_PARALLEL_WORK`` (BoxQP's default
``workers=None``): its columns are then solved there,
in parallel, and the child's own peak drops. "worker MB" is the largest worker's peak (RUSAGE_CHILDREN
of the child; '-' where none ran); a forked worker shares the child's pages, so the two do not add up.
The plot's memory panel shows the larger of the two, the biggest single process. Once a run exceeds
``--timeout`` (whole child process), the larger sizes of that solve in that dimension are skipped.

    python benchmarks/scaling.py [--dims 2 3] [--solves bbw bbw-pou biharmonic]
                                 [--max-vertices N [N3]] [--min-vertices N] [--at-least] [--bones N]
                                 [--timeout S] [--plot PATH]

The defaults (12,000 vertices in 2-D, 8,000 in 3-D, 300 s) took 4-5 minutes on two cores.

``--grid N`` runs one large case instead, stage by stage: a square grid of about N vertices (two
triangles per cell; the side rounded up to 2^L m + 1, so that coarser grids of every other row and column
nest in it down to at most ``NESTED_COARSEST`` vertices) with 4 point handles at its quarter points, the
per-handle bbw solve (:class:`~bbweights.solvers.box_qp.BoxQP`, as ``bbw weights`` runs it) in a fresh
process. With ``--grid-start nested`` (the default) the coarsest grid is solved from the unconstrained
start and each finer one from the coarser one's weights, interpolated on its triangles (``warm_start``);
``none`` starts the large grid from the unconstrained solution. It prints, per stage (the coarser grids,
mesh, assembly, the solver's memory plan, the factorization of the whole matrix and the start, the
columns' active-set steps), the seconds, the process's own peak resident set (VmHWM, reset at each stage)
and the job's peak (the proportional set size of the process and its forked workers, summed, sampled
every 0.2 s, so shared pages count once). ``--grid-workers`` sets the processes (default: the solver's
choice, which memory may lower) and ``--max-steps K`` stops each column after K active-set steps:

    python benchmarks/scaling.py --grid 2000000 [--grid-start nested|none] [--max-steps K] [--grid-workers 1]
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SOLVES = ("bbw", "bbw-pou", "biharmonic")
DEFAULT_MAX_VERTICES = {2: 12_000, 3: 8_000}
TETGEN_SWITCHES = "pq2"
# Sizes nearer than this (relative) to the previous one are dropped, and a calibrated mesh this
# close to its target is accepted.
SIZE_TOLERANCE = 0.15

CHILD_SCRIPT = r"""
import json, resource, sys, time
import numpy as np
from bbweights.methods import bounded_biharmonic_weights, k_harmonic_weights

inputs, solve, out = sys.argv[1:4]
# ru_maxrss is KiB on Linux, bytes on macOS.
unit = 1.0 / 1024 ** 2 if sys.platform == "darwin" else 1.0 / 1024
with np.load(inputs) as d:
    V, T, b, bc = d["V"], d["T"], d["b"], d["bc"]
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * unit
t = time.perf_counter()
if solve == "biharmonic":
    r = k_harmonic_weights(V, T, b, bc, order=2)
else:
    r = bounded_biharmonic_weights(V, T, b, bc, partition_of_unity=solve == "bbw-pou")
seconds = time.perf_counter() - t
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * unit
# The per-handle solve may fork worker processes (they are joined by now): the largest one's peak.
workers = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * unit
with open(out, "w") as f:
    json.dump({"seconds": seconds, "peak_mb": peak, "base_mb": base, "worker_mb": workers}, f)
"""


GRID_SCRIPT = r"""
import json, os, re, sys, threading, time
import numpy as np
from bbweights.methods.problem import WeightProblem
from bbweights.solvers.box_qp import BoxQP, BoxQPOptions

side, workers, max_steps, out, start = int(sys.argv[1]), sys.argv[2], int(sys.argv[3]), sys.argv[4], sys.argv[5]
NESTED_COARSEST = int(sys.argv[6])
workers = None if workers == "auto" else int(workers)
MB = 1024.0

def status(key, pid="self"):
    with open(f"/proc/{pid}/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith(key + ":")) / MB

def children():
    pids = []
    for task in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{task}/children") as f:
                pids += f.read().split()
        except OSError:
            pass
    return pids

def pss(pid):
    try:
        with open(f"/proc/{pid}/smaps_rollup") as f:
            return next(int(line.split()[1]) for line in f if line.startswith("Pss:")) / MB
    except (OSError, StopIteration):
        return 0.0

peak = {"job": 0.0, "worker": 0.0}
def sample():
    while True:
        kids = children()
        peak["job"] = max(peak["job"], pss("self") + sum(pss(k) for k in kids))
        for k in kids:
            try:
                peak["worker"] = max(peak["worker"], status("VmRSS", k))
            except (OSError, StopIteration):
                pass
        time.sleep(0.2)
threading.Thread(target=sample, daemon=True).start()

stages, notes = [], []
clock = {"t": time.perf_counter(), "name": None}
def begin(name):
    now = time.perf_counter()
    if clock["name"] is not None:
        stages.append({"stage": clock["name"], "seconds": now - clock["t"], "peak_mb": status("VmHWM"),
                       "job_mb": max(peak["job"], pss("self")), "worker_mb": peak["worker"]})
    with open("/proc/self/clear_refs", "w") as f:  # VmHWM from here on
        f.write("5")
    peak["job"], peak["worker"] = 0.0, 0.0
    clock.update(t=now, name=name)

def grid_vertices(side):
    x = np.linspace(0.0, 1.0, side)
    return np.column_stack([np.tile(x, side), np.repeat(x, side)])

def grid(side):
    V = grid_vertices(side)
    idx = np.arange(side * side).reshape(side, side)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    T = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    q = [side // 4, 3 * side // 4]
    return V, T, np.array([i * side + j for i in q for j in q])

levels = []
if start == "nested":
    # Coarser grids of the same square, each about a quarter of the next: the coarsest solved from the
    # unconstrained start, each finer one from the coarser one's weights, interpolated on its triangles.
    from bbweights.domain.coarsen import CoarseMesh
    from bbweights.methods import bounded_biharmonic_weights
    begin("coarser grids")
    sides = [side]  # each the next one's every other row and column (side = 2 * coarser side - 1)
    while sides[-1] % 2 and sides[-1] ** 2 > NESTED_COARSEST:
        sides.append((sides[-1] + 1) // 2)
    W = None
    for s in reversed(sides[1:]):
        Vc, Tc, hc = grid(s)
        t = time.perf_counter()
        r = bounded_biharmonic_weights(Vc, Tc, hc, np.eye(4), normalize=False, coarse_start=False, warm_start=W,
                                       options=BoxQPOptions(workers=workers, max_iter=max_steps, fallback=None))
        levels.append({"vertices": s * s, "seconds": time.perf_counter() - t, "steps": [int(k) for k in r.solver.iterations]})
        print(f"  coarser grid {s} x {s}: {levels[-1]['steps']} steps, {levels[-1]['seconds']:.1f} s", file=sys.stderr, flush=True)
        nxt = sides[sides.index(s) - 1]
        W = CoarseMesh(Vc, Tc, hc).interpolation(grid_vertices(nxt)) @ r.raw
    X0 = W
else:
    X0 = None
begin("mesh")
V, T, handles = grid(side)
begin("assembly")
P = WeightProblem.build(V, T, handles, np.eye(4))
del V, T
if X0 is not None:
    X0 = X0[P.free]
begin("memory plan")
processes = {"n": 1}
def progress(done, total, message):
    starting = re.search(r"starting, in (\d+) process", message)
    if "factoring the" in message and clock["name"] == "memory plan":
        begin("factorization and start")
    elif starting:
        begin("columns")
        processes["n"] = int(starting.group(1))
    if "none yet" in message or starting:
        notes.append(message.partition(": ")[2])
    print(f"  [{time.perf_counter() - t0:8.1f} s] {done}/{total} {message}", file=sys.stderr, flush=True)
t0 = time.perf_counter()
options = BoxQPOptions(workers=workers, max_iter=max_steps, fallback=None)
r = BoxQP(P.H, options, laplacian=P.laplacian).solve(P.F, x0=X0, offset=P.fixed_energy, progress=progress)
begin(None)
column_seconds = stages[-1]["seconds"] if stages[-1]["stage"] == "columns" else float("nan")
with open(out, "w") as f:
    json.dump({"vertices": side * side, "unknowns": int(P.H.shape[0]), "stages": stages, "notes": notes,
               "steps": [int(s) for s in r.iterations], "factorizations": int(r.factorizations),
               "column_seconds": column_seconds, "processes": processes["n"], "converged": bool(r.success),
               "levels": levels, "gap": float(r.duality_gap.max())}, f)
"""

# The --grid case's nested start: coarser grids down to at most this many vertices.
NESTED_COARSEST = 40_000


def run_grid(vertices: int, workers: int | None, max_steps: int, timeout: float, start: str) -> None:
    """The ``--grid`` case (see the module docstring): run it in a fresh process and print its stages."""
    side = math.ceil(math.sqrt(vertices))
    if start == "nested":  # the next side of the form 2^L m + 1 whose coarsest grid has at most NESTED_COARSEST
        levels = 0
        while ((side - 2) // 2 ** levels + 2) ** 2 > NESTED_COARSEST:
            levels += 1
        side = -(-(side - 1) // 2 ** levels) * 2 ** levels + 1
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "grid.json"
        cmd = [sys.executable, "-c", GRID_SCRIPT, str(side), "auto" if workers is None else str(workers),
               str(max_steps), str(out), start, str(NESTED_COARSEST)]
        try:
            proc = subprocess.run(cmd, stderr=None, timeout=timeout)
        except subprocess.TimeoutExpired:
            print(f"timed out (> {timeout:g} s)")
            return
        if proc.returncode != 0:
            print(f"failed: exit status {proc.returncode}")
            return
        r = json.loads(out.read_text())
    print(f"\n2-D grid {side} x {side}: {r['vertices']:,} vertices ({r['unknowns']:,} unknowns), 4 point handles, "
          f"per-handle bbw, at most {max_steps} active-set steps per column, "
          + ("from the unconstrained start" if start == "none" else "started from coarser grids:"))
    for level in r["levels"]:
        print(f"  coarser grid of {level['vertices']:,} vertices: {level['seconds']:.1f} s, active-set steps "
              f"{level['steps']}")
    for note in r["notes"]:
        print(f"  solver: {note}")
    head = f"{'stage':<24} {'seconds':>9} {'peak MB':>9} {'job MB':>9} {'worker MB':>9}"
    print(head)
    print("-" * len(head))
    for st in r["stages"]:
        worker = f"{st['worker_mb']:>9.0f}" if st["worker_mb"] > 0 else f"{'-':>9}"
        print(f"{st['stage']:<24} {st['seconds']:>9.1f} {st['peak_mb']:>9.0f} {st['job_mb']:>9.0f} {worker}")
    total = sum(r["steps"])
    per_step = r["column_seconds"] * r["processes"] / max(total, 1)
    print(f"\nactive-set steps per column {r['steps']} ({r['factorizations']} factorizations) in "
          f"{r['processes']} process{'es' if r['processes'] > 1 else ''}: {per_step:.3g} s per step and process, "
          f"{'converged' if r['converged'] else 'not converged (step cap)'} (largest certified gap {r['gap']:.2g})")


def target_sizes(limit: int) -> list[int]:
    """1k, 2k, 5k, 10k, ... up to ``limit``, plus ``limit`` when the series ends below 2/3 of it."""
    sizes, decade = [], 1000
    while decade <= limit:
        sizes += [s for s in (decade, 2 * decade, 5 * decade) if s <= limit]
        decade *= 10
    if not sizes or 1.5 * sizes[-1] < limit:
        sizes.append(limit)
    return sizes


def calibrate(make, target: int, guess: float, tries: int = 6, at_least: bool = False):
    """The mesh from ``make(bound)`` whose vertex count is nearest ``target``, by secant steps in log-log.

    ``at_least`` accepts only meshes of ``target`` vertices or more (aiming a little above it), so that a
    target such as the issue's 100,000 vertices is met rather than approached; the largest mesh made
    stands in when none reaches it.
    """
    aim = target * (1 + SIZE_TOLERANCE / 4) if at_least else target
    best, last, largest = None, None, None
    bound = guess
    for _ in range(tries):
        mesh = make(bound)
        n = len(mesh[0])
        if largest is None or n > len(largest[0]):
            largest = mesh
        qualifies = n >= target or not at_least
        if qualifies and (best is None or abs(math.log(n / aim)) < abs(math.log(len(best[0]) / aim))):
            best = mesh
        if qualifies and abs(n / aim - 1) <= SIZE_TOLERANCE / 2:
            break
        # Vertex count ~ bound^slope with slope about -1; flatter near the coarsest mesh.
        slope = -1.0
        if last is not None and last[0] != bound and last[1] != n:
            slope = math.log(n / last[1]) / math.log(bound / last[0])
        slope = min(max(slope, -1.5), -0.2)
        last = (bound, n)
        bound *= (aim / n) ** (1 / slope)
    return best if best is not None else largest


def chain_rig(rig, n: int):
    """``rig``'s bone chain resampled into ``n`` bones of equal length (the joints stay on the chain)."""
    from bbweights.rig import Rig

    P = rig.joints[np.r_[rig.bones[:, 0], rig.bones[-1, 1]]]  # the chain's joints, in order
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))]
    t = np.linspace(0.0, s[-1], n + 1)
    joints = np.column_stack([np.interp(t, s, P[:, k]) for k in range(P.shape[1])])
    return Rig(joints=joints, bones=np.column_stack([np.arange(n), np.arange(1, n + 1)]))


def domains(dim: int, limit: int, bones: int | None = None, least: int = 0, at_least: bool = False):
    """Yield ``(V, T, rig)`` meshes of the dimension's example, growing towards ``limit`` vertices.

    ``bones`` re-rigs the 3-D limb (:func:`chain_rig`); targets below ``least`` vertices are skipped;
    ``at_least`` makes every mesh at least its target size (:func:`calibrate`).
    """
    from bbweights.domain import tetrahedralize_surface, triangulate_outline
    from bbweights.examples import character_2d, limb_3d
    from bbweights.geometry import simplex_signed_volumes

    if dim == 2:
        ex = character_2d()

        def make(bound):
            return triangulate_outline(ex.outline, rig=ex.rig, max_area=bound)
        V, F = make(None)
        measure = float(simplex_signed_volumes(V, F).sum())
        coarsest, per_vertex = None, 0.8  # vertices ~ 0.8 area / max_area
    else:
        ex = limb_3d()
        if bones:
            ex = dataclasses.replace(ex, rig=chain_rig(ex.rig, bones))

        def make(bound):
            m = tetrahedralize_surface(ex.vertices, ex.faces, ex.rig, switches=TETGEN_SWITCHES,
                                       max_volume=bound)
            return m.vertices, m.tetrahedra
        coarsest = make(None)
        measure = float(simplex_signed_volumes(*coarsest).sum())
        per_vertex = 0.33  # vertices ~ 0.33 volume / max_volume beyond the unbounded mesh
    previous = 0
    for target in target_sizes(limit):
        if target < least:
            continue
        if coarsest is not None and len(coarsest[0]) >= (1 - SIZE_TOLERANCE) * target:
            mesh = coarsest  # no volume bound: TetGen's quality refinement alone
        else:
            mesh = calibrate(make, target, per_vertex * measure / target, at_least=at_least)
        n = len(mesh[0])
        if n > (1 + SIZE_TOLERANCE) * limit or n < (1 + SIZE_TOLERANCE) * previous:
            continue
        previous = n
        yield mesh[0], mesh[1], ex.rig


def run_solve(inputs: Path, solve: str, timeout: float) -> dict:
    """One solve in a fresh interpreter; its figures, or ``{"status": "timed out" | "failed: ..."}``."""
    out = inputs.with_name(f"{inputs.stem}-{solve}.json")
    try:
        proc = subprocess.run([sys.executable, "-c", CHILD_SCRIPT, str(inputs), solve, str(out)],
                              capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"status": "timed out"}
    if proc.returncode != 0:
        lines = proc.stderr.strip().splitlines() or [f"exit status {proc.returncode}"]
        return {"status": "failed", "error": lines[-1]}
    return {"status": "ok", **json.loads(out.read_text())}


def print_table(rows: list[dict], timeout: float) -> None:
    head = (f"{'dim':>3} {'vertices':>8} {'elements':>8} {'handles':>7} {'solve':<10} {'seconds':>9} "
            f"{'peak MB':>8} {'base MB':>8} {'worker MB':>9}")
    print(head)
    print("-" * len(head))
    for r in rows:
        left = f"{r['dim']:>3} {r['vertices']:>8} {r['elements']:>8} {r['handles']:>7} {r['solve']:<10}"
        if r["status"] == "ok":
            workers = f"{r['worker_mb']:>9.0f}" if r["worker_mb"] > 0 else f"{'-':>9}"
            print(f"{left} {r['seconds']:>9.3f} {r['peak_mb']:>8.0f} {r['base_mb']:>8.0f} {workers}")
        elif r["status"] == "timed out":
            print(f"{left} {'timed out':>9} (> {timeout:g} s)")
        elif r["status"] == "skipped":
            print(f"{left} {'skipped':>9} (a smaller size timed out)")
        else:
            print(f"{left} {'failed':>9} {r['error']}")
    print("\nfitted exponent p in seconds ~ vertices^p (least squares over the completed sizes):")
    for dim in sorted({r["dim"] for r in rows}):
        for solve in SOLVES:
            done = [r for r in rows if r["dim"] == dim and r["solve"] == solve and r["status"] == "ok"]
            if len(done) >= 2:
                p = np.polyfit(np.log([r["vertices"] for r in done]), np.log([r["seconds"] for r in done]), 1)[0]
                print(f"  {dim}-D {solve:<10} p = {p:.2f}  ({len(done)} sizes)")


def plot(rows: list[dict], path: Path, timeout: float) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4.6), layout="constrained")
    FigureCanvasAgg(fig)
    ax_t, ax_m = fig.subplots(1, 2)
    colors = {"bbw": "tab:blue", "bbw-pou": "tab:red", "biharmonic": "tab:green"}
    styles = {2: ("-", "o"), 3: ("--", "s")}
    for dim in sorted({r["dim"] for r in rows}):
        line, marker = styles[dim]
        for solve in SOLVES:
            sel = [r for r in rows if r["dim"] == dim and r["solve"] == solve]
            done = [r for r in sel if r["status"] == "ok"]
            late = [r["vertices"] for r in sel if r["status"] == "timed out"]
            if late:
                ax_t.plot(late, [timeout] * len(late), linestyle="none", marker="x", markersize=9,
                          color=colors[solve])
            if done:
                x = [r["vertices"] for r in done]
                kw = dict(color=colors[solve], linestyle=line, marker=marker, label=f"{dim}-D {solve}")
                ax_t.plot(x, [r["seconds"] for r in done], **kw)
                # A forked worker may outgrow the process that forked it: show the larger.
                ax_m.plot(x, [max(r["peak_mb"], r["worker_mb"]) for r in done], **kw)
    if any(r["status"] == "timed out" for r in rows):
        ax_t.axhline(timeout, color="0.6", linewidth=0.8, linestyle=":")
        ax_t.annotate(f"timeout {timeout:g} s (x: timed out)", (0.02, 0.97), xycoords="axes fraction",
                      va="top", fontsize=8, color="0.4")
    panels = ((ax_t, "solve seconds", "Solve time"),
              (ax_m, "peak RSS (MiB)", "Peak memory (largest single process)"))
    for ax, label, title in panels:
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("vertices")
        ax.set_ylabel(label)
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
    ax_t.legend(fontsize=8)
    fig.savefig(path, dpi=120)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dims", nargs="+", type=int, choices=(2, 3), default=[2, 3])
    ap.add_argument("--solves", nargs="+", choices=SOLVES, default=list(SOLVES))
    ap.add_argument("--max-vertices", nargs="+", type=int, metavar="N",
                    help="largest mesh: one value for every dimension, or two for 2-D and 3-D "
                         f"(default {DEFAULT_MAX_VERTICES[2]} and {DEFAULT_MAX_VERTICES[3]})")
    ap.add_argument("--min-vertices", type=int, default=0, metavar="N",
                    help="skip the target sizes below N vertices")
    ap.add_argument("--bones", type=int, default=None, metavar="N",
                    help="3-D: rig the limb with a chain of N bones instead of its 3")
    ap.add_argument("--at-least", action="store_true",
                    help="mesh each target size to at least that many vertices instead of the nearest count")
    ap.add_argument("--timeout", type=float, default=300.0,
                    help="seconds per run; larger sizes of a solve are skipped after one exceeds it")
    ap.add_argument("--plot", default="scaling.png", help="PNG to write ('' for none)")
    ap.add_argument("--grid", type=int, default=None, metavar="N",
                    help="instead of the series: one 2-D grid of about N vertices with 4 point handles, stage by "
                         "stage (time and peak memory)")
    ap.add_argument("--grid-workers", type=int, default=None, metavar="W",
                    help="--grid: worker processes (default: the solver's choice)")
    ap.add_argument("--max-steps", type=int, default=300, metavar="K",
                    help="--grid: active-set steps per column at most (default 300, the solver's)")
    ap.add_argument("--grid-start", choices=["nested", "none"], default="nested",
                    help="--grid: start from the weights of coarser grids (each a quarter of the next), or from "
                         "the unconstrained solution")
    args = ap.parse_args()
    if args.grid is not None:
        if args.grid < 100 or args.max_steps < 1:
            ap.error("--grid takes at least 100 vertices, --max-steps at least 1")
        run_grid(args.grid, args.grid_workers, args.max_steps, args.timeout, args.grid_start)
        return
    limits = dict(DEFAULT_MAX_VERTICES)
    if args.max_vertices:
        if len(args.max_vertices) > 2 or min(args.max_vertices) < 100:
            ap.error("--max-vertices takes one or two values of at least 100")
        limits = {2: args.max_vertices[0], 3: args.max_vertices[-1]}
    if args.timeout <= 0:
        ap.error("--timeout must be positive")
    if args.bones is not None and args.bones < 1:
        ap.error("--bones must be at least 1")
    from bbweights.errors import BBWError
    from bbweights.rig import boundary_conditions

    start = time.perf_counter()
    rows: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp:
        for dim in args.dims:
            late: set[str] = set()
            try:
                meshes = list(domains(dim, limits[dim], args.bones, args.min_vertices, args.at_least))
            except BBWError as exc:
                print(f"{dim}-D meshing failed: {type(exc).__name__}: {exc}", file=sys.stderr)
                continue
            for V, T, rig in meshes:
                bcs = boundary_conditions(V, rig, warn_partial=False)
                inputs = Path(tmp) / f"d{dim}-n{len(V)}.npz"
                np.savez(inputs, V=V, T=T, b=bcs.b, bc=bcs.bc)
                for solve in args.solves:
                    row = dict(dim=dim, vertices=len(V), elements=len(T), handles=bcs.bc.shape[1], solve=solve)
                    row.update({"status": "skipped"} if solve in late else run_solve(inputs, solve, args.timeout))
                    if row["status"] == "timed out":
                        late.add(solve)
                    rows.append(row)
                    what = f"{row['seconds']:.2f} s" if row["status"] == "ok" else row["status"]
                    print(f"  {dim}-D {len(V):>7} vertices {solve:<10} {what}", file=sys.stderr, flush=True)
    print_table(rows, args.timeout)
    if args.plot:
        plot(rows, Path(args.plot), args.timeout)
        print(f"\nplot written to {args.plot}")
    print(f"total {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
