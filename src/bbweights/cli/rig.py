"""``bbw rig``: a skinned glTF character in, the same asset with new weights out."""
from __future__ import annotations

import json
import os
from pathlib import Path

import click

from ._common import (MethodName, Reporter, StagedOutputs, about_file, domain_options, handle_errors, json_safe,
                      quiet_option, write_text_file)

GLTF_EXTENSIONS = (".glb", ".gltf")
WEIGHT_TYPES = ("unsigned_short", "unsigned_byte", "float")


def _check_paths(asset: str, output: str, json_path, figure_path) -> None:
    """Refuse, before reading anything, outputs that cannot be written or would replace the input."""
    from ..errors import InputError
    from ._common import check_output_paths

    ext = Path(output).suffix.lower()
    if ext not in GLTF_EXTENSIONS:
        raise InputError(f"-o {output}: unknown glTF format '{ext or '(no extension)'}': supported extensions "
                         f"are {', '.join(GLTF_EXTENSIONS)}")
    if figure_path and Path(figure_path).suffix.lower() != ".png":
        raise InputError(f"--figure {figure_path}: the contact sheet is a PNG file (.png)")
    if json_path and Path(json_path).suffix.lower() != ".json":
        raise InputError(f"--json {json_path}: the report is a JSON file (.json)")
    check_output_paths([("-o", output), ("--json", json_path), ("--figure", figure_path)],
                       {asset: "the input asset"})


@click.command()
@click.argument("asset", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="The rebound asset: .glb or .gltf (everything of ASSET kept but the skin weights).")
@click.option("--method", type=MethodName(), default="bbw", show_default=True,
              help="Weight method (one that takes bones): see 'bbw methods'.")
@click.option("--influences", type=click.IntRange(1, 64), default=4, show_default=True,
              help="Weights per vertex at most: the best weights with that support are re-solved, not truncated.")
@click.option("--exclude-joints", "exclude", metavar="REGEX", default=None,
              help="Joints whose name matches (Python regular expression, searched) get zero weight: helpers, "
                   "twist or IK targets, weapons.")
@domain_options
@click.option("--samples-per-bone", type=click.IntRange(0, 1000), default=10, show_default=True,
              help="Points embedded along each segment of the skeleton (at least).")
@click.option("--weight-type", type=click.Choice(WEIGHT_TYPES), default="unsigned_short", show_default=True,
              help="How the weights are stored: 16- or 8-bit normalized integers or 32-bit floats.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False),
              help="Write a JSON report: repairs, timings, the influence limit's energies, and for the input's "
                   "weights and ours the unweighted vertices, rows not summing to one, the weight leaking "
                   "across gaps and the deformation difference per animation time.")
@click.option("--figure", "figure_path", type=click.Path(dir_okay=False),
              help="Draw a contact sheet (PNG): the first animation with the input's and the new weights, and "
                   "the weights of a few major joints.")
@click.option("--blender", "blender_python", metavar="PYTHON", default=None,
              help="A Python that imports Blender's bpy: the report then compares Blender's automatic weights "
                   "too.")
@quiet_option
@handle_errors
def rig(asset, output, method, influences, exclude, domain, resolution, samples_per_bone, weight_type, json_path,
        figure_path, blender_python, quiet):
    """Rebind the skinned glTF character ASSET: new weights for its skeleton, written into a copy.

    \b
    bbw rig fox.glb -o fox-bbw.glb --json report.json --figure sheet.png

    Every skinned primitive of the default scene is weighted together, in bind
    space, on one domain (messy meshes get a volume carved by winding
    numbers). One weight column per skin joint: a joint's handle is its
    segments to its child joints; end sites and --exclude-joints get zero
    columns. Only JOINTS_n / WEIGHTS_n change in the output; the input is
    never modified.
    """
    import time

    import numpy as np

    from ..errors import InputError
    from ..io.gltf_asset import GltfAsset
    from ..methods import get_method
    from ..rebind import rebind, rebind_report

    if exclude is not None:
        import re

        try:
            re.compile(exclude)
        except re.error as exc:
            raise InputError(f"--exclude-joints {exclude!r} is not a regular expression ({exc})") from None
    if "bones" not in get_method(method).handles:
        raise InputError(f"--method {method} does not take bones, which a skeleton's handles are")
    _check_paths(asset, output, json_path, figure_path)
    rep = Reporter(quiet)
    t0 = time.perf_counter()
    rep.stage(f"reading {asset}")
    try:
        gltf = GltfAsset.read(asset)
        rb = rebind(gltf, method=method, influences=influences, exclude=exclude, domain=domain,
                    resolution=resolution, samples_per_bone=samples_per_bone, progress=rep.progress,
                    stage=rep.stage)
    except InputError as exc:  # about the asset's contents (its skins, meshes, skeleton): name the file
        raise about_file(exc, asset)
    lim = rb.limit
    if lim.method == "re-solved":
        rep.stage(f"{influences} influences: energy {lim.energy:.6g} re-solved against {lim.energy_truncated:.6g} "
                  f"truncated ({lim.energy_unrestricted:.6g} before the limit); truncation would drop up to "
                  f"{lim.dropped_max:.1%} of a vertex's weight")
    others = {}
    blender_info = None
    if blender_python:
        from ..blender_weights import automatic_weights

        rep.stage("Blender's automatic weights (bone heat)")
        t = time.perf_counter()
        others["blender_automatic"], blender_info = automatic_weights(asset, rb.character, blender_python)
        blender_info["seconds_total"] = time.perf_counter() - t
    report = None
    if json_path:
        rep.stage("measuring the weights (gaps, deformation per animation time)")
        t = time.perf_counter()
        comparison = rebind_report(rb, others)
        rb.timings["report"] = time.perf_counter() - t
        ch = rb.character
        sk = ch.skeleton
        report = {
            "input": str(asset), "output": str(output), "method": method, "influences": influences,
            "primitives": [p.label for p in ch.primitives], "vertices": int(len(ch.vertices)),
            "triangles": int(len(ch.triangles)), "joints": sk.names,
            "zero_columns": {sk.names[j]: why for j, why in sk.zero.items()},
            "lost_handles": [sk.names[sk.handle_joint[j]] for j in np.flatnonzero(rb.rig_weights.domain.lost)]
            if rb.rig_weights.domain.lost is not None else [],
            "domain": rb.rig_weights.domain.report, "limit": lim.as_dict(), "weights": comparison,
            "timings": {k: float(v) for k, v in rb.timings.items()},
        }
        if blender_info is not None:
            report["blender"] = blender_info
    written = [output]
    with StagedOutputs() as staged:
        if figure_path:
            from ..viz.rebind import plot_rebind_sheet

            rep.stage(f"drawing {figure_path}")
            staged.write(figure_path, lambda tmp: plot_rebind_sheet(rb, tmp))
            written.append(figure_path)
        # The asset last, written in place atomically (with a .gltf's own .bin beside it, named after it).
        t = time.perf_counter()
        # -o through a symbolic link replaces the file the link points to; the link stays.
        rebound = rb.write(os.path.realpath(output) if os.path.islink(output) else output, weight_type=weight_type)
        rb.timings["write"] = time.perf_counter() - t
        if rebound.buffer_path:
            written.insert(1, rebound.buffer_path)
        if report is not None:
            report["timings"]["write"] = rb.timings["write"]
            report["bytes_added"] = int(rebound.bytes_added)
            report["seconds"] = time.perf_counter() - t0
            write_text_file(staged, json_path, json.dumps(json_safe(report), indent=1, allow_nan=False))
            written.append(json_path)
        staged.commit()
    rep.done(f"{method}: {len(rb.character.vertices):,} vertices x {len(rb.character.skeleton.joints)} joints, "
             f"{influences} influences, in {time.perf_counter() - t0:.1f} s -> " + ", ".join(map(str, written)))
