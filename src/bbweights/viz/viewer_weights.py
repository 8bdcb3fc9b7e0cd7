"""The viewer's weights: the methods that apply to its rig, and computing them without forking a threaded process.

The viewer serves its page from viser's threads, so once it runs the process
is multithreaded, and forking it (as the solvers do for their column
workers, :mod:`bbweights.solvers.parallel`) could deadlock the child on a
lock another thread held. Weights asked for then are computed by
:class:`WeightsJob` in a process of the ``spawn`` start method: a fresh
interpreter, single-threaded, which may fork its own workers safely. Only
the inputs, progress messages and the weights cross the pipe. Weights asked
for while the process has one thread (the viewer's first, before it serves)
are computed in it directly (:meth:`MethodWeights.compute`).

As everywhere with ``spawn``, a script that makes a viewer and switches
methods needs the ``if __name__ == "__main__":`` guard: the child imports
the main module.
"""
from __future__ import annotations

import atexit
import multiprocessing as mp
import threading
from multiprocessing.connection import wait
from typing import Callable

import numpy as np

from ..errors import InputError, SolverError

__all__ = ["GIVEN", "START_METHOD", "check_method", "applicable_methods", "WeightsJob", "MethodWeights"]

#: The method entry for weights given by the caller (not recomputed).
GIVEN = "(given weights)"
#: How a :class:`WeightsJob` starts its process.
START_METHOD = "spawn"
#: The keyword arguments of :func:`~bbweights.pipeline.compute_weights` that a method's check looks at.
CHECKED = ("order", "partition_of_unity", "solver", "options", "constraints")

Progress = Callable[[int, int, str], None]


def _checked_settings(compute_options: dict | None) -> dict:
    """The settings of :data:`CHECKED` among ``compute_options`` (a ``constraints`` file read)."""
    from ..methods.constraints import WeightConstraints

    settings = {key: value for key, value in (compute_options or {}).items() if key in CHECKED}
    constraints = settings.get("constraints")
    if constraints is not None and not isinstance(constraints, WeightConstraints):
        settings["constraints"] = WeightConstraints.from_file(constraints)
    return settings


def check_method(name: str, rig, compute_options: dict | None = None) -> None:
    """Refuse method ``name`` if the registry says it cannot weight ``rig`` with these options.

    Parameters
    ----------
    name : str
        A registered method.
    rig : Rig
        The handles.
    compute_options : dict or None
        Keyword arguments for :func:`~bbweights.pipeline.compute_weights`;
        those of :data:`CHECKED` are checked too (a ``constraints`` file is
        read).

    Raises
    ------
    InputError
        An unknown method, or settings it does not take.
    RigError
        A kind of handle it does not support (:meth:`bbweights.methods.Method.check`).
    """
    from ..methods import get_method

    get_method(name).check(rig, **_checked_settings(compute_options))


def applicable_methods(rig, compute_options: dict | None = None) -> tuple:
    """Names of the registered methods that can weight ``rig`` with these options, in registry order.

    Each method's own :meth:`~bbweights.methods.Method.check` decides (see :func:`check_method`).

    Examples
    --------
    >>> from bbweights.rig import Rig
    >>> bones = Rig(joints=[[0., 0], [1, 0]], bones=[[0, 1]])
    >>> "bbw" in applicable_methods(bones), "mvc" in applicable_methods(bones)
    (True, False)
    """
    from ..methods import get_method, method_names

    settings = _checked_settings(compute_options)
    names = []
    for name in method_names():
        try:
            get_method(name).check(rig, **settings)
        except InputError:  # RigError included
            continue
        names.append(name)
    return tuple(names)


def _send(conn, message: tuple) -> None:
    """Send to the viewer; end this process quietly if the viewer has gone."""
    try:
        conn.send(message)
    except (BrokenPipeError, ConnectionResetError):
        raise SystemExit(1) from None


def _compute_in_child(conn, mesh, rig, method: str, options: dict) -> None:
    """The spawned process: compute, reporting stages and progress, then send the weights or the error."""
    from ..pipeline import compute_weights

    try:
        rw = compute_weights(mesh, rig, method=method, **options,
                             progress=lambda done, total, message="": _send(conn, ("progress", done, total, message)),
                             stage=lambda text: _send(conn, ("stage", text)))
        _send(conn, ("done", np.asarray(rw.weights, dtype=float)))
    except Exception as exc:  # sent to the viewer, which shows it
        try:
            conn.send(("error", exc))
        except (BrokenPipeError, ConnectionResetError):
            raise SystemExit(1) from None
        except Exception:  # an exception that does not pickle: its type and message
            _send(conn, ("error", SolverError(f"{type(exc).__name__}: {exc}")))
    finally:
        conn.close()


class WeightsJob:
    """One weights computation in a process of the ``spawn`` start method.

    Nothing is forked from this process: the child is a fresh interpreter
    (started by fork-and-exec in C), so it has one thread however many this
    one has, and the solvers may fork their column workers from it.

    Parameters
    ----------
    mesh : MeshData or str
        What :func:`~bbweights.pipeline.compute_weights` takes.
    rig : Rig
        The handles.
    method : str
        A registered method.
    options : dict or None
        Further keyword arguments of :func:`~bbweights.pipeline.compute_weights`.

    Examples
    --------
    >>> from bbweights.io import MeshData
    >>> from bbweights.rig import Rig
    >>> mesh = MeshData([[0., 0], [1, 0], [1, 1], [0, 1]], triangles=[[0, 1, 2], [0, 2, 3]])
    >>> W = WeightsJob(mesh, Rig(joints=[[0., 0], [1, 1]]), "harmonic").run()
    >>> W.shape, W[[0, 2]].tolist()
    ((4, 2), [[1.0, 0.0], [0.0, 1.0]])
    """

    def __init__(self, mesh, rig, method: str, options: dict | None = None):
        self.method = method
        self._args = (mesh, rig, method, dict(options or {}))
        self._lock = threading.Lock()
        self._process = None
        self._cancelled = False

    @property
    def start_method(self) -> str:
        """The start method of the process computing (``"spawn"``)."""
        return START_METHOD

    def run(self, progress: Progress | None = None, stage: Callable[[str], None] | None = None
            ) -> np.ndarray | None:
        """Compute the weights in a spawned process and wait for them (once per job).

        Parameters
        ----------
        progress : callable(done, total, message) or None
            Called here with the child's progress reports.
        stage : callable(str) or None
            Called here as each of the child's stages starts.

        Returns
        -------
        (n, m) float or None
            The weights; None if :meth:`cancel` stopped the computation.

        Raises
        ------
        BBWError
            What :func:`~bbweights.pipeline.compute_weights` raised in the child.
        SolverError
            The child ended without an answer (killed, e.g. for lack of memory).
        """
        ctx = mp.get_context(START_METHOD)
        receive, send = ctx.Pipe(duplex=False)
        with self._lock:
            if self._cancelled or self._process is not None:
                receive.close()
                send.close()
                if self._cancelled:
                    return None
                raise InputError("a WeightsJob runs once")
            # Not a daemon: daemonic processes may not have the solvers' worker processes.
            process = ctx.Process(target=_compute_in_child, args=(send, *self._args), daemon=False,
                                  name=f"bbw-view-{self.method}")
            process.start()
            self._process = process
        send.close()  # the child's end: EOF here once the child has ended
        atexit.register(self.cancel)  # not joined at exit while it computes (nobody would read its answer)
        answered = []
        try:
            return self._answer(receive, process, progress, stage, answered)
        finally:
            receive.close()
            atexit.unregister(self.cancel)
            # A child that answered ends by itself; one still computing (a callback here raised) is stopped.
            process.join(timeout=10 if answered else 0)
            for stop in (process.terminate, process.kill):
                if process.is_alive():
                    stop()
                    process.join(timeout=5)

    def _answer(self, receive, process, progress, stage, answered: list):
        while True:
            wait([receive, process.sentinel])
            if not receive.poll():
                break  # the child ended with nothing more to say
            try:
                kind, *payload = receive.recv()
            except EOFError:
                break
            except Exception as exc:  # an answer that does not unpickle here
                raise SolverError(f"the {self.method} weights computation answered what cannot be read: "
                                  f"{exc}") from None
            if kind == "progress" and progress is not None:
                progress(*payload)
            elif kind == "stage" and stage is not None:
                stage(*payload)
            elif kind in ("done", "error"):
                answered.append(kind)
                if kind == "error":
                    raise payload[0]
                return payload[0]
        process.join(timeout=10)
        if self._cancelled:
            return None
        code = process.exitcode
        how = (f"killed by signal {-code}, perhaps by the system for lack of memory" if code is not None and code < 0
               else f"exit status {code}; its error, if any, is on standard error")
        raise SolverError(f"the process computing {self.method} weights ended without an answer ({how})")

    @property
    def cancelled(self) -> bool:
        """Whether :meth:`cancel` was called."""
        return self._cancelled

    def cancel(self) -> None:
        """Stop the computation (the child and its workers end); :meth:`run` then returns None."""
        with self._lock:
            self._cancelled = True
            process = self._process
        if process is not None and process.exitcode is None:
            process.terminate()


class MethodWeights:
    """The weights of every method used so far, and the computation of one more at a time.

    Parameters
    ----------
    mesh : MeshData
        The shape, as :func:`~bbweights.pipeline.compute_weights` takes it.
    rig : Rig
        The handles, as given (compute_weights fits them to the shape).
    compute_options : dict or None
        Further keyword arguments of :func:`~bbweights.pipeline.compute_weights`.
    """

    def __init__(self, mesh, rig, compute_options: dict | None = None):
        self._mesh, self._rig = mesh, rig
        self._options = dict(compute_options or {})
        self._known: dict[str, np.ndarray] = {}
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._job: WeightsJob | None = None
        self.computing: str | None = None  # the method last started by start()

    def __contains__(self, method: str) -> bool:
        with self._lock:
            return method in self._known

    def __getitem__(self, method: str) -> np.ndarray:
        with self._lock:
            return self._known[method]

    def add(self, method: str, W: np.ndarray) -> None:
        """Keep ``W (n, m)`` as ``method``'s weights."""
        with self._lock:
            self._known[method] = W

    def compute(self, method: str, progress: Progress | None = None,
                stage: Callable[[str], None] | None = None) -> np.ndarray:
        """``method``'s weights, computed now on this thread (and kept).

        In this process while it has a single thread (so that its solvers may
        fork); otherwise in a spawned process (:class:`WeightsJob`).

        Raises
        ------
        BBWError
            What :func:`~bbweights.pipeline.compute_weights` raises.
        SolverError
            Also: the computation was cancelled, or its process killed.
        """
        if threading.active_count() == 1:
            from ..pipeline import compute_weights

            rw = compute_weights(self._mesh, self._rig, method=method, progress=progress, stage=stage,
                                 **self._options)
            W = np.asarray(rw.weights, dtype=float)
        else:
            W = self._run(WeightsJob(self._mesh, self._rig, method, self._options), progress, stage)
        self.add(method, W)
        return W

    def _run(self, job: WeightsJob, progress, stage) -> np.ndarray:
        with self._lock:
            self._job = job
        try:
            W = job.run(progress=progress, stage=stage)
        finally:
            with self._lock:
                if self._job is job:
                    self._job = None
        if W is None:
            raise SolverError(f"the {job.method} weights computation was cancelled")
        return W

    @property
    def busy(self) -> bool:
        """Whether a computation started by :meth:`start` is under way."""
        t = self._thread
        return t is not None and t.is_alive()

    def start(self, method: str, done: Callable[[str, np.ndarray], None],
              failed: Callable[[str, Exception], None], progress: Progress | None = None) -> None:
        """Compute ``method``'s weights on a thread, in a spawned process; then call ``done(method, W)``.

        ``failed(method, exc)`` is called instead if the computation raises;
        neither is called after :meth:`cancel`. One computation at a time.

        Raises
        ------
        InputError
            A computation is under way already.
        """
        if self.busy:
            raise InputError(f"the {self.computing} weights are being computed; one method at a time")
        job = WeightsJob(self._mesh, self._rig, method, self._options)
        with self._lock:
            self._job = job  # cancel() reaches it even before the thread runs it

        def work() -> None:
            try:
                W = self._run(job, progress, None)
            except Exception as exc:  # handed to the caller, which shows it
                if not job.cancelled:
                    failed(method, exc)
                return
            self.add(method, W)
            if not job.cancelled:
                done(method, W)

        self.computing = method
        self._thread = threading.Thread(target=work, name="bbw-view-weights", daemon=True)
        self._thread.start()

    def join(self, timeout: float | None = None) -> bool:
        """Wait for the computation under way (if any); False if it still runs after ``timeout`` seconds."""
        t = self._thread
        if t is None:
            return True
        t.join(timeout)
        return not t.is_alive()

    def cancel(self) -> None:
        """Stop the computation under way, if any (its callbacks are not called)."""
        with self._lock:
            job = self._job
        if job is not None:
            job.cancel()
