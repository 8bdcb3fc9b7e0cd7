"""An interactive viewer in the browser: a shape coloured by one handle's weight, deformed by dragging gizmos.

The page is served by viser (``pip install 'bbweights[view]'``), imported only
when a :class:`Viewer` is made. The shape is drawn flat (z = 0) for a 2-D mesh,
by its boundary surface for a tet mesh, and as given for a closed surface.
Each handle gets a gizmo: point handles translate, bones rotate about their
start joint, and a bone's descendants follow it (forward kinematics).

:class:`Viewer` checks the inputs and joins the parts, one concern each:

* :mod:`~bbweights.viz.viewer_scene`: the shape in weight bands, the skeleton, the camera;
* :mod:`~bbweights.viz.viewer_gizmos`: the gizmos, and the pose read from them;
* :mod:`~bbweights.viz.viewer_deform`: skinning each new pose on a worker thread;
* :mod:`~bbweights.viz.viewer_weights`: the methods that apply to the rig, and their
  weights computed in a spawned process (the served process is never forked);
* :mod:`~bbweights.viz.viewer_panel`: the panel's controls and notices.
"""
from __future__ import annotations

import contextlib
import dataclasses
import io
import threading
import time
from pathlib import Path

import numpy as np

from .._optional import require
from ..errors import InputError, RigError
from ..rig import Rig
from .viewer_deform import SKINNING
from .viewer_scene import LEVELS, band_colors
from .viewer_weights import GIVEN

__all__ = ["Viewer", "SKINNING", "LEVELS", "GIVEN", "band_colors", "rig_in_dimension"]


def rig_in_dimension(rig: Rig, dim: int) -> Rig:
    """``rig`` with its joints in ``dim`` coordinates (a ``.tgf`` has 3 columns even for a 2-D shape).

    Everything else is kept: bones, cage edges and faces, pseudo edges, bone
    groups, joint names.

    Examples
    --------
    >>> rig = Rig(joints=[[0., 0, 0], [1, 0, 0], [0, 1, 0]], cage_faces=[[0, 1, 2]])
    >>> flat = rig_in_dimension(rig, 2)
    >>> flat.dim, flat.cage_faces.tolist()
    (2, [[0, 1, 2]])
    """
    return rig if rig.dim == dim else dataclasses.replace(rig, joints=rig.joints[:, :dim])


def _check_host(host: str) -> None:
    """Refuse a host this machine cannot serve on (viser would retry forever)."""
    import socket

    try:
        infos = socket.getaddrinfo(host, 0, type=socket.SOCK_STREAM)
        family, _, _, _, address = infos[0]
        with socket.socket(family, socket.SOCK_STREAM) as s:
            s.bind(address)
    except OSError as exc:
        raise InputError(f"cannot serve on host {host!r}: {exc.strerror or exc}") from None


def _given_weights(weights, n: int, m: int) -> np.ndarray:
    """(n, m) float: the weights passed in (a matrix file is read), checked."""
    from ..io import read_matrix

    W = read_matrix(weights) if isinstance(weights, (str, Path)) else np.asarray(weights, dtype=float)
    if W.ndim != 2 or W.shape != (n, m):
        raise InputError(f"the weights must have one row per mesh vertex and one column per handle, "
                         f"({n}, {m}), got {W.shape}")
    if not np.all(np.isfinite(W)):
        raise InputError("the weights have NaN or infinite entries")
    return W


class Viewer:
    """A local web page showing ``mesh`` coloured by a handle's weight, deformed by gizmos.

    Creating a Viewer starts the server (in background threads) and returns;
    open :attr:`url` in a browser. Everything the panel does is also a method
    (:meth:`select_handle`, :meth:`set_skinning`, :meth:`set_method`,
    :meth:`set_pose`), and the state it shows can be read back
    (:attr:`current_vertices`, :attr:`face_colors`).

    Weights of a method picked once the page is served are computed in a
    process of the ``spawn`` start method (see
    :mod:`~bbweights.viz.viewer_weights`), so a script that makes a Viewer
    needs the ``if __name__ == "__main__":`` guard.

    Parameters
    ----------
    mesh : str, Path or MeshData
        A 2-D triangle mesh, a tet mesh or a closed triangle surface.
    rig : Rig, str or Path
        The handles (a ``.tgf`` file or a Rig).
    weights : (n, m) float, str, Path or None
        Weights of the mesh's ``n`` vertices, one column per handle (a matrix
        file is read with :func:`bbweights.io.read_matrix`). None computes
        them with :func:`bbweights.pipeline.compute_weights` and ``method``.
    method : str
        Weight method used when ``weights`` is None, and the panel's initial
        choice. Picking another method in the panel recomputes the weights.
    host : str
        Interface to serve on; the default serves this machine only.
    port : int
        Port to serve on (the next free one if it is taken; 0: any free port).
    skinning : {"lbs", "dqs"}
        Initial skinning type.
    handle : int
        Weight column shown first.
    compute_options : dict or None
        Extra keyword arguments to :func:`~bbweights.pipeline.compute_weights`.
    stage, progress : callable or None
        Passed to the first weight computation (when ``weights`` is None).

    Attributes
    ----------
    server : viser.ViserServer
        The running server.
    rest_vertices : (n, d) float
        The mesh's vertices.
    faces : (f, 3) int
        The triangles drawn (a tet mesh's boundary).
    rig : Rig
        The handles in the shape's dimension.
    methods : tuple of str
        The panel's method list: :data:`GIVEN` (with weights passed in), then
        the registered methods that apply to the rig
        (:func:`~bbweights.viz.viewer_weights.applicable_methods`).
    panel : Panel
        The page's controls (:class:`~bbweights.viz.viewer_panel.Panel`).
    scene : ShapeScene
        What is drawn (:class:`~bbweights.viz.viewer_scene.ShapeScene`).

    Raises
    ------
    MissingDependencyError
        viser is not installed.
    InputError, MeshError, RigError, FormatError
        Bad inputs, reported before the server starts.

    Examples
    --------
    >>> from bbweights.io import MeshData
    >>> mesh = MeshData([[0., 0], [1, 0], [1, 1], [0, 1]], triangles=[[0, 1, 2], [0, 2, 3]])
    >>> rig = Rig(joints=[[0., 0], [1, 1]])
    >>> with Viewer(mesh, rig, weights=[[1, 0], [.5, .5], [0, 1], [.5, .5]], port=0) as v:
    ...     v.set_pose(translations=[[0.0, 0.0], [0.5, 0.0]])
    ...     _ = v.wait_idle()
    ...     v.current_vertices[[1, 2]].tolist()
    [[1.25, 0.0], [1.5, 1.0]]
    """

    def __init__(self, mesh, rig, weights=None, *, method: str = "bbw", host: str = "127.0.0.1",
                 port: int = 8080, skinning: str = "lbs", handle: int = 0, compute_options: dict | None = None,
                 stage=None, progress=None):
        from ..deform.kinematics import bone_order
        from ..io import MeshData, read_mesh
        from ..methods import get_method
        from .viewer_scene import shown_surface
        from .viewer_weights import MethodWeights, applicable_methods

        if skinning not in SKINNING:
            raise InputError(f"skinning must be one of {', '.join(SKINNING)}, got {skinning!r}")
        get_method(method)
        self._mesh = mesh if isinstance(mesh, MeshData) else read_mesh(mesh)
        rig_given = rig if isinstance(rig, Rig) else Rig.from_file(rig)
        V3, F, d = shown_surface(self._mesh)
        if rig_given.dim < d:
            raise RigError(f"the rig is {rig_given.dim}-D but the mesh is {d}-D")
        self.dim = d
        self._V3 = np.ascontiguousarray(V3, dtype=float)
        self.rest_vertices = self._V3[:, :d].copy()
        self.faces = np.asarray(F, dtype=np.int64)
        self.rig = rig_in_dimension(rig_given, d)
        bone_order(self.rig)  # refuses a rig forward kinematics cannot pose (a cycle)
        if self.rig.grouped:
            raise RigError("the viewer turns each bone on its own, but this rig groups bones into handles")
        m = self.rig.n_handles
        self._compute_options = dict(compute_options or {})

        # Weights: given, or computed now (before serving: the page needs them).
        self._weights = MethodWeights(self._mesh, rig_given, self._compute_options)
        if weights is not None:
            self._weights.add(GIVEN, _given_weights(weights, len(self.rest_vertices), m))
            first = GIVEN
        else:
            self._weights.compute(method, stage=stage, progress=progress)
            first = method
        if not 0 <= int(handle) < m:
            raise InputError(f"handle must be a weight column in 0..{m - 1}, got {handle}")
        applicable = applicable_methods(self.rig, self._compute_options)
        self.methods = ((GIVEN,) if weights is not None else ()) + applicable

        self._lock = threading.RLock()
        self._method = first
        self._handle = int(handle)
        self._W = self._weights[first]

        _check_host(host)
        viser = require("viser", extra="view", feature="the interactive viewer (bbw view)")
        # viser prints a banner whatever its verbose flag; the caller prints the URL instead.
        with contextlib.redirect_stdout(io.StringIO()):
            self.server = viser.ViserServer(host=host, port=int(port), verbose=False)
        try:
            self._build(skinning)
        except BaseException:
            self.server.stop()
            raise
        self._deform.start()

    def _build(self, skinning: str) -> None:
        from .viewer_deform import DeformLoop
        from .viewer_gizmos import RigGizmos
        from .viewer_panel import Panel
        from .viewer_scene import ShapeScene, frame_camera

        server, rig, d = self.server, self.rig, self.dim
        frame_camera(server, self._V3, d)
        diag = float(np.linalg.norm(np.ptp(self._V3, axis=0)))
        self.scene = ShapeScene(server, self.faces, rig, d, diag)
        self._rig_gizmos = RigGizmos(server, rig, d, size=0.09 * diag)
        self._deform = DeformLoop(rig, self.rest_vertices, self._W, skinning, pose=self._rig_gizmos.pose,
                                  draw=self._draw, lock=self._lock)
        self.scene.draw_skeleton(self._deform.transforms)
        self._rig_gizmos.on_update(self._on_gizmo)
        self.panel = Panel(
            server, f"**bbw view** &nbsp; {len(self.rest_vertices)} vertices, {rig.n_handles} handles. "
                    "Drag an arrow to move a point handle, a ring to turn a bone.",
            rig.handle_names(), self._handle, self.methods, self._method, skinning,
            on_handle=self._show_handle, on_method=self._use_method, on_skinning=self._deform.set_skinning,
            on_opacity=self._set_opacity, on_reset=self.reset_pose)
        self._show_handle(self._handle)

    # ------------------------------------------------------------------ public state
    @property
    def url(self) -> str:
        """The page's address."""
        host = self.server.get_host()
        shown = "127.0.0.1" if host in ("0.0.0.0", "") else host
        shown = f"[{shown}]" if ":" in shown else shown
        return f"http://{shown}:{self.server.get_port()}/"

    @property
    def weights(self) -> np.ndarray:
        """(n, m) the weights in use."""
        with self._lock:
            return self._W

    @property
    def method(self) -> str:
        """The method the weights in use come from (:data:`GIVEN` for weights passed in)."""
        with self._lock:
            return self._method

    @property
    def handle(self) -> int:
        """The weight column shown."""
        with self._lock:
            return self._handle

    @property
    def skinning(self) -> str:
        """``"lbs"`` or ``"dqs"``."""
        with self._lock:
            return self._deform.skinning

    @property
    def current_vertices(self) -> np.ndarray:
        """(n, d) float: the deformed vertices last sent to the page (a copy)."""
        with self._lock:
            return self._deform.current.copy()

    @property
    def transforms(self) -> np.ndarray:
        """(m, d, d+1) float: the handle transforms of the pose last drawn."""
        with self._lock:
            return self._deform.transforms.copy()

    @property
    def gizmos(self) -> list:
        """The gizmos (viser transform controls): one per point handle, then one per bone.

        Without grouped bones that is one per weight column. A point handle's
        gizmo sits at its joint; a bone's at its start joint, with its x axis
        along the bone (its ``position`` and ``wxyz`` are relative to its
        parent bone's gizmo).
        """
        return self._rig_gizmos.all

    @property
    def face_colors(self) -> np.ndarray:
        """(f, 3) uint8: the colour each drawn face has on the page (its weight band's colour)."""
        with self._lock:
            return self.scene.face_colors

    def wait_idle(self, timeout: float = 10.0) -> bool:
        """Wait until every gizmo change so far is drawn and no weights are being computed.

        Returns False on timeout.
        """
        end = time.monotonic() + timeout
        if not self._weights.join(max(0.0, end - time.monotonic())):
            return False
        return self._deform.wait_idle(max(0.0, end - time.monotonic()))

    # ------------------------------------------------------------------ panel actions
    def select_handle(self, j: int) -> None:
        """Colour the shape by weight column ``j`` (as the panel's weight list does)."""
        names = self.panel.handle_names
        if not 0 <= int(j) < len(names):
            raise InputError(f"handle must be a weight column in 0..{len(names) - 1}, got {j}")
        if self.panel.weight.value != names[int(j)]:
            self.panel.weight.value = names[int(j)]  # the panel calls _show_handle back
        elif int(j) != self.handle:
            self._show_handle(int(j))

    def set_skinning(self, skinning: str) -> None:
        """Skin with ``"lbs"`` or ``"dqs"`` from now on (as the panel's skinning list does)."""
        if skinning not in SKINNING:
            raise InputError(f"skinning must be one of {', '.join(SKINNING)}, got {skinning!r}")
        self.panel.skinning.value = SKINNING[skinning]
        self._deform.set_skinning(skinning)

    def set_method(self, method: str, wait: bool = True) -> None:
        """Use the weights of ``method``, computing them (once) if needed, as the panel's method list does.

        Parameters
        ----------
        method : str
            One of :attr:`methods`: a registered method that applies to the
            rig, or :data:`GIVEN` for the weights passed in.
        wait : bool
            Return only when the weights are in use.

        Raises
        ------
        InputError
            ``method`` is not in the list (RigError: it does not apply to the rig).
        """
        from .viewer_weights import check_method

        if method not in self.methods:
            if method == GIVEN:
                raise InputError("no weights were given to this viewer, so there are none to go back to")
            check_method(method, self.rig, self._compute_options)  # says why it does not apply
            raise InputError(f"method must be one of {', '.join(self.methods)}, got {method!r}")
        self._weights.join()
        self.panel.method.value = method  # the panel calls _use_method back
        if wait:
            self.wait_idle(timeout=3600)

    def set_pose(self, rotations=None, translations=None) -> None:
        """Move the gizmos to a pose and draw it (the page shows the gizmos moved).

        Parameters
        ----------
        rotations : (nb, 4), (nb, d, d), (nb,) float or None
            Each bone's rotation about its start joint, relative to its parent, in any
            form :func:`bbweights.deform.forward_kinematics` takes (quaternions
            x y z w, matrices, 2-D angles); None: rest.
        translations : (p, d) float or None
            Translations of the point handles; None: none.

        Raises
        ------
        InputError
            Rotations or translations of the wrong shape, or not rotations.
        """
        with self.server.atomic():
            self._rig_gizmos.set_pose(rotations, translations)
        self._deform.request()

    def reset_pose(self) -> None:
        """Put every handle back at rest."""
        self.set_pose()

    def close(self) -> None:
        """Stop the server, the deformation worker and any weights computation."""
        self._weights.cancel()
        self._deform.close()
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()
        self._weights.join(timeout=15)

    def __enter__(self) -> "Viewer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ callbacks
    def _in_scene(self, U: np.ndarray) -> np.ndarray:
        """(n, 3) float32: vertices ``U (n, d)`` in the scene (z = 0 for a 2-D shape)."""
        V = np.zeros((len(U), 3), dtype=np.float32)
        V[:, : self.dim] = U
        return V

    def _draw(self, U: np.ndarray, A: np.ndarray) -> None:
        """The deformation loop's output: move the drawn shape and skeleton."""
        self.scene.move(self._in_scene(U), A)

    def _show_handle(self, j: int) -> None:
        with self._lock:
            self._handle = j
            self.scene.show_weight(self._W, j, self._in_scene(self._deform.current))

    def _set_opacity(self, opacity: float) -> None:
        with self._lock:
            self.scene.set_opacity(opacity)

    def _on_gizmo(self, event) -> None:
        if getattr(event, "phase", "update") == "start" and self.panel.follow.value:
            j = self._rig_gizmos.column_of(event.target.name)
            if j is not None and j != self.handle:
                self.select_handle(j)
        self._deform.request()

    def _use_method(self, method: str) -> None:
        """Switch to ``method``'s weights: at once when known, else computed on a thread with a notice."""
        from .viewer_panel import ComputeNotice

        with self._lock:
            if method == self._method:
                return
            if method in self._weights:
                self._install(method, self._weights[method])
                return
            if self._weights.busy:
                # One computation at a time (the list is disabled meanwhile): show the one running.
                self.panel.method.value = self._weights.computing
                return
            notice = ComputeNotice(self.server, method,
                                   f"{len(self.rest_vertices)} vertices, {self.rig.n_handles} handles")
            self.panel.method.disabled = True

            def done(name: str, W: np.ndarray) -> None:
                with self._lock:
                    self._install(name, W)
                    self.panel.method.disabled = False
                notice.ready()

            def failed(name: str, exc: Exception) -> None:  # shown on the page; the weights in use stay
                notice.failed(exc)
                with self._lock:
                    self.panel.method.disabled = False
                    self.panel.method.value = self._method  # known: no recomputation

            self._weights.start(method, done=done, failed=failed, progress=notice.progress)

    def _install(self, method: str, W: np.ndarray) -> None:
        with self._lock:
            self._method, self._W = method, W
            self._deform.set_weights(W)
            self._show_handle(self._handle)
