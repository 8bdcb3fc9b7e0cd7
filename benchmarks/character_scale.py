"""A character-scale solve: the generated 65-joint humanoid on a volume of about 30,000 vertices, stage by stage.

The clean humanoid (:func:`bbweights.examples.humanoid_3d`, one closed surface of ``--surface-vertices``)
with its rig (one bone handle per bone, 64 columns; ``--handles joints`` takes the glTF skeleton's
handles instead, one per joint with children, as ``bbw rig`` makes them) is weighted in this process
with the library's public functions, one stage at a time, each timed with ``time.perf_counter``:

  volume        load_domain(..., MeshingOptions(resolution=N)): the volume (its vertex and tetrahedron
                counts, TetGen's or the carved volume's own steps from the domain's report)
  conditions    domain_conditions(domain): the handles' vertices and values (b, bc)
  assembly      WeightProblem.build: H = L M^-1 L on the unknowns, F, the Laplacian splitting
  factor+start  BoxQP(H, laplacian=...).unconstrained(F): the factorization of H and the unconstrained start
  columns       BoxQP.solve(F, 0, 1, x0=start, offset=...) with the default workers (every core)
  normalize     the columns assembled on the whole domain, rows divided by their sums, their energies
  transfer      RigWeights.weights: the weights carried to the input surface's vertices

(a method other than bbw, ``--method``, is solved whole by ``compute_weights`` on the same domain: one
"solve" stage instead of assembly to normalize). Then, unless ``--no-columns``, every column is solved
again alone in this process by one BoxQP with ``BoxQPOptions(workers=1)`` (its factorization of H made
once, before the first column, and shared; every column starting from the same unconstrained start),
under one BLAS thread as the forked workers run: a table sorted by time (column, handle, seconds,
active-set steps, factorizations, CG iterations, certified relative duality gap), the sum, median and
maximum of the seconds and the parallel speed-up (that sum over the all-cores solve's wall time). The
first column to take conjugate gradients also pays the one-off ordering of the Laplacian for their
preconditioner (the workers pay it in their first such column too).

Unless ``--no-rig``, the same character is written as a skinned glTF (:func:`bbweights.examples.humanoid_gltf`)
and rebound by ``bbw rig IN.glb -o OUT.glb --resolution N --json report.json -q`` as a whole process:
its wall time, the peak resident memory of its largest process (the command or one of its workers,
from ``wait4``), and the stage timings of its JSON report (its ``report`` stage measures the weights,
which only ``--json`` asks for; ``influences`` is the 4-influence re-solve).

    python benchmarks/character_scale.py [--volume-vertices 30000] [--surface-vertices 25000] [--method bbw]
        [--handles bones|joints] [--no-rig] [--no-columns] [--json FILE]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Sequence, TypeVar

import numpy as np

if TYPE_CHECKING:
    from bbweights.methods import WeightProblem
    from bbweights.rig import Rig

T = TypeVar("T")

# The console script beside this Python (as a user runs it), or the same entry point through -c.
_SCRIPT = Path(sys.executable).with_name("bbw")
BBW = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-c", "from bbweights.cli import run; run()"]

LABEL = 46  # width of a stage's label

# What the stages of bbw rig's JSON report ("timings") hold.
RIG_STAGES = {"read": "the asset, its skins", "domain": "volume", "conditions": "boundary conditions",
              "solve": "assembly to normalization", "influences": "4-influence re-solve",
              "report": "measuring, for --json", "write": "the rebound asset"}


def timed(fn: Callable[[], T]) -> tuple[T, float]:
    """``fn()`` and its wall seconds."""
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def stage_line(label: str, seconds: float, detail: str = "") -> None:
    print(f"  {label:<{LABEL}s} {seconds:9.2f} s  {detail}".rstrip(), flush=True)


def peak_mb(usage: resource.struct_rusage) -> float:
    """``ru_maxrss`` in MiB (kilobytes on Linux, bytes on macOS)."""
    return usage.ru_maxrss / (2 ** 20 if sys.platform == "darwin" else 2 ** 10)


def handle_labels(rig: Rig, joint_names: Sequence[str] | None) -> list[str]:
    """A readable name per weight column: the rig's own names, or its bones' ``Parent->Child`` joint names."""
    if rig.joint_names is not None or joint_names is None:
        return rig.handle_names()
    names = np.asarray(joint_names, dtype=object)
    bones = names[rig.bones[:, 0]] + "->" + names[rig.bones[:, 1]]
    return ([str(names[j]) for j in rig.point_handles]
            + [", ".join(bones[rig.bone_groups == g]) for g in range(rig.n_groups)])


def character(args: argparse.Namespace, folder: Path) -> dict:
    """The surface and rig to weight, the glTF asset where one is needed, and the generation's seconds."""
    from bbweights.examples import humanoid_3d, humanoid_gltf, humanoid_skeleton

    out: dict = {"asset": None}
    if not args.no_rig or args.handles == "joints":
        out["asset"], out["gltf_seconds"] = timed(lambda: Path(humanoid_gltf(folder / "humanoid.glb",
                                                                            args.surface_vertices, messy=False)))
    if args.handles == "joints":
        from bbweights.io.gltf_asset import GltfAsset
        from bbweights.rebind import character as asset_character

        ch, seconds = timed(lambda: asset_character(GltfAsset.read(out["asset"])))
        out.update(vertices=ch.vertices, faces=ch.triangles, rig=ch.skeleton.rig, seconds=seconds,
                   joints=len(ch.skeleton.joints), labels=ch.skeleton.rig.handle_names())
    else:
        ex, seconds = timed(lambda: humanoid_3d(args.surface_vertices))
        sk = humanoid_skeleton()
        out.update(vertices=ex.vertices, faces=ex.faces, rig=ex.rig, seconds=seconds, joints=len(sk.names),
                   labels=handle_labels(ex.rig, sk.names))
    return out


def in_process(V: np.ndarray, F: np.ndarray, rig: Rig, args: argparse.Namespace) -> dict:
    """The weights pipeline stage by stage in this process; the numbers, and what the per-column solves need."""
    from bbweights.domain import MeshingOptions
    from bbweights.io import MeshData
    from bbweights.methods import WeightProblem, WeightsResult, get_method
    from bbweights.methods.result import normalized_rows
    from bbweights.pipeline import RigWeights, compute_weights, domain_conditions, load_domain
    from bbweights.solvers.box_qp import BoxQP, BoxQPOptions

    stages: dict = {}
    out: dict = {"stages": stages}
    t_all = time.perf_counter()

    dom, stages["volume"] = timed(lambda: load_domain(MeshData(vertices=V, triangles=F), rig,
                                                      meshing=MeshingOptions(resolution=args.volume_vertices)))
    report = dom.report or {}
    steps = report.get("seconds", {})
    out["domain"] = {"source": dom.source, "vertices": int(len(dom.vertices)), "tetrahedra": int(len(dom.elements)),
                     "input_vertices": int(dom.n_input), "steps": steps}
    stage_line("volume (meshing)", stages["volume"],
               f"{dom.source}: {len(dom.vertices):,} vertices, {len(dom.elements):,} tetrahedra")
    if steps:
        print(f"  {'  its steps (seconds)':<{LABEL}s} {'':11s} " + ", ".join(f"{k} {v:.2f}" for k, v in steps.items()))

    (columns, solved, cond), stages["conditions"] = timed(lambda: domain_conditions(dom))
    solve_rig = dom.rig if solved is None else solved
    out["columns_solved"] = None if columns is None else columns.tolist()
    stage_line("boundary conditions", stages["conditions"],
               f"{len(cond.b):,} handle vertices, {solve_rig.n_handles} of {dom.rig.n_handles} handles in the volume")

    if args.method != "bbw":
        rw, seconds = timed(lambda: compute_weights(dom, method=args.method))
        stages["solve"] = rw.timings["solve"]
        stage_line(f"solve ({args.method}, whole method)", stages["solve"],
                   f"compute_weights on the domain: {seconds:.2f} s in all")
    else:
        order = get_method("bbw").default_order
        P, stages["assembly"] = timed(lambda: WeightProblem.build(dom.vertices, dom.elements, cond.b, cond.bc,
                                                                  order=order))
        stage_line("assembly of the energy (H = L M^-1 L)", stages["assembly"],
                   f"H: {P.H.shape[0]:,} unknowns, {P.H.nnz:,} non-zeros; {P.m} columns")

        qp = BoxQP(P.H, BoxQPOptions(), laplacian=P.laplacian)
        X0, stages["factor_start"] = timed(lambda: qp.unconstrained(P.F))
        stage_line("factorization of H + unconstrained start", stages["factor_start"])

        messages: list[str] = []
        offset = P.fixed_energy
        res, stages["columns"] = timed(lambda: qp.solve(P.F, lo=0.0, hi=1.0, x0=X0, offset=offset,
                                                        progress=lambda done, total, msg: messages.append(msg)))
        started = next((m.split("starting, ", 1)[1] for m in messages if "starting, " in m), "")
        stage_line("constrained column solve (default workers)", stages["columns"],
                   f"{res.status.value} {started}; {res.total_iterations:,} active-set steps, "
                   f"{res.factorizations:,} factorizations, {res.total_cg_iterations:,} CG iterations, "
                   f"max gap {res.duality_gap.max():.2g}")
        if not res.success:
            print(f"  warning: {res.message}")

        def normalize() -> WeightsResult:
            raw = P.assemble(res.x)
            return WeightsResult(weights=normalized_rows(raw, res), raw=raw, method="bbw", energy=P.energy(raw),
                                 seconds=stages["assembly"] + stages["factor_start"] + stages["columns"],
                                 solver=res, info={"partition_of_unity": False, "order": P.order})
        result, stages["normalize"] = timed(normalize)
        stage_line("normalization (rows / their sums, energies)", stages["normalize"])
        rw = RigWeights(domain=dom, rig=dom.rig, conditions=cond, result=result, columns=columns, solved=solved)
        out.update(problem=P, start=X0, result=res, workers_note=started)
        out["solve"] = {"status": res.status.value, "processes": started, "unknowns": int(P.H.shape[0]),
                        "H_nnz": int(P.H.nnz), "columns": int(P.m), "active_set_steps": res.total_iterations,
                        "factorizations": res.factorizations, "cg_iterations": res.total_cg_iterations,
                        "max_duality_gap": float(res.duality_gap.max()), "fallbacks": int(res.fallbacks.sum()),
                        "iterations": res.iterations.tolist()}

    W, stages["transfer"] = timed(lambda: rw.weights)
    stage_line("transfer to the surface's vertices", stages["transfer"],
               f"{W.shape[0]:,} x {W.shape[1]} weights, rows sum to 1 within {np.abs(W.sum(axis=1) - 1).max():.1e}")
    out["wall"] = time.perf_counter() - t_all
    stages["total"] = float(sum(stages.values()))
    stage_line("total", stages["total"], f"(wall from the volume on: {out['wall']:.2f} s)")
    out["columns"] = columns
    return out


def per_column(P: WeightProblem, X0: np.ndarray) -> tuple[list[dict], float]:
    """Each column solved alone, in this process, by one shared BoxQP with one worker and one BLAS thread.

    Returns a row per column and the seconds of the shared factorization of H.
    """
    from bbweights.solvers.box_qp import BoxQP, BoxQPOptions
    from bbweights.solvers.parallel import one_blas_thread

    offsets = P.fixed_energy
    rows = []
    with one_blas_thread():
        qp = BoxQP(P.H, BoxQPOptions(workers=1), laplacian=P.laplacian)
        _, factor_seconds = timed(lambda: qp.unconstrained(P.F[:, :1]))  # factors H, once for every column
        for j in range(P.m):
            r, seconds = timed(lambda: qp.solve(P.F[:, [j]], lo=0.0, hi=1.0, x0=X0[:, [j]], offset=offsets[[j]]))
            rows.append({"column": j, "seconds": seconds, "status": r.status.value, "steps": int(r.iterations[0]),
                         "factorizations": r.factorizations, "cg_iterations": int(r.cg_iterations[0]),
                         "duality_gap": float(r.duality_gap[0]), "fallback": bool(r.fallbacks[0])})
    return rows, factor_seconds


def print_columns(rows: list[dict], labels: list[str], all_cores: float, workers: str, factor_seconds: float,
                  parallel_steps: np.ndarray) -> dict:
    """The per-column table, slowest first, and its summary (returned)."""
    seconds = np.array([r["seconds"] for r in rows])
    width = max(12, min(40, max(len(s) for s in labels)))
    print(f"\nper column, each alone in this process (workers=1, one BLAS thread; H factored once, "
          f"{factor_seconds:.2f} s, shared; the same unconstrained start)")
    print(f"  {'col':>4s}  {'handle':<{width}s} {'seconds':>8s} {'steps':>6s} {'factor.':>7s} {'CG it.':>7s} "
          f"{'gap':>8s}")
    for r in sorted(rows, key=lambda r: -r["seconds"]):
        j = r["column"]
        flag = "" if r["status"] == "solved" else f"  {r['status']}"
        flag += "  (fallback)" if r["fallback"] else ""
        flag += f"  (all-cores: {int(parallel_steps[j])} steps)" if parallel_steps[j] != r["steps"] else ""
        print(f"  {j:4d}  {labels[j][:width]:<{width}s} {r['seconds']:8.3f} {r['steps']:6d} {r['factorizations']:7d} "
              f"{r['cg_iterations']:7d} {r['duality_gap']:8.1e}{flag}")
    total = float(seconds.sum())
    summary = {"sum": total, "median": float(np.median(seconds)), "max": float(seconds.max()),
               "factor_seconds": factor_seconds, "all_cores": all_cores, "speedup": total / all_cores,
               "same_steps_as_all_cores": int(np.sum(parallel_steps == [r["steps"] for r in rows]))}
    print(f"  {len(rows)} columns: sum {total:.2f} s, median {summary['median']:.3f} s, max {summary['max']:.2f} s; "
          f"{summary['same_steps_as_all_cores']} of them took the all-cores solve's steps")
    print(f"  all-cores solve ({workers}) {all_cores:.2f} s: parallel speed-up {summary['speedup']:.2f}x "
          f"(sum / wall) on {os.cpu_count()} cores")
    return summary


def run_rig(asset: Path, folder: Path, resolution: int, method: str) -> dict:
    """``bbw rig`` on ``asset`` as a whole process: wall seconds, exit status, peak memory, its JSON report."""
    report = folder / "report.json"
    extra = ["--method", method] if method != "bbw" else []
    cmd = [*BBW, "rig", str(asset), "-o", str(folder / "rebound.glb"), "--resolution", str(resolution),
           "--json", str(report), "-q", *extra]
    with open(folder / "rig-stderr.txt", "w+") as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err)
        # wait4: the child's resource use, its own waited-for children (the column workers) included.
        _, status, usage = os.wait4(proc.pid, 0)
        seconds = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        tail = err.read().strip().splitlines()[-5:]
    shown = ["bbw", "rig", asset.name, "-o", "rebound.glb", "--resolution", str(resolution), "--json", report.name,
             "-q", *extra]
    out = {"command": " ".join(shown), "seconds": seconds, "rc": proc.returncode, "peak_mb": peak_mb(usage),
           "stderr": tail}
    if proc.returncode == 0:
        rep = json.loads(report.read_text())
        out.update(timings=rep["timings"], report_seconds=rep.get("seconds"), vertices=rep["vertices"],
                   joints=len(rep["joints"]), zero_columns=len(rep["zero_columns"]),
                   lost_handles=rep["lost_handles"], domain={k: v for k, v in (rep.get("domain") or {}).items()
                                                             if k in ("domain", "volume_vertices", "volume_tetrahedra",
                                                                      "seconds")},
                   limit=rep.get("limit"))
    return out


def print_rig(r: dict) -> None:
    print(f"\nbbw rig, whole process: {r['command']}")
    if r["rc"] != 0:
        print(f"  failed (exit status {r['rc']}): " + " | ".join(r["stderr"]))
        return
    d = r["domain"]
    handles = r["joints"] - r["zero_columns"]
    print(f"  {r['vertices']:,} vertices, {r['joints']} joints ({handles} handles, {r['zero_columns']} zero columns, "
          f"{len(r['lost_handles'])} lost); domain {d.get('domain', '?')!r}: {d.get('volume_vertices', 0):,} vertices, "
          f"{d.get('volume_tetrahedra', 0):,} tetrahedra")
    for name, seconds in r["timings"].items():
        stage_line(f"{name} ({RIG_STAGES[name]})" if name in RIG_STAGES else name, seconds)
    inside = r["report_seconds"]
    stage_line("total (wall, whole process)", r["seconds"],
               f"{inside:.2f} s inside the command; peak {r['peak_mb']:,.0f} MiB (largest process)")
    if d.get("seconds"):
        print("  volume steps: " + ", ".join(f"{k} {v:.2f}" for k, v in d["seconds"].items()))


def main(argv: Sequence[str] | None = None) -> None:
    from bbweights.methods import method_names

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--volume-vertices", type=int, default=30_000, help="the volume's vertex budget (resolution)")
    ap.add_argument("--surface-vertices", type=int, default=25_000, help="the generated surface's vertices")
    ap.add_argument("--method", default="bbw", choices=method_names(),
                    help="weight method (per-column figures for bbw only)")
    ap.add_argument("--handles", choices=("bones", "joints"), default="bones",
                    help="bones: humanoid_3d's rig, a handle per bone; joints: the glTF skeleton's (bbw rig's)")
    ap.add_argument("--no-rig", action="store_true", help="skip the bbw rig process")
    ap.add_argument("--no-columns", action="store_true", help="skip the per-column re-solves")
    ap.add_argument("--json", default=None, help="also write every number here")
    args = ap.parse_args(argv)

    cores = os.cpu_count()
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else cores
    with tempfile.TemporaryDirectory(prefix="bbw-character-") as tmp:
        folder = Path(tmp)
        ch = character(args, folder)
        rig = ch["rig"]
        print(f"character scale: {cores} cores ({usable} usable), {platform.machine()}, Python "
              f"{platform.python_version()}, numpy {np.__version__}; method {args.method}")
        gltf = f", its glTF {ch['gltf_seconds']:.1f} s" if ch["asset"] else ""
        print(f"humanoid: {len(ch['vertices']):,} surface vertices, {len(ch['faces']):,} triangles, {ch['joints']} "
              f"joints, {rig.n_handles} handles ({args.handles}); volume budget {args.volume_vertices:,} "
              f"(generated in {ch['seconds']:.1f} s{gltf})")
        print("\nin this process, stage by stage")
        results: dict = {"machine": {"cores": cores, "usable_cores": usable, "machine": platform.machine(),
                                     "python": platform.python_version()},
                         "args": vars(args),
                         "surface": {"vertices": int(len(ch["vertices"])), "triangles": int(len(ch["faces"])),
                                     "joints": ch["joints"], "handles": rig.n_handles, "seconds": ch["seconds"]}}
        run = in_process(ch["vertices"], ch["faces"], rig, args)
        results.update(stages=run["stages"], domain=run["domain"], solve=run.get("solve"),
                       columns_solved=run["columns_solved"])
        own, children = (peak_mb(resource.getrusage(who)) for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
        print(f"  peak resident memory: this process {own:,.0f} MiB, its largest child process (column workers, "
              f"meshing) {children:,.0f} MiB")
        results["peak_mb"] = {"process": own, "largest_child": children}

        if args.method == "bbw" and not args.no_columns:
            cols = run["columns"]
            labels = ch["labels"] if cols is None else [ch["labels"][c] for c in cols]
            rows, factor_seconds = per_column(run["problem"], run["start"])
            for r in rows:
                r["handle"] = labels[r["column"]]
            summary = print_columns(rows, labels, run["stages"]["columns"], run["workers_note"], factor_seconds,
                                    run["result"].iterations)
            results["per_column"] = {"rows": rows, **summary}
        elif not args.no_columns:
            print(f"\nper-column figures are for bbw only (--method {args.method})")

        if not args.no_rig:
            r = run_rig(ch["asset"], folder, args.volume_vertices, args.method)
            print_rig(r)
            results["rig"] = r
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1, default=str))


if __name__ == "__main__":
    main()
