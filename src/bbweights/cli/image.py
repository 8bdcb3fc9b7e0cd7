"""``bbw image``: deform a picture with a rig and a pose (mesh its silhouette, weights, skinning, render)."""
from __future__ import annotations

from pathlib import Path

import click

from ._common import (MethodName, Reporter, StagedOutputs, about_file, check_output_paths, handle_errors,
                      plain_message, quiet_option, read_rig)


def _background(value: str) -> str:
    """'auto', 'transparent' or a '#rrggbb' colour, checked early."""
    from ..domain.silhouette import parse_colour
    from ..errors import InputError

    v = value.strip().lower()
    if v in ("auto", "transparent"):
        return v
    try:
        parse_colour(v)
    except InputError:
        raise InputError(f"--background {value}: expected auto, transparent or a colour #rrggbb") from None
    return v


def _check_paths(picture: str, rig_path: str, pose_path: str, outputs: list[tuple[str, str | None]]) -> None:
    """Refuse, before any work, outputs that are not PNG, cannot be written or would clobber an input."""
    from ..errors import InputError

    for flag, path in outputs:
        if path and Path(path).suffix.lower() != ".png":
            raise InputError(f"{flag} {path}: pictures are written as PNG; give a name ending in .png")
    check_output_paths(outputs, {picture: "the input picture", rig_path: "the rig file", pose_path: "the pose file"})


@click.command()
@click.argument("picture", type=click.Path(dir_okay=False))
@click.option("--handles", "rig_path", required=True, type=click.Path(dir_okay=False),
              help="The rig (.tgf) in the picture's pixel coordinates: x to the right, y down, origin at the "
                   "top-left corner of the top-left pixel (z, if any, constant and ignored).")
@click.option("--pose", "pose_path", required=True, type=click.Path(dir_okay=False),
              help="Handle transforms (.dmat/.npy/.csv): (bones, 4) quaternions x y z w about z (relative, "
                   "forward kinematics; y is down, so positive angles turn clockwise on screen), (bones, 1) "
                   "angles, (points, 2) translations of point handles, or stacked affines (3 m, 2).")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="The deformed picture (.png).")
@click.option("--weights-figure", type=click.Path(dir_okay=False),
              help="Also draw the weight map of every handle over the picture (.png).")
@click.option("--before-after", type=click.Path(dir_okay=False),
              help="Also draw the picture at rest and deformed side by side, with the rig (.png).")
@click.option("--method", type=MethodName(), default="bbw", show_default=True,
              help="Weight method: see 'bbw methods'.")
@click.option("--background", default="auto", show_default=True,
              help="auto: the picture's transparency decides what is the figure, or for an opaque picture "
                   "the corners' colour is the background (and fills the output); transparent: the same, "
                   "with a transparent output; #rrggbb: the background colour of an opaque picture, and "
                   "the colour the output is composited over.")
@click.option("--tolerance", type=click.FloatRange(0, 1, max_open=True), default=0.1, show_default=True,
              help="Opaque pictures: colour difference (0-1, largest channel) from the background above which "
                   "a pixel belongs to the figure.")
@click.option("--threshold", type=click.FloatRange(0, 1, max_open=True), default=0.5, show_default=True,
              help="Pictures with transparency: alpha above which a pixel belongs to the figure.")
@click.option("--simplify", type=click.FloatRange(0, 100), default=1.0, show_default=True,
              help="Outline simplification tolerance in pixels.")
@click.option("--margin", type=click.FloatRange(0, 100), default=2.0, show_default=True,
              help="Grow the figure by this many pixels before meshing, so the mesh covers its soft edge.")
@click.option("--keep", type=click.Choice(["largest", "all"]), default="largest", show_default=True,
              help="Mesh the largest connected part of the figure, or all parts (each needs a handle).")
@click.option("--max-area", type=click.FloatRange(0, min_open=True), default=None,
              help="Largest triangle area in square pixels [default: the silhouette's area / 1500].")
@click.option("--fit", is_flag=True, help="Size the output to the deformed figure instead of the input's size.")
@quiet_option
@handle_errors
def image(picture, rig_path, pose_path, output, weights_figure, before_after, method, background, tolerance,
          threshold, simplify, margin, keep, max_area, fit, quiet):
    """Deform PICTURE (a PNG) by the handles of RIG in POSE and write the result.

    The figure is found from the alpha channel (or, for an opaque picture,
    from the background colour), its outline traced and meshed with the
    handles embedded; weights are computed on the mesh, the mesh deformed by
    linear blend skinning and the picture re-rendered from it.
    """
    import time

    from ..deform import read_pose
    from ..deform.image import ImageDeformer, read_png, write_png
    from ..errors import MeshError, RigError

    background = _background(background)
    _check_paths(picture, rig_path, pose_path, [("-o", output), ("--weights-figure", weights_figure),
                                                ("--before-after", before_after)])
    img = read_png(picture)
    rig = read_rig(rig_path)
    transforms = read_pose(pose_path, rig, dim=2)

    rep = Reporter(quiet)
    t0 = time.perf_counter()
    rep.stage(f"tracing the figure in {picture} ({img.shape[1]} x {img.shape[0]} pixels), meshing it")
    colour = background if background.startswith("#") else None
    try:
        deformer = ImageDeformer(img, rig, method=method, threshold=threshold, background=colour,
                                 tolerance=tolerance, simplify=simplify, margin=margin, keep=keep,
                                 max_area=max_area,
                                 weights_options={"progress": rep.progress, "stage": rep.stage})
    except RigError as exc:
        raise RigError(f"{rig_path}: {plain_message(exc)} (the figure of {picture}; the rig must be in its "
                       f"pixel coordinates, x right and y down from the top-left corner)") from exc
    except MeshError as exc:
        raise about_file(exc, picture)
    rep.stage(f"rendering the deformed picture ({len(deformer.triangles)} triangles)")
    out = deformer.deform(transforms, fit=fit, fill=background)
    seconds = time.perf_counter() - t0

    written = []
    with StagedOutputs() as staged:
        if weights_figure:
            from ..viz import plot_image_weights

            rep.stage("drawing the weight maps")
            staged.write(weights_figure, lambda tmp: plot_image_weights(
                img, deformer.vertices, deformer.triangles, deformer.weights, rig=deformer.rig, path=tmp,
                title=f"{method} weights of {Path(rig_path).name} on {Path(picture).name}"))
            written.append(weights_figure)
        if before_after:
            from ..viz import plot_image_pose

            rep.stage("drawing the picture before and after")
            staged.write(before_after, lambda tmp: plot_image_pose(
                img, out.image, deformer.rig, transforms, after_origin=out.origin, path=tmp))
            written.append(before_after)
        # The picture last: -o appears only when every other output was written.
        staged.write(output, lambda tmp: write_png(tmp, out.image))
        staged.commit()
    h, w = out.image.shape[:2]
    where = f" with its top-left corner at ({out.origin[0]:g}, {out.origin[1]:g})" if fit else ""
    rep.done(f"{method}: {len(deformer.vertices)} vertices x {deformer.rig.n_handles} handles, {w} x {h} "
             f"picture{where} in {seconds:.2f} s -> " + ", ".join(str(p) for p in [output, *written]))
