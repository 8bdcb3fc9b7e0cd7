"""``bbw view``: serve a page that shows a shape's weights and deforms it by dragging the handles."""
from __future__ import annotations

import click

from ._common import (MethodName, Reporter, about_file, check_coordinates, check_domain_options, domain_options,
                      handle_errors, quiet_option, read_rig)


@click.command()
@click.argument("mesh", type=click.Path(dir_okay=False))
@click.option("--handles", "rig_path", required=True, type=click.Path(dir_okay=False),
              help="The rig: a .tgf file of point handles, bones and cage edges.")
@click.option("--weights", "weights_path", type=click.Path(dir_okay=False),
              help="Weights of MESH's vertices (.dmat, .npy or .csv, one column per handle); "
                   "computed with --method when left out.")
@click.option("--method", type=MethodName(), default="bbw", show_default=True,
              help="Weight method when --weights is left out (the page can switch to any method that "
                   "applies to the rig).")
@click.option("--skinning", type=click.Choice(["lbs", "dqs"]), default="lbs", show_default=True,
              help="Initial skinning type: linear blend or dual quaternion.")
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Interface to serve on (0.0.0.0 serves every interface: anyone who can reach it can see the shape).")
@click.option("--port", type=click.IntRange(0, 65535), default=8080, show_default=True,
              help="Port to serve on (the next free one if taken; 0: any free port).")
@domain_options
@quiet_option
@handle_errors
def view(mesh, rig_path, weights_path, method, skinning, host, port, domain, resolution, quiet):
    """Show MESH coloured by a handle's weight in the browser, with a gizmo on each handle.

    Dragging a gizmo deforms the shape at once; the page's panel picks the
    weight shown, the weight method and the skinning type. Stop with Ctrl-C.
    """
    import signal
    import threading
    from pathlib import Path

    from ..errors import InputError, MeshError, RigError
    from ..io import read_matrix, read_mesh
    from ..viz.viewer import Viewer

    # Inputs are read and checked before anything is served.
    for flag, path in (("MESH", mesh), ("--handles", rig_path), ("--weights", weights_path)):
        if path is not None and not Path(path).is_file():
            raise InputError(f"{flag} {path}: no such file")
    data = read_mesh(mesh)
    check_coordinates(data.vertices, mesh, "vertex", extent=True)
    check_domain_options(data, mesh, domain, resolution)
    if weights_path is not None and (domain != "auto" or resolution is not None):
        raise InputError("--domain and --resolution choose how weights are computed; with --weights they are read")
    rig = read_rig(rig_path)
    W = None
    if weights_path is not None:
        W = read_matrix(weights_path)
        W = W.reshape(len(W), -1)
        if W.shape != (len(data.vertices), rig.n_handles):
            raise InputError(f"{weights_path}: the weights are {W.shape[0]} x {W.shape[1]} but {mesh} has "
                             f"{len(data.vertices)} vertices and {rig_path} has {rig.n_handles} handles "
                             "(one row per vertex, one column per handle)")

    rep = Reporter(quiet)
    try:
        options = {k: v for k, v in (("domain", domain), ("resolution", resolution))
                   if v is not None and v != "auto"}
        viewer = Viewer(data, rig, W, method=method, host=host, port=port, skinning=skinning,
                        compute_options=options or None, stage=rep.stage, progress=rep.progress)
    except MeshError as exc:
        raise about_file(exc, mesh)
    except RigError as exc:
        raise about_file(exc, rig_path)

    def stop(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)  # a service manager's stop: as Ctrl-C
    try:  # from the announcement on: a Ctrl-C as soon as the address is out stops as cleanly
        rep.done(f"bbw view: serving {mesh} on {viewer.url} (Ctrl-C stops)")
        threading.Event().wait()
    except KeyboardInterrupt:
        click.echo("bbw view: stopped", err=True)
    finally:
        signal.signal(signal.SIGTERM, previous)
        viewer.close()
