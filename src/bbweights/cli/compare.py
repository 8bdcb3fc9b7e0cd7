"""``bbw compare``: run several weight methods on one shape and tabulate their measured properties."""
from __future__ import annotations

import json
import math
from pathlib import Path

import click

from ._common import (MethodName, Reporter, StagedOutputs, about_file, check_domain_options, check_meshing_options,
                      check_output_paths, handle_errors, json_safe, meshing_options, quiet_option, read_shape_and_rig,
                      write_text_file)

FIGURE_EXTENSIONS = (".png", ".pdf", ".svg")


def _number(v, fmt: str) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    if v == 0:
        return "0"
    return format(v, fmt)


def _yes_no(v) -> str:
    return "n/a" if v is None else ("yes" if v else "no")


# (row label, key of WeightProperties.as_dict(), how to show a value)
ROWS = (
    ("energy, sum of 1/2 w'Q2w", "energy", lambda v: _number(v, ".4g")),
    ("gradient ratio at handles", "handle_gradient_ratio", lambda v: _number(v, ".2f")),
    ("smooth at handles", "smooth_at_handles", _yes_no),
    ("min weight", "min_weight", lambda v: _number(v, ".3g")),
    ("negative entries", "negative_entries", lambda v: f"{v:,}"),
    ("shape leak, max w across a gap", "shape_leak", lambda v: _number(v, ".3g")),
    ("sparsity, entries |w| < 1e-6", "sparsity", lambda v: _number(100 * v, ".1f") + "%"),
    ("mean support, area fraction", "mean_support", lambda v: _number(100 * v, ".1f") + "%"),
    ("spurious extrema", "spurious_extrema", lambda v: f"{v:,}"),
    ("partition of unity error", "partition_error", lambda v: _number(v, ".1e")),
    ("interpolation error", "interpolation_error", lambda v: _number(v, ".1e")),
    ("linear precision error / diag", "linear_precision_error", lambda v: _number(v, ".2e")),
    ("seconds", "seconds", lambda v: _number(v, ".3g")),
)


def format_table(comparison, heading: str = "") -> str:
    """The property table of a :class:`~bbweights.analysis.Comparison`: one row per property, one column per method.

    Skipped methods get a column of dashes; notes (why a figure is n/a, why
    a method was skipped) follow the table.
    """
    names = list(comparison.properties) + list(comparison.skipped)
    figures = {n: p.as_dict() for n, p in comparison.properties.items()}
    cells = [[show(figures[n][key]) if n in figures else "-" for n in names] for _, key, show in ROWS]
    label_w = max(len(label) for label, _, _ in ROWS)
    widths = [max(len(n), *(len(row[i]) for row in cells)) for i, n in enumerate(names)]
    lines = [heading] if heading else []
    lines.append(" " * label_w + "".join(f"  {n:>{w}}" for n, w in zip(names, widths)))
    for (label, _, _), row in zip(ROWS, cells):
        lines.append(f"{label:<{label_w}}" + "".join(f"  {c:>{w}}" for c, w in zip(row, widths)))
    notes: dict = {}
    labels = {key: label for label, key, _ in ROWS}
    for n, p in comparison.properties.items():
        for key, why in p.notes.items():
            notes.setdefault(f"{labels.get(key, key)}: {why}", []).append(n)
    for text, methods in notes.items():
        lines.append(f"note: {text} ({', '.join(methods) if len(methods) < len(names) else 'all methods'})")
    for n, why in comparison.skipped.items():
        lines.append(f"note: {n} skipped: {why}")
    return "\n".join(lines)


def _rig_summary(rig) -> str:
    parts = []
    p = len(rig.point_handles)
    if p:
        parts.append(f"{p} point handle{'s' * (p != 1)}")
    if len(rig.bones):
        parts.append(f"{len(rig.bones)} bone{'s' * (len(rig.bones) != 1)}")
    if len(rig.cage_edges):
        parts.append(f"{len(rig.cage_edges)} cage edges")
    return ", ".join(parts)


@click.command()
@click.argument("mesh", type=click.Path(dir_okay=False))
@click.option("--handles", "rig_path", required=True, type=click.Path(dir_okay=False),
              help="The rig: a .tgf file of point handles, bones and cage edges.")
@click.option("--methods", type=MethodName(many=True), default=None,
              help="Comma-separated methods, in column order (default: every method that supports the "
                   "rig's handles; see 'bbw methods').")
@click.option("--json", "json_path", type=click.Path(dir_okay=False),
              help="Write the figures as JSON: {method: {energy, min_weight, ...}}; a skipped method maps "
                   "to {\"skipped\": reason}; n/a is null.")
@click.option("--figure", "figure_path", type=click.Path(dir_okay=False),
              help="Draw one handle's weight under each method (.png, .pdf or .svg), on the scale 0 to 1 "
                   "(below 0 orange, above 1 magenta).")
@click.option("--handle", "handle", type=click.IntRange(min=0), default=None,
              help="The handle the figure shows: N is weight column N, named 'handle N (...)' in figures "
                   "and reports (0-based, as the columns: point handles in joint order, then bones in edge "
                   "order; joints count from 0 too, where the .tgf file counts from 1). Default 0.")
@meshing_options
@quiet_option
@handle_errors
def compare(mesh, rig_path, methods, json_path, figure_path, handle, remesh, samples_per_bone, switches, domain,
            resolution, quiet):
    """Compare weight methods on MESH: each runs once on one shared domain and is measured there.

    \b
    Rows (see bbweights.analysis for the exact definitions):
      energy              sum over handles of 1/2 w'Q2w (biharmonic energy) of the final weights
      gradient ratio      slope spread 1 ring from the handle / 2 rings away (median over handles):
                          ~0.4 smooth, ~1 a kink (cone, crease), more a spike; smooth if <= 0.75
      min weight, negative entries (< -1e-12)
      shape leak          the most weight a handle puts on vertices near it in space but
                          far from it along the shape (across a gap)
      sparsity            fraction of entries with |w| < 1e-6; mean support: area where |w_j| >= 1e-6
      spurious extrema    local maxima and minima away from the handles, standing out by > 1e-6
      partition error     max |sum_j w_j - 1|;  interpolation error: max |w - bc| on the handles
      linear precision    max |sum_j w_j h_j - x| / bounding-box diagonal (points and cages only)
      seconds             each method's own solve
    """
    from ..analysis import compare_methods
    from ..domain import MeshingOptions
    from ..errors import InputError, MeshError, RigError
    from ..methods import get_method

    check_meshing_options(switches, domain)
    if handle is not None and not figure_path:
        raise InputError("--handle chooses the column --figure draws; give --figure too")
    if figure_path and Path(figure_path).suffix.lower() not in FIGURE_EXTENSIONS:
        ext = Path(figure_path).suffix.lower() or "(no extension)"
        raise InputError(f"--figure {figure_path}: unknown picture format '{ext}': supported extensions are "
                         f"{', '.join(FIGURE_EXTENSIONS)}")
    check_output_paths([("--json", json_path), ("--figure", figure_path)],
                       {mesh: "the input mesh", rig_path: "the rig file"})
    data, rig = read_shape_and_rig(mesh, rig_path, remesh)
    check_domain_options(data, mesh, domain, resolution)
    handle = 0 if handle is None else handle
    if handle >= rig.n_handles:
        raise InputError(f"--handle {handle}: the rig has {rig.n_handles} handles, numbered 0 to "
                         f"{rig.n_handles - 1}")
    for name in methods or ():
        try:
            get_method(name).check(rig)
        except RigError as exc:
            raise InputError(f"--methods {name}: {exc}") from None

    rep = Reporter(quiet)
    try:
        meshing = MeshingOptions(remesh=remesh, switches=switches, samples_per_bone=samples_per_bone, domain=domain,
                                 resolution=resolution)
        comparison = compare_methods(data, rig, methods, meshing=meshing, stage=rep.stage, progress=rep.progress)
    except MeshError as exc:
        raise about_file(exc, mesh)
    except RigError as exc:
        raise about_file(exc, rig_path)
    dom = comparison.domain
    heading = (f"{mesh} with {rig_path}: {dom.dim}-D, {len(dom.vertices):,} vertices, "
               f"{len(dom.elements):,} {'triangles' if dom.elements.shape[1] == 3 else 'tetrahedra'}, "
               f"{comparison.rig.n_handles} handles ({_rig_summary(comparison.rig)})")

    written = []
    with StagedOutputs() as staged:
        if figure_path:
            from ..viz.comparison import plot_comparison

            shown = comparison.rig.handle_names()[handle]
            rep.stage(f"drawing {shown}")
            staged.write(figure_path, lambda tmp: plot_comparison(
                dom.vertices, dom.elements, comparison.weights, comparison.rig, handle=handle,
                b=comparison.conditions.b, path=tmp, title=f"{Path(mesh).name}: {shown}"))
            written.append(figure_path)
        if json_path:
            write_text_file(staged, json_path, json.dumps(json_safe(comparison.as_dict()), indent=2,
                                                          allow_nan=False))
            written.append(json_path)
        staged.commit()
    click.echo(format_table(comparison, heading))
    if written:
        rep.stage("wrote " + ", ".join(str(p) for p in written))
