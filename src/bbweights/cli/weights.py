"""``bbw weights``: compute weights of a rig on a shape and write them."""
from __future__ import annotations

import json
from pathlib import Path

import click

from ._common import (MethodName, Reporter, StagedOutputs, about_file, check_domain_options, check_meshing_options,
                      check_output_paths, handle_errors, json_safe, meshing_options, quiet_option, read_shape_and_rig,
                      write_text_file)

# What bbweights.io.write_matrix writes, by extension (the io layer has no public list of them).
MATRIX_EXTENSIONS = (".csv", ".dmat", ".npy")


def weights_report(rw, method: str, seconds: float) -> dict:
    """The JSON report of a :class:`~bbweights.pipeline.RigWeights` (also used by the demo)."""
    import numpy as np

    res = rw.result
    W = rw.weights
    raw = rw.raw
    report = {
        "method": method,
        "vertices": int(W.shape[0]),
        "domain_vertices": int(len(rw.domain.vertices)),
        "domain_elements": int(len(rw.domain.elements)),
        "domain_source": rw.domain.source,
        "dimension": int(rw.domain.dim),
        "handles": int(W.shape[1]),
        "handle_names": rw.rig.handle_names(),
        "seconds": seconds,
        "timings": {k: float(v) for k, v in rw.timings.items()},
        "min_weight": float(W.min()),
        "max_weight": float(W.max()),
        "raw_min_weight": float(raw.min()),
        "raw_max_weight": float(raw.max()),
        "partition_of_unity_error": float(np.abs(W.sum(axis=1) - 1).max()),
        "energy": [float(e) for e in _all_columns(rw, res.energy)],
        "partition_of_unity": bool(res.info.get("partition_of_unity", False)),
        "zero_columns": [rw.rig.handle_names()[j] for j in np.flatnonzero(rw.domain.lost)]
        if rw.domain.lost is not None else [],
    }
    if rw.domain.report is not None:
        report["domain_report"] = rw.domain.report
    if res.solver is not None:
        s = res.solver
        report["solver"] = {
            "name": s.solver,
            "status": s.status.value,
            "message": s.message,
            "iterations": [int(i) for i in s.iterations],
            "factorizations": int(s.factorizations),
            "kkt_residual": [float(k) for k in s.kkt_residual],
            "max_kkt_residual": _finite_max(s.kkt_residual),
            "max_violation_before_clipping": float(s.max_violation),
            "fallbacks": [bool(f) for f in s.fallbacks],
            "duality_gap": [float(g) for g in s.duality_gap] if s.duality_gap is not None else None,
            "cg_iterations": [int(k) for k in s.cg_iterations] if s.cg_iterations is not None else None,
            "seconds": float(s.seconds),
        }
    else:
        report["solver"] = {"name": "direct", "status": "solved", "iterations": [1] * int(W.shape[1])}
    return json_safe(report)


def _all_columns(rw, values) -> list:
    """Per-solved-column ``values`` spread over every handle's column (0 for handles with no weight)."""
    import numpy as np

    values = np.asarray(values, dtype=float)
    if rw.columns is None:
        return list(values)
    out = np.zeros(rw.rig.n_handles)
    out[rw.columns] = values
    return list(out)


def _finite_max(values) -> float:
    """Largest finite value, NaN when there is none (without numpy's all-NaN warning)."""
    import numpy as np

    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(v.max()) if v.size else float("nan")


def _check_outputs(mesh: str, rig_path: str, output: str, volume: str | None, json_path: str | None,
                   constraints_path: str | None = None):
    """Refuse, before any work, output paths that cannot be written or would clobber another file.

    Returns the path of the volume's weights (``volume`` with ``.dmat``), or None.
    """
    from ..errors import InputError
    from ..io.mesh import supported_extensions

    volume_weights = str(Path(volume).with_suffix(".dmat")) if volume else None
    named = [("-o", output), ("--volume", volume), ("--volume's weights", volume_weights),
             ("--json", json_path)]
    inputs = {mesh: "the input mesh", rig_path: "the rig file"}
    if constraints_path:
        inputs[constraints_path] = "the constraints file"
    check_output_paths(named, inputs)
    ext = Path(output).suffix.lower()
    if ext not in MATRIX_EXTENSIONS:
        raise InputError(f"-o {output}: unknown weights format '{ext or '(no extension)'}': supported "
                         f"extensions are {', '.join(MATRIX_EXTENSIONS)}")
    if volume:
        ext = Path(volume).suffix.lower()
        if ext not in supported_extensions():
            raise InputError(f"--volume {volume}: unknown mesh format '{ext or '(no extension)'}': "
                             f"supported extensions are {', '.join(supported_extensions())}")
    return volume_weights


@click.command()
@click.argument("mesh", type=click.Path(dir_okay=False))
@click.option("--handles", "rig_path", required=True, type=click.Path(dir_okay=False),
              help="The rig: a .tgf file of point handles, bones and cage edges.")
@click.option("--method", type=MethodName(), default="bbw", show_default=True,
              help="Weight method: see 'bbw methods' for the list.")
@click.option("--order", type=click.IntRange(2, 3), default=None,
              help="Energy order for methods that take one (2 biharmonic, the default; 3 triharmonic).")
@click.option("--partition-of-unity", is_flag=True,
              help="Methods that take it (bbw): solve one coupled problem with sum_j w_j = 1 as a constraint.")
@click.option("--raw", is_flag=True, help="Write the per-handle solutions before row normalization (with "
              "--constraints: solved per handle, the constraints holding in them).")
@meshing_options
@click.option("--solver", type=click.Choice(["pdas", "clarabel", "osqp"]), default="pdas", show_default=True,
              help="bbw: QP solver (clarabel/osqp are slow references).")
@click.option("--power", type=float, default=None,
              help="shepard: the exponent p of the inverse distances d^-p (default 2).")
@click.option("--constraints", "constraints_path", type=click.Path(dir_okay=False),
              help="A JSON file of extra constraints (fixed rows, bounds, linear equalities and "
                   "inequalities; vertex indices of MESH): see the README.")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="Weights file: .dmat, .npy or .csv (one row per vertex of MESH, one column per handle: "
                   "column j, counted from 0, is 'handle j').")
@click.option("--volume", type=click.Path(dir_okay=False),
              help="Also write the volume mesh the weights were computed on (.mesh, .msh, .vtk or .vtu "
                   "for tetrahedra) and its weights beside it (same name, .dmat).")
@click.option("--json", "json_path", type=click.Path(dir_okay=False),
              help="Write a JSON report; its handle_names name each column as figures, bbw compare and "
                   "glTF joints do: 'handle 0 (point, joint 11)', 'handle 3 (bone, joints 1->3)' (counted "
                   "from 0; a .tgf file counts its joints from 1).")
@quiet_option
@handle_errors
def weights(mesh, rig_path, method, order, partition_of_unity, raw, remesh, samples_per_bone, switches, domain,
            resolution, solver, power, constraints_path, output, volume, json_path, quiet):
    """Compute weights of the handles in RIG on MESH.

    MESH is a 2-D triangle mesh (.obj/.off/.ply/..., z constant), a tet mesh
    (.mesh/.msh/.vtk) or a 3-D triangle surface: a clean closed one is
    tetrahedralized with the handles embedded, any other (self-intersecting,
    open, made of interpenetrating parts) gets a volume carved by winding
    numbers (see --domain). Rows of the output follow MESH's own vertices.
    """
    import time

    import numpy as np

    from ..errors import InputError, MeshError, RigError
    from ..io import write_matrix, write_mesh
    from ..pipeline import compute_weights

    # Everything that can be refused cheaply is refused before any work or progress output.
    from ..methods import get_method

    spec = get_method(method)
    options = {"power": power} if power is not None else {}
    # The method's own rules (Method.refusals, which compute_weights applies too), named by this command's
    # options; --raw is this command's own.
    refusals = spec.refusals(order, partition_of_unity, solver, options)
    flags = {"partition_of_unity": "--partition-of-unity", "order": f"--order {order}", "solver": f"--solver {solver}",
             "options": f"--power {power:g}" if power is not None else ""}
    refused = [flags[a] for a in ("partition_of_unity",) if a in refusals]
    refused += ["--raw"] if raw and not spec.normalizes else []
    refused += [flags[a] for a in ("order", "solver", "options") if a in refusals]
    if refused:
        raise InputError(f"{' and '.join(refused)} do{'' if len(refused) > 1 else 'es'} not apply to "
                         f"--method {method}")
    if power is not None:
        from ..methods.shepard import check_power

        try:
            check_power(power)
        except InputError as exc:
            raise InputError(f"--power: {exc}") from None
    constraints = None
    if constraints_path is not None:
        from ..methods.constraints import WeightConstraints

        constraints = WeightConstraints.from_file(constraints_path)
        why = spec.refusals(constraints=constraints).get("constraints")
        if why:
            raise InputError(f"--constraints: {why}")
        if raw and "normalize" in spec.options:
            # The constraints hold in what is written: with --raw the per-handle solutions, without it the
            # normalized weights, solved together (which --raw spares).
            options["normalize"] = False
    from ..domain import MeshingOptions

    check_meshing_options(switches, domain)
    volume_weights = _check_outputs(mesh, rig_path, output, volume, json_path, constraints_path)
    data, rig = read_shape_and_rig(mesh, rig_path, remesh)
    check_domain_options(data, mesh, domain, resolution)

    rep = Reporter(quiet)
    t0 = time.perf_counter()
    try:
        meshing = MeshingOptions(remesh=remesh, switches=switches, samples_per_bone=samples_per_bone, domain=domain,
                                 resolution=resolution)
        rw = compute_weights(data, rig, method=method, meshing=meshing, order=order,
                             partition_of_unity=partition_of_unity, solver=solver, options=options,
                             constraints=constraints, progress=rep.progress, stage=rep.stage)
    except MeshError as exc:
        raise about_file(exc, mesh)
    except RigError as exc:
        raise about_file(exc, rig_path)
    seconds = time.perf_counter() - t0
    W = rw.raw if raw else rw.weights

    written = []
    with StagedOutputs() as staged:
        if volume:
            VV = rw.domain.vertices
            if rw.domain.dim == 2 and data.vertices.shape[1] == 3:
                # A planar mesh given in 3-D: put the volume back in its plane, so that its first
                # rows are the input's vertices.
                VV = np.column_stack([VV, np.full(len(VV), data.vertices[0, 2])])
            tets = rw.domain.elements.shape[1] == 4
            staged.write(volume, lambda tmp: write_mesh(tmp, VV, F=None if tets else rw.domain.elements,
                                                        T=rw.domain.elements if tets else None))
            staged.write(volume_weights, lambda tmp: write_matrix(tmp, rw.domain_raw if raw else rw.domain_weights))
            written += [volume, volume_weights]
        # The weights first (their writing is timed for the report), moved onto -o last: the -o file
        # appears only when every other output was written.
        t_write = time.perf_counter()
        staged.write(output, lambda tmp: write_matrix(tmp, W))
        seconds_write = time.perf_counter() - t_write
        if json_path:
            report = weights_report(rw, method, seconds)
            report["timings"]["write"] = seconds_write
            report["output"] = str(output)
            report["raw"] = bool(raw)
            if volume:
                report["volume"] = str(volume)
                report["volume_weights"] = volume_weights
            write_text_file(staged, json_path, json.dumps(report, indent=2, allow_nan=False))
            written.append(json_path)
        staged.move_last(output)
        staged.commit()
    rep.done(f"{method}: {W.shape[0]} vertices x {W.shape[1]} handles in {seconds:.2f} s -> "
             + ", ".join(str(p) for p in [output, *written]))
