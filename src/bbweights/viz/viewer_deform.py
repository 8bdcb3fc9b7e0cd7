"""The viewer's deformation loop: skin the shape for the latest pose on a worker thread.

Every gizmo change asks for a redraw; the worker reads the pose, computes the
handle transforms (forward kinematics) and skins the vertices (linear blend
with a precomputed operator, or dual quaternions), then hands them to the
scene. Requests that arrive while it works collapse into one redraw, so a
burst of drag events costs one skinning per pass, never a queue.
"""
from __future__ import annotations

import threading
import time
import warnings
from typing import Callable

import numpy as np

__all__ = ["SKINNING", "DeformLoop"]

#: Skinning types the panel offers: key -> label.
SKINNING = {"lbs": "linear blend (LBS)", "dqs": "dual quaternion (DQS)"}


class DeformLoop:
    """A worker thread that skins ``rest (n, d)`` for the pose read from ``pose()`` whenever asked.

    Parameters
    ----------
    rig : Rig
        The handles, in dimension ``d``.
    rest : (n, d) float
        The rest vertices.
    weights : (n, m) float
        The weights skinned with (changed by :meth:`set_weights`).
    skinning : {"lbs", "dqs"}
    pose : callable() -> (rotations (nb, d, d), translations (p, d))
        Reads the pose to draw (called on the worker, with ``lock`` held).
    draw : callable(U (n, d), A (m, d, d+1))
        Shows the deformed vertices and the transforms (on the worker, with ``lock`` held).
    lock : threading.RLock
        The lock that guards the viewer's state; the loop's condition uses it.

    Attributes
    ----------
    current : (n, d) float
        The vertices last drawn.
    transforms : (m, d, d+1) float
        The handle transforms last drawn.
    """

    def __init__(self, rig, rest: np.ndarray, weights: np.ndarray, skinning: str,
                 pose: Callable[[], tuple], draw: Callable[[np.ndarray, np.ndarray], None], lock):
        from ..deform import handle_transforms

        self.rig, self.rest, self.dim = rig, rest, rest.shape[1]
        self.skinning = skinning
        self.current = rest.copy()
        self.transforms = handle_transforms(rig, dim=self.dim)
        self._pose, self._draw = pose, draw
        self._wake = threading.Condition(lock)
        self._dirty = self._busy = self._closing = False
        self._skinners = self._make_skinners(weights)
        self._thread = threading.Thread(target=self._work, name="bbw-view-deform", daemon=True)

    def start(self) -> None:
        """Start the worker."""
        self._thread.start()

    def _make_skinners(self, W: np.ndarray) -> dict:
        """Both skinning types, precomputed for these weights (each pose is then one product)."""
        from ..deform import DualQuaternionSkinning, LinearBlendSkinning

        return {"lbs": LinearBlendSkinning(self.rest, W), "dqs": DualQuaternionSkinning(self.rest, W)}

    def set_weights(self, W: np.ndarray) -> None:
        """Skin with the weights ``W (n, m)`` from now on, and redraw."""
        skinners = self._make_skinners(W)
        with self._wake:
            self._skinners = skinners
            self._request()

    def set_skinning(self, skinning: str) -> None:
        """Skin with ``"lbs"`` or ``"dqs"`` from now on, and redraw."""
        with self._wake:
            self.skinning = skinning
            self._request()

    def request(self) -> None:
        """Ask for a redraw of the latest pose."""
        with self._wake:
            self._request()

    def _request(self) -> None:
        self._dirty = True
        self._wake.notify_all()

    def wait_idle(self, timeout: float) -> bool:
        """Wait until every redraw asked for so far is drawn; False on timeout."""
        end = time.monotonic() + timeout
        with self._wake:
            while self._dirty or self._busy:
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._wake.wait(left)
        return True

    def close(self, timeout: float = 5.0) -> None:
        """Stop the worker (after the redraw under way)."""
        with self._wake:
            self._closing = True
            self._wake.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout=timeout)

    def _work(self) -> None:
        while True:
            with self._wake:
                while not self._dirty and not self._closing:
                    self._wake.wait()
                if self._closing:
                    return
                self._dirty = False
                self._busy = True
            try:
                self._redraw()
            except Exception as exc:  # keep serving; the page shows the last good pose
                warnings.warn(f"bbw view: could not deform the shape: {exc}")
            finally:
                with self._wake:
                    self._busy = False
                    self._wake.notify_all()

    def _redraw(self) -> None:
        from ..deform import handle_transforms

        with self._wake:
            R, t = self._pose()
            A = handle_transforms(self.rig, rotations=R, translations=t, dim=self.dim)
            U = np.asarray(self._skinners[self.skinning].deform(A), dtype=float)
            self.transforms, self.current = A, U
            self._draw(U, A)
