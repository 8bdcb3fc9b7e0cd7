"""``bbw export``: a mesh, its rig and its weights as a skinned glTF 2.0 file."""
from __future__ import annotations

from pathlib import Path

import click

from ._common import (Reporter, StagedOutputs, check_coordinates, check_output_paths, handle_errors, quiet_option,
                      read_rig)

# bbweights.io.gltf's names, repeated so that ``bbw --help`` imports no numpy.
GLTF_EXTENSIONS = (".glb", ".gltf")
WEIGHT_TYPES = ("unsigned_short", "unsigned_byte", "float")
# A share of a vertex's weight below this is below what the file can store (float32 at best, 6e-8 apart
# near 1): dropping it drops nothing, and it is shown as 0.
DROPPED_TOLERANCE = 1e-9


def _percent(fraction: float) -> str:
    """A share of a vertex's weight as a percentage, ``0%`` below :data:`DROPPED_TOLERANCE`."""
    return "0%" if fraction < DROPPED_TOLERANCE else f"{100 * fraction:.3g}%"


def _check_paths(mesh: str, rig_path: str, weights_path: str, output: str) -> None:
    """Refuse, before reading anything, an output that cannot be written or would replace an input."""
    from ..errors import InputError

    ext = Path(output).suffix.lower()
    if ext not in GLTF_EXTENSIONS:
        raise InputError(f"-o {output}: unknown glTF format '{ext or '(no extension)'}': supported extensions "
                         f"are {', '.join(GLTF_EXTENSIONS)}")
    check_output_paths([("-o", output)], {mesh: "the MESH file", rig_path: "the --handles file",
                                          weights_path: "the --weights file"})


@click.command()
@click.argument("mesh", type=click.Path(dir_okay=False))
@click.option("--handles", "rig_path", required=True, type=click.Path(dir_okay=False),
              help="The rig the weights were computed for (.tgf).")
@click.option("--weights", "weights_path", required=True, type=click.Path(dir_okay=False),
              help="The weights: .dmat, .npy or .csv, one row per vertex of MESH, one column per handle "
                   "(as 'bbw weights' writes them).")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="The glTF file: .glb (binary) or .gltf (JSON, buffer embedded).")
@click.option("--influences", type=int, default=4, show_default=True,
              help="Weights per vertex at most: where the weights have more, the best bounded biharmonic "
                   "weights with each vertex's largest ones are re-solved on the shape (more than 4 go into "
                   "further JOINTS_n/WEIGHTS_n sets, which not every viewer reads).")
@click.option("--truncate", is_flag=True,
              help="Keep each vertex's largest weights and renormalise them instead of re-solving (for weights "
                   "that no energy describes, e.g. from --method shepard or mvc).")
@click.option("--weight-type", type=click.Choice(WEIGHT_TYPES), default="unsigned_short", show_default=True,
              help="How the weights are stored: 16- or 8-bit normalized integers (summing exactly to one) "
                   "or 32-bit floats.")
@quiet_option
@handle_errors
def export(mesh, rig_path, weights_path, output, influences, truncate, weight_type, quiet):
    """Write MESH skinned by the handles of RIG with the weights W, as glTF 2.0.

    Each weight column becomes a joint (named as in 'bbw weights --json': point handles, then bones),
    bones placed at their tail with the rig's hierarchy. A tet mesh exports its boundary surface, a 2-D
    mesh lies in z = 0. The file passes the Khronos glTF-Validator and imports into Blender with one
    vertex group per handle.
    """
    from ..errors import InputError
    from ..io import read_matrix, read_mesh
    from ..io.gltf import write_gltf

    if influences < 1:
        raise InputError(f"--influences must be at least 1, got {influences}")
    _check_paths(mesh, rig_path, weights_path, output)
    rep = Reporter(quiet)
    rep.stage(f"reading {mesh}, {rig_path} and {weights_path}")
    data = read_mesh(mesh)
    check_coordinates(data.vertices, mesh, "vertex", extent=not truncate)  # weights may be re-solved on it
    rig = read_rig(rig_path)
    W = read_matrix(weights_path)
    n, m = len(data.vertices), rig.n_handles
    if W.shape != (n, m):
        raise InputError(f"--weights {weights_path} is {W.shape[0]} x {W.shape[1]}, but {mesh} has {n} vertices "
                         f"and {rig_path} {m} handles: expected one row per vertex and one column per handle "
                         "(the weights 'bbw weights MESH --handles RIG' writes)")
    V = data.vertices_2d if data.dim == 2 else data.vertices
    F = data.tetrahedra if data.is_volume else data.triangles
    limit_note = ""
    if not truncate and (W > 0).sum(axis=1).max(initial=0) > influences:
        W, limit_note = _resolved(data, rig, W, influences, rep)
    written = {}
    with StagedOutputs() as staged:
        staged.write(output, lambda tmp: written.update(
            result=write_gltf(tmp, V, F, W, rig, influences=influences, weight_type=weight_type)))
        staged.commit()
    r = written["result"]
    if r.max_dropped >= DROPPED_TOLERANCE:
        import warnings

        warnings.warn(f"keeping the {r.influences} largest weights dropped up to {_percent(r.max_dropped)} of a "
                      "vertex's weight (re-solve without --truncate, or raise --influences)", UserWarning,
                      stacklevel=2)
    rep.done(f"{output}: {len(r.vertices)} vertices, {r.triangles} triangles, {len(r.joints)} joints, "
             f"{r.influences} weights per vertex ({weight_type}){limit_note}")


def _resolved(data, rig, W, influences: int, rep):
    """The best bounded biharmonic weights with each vertex's ``influences`` largest weights of ``W``, and a note."""
    from ..methods.influences import limit_support
    from ..pipeline import domain_conditions, load_domain

    rep.stage(f"re-solving the weights with at most {influences} per vertex on the shape's domain")
    domain = load_domain(data, rig, stage=rep.stage)
    columns, _, conditions = domain_conditions(domain)
    Wm = W if columns is None else W[:, columns]
    lim = limit_support(domain, conditions, influences, mesh_weights=Wm, order=2, columns=columns,
                        n_columns=rig.n_handles, progress=rep.progress)
    note = (f"; re-solved with {influences} influences (energy {lim.energy:.6g}; keeping the largest weights would "
            f"have dropped up to {_percent(lim.dropped_max)} of a vertex's weight)")
    return lim.weights, note
