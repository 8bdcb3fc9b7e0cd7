"""``bbw deform``: pose a rig and move a mesh with its weights (linear blend or dual quaternion skinning)."""
from __future__ import annotations

from pathlib import Path

import click

from ._common import (Reporter, StagedOutputs, check_coordinates, check_output_paths, handle_errors, quiet_option,
                      read_rig)


def _check_paths(mesh: str, inputs: dict, output: str) -> None:
    """Refuse, before any reading, an output that cannot be written or would replace an input."""
    from ..errors import InputError
    from ..io.mesh import supported_extensions

    ext = Path(output).suffix.lower()
    if ext not in supported_extensions():
        raise InputError(f"-o {output}: unknown mesh format '{ext or '(no extension)'}': supported extensions "
                         f"are {', '.join(supported_extensions())}")
    check_output_paths([("-o", output)], {path: what for what, path in inputs.items()})


@click.command()
@click.argument("mesh", type=click.Path(dir_okay=False))
@click.option("--handles", "rig_path", type=click.Path(dir_okay=False),
              help="The rig: a .tgf file (the one the weights were computed for). Not for a glTF MESH.")
@click.option("--weights", "weights_path", type=click.Path(dir_okay=False),
              help="Weights: .dmat, .npy or .csv, one row per vertex of MESH, one column per handle "
                   "(as 'bbw weights' writes them). Not for a glTF MESH.")
@click.option("--animation", default=None,
              help="A glTF MESH: the animation to play, by name or index (default: the rest pose).")
@click.option("--time", "seconds", type=float, default=None,
              help="A glTF MESH: the time in the animation, in seconds (clamped to its keys; default 0).")
@click.option("--pose", "pose_path", type=click.Path(dir_okay=False),
              help="The pose (.dmat, .npy or .csv): bone quaternions x y z w, (bones, 4) or one column; "
                   "or point-handle translations (points, dim); or stacked transposed affine transforms "
                   "(handles*(dim+1), dim), libigl's LBS layout.")
@click.option("--skinning", type=click.Choice(["lbs", "dqs"]), default="lbs", show_default=True,
              help="Linear blend skinning, or dual quaternion skinning (rigid transforms only).")
@click.option("--top-k", type=click.IntRange(1, None), default=None,
              help="Use only each vertex's K largest weights, renormalised (faster for many handles).")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="The deformed mesh (.obj, .off, .ply, .mesh, ...) with MESH's triangles and tetrahedra; "
                   "a tet mesh written to a surface format keeps its triangles, or its boundary if it has none.")
@quiet_option
@handle_errors
def deform(mesh, rig_path, weights_path, animation, seconds, pose_path, skinning, top_k, output, quiet):
    """Deform MESH: pose the rig of --handles with --pose, move the vertices by --weights.

    \b
    bbw deform hand.mesh --handles hand.tgf --weights W.dmat --pose hand-pose.dmat -o posed.mesh
    bbw deform fox.glb --animation Walk --time 0.5 -o posed.obj

    A flat (2-D) mesh is posed in its plane: bone rotations must then turn
    about z. A skinned glTF MESH (.glb, .gltf) is posed by its own animation
    and skin weights: its skinned primitives, rows in the order of the file's
    nodes, then primitives. Vertices keep their order; nothing is written on
    failure.
    """
    import warnings

    import numpy as np

    from ..deform import DualQuaternionSkinning, LinearBlendSkinning, read_pose
    from ..errors import InputError
    from ..io import read_matrix, read_mesh, write_mesh
    from ..io.mesh import format_for

    if Path(mesh).suffix.lower() in (".glb", ".gltf"):
        given = [flag for flag, value in (("--handles", rig_path), ("--weights", weights_path),
                                          ("--pose", pose_path), ("--top-k", top_k)) if value is not None]
        if given:
            raise InputError(f"{', '.join(given)}: a glTF MESH is posed by its own skin, weights and "
                             "--animation / --time")
        _check_paths(mesh, {"the input asset": mesh}, output)
        _deform_gltf(mesh, animation, seconds, skinning, output, Reporter(quiet))
        return
    missing = [flag for flag, value in (("--handles", rig_path), ("--weights", weights_path),
                                        ("--pose", pose_path)) if value is None]
    if missing:
        raise InputError(f"{', '.join(missing)} {'is' if len(missing) == 1 else 'are'} needed to deform {mesh} "
                         "(a mesh file; a skinned glTF is posed with --animation and --time instead)")
    if animation is not None or seconds is not None:
        raise InputError("--animation and --time apply to a skinned glTF MESH (.glb, .gltf)")

    _check_paths(mesh, {"the input mesh": mesh, "the rig file": rig_path, "the weights file": weights_path,
                        "the pose file": pose_path}, output)
    rep = Reporter(quiet)
    data = read_mesh(mesh)
    check_coordinates(data.vertices, mesh, "vertex")
    rig = read_rig(rig_path)
    W = read_matrix(weights_path)
    n, m = len(data.vertices), rig.n_handles
    if W.shape[0] != n:
        raise InputError(f"{weights_path} has {W.shape[0]} rows but {mesh} has {n} vertices: the weights must "
                         "be computed on this mesh (one row per vertex)")
    if W.shape[1] != m:
        raise InputError(f"{weights_path} has {W.shape[1]} columns but {rig_path} has {m} handles "
                         f"({len(rig.point_handles)} point handles, {len(rig.bones)} bones): one column per handle")
    if not np.all(np.isfinite(W)):
        r = int(np.flatnonzero(~np.all(np.isfinite(W), axis=1))[0])
        raise InputError(f"{weights_path}: row {r + 1} has a NaN or infinite weight")
    off = float(np.abs(W.sum(axis=1) - 1).max()) if n else 0.0
    if off > 1e-6:
        warnings.warn(f"{weights_path}: rows do not sum to one (off by up to {off:.3g}), so skinning scales "
                      "the shape; use normalised weights (not --raw)", UserWarning, stacklevel=2)
    d = data.dim
    A = read_pose(pose_path, rig, dim=d)
    V = data.vertices[:, :d]

    rep.stage(f"{skinning}: {n} vertices, {m} handles" + (f", top {top_k} weights" if top_k else ""))
    if skinning == "lbs":
        U = LinearBlendSkinning(V, W, top_k=top_k).deform(A)
    else:
        try:
            U = DualQuaternionSkinning(V, W, top_k=top_k).deform(A)
        except InputError as exc:
            raise InputError(f"--skinning dqs: {exc} (in {pose_path})") from exc
    if d < data.vertices.shape[1]:
        U = np.column_stack([U, data.vertices[:, d:]])  # a flat mesh keeps its plane's z

    F, T = data.triangles, data.tetrahedra
    if len(T) and not format_for(output).tetrahedra:
        if not len(F):
            from ..geometry import boundary_faces

            F = boundary_faces(T, data.vertices)
        T = None
    with StagedOutputs() as staged:
        staged.write(output, lambda tmp: write_mesh(tmp, U, F=F, T=T))
        staged.commit()
    moved = np.linalg.norm(U - data.vertices, axis=1)
    rep.done(f"{skinning}: {n} vertices moved by up to {moved.max(initial=0):.4g} (mean "
             f"{moved.mean() if n else 0:.4g}) -> {output}")


def _deform_gltf(path: str, animation, seconds, skinning: str, output: str, rep) -> None:
    """Pose a skinned glTF by its own animation and weights and write the skinned primitives as one mesh."""
    import numpy as np

    from ..deform.gltf_pose import animation_index, animation_names, pose_skinned
    from ..errors import InputError
    from ..io import write_mesh
    from ..io.gltf_asset import GltfAsset

    asset = GltfAsset.read(path)
    prims = asset.skinned_primitives()
    if animation is not None:
        try:
            animation = animation_index(asset, int(animation) if str(animation).lstrip("-").isdigit() else animation)
        except InputError as exc:
            raise InputError(f"--animation {animation}: {exc}") from None
    elif seconds is not None and animation_names(asset):
        raise InputError("--time needs --animation (the rest pose has no time)")
    t = 0.0 if seconds is None else float(seconds)
    if not np.isfinite(t):
        raise InputError(f"--time must be a finite number of seconds, got {seconds}")
    what = "rest pose" if animation is None else f"{animation_names(asset)[animation]} at {t:g} s"
    rep.stage(f"{skinning}: {len(prims)} skinned primitive(s), {what}")
    U = np.vstack(pose_skinned(asset, animation, t, skinning=skinning))
    offsets = np.cumsum([0] + [len(p.positions) for p in prims])
    F = np.vstack([p.triangles + o for p, o in zip(prims, offsets[:-1])])
    with StagedOutputs() as staged:
        staged.write(output, lambda tmp: write_mesh(tmp, U, F=F))
        staged.commit()
    rep.done(f"{skinning}: {len(U):,} vertices of {len(prims)} skinned primitive(s), {what} -> {output}")
