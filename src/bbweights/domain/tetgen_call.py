"""TetGen run in a child process, so that its crashes, printing and memory stay out of ours.

TetGen is native code: on some inputs (two interpenetrating closed surfaces,
for one) it dereferences bad memory or aborts, which would end the Python
process with no message. :func:`run_tetgen` forks a child that runs TetGen
with its standard output and error sent to the null device and hands the
mesh back through a pipe. The child works in a temporary directory of its
own, removed when it ends: TetGen writes the facets it could not recover
(``tetgen-tmpfile_skipped.face`` and ``.node``) into the working directory,
which would otherwise be the user's. A child killed by a signal, or one that exits
without an answer, becomes a :class:`~bbweights.errors.MeshError` naming
what was being meshed. The child ends with this process however it ends
(``kill -9`` included). Where processes cannot be forked (no ``fork`` start
method), TetGen runs in this process, with its printing silenced the same way
(and such files, if any, land in the working directory).
"""
from __future__ import annotations

import contextlib
import ctypes
import faulthandler
import multiprocessing as mp
import os
import shutil
import signal
import sys
import tempfile

import numpy as np

from .._optional import require
from ..child_processes import die_with_parent
from ..errors import MeshError


def run_tetgen(points: np.ndarray, faces: np.ndarray, switches: str, what: str,
               quiet: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """TetGen's tetrahedralization of the piecewise linear complex ``(points, faces)`` with ``switches``.

    Parameters
    ----------
    points : (n, 3) float
        Input vertices (isolated ones become mesh vertices with ``p``).
    faces : (f, 3) int
        Input triangles (facets of the complex).
    switches : str
        TetGen's switches, used as given (validate them first).
    what : str
        What is being meshed, for messages ("the surface", "the volume's points").
    quiet : bool
        Send TetGen's printing to the null device.

    Returns
    -------
    nodes : (N, 3) float
        Output vertices (the input's first, where TetGen keeps them).
    elements : (t, 4) int64
        Tetrahedra.

    Raises
    ------
    MeshError
        TetGen refusing the input (its own message), crashing (the signal is
        named) or ending without an answer.
    MissingDependencyError
        Without the ``tetgen`` package.
    """
    require("tetgen", feature="tetrahedralizing " + what)
    points = np.ascontiguousarray(points, dtype=float)
    faces = np.ascontiguousarray(faces, dtype=np.int32)
    if "fork" not in mp.get_all_start_methods():
        with _silenced(quiet):
            return _answer(_tetgen(points, faces, switches), switches, what)
    ctx = mp.get_context("fork")
    receive, send = ctx.Pipe(duplex=False)
    workdir = tempfile.mkdtemp(prefix="bbw-tetgen-")
    try:
        child = ctx.Process(target=_child, args=(send, points, faces, switches, quiet, os.getpid(), workdir),
                            daemon=True)
        child.start()
        send.close()
        try:
            answer = receive.recv()
        except EOFError:
            answer = None
        finally:
            receive.close()
            child.join()
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    if answer is None:
        code = child.exitcode
        how = f"was killed by {signal.Signals(-code).name}" if code is not None and code < 0 else \
            f"exited with status {code}"
        raise MeshError(f"TetGen crashed while tetrahedralizing {what} with switches '{switches}' (it {how}); "
                        "the input is one TetGen cannot handle (often intersecting or touching parts)")
    return _answer(answer, switches, what)


def _tetgen(points: np.ndarray, faces: np.ndarray, switches: str):
    """TetGen in this process: ``("mesh", nodes, elements)`` or ``("error", message)``."""
    import tetgen

    try:
        nodes, elems = tetgen.TetGen(points, faces).tetrahedralize(switches=switches)[:2]
    except RuntimeError as exc:
        return ("error", str(exc))
    return ("mesh", np.asarray(nodes, dtype=float), np.asarray(elems, dtype=np.int64))


def _child(send, points, faces, switches, quiet, parent: int, workdir: str) -> None:
    """The forked child: TetGen's answer into the pipe, then an immediate exit (no clean-up of the parent's state).

    It ends with ``parent`` however that ends (:func:`~bbweights.child_processes.die_with_parent`),
    and runs TetGen in ``workdir`` (the files TetGen writes go there).
    """
    try:
        die_with_parent(parent)
        os.chdir(workdir)
        faulthandler.disable()  # a crash here is reported by the parent, not dumped by the child
        if quiet:
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, 1)
            os.dup2(null, 2)
        send.send(_tetgen(points, faces, switches))
        send.close()
    finally:
        os._exit(0)


def _answer(answer, switches: str, what: str) -> tuple[np.ndarray, np.ndarray]:
    if answer[0] == "error":
        raise MeshError(f"TetGen failed to tetrahedralize {what} with switches '{switches}': {answer[1]}")
    return answer[1], answer[2]


@contextlib.contextmanager
def _silenced(enabled: bool):
    """Send what compiled code prints to file descriptor 1 to the null device (in this process)."""
    if not enabled:
        yield
        return
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError, AttributeError):
        # No usable descriptor 1 (an embedded interpreter): let the output through.
        yield
        return
    try:
        libc = ctypes.CDLL(None)
    except OSError:
        libc = None
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        yield
    finally:
        if libc is not None:
            libc.fflush(None)  # C stdio buffers still hold text meant for the null device
        os.dup2(saved, 1)
        os.close(saved)
        os.close(null)
