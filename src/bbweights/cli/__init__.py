"""The ``bbw`` command line: one module per subcommand, heavy imports inside the handlers."""
from __future__ import annotations

import sys

import click

from .. import __version__, runtime
from ._common import OneLineUsageGroup
from .compare import compare
from .demo import demo
from .export import export
from .deform import deform
from .image import image
from .methods import methods
from .rig import rig
from .view import view
from .weights import weights


@click.group(name="bbw", cls=OneLineUsageGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="bbw")
def main() -> None:
    """Deformation weights for points, bones and cages, in 2-D and 3-D.

    \b
    Start with:   bbw demo
    Your shape:   bbw weights shape.obj --handles rig.tgf -o weights.dmat
    Skinned glTF: bbw export shape.obj --handles rig.tgf --weights weights.dmat -o shape.glb
    Rebind glTF:  bbw rig character.glb -o character-bbw.glb --json report.json
    Methods:      bbw compare shape.obj --handles rig.tgf --figure methods.png
    Pose it:      bbw deform shape.obj --handles rig.tgf --weights weights.dmat --pose pose.dmat -o posed.obj
    A picture:    bbw image in.png --handles rig.tgf --pose pose.dmat -o out.png
    Interactive:  bbw view shape.obj --handles rig.tgf
    """


main.add_command(weights)
main.add_command(demo)
main.add_command(methods)
main.add_command(export)
main.add_command(compare)
main.add_command(deform)
main.add_command(image)
main.add_command(view)
main.add_command(rig)


def run() -> None:
    """The ``bbw`` console script: :func:`main`, with the console script's process settings.

    Both are :mod:`bbweights.runtime`'s, applied here and nowhere else:
    every subcommand but the help needs scipy.sparse, which is imported
    first without numpy's unused submodules
    (:func:`~bbweights.runtime.import_scipy_sparse`), and the objects are
    frozen before the interpreter exits, which spares its last garbage
    collection (:func:`~bbweights.runtime.freeze_before_exit`).
    """
    if len(sys.argv) > 1 and not {"-h", "--help", "--version"} & set(sys.argv[1:]):
        runtime.import_scipy_sparse()
    try:
        main()
    finally:
        runtime.freeze_before_exit()
