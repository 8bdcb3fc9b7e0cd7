"""Tests of the interactive viewer (bbweights.viz.viewer): in Python, and end to end in headless Chromium.

The browser test serves the viewer in this process, opens the page with
playwright-core (tests/viz/drag_gizmo.mjs) in Debian's chromium, finds a
gizmo on a screenshot near where the client's reported camera projects it,
drags it with the real mouse, and checks the vertices the server then holds
against the closed form of linear blend skinning for the pose the gizmos
reached (a translation of a point handle, a rotation of a leaf bone about its
tail). The tools come from .ci/install-browser.sh; without them the browser
test is skipped (and fails when CI is set).
"""
from __future__ import annotations

import json
import os
import queue
import shutil
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from bbweights.domain import triangulate_outline
from bbweights.examples import character_2d
from bbweights.io import MeshData
from bbweights.pipeline import compute_weights

ROOT = Path(__file__).resolve().parents[2]
PLAYWRIGHT_CORE = ROOT / ".tools" / "node" / "node_modules" / "playwright-core"
CHROMIUM = Path(os.environ.get("CHROMIUM", "/usr/bin/chromium"))
DRIVER = Path(__file__).with_name("drag_gizmo.mjs")
INSTALL = "run .ci/install-browser.sh"
POINT_HEAD = 0      # weight column of the character's point handle (joint 11, on top of the head)
BONE_SHIN = 1 + 7   # weight column of the left shin (bone 7, joints 7 -> 8, a leaf)


def _need(ok: bool, reason: str) -> None:
    """Skip without a tool, except under CI, where a missing tool is a failure."""
    if not ok:
        if os.environ.get("CI"):
            pytest.fail(f"{reason} (CI is set; {INSTALL})")
        pytest.skip(f"{reason}; {INSTALL}")


@pytest.fixture(scope="module")
def viser():
    try:
        import viser
    except ImportError:
        _need(False, "viser is not installed (pip install 'bbweights[view]')")
    return viser


@pytest.fixture(scope="module")
def character():
    """(mesh, rig, bbw weights) of the built-in 2-D character."""
    ex = character_2d()
    V, F = triangulate_outline(ex.outline, rig=ex.rig)
    mesh = MeshData(vertices=V, triangles=F)
    return mesh, ex.rig, compute_weights(mesh, ex.rig, method="bbw").weights


@pytest.fixture
def viewer(viser, character):
    from bbweights.viz.viewer import Viewer

    mesh, rig, W = character
    v = Viewer(mesh, rig, W, port=0, handle=3)
    yield v
    v.close()


# ------------------------------------------------------------------ oracles

def _rotation_about(c: np.ndarray, theta: float) -> np.ndarray:
    """(2, 3) affine map of a rotation by ``theta`` about the point ``c``."""
    R = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    return np.column_stack([R, c - R @ c])


def _lbs_closed_form(V: np.ndarray, W: np.ndarray, moved: dict) -> np.ndarray:
    """v + sum_j w_j (A_j v - v) over the handles ``moved`` {column: (2, 3) affine}; the rest stay."""
    out = V.copy()
    for j, A in moved.items():
        out += W[:, [j]] * (V @ A[:, :2].T + A[:, 2] - V)
    return out


def _angle_z(wxyz) -> float:
    """Angle of a rotation about z given as a quaternion w x y z."""
    w, x, y, z = wxyz
    assert abs(x) < 1e-6 and abs(y) < 1e-6, f"not a rotation about z: {wxyz}"
    return 2.0 * np.arctan2(z, w)


def _wrap(a: float) -> float:
    return (a + np.pi) % (2 * np.pi) - np.pi


# ------------------------------------------------------------------ without a browser

def test_weight_switch_recolours_by_the_chosen_column(viewer, character):
    from matplotlib import colormaps

    _, _, W = character
    F = viewer.faces
    for j in (POINT_HEAD, BONE_SHIN):
        viewer.select_handle(j)
        assert viewer.handle == j and viewer.panel.weight.value == viewer.rig.handle_names()[j]
        mean = W[F, j].mean(axis=1)
        # The continuous colormap at each face's mean weight, against the band colour shown: within
        # the colour change across one band of 1/32.
        want = colormaps["viridis"](mean)[:, :3] * 255
        got = viewer.face_colors.astype(float)
        step = np.abs(np.diff(colormaps["viridis"](np.linspace(0, 1, 257))[:, :3] * 255, axis=0)).max()
        assert np.abs(got - want).max() <= 256 / 32 * step / 2 + 1
        # Faces away from the handle are drawn dark, faces on it bright.
        assert got[mean < 1e-3].sum(axis=1).max() < got[mean > 0.99].sum(axis=1).min()


def test_skinning_switch_changes_the_served_vertices(viewer, character):
    """A leaf bone turned: LBS is the closed form; DQS keeps every vertex at its distance from the joint."""
    mesh, rig, W = character
    V = viewer.rest_vertices
    theta = np.deg2rad(70.0)
    c = rig.joints[7]
    R = np.broadcast_to(np.eye(2), (len(rig.bones), 2, 2)).copy()
    R[7] = _rotation_about(c, theta)[:, :2]
    viewer.set_pose(rotations=R)
    assert viewer.wait_idle()
    lbs = viewer.current_vertices
    np.testing.assert_allclose(lbs, _lbs_closed_form(V, W, {BONE_SHIN: _rotation_about(c, theta)}), atol=1e-9)

    viewer.set_skinning("dqs")
    assert viewer.wait_idle() and viewer.skinning == "dqs"
    dqs = viewer.current_vertices
    w = W[:, BONE_SHIN]
    # Blending the identity with a turn about c by theta turns each vertex about c by
    # phi = 2 atan(w sin(theta/2) / (1 - w + w cos(theta/2))): rigid, unlike LBS, which shrinks.
    phi = 2 * np.arctan2(w * np.sin(theta / 2), 1 - w + w * np.cos(theta / 2))
    X = V - c
    want = c + np.column_stack([np.cos(phi) * X[:, 0] - np.sin(phi) * X[:, 1],
                                np.sin(phi) * X[:, 0] + np.cos(phi) * X[:, 1]])
    np.testing.assert_allclose(dqs, want, atol=1e-9)
    mixed = (w > 0.3) & (w < 0.7) & (np.linalg.norm(X, axis=1) > 0.05)
    assert mixed.sum() > 5
    r_lbs = np.linalg.norm(lbs[mixed] - c, axis=1)
    assert np.all(r_lbs < np.linalg.norm(X[mixed], axis=1) - 1e-6)   # the LBS shrink DQS avoids

    viewer.reset_pose()
    assert viewer.wait_idle()
    np.testing.assert_allclose(viewer.current_vertices, V, atol=1e-12)


def test_method_switch_recomputes_the_weights(viewer, character):
    from bbweights.viz.viewer import GIVEN

    mesh, rig, W = character
    assert viewer.method == GIVEN
    viewer.select_handle(BONE_SHIN)
    before = viewer.face_colors
    viewer.set_method("harmonic")
    assert viewer.method == "harmonic"
    want = compute_weights(mesh, rig, method="harmonic").weights
    np.testing.assert_allclose(viewer.weights, want, atol=1e-12)
    assert not np.array_equal(viewer.face_colors, before)
    viewer.set_method(GIVEN)  # known: switched back without computing
    np.testing.assert_array_equal(viewer.weights, W)
    np.testing.assert_array_equal(viewer.face_colors, before)


def test_bad_inputs_are_refused_before_serving(viser, character):
    from bbweights.errors import InputError, RigError
    from bbweights.rig import Rig
    from bbweights.viz.viewer import Viewer

    mesh, rig, W = character
    with pytest.raises(InputError, match="one row per mesh vertex"):
        Viewer(mesh, rig, W[:, :3], port=0)
    with pytest.raises(InputError, match="NaN"):
        Viewer(mesh, rig, np.full_like(W, np.nan), port=0)
    with pytest.raises(InputError, match="cannot serve on host"):
        Viewer(mesh, rig, W, host="256.1.1.1", port=0)
    with pytest.raises(RigError, match="cycle"):
        Viewer(mesh, Rig(joints=[[0, 0], [1, 0], [1, 1]], bones=[[0, 1], [1, 2], [2, 0]]), port=0,
               weights=np.full((len(mesh.vertices), 3), 1 / 3))


def test_grabbing_a_gizmo_shows_its_weight_and_the_panel_sets_opacity(viewer):
    from types import SimpleNamespace

    grab = SimpleNamespace(phase="start", target=viewer.gizmos[BONE_SHIN])
    viewer._on_gizmo(grab)
    assert viewer.handle == BONE_SHIN and viewer.panel.weight.value == viewer.rig.handle_names()[BONE_SHIN]
    viewer.panel.follow.value = False
    viewer._on_gizmo(SimpleNamespace(phase="start", target=viewer.gizmos[POINT_HEAD]))
    assert viewer.handle == BONE_SHIN
    assert viewer.wait_idle()
    viewer.panel.opacity.value = 0.5
    assert viewer.scene.opacity == 0.5


def test_method_switch_never_forks_the_served_process(viewer, character, monkeypatch):
    """Weights computed while the page is served come from a spawned process: this one never forks."""
    mesh, rig, W = character
    forks = []

    def no_fork():
        forks.append(threading.current_thread().name)
        raise RuntimeError("the served process forked")

    monkeypatch.setattr(os, "fork", no_fork)
    monkeypatch.setattr(os, "cpu_count", lambda: 4)  # column workers here, however many cores there are
    viewer.set_method("bbw")
    assert forks == []
    assert viewer.method == "bbw"
    np.testing.assert_allclose(viewer.weights, W, atol=1e-10)  # the fixture's weights are bbw's


def test_close_while_computing_stops_the_computation(viewer):
    viewer.set_method("monotonic", wait=False)
    job = viewer._weights._job
    assert job is not None and viewer._weights.busy
    t = time.monotonic()
    viewer.close()
    assert time.monotonic() - t < 15 and not viewer._weights.busy
    assert job.cancelled and (job._process is None or job._process.exitcode is not None)


def test_the_method_list_holds_only_methods_for_the_rig(viewer, character):
    from bbweights.errors import InputError, RigError
    from bbweights.viz.viewer import GIVEN
    from bbweights.viz.viewer_weights import applicable_methods

    _, rig, _ = character   # bones and a point handle: no cage
    assert viewer.methods == (GIVEN, *applicable_methods(rig))
    assert tuple(viewer.panel.method.options) == viewer.methods
    assert "mvc" not in viewer.methods and "bbw" in viewer.methods
    with pytest.raises(RigError, match="method 'mvc' supports cages handles only"):
        viewer.set_method("mvc")
    with pytest.raises(InputError, match="must be one of"):
        viewer.set_method("nosuch")
    assert viewer.method == GIVEN


def test_a_flattened_rig_keeps_its_cage_faces_and_names(viser):
    """A 3-D rig (as a .tgf gives) on a 2-D shape is rebuilt in 2-D with everything else it has."""
    from bbweights.errors import RigError
    from bbweights.rig import Rig
    from bbweights.viz.viewer import Viewer

    joints = np.array([[-0.5, -0.5, 0.0], [0.5, -0.5, 0.0], [0.0, 0.5, 0.0], [0.6, 0.6, 0.0], [0.8, 0.8, 0.0],
                       [0.6, 0.9, 0.0]])
    rig3 = Rig(joints=joints, bones=[[3, 4], [3, 5]], cage_faces=[[0, 1, 2]],
               joint_names=["a", "b", "c", "hip", "l", "r"])
    outline = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    V, F = triangulate_outline(outline, max_area=0.1)
    mesh = MeshData(vertices=V, triangles=F)
    W = np.full((len(V), rig3.n_handles), 1.0 / rig3.n_handles)
    with Viewer(mesh, rig3, W, port=0) as v:
        assert v.rig.dim == 2
        np.testing.assert_array_equal(v.rig.joints, joints[:, :2])
        np.testing.assert_array_equal(v.rig.cage_faces, [[0, 1, 2]])
        assert v.rig.joint_names == rig3.joint_names
        assert v.panel.handle_names == rig3.handle_names()
    # Grouped bones are kept too, and refused: a pose has one transform per bone.
    grouped = Rig(joints=joints, bones=[[3, 4], [3, 5]], bone_groups=[0, 0])
    with pytest.raises(RigError, match="groups bones"):
        Viewer(mesh, grouped, W[:, :4], port=0)


def test_bone_gizmos_nest_under_their_parents_whatever_the_bone_order(viser):
    """Bones listed children first: each gizmo's scene node still lies under its parent bone's."""
    from bbweights.rig import Rig
    from bbweights.viz.viewer import Viewer

    rig = Rig(joints=[[0.0, 0.0], [0.3, 0.0], [0.6, 0.0], [0.9, 0.0], [0.3, 0.4]],
              bones=[[2, 3], [1, 2], [0, 1], [1, 4]])
    outline = np.array([[-0.2, -0.2], [1.1, -0.2], [1.1, 0.6], [-0.2, 0.6]])
    V, F = triangulate_outline(outline, rig=rig, max_area=0.05)
    W = np.full((len(V), rig.n_handles), 1.0 / rig.n_handles)
    with Viewer(MeshData(vertices=V, triangles=F), rig, W, port=0) as v:
        names = [g.name for g in v.gizmos]
        assert names == ["/rig/bone2/bone1/bone0", "/rig/bone2/bone1", "/rig/bone2", "/rig/bone2/bone3"]
        v.set_pose(rotations=[0.0, 0.0, np.pi / 2, 0.0])  # the root turns: every bone follows
        assert v.wait_idle()
        np.testing.assert_allclose(v.transforms[:, :, :2], np.tile([[0.0, -1.0], [1.0, 0.0]], (4, 1, 1)),
                                   atol=1e-12)


# ------------------------------------------------------------------ in the browser

class _Page:
    """The node driver: one JSON command per line in, one JSON answer per line out."""

    def __init__(self, url: str, width: int, height: int):
        self.proc = subprocess.Popen(
            ["node", str(DRIVER), str(PLAYWRIGHT_CORE), url, str(width), str(height)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self._lines: queue.Queue = queue.Queue()
        threading.Thread(target=lambda: [self._lines.put(x) for x in self.proc.stdout], daemon=True).start()
        self.ready = self._answer(60)

    def _answer(self, timeout: float) -> dict:
        try:
            return json.loads(self._lines.get(timeout=timeout))
        except queue.Empty:
            self.close()
            raise AssertionError(f"the browser driver did not answer in {timeout} s: {self.proc.stderr.read()}")

    def send(self, timeout: float = 30, **command) -> dict:
        if self.proc.poll() is not None:
            raise AssertionError(f"the browser driver exited: {self.proc.stderr.read()}")
        self.proc.stdin.write(json.dumps(command) + "\n")
        self.proc.stdin.flush()
        return self._answer(timeout)

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.stdin.write('{"quit": true}\n')
                self.proc.stdin.flush()
                self.proc.wait(timeout=15)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait()


def _camera(viewer, timeout: float = 30.0):
    """The connected page's camera, once it has reported its size."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        clients = list(viewer.server.get_clients().values())
        if clients and clients[0].camera.image_width > 0:
            return clients[0].camera
        time.sleep(0.1)
    raise AssertionError("the page did not connect and report its camera")


def _project(viser, camera, X, canvas) -> np.ndarray:
    """(k, 2) page pixels of world points ``X (k, 3)`` (viser cameras: x right, y down, z forward)."""
    R = viser.transforms.SO3(np.asarray(camera.wxyz)).as_matrix()
    P = (np.atleast_2d(X) - camera.position) @ R
    f = 0.5 * camera.image_height / np.tan(0.5 * camera.fov)
    u = 0.5 * camera.image_width + f * P[:, 0] / P[:, 2]
    v = 0.5 * camera.image_height + f * P[:, 1] / P[:, 2]
    return np.column_stack([u + canvas[0], v + canvas[1]])


def _find_on_ray(image: np.ndarray, start, direction, length: float, is_colour) -> np.ndarray | None:
    """The middle of the pixels of a colour along a ray on a screenshot (None if none)."""
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    s = np.arange(0.0, length, 0.5)
    pts = np.asarray(start, float) + s[:, None] * d
    ij = np.round(pts).astype(int)
    h, w = image.shape[:2]
    ok = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
    hit = np.zeros(len(s), bool)
    hit[ok] = is_colour(image[ij[ok, 1], ij[ok, 0], :3])
    if not hit.any():
        return None
    return pts[np.flatnonzero(hit)[len(np.flatnonzero(hit)) // 2]]


def _red(px):    # the gizmo's x arrow (#ff2060)
    return (px[:, 0] > 0.75) & (px[:, 1] < 0.45) & (px[:, 2] < 0.6) & (px[:, 2] > 0.15)


def _blue(px):   # the gizmo's ring about z (#2080ff)
    return (px[:, 2] > 0.75) & (px[:, 0] < 0.4) & (px[:, 1] > 0.3) & (px[:, 1] < 0.7)


def _wait_moved(gizmo, rest_position, rest_wxyz, timeout: float = 15.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if (np.abs(np.asarray(gizmo.position) - rest_position).max() > 1e-6
                or np.abs(np.asarray(gizmo.wxyz) - rest_wxyz).max() > 1e-6):
            return
        time.sleep(0.05)
    raise AssertionError("the gizmo did not move on the server after the mouse drag")


def _settle(viewer, gizmo, drawn_is_current, timeout: float = 15.0) -> None:
    """Wait until the drag's last events are in: the pose drawn is the gizmo's, and stays so a moment."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        assert viewer.wait_idle()
        before = (tuple(gizmo.position), tuple(gizmo.wxyz))
        if drawn_is_current():
            time.sleep(0.25)
            assert viewer.wait_idle()
            if (tuple(gizmo.position), tuple(gizmo.wxyz)) == before and drawn_is_current():
                return
        time.sleep(0.05)
    raise AssertionError("the drawn pose did not settle on the gizmo's")


def _wait_for(condition, what: str, timeout: float = 15.0) -> None:
    end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > end:
            raise AssertionError(f"{what} on the page did not reach the server")
        time.sleep(0.05)


@pytest.mark.slow
def test_mouse_on_gizmos_and_panel_changes_the_served_shape(viser, viewer, character, tmp_path):
    from matplotlib.image import imread

    _need(shutil.which("node") is not None, "node is not installed")
    _need(CHROMIUM.is_file(), f"{CHROMIUM} is not installed")
    _need((PLAYWRIGHT_CORE / "package.json").is_file(), f"playwright-core is not installed in {PLAYWRIGHT_CORE}")
    mesh, rig, W = character
    V = viewer.rest_vertices
    page = _Page(viewer.url, 960, 720)
    try:
        canvas = page.ready["canvas"]
        shot = tmp_path / "page.png"

        # 1. The point handle on the head: grab its x arrow, drag it right.
        g = viewer.gizmos[POINT_HEAD]
        rest_p, rest_q = np.array(g.position), np.array(g.wxyz)
        c = np.append(rig.joints[11], 0.0)
        image, grab = None, None
        for _ in range(40):  # until the page has drawn the gizmo
            camera = _camera(viewer)
            centre, tip = _project(viser, camera, np.array([c, c + [g.scale, 0, 0]]), canvas)
            page.send(screenshot=str(shot))
            image = imread(shot)
            grab = _find_on_ray(image, centre, tip - centre, 1.2 * np.linalg.norm(tip - centre), _red)
            if grab is not None:
                break
            time.sleep(0.25)
        assert grab is not None, f"no x arrow drawn right of {centre} on the page (see {shot})"
        px_per_unit = np.linalg.norm(tip - centre) / g.scale
        drag = 90.0
        page.send(drag=[*grab, grab[0] + drag, grab[1]], steps=6)
        _wait_moved(g, rest_p, rest_q)
        _settle(viewer, g, lambda: np.allclose(viewer.transforms[POINT_HEAD, :, 2],
                                               (np.asarray(g.position) - rest_p)[:2], atol=1e-12))
        t = np.asarray(g.position) - rest_p
        assert t[0] == pytest.approx(drag / px_per_unit, rel=0.15), (t, drag / px_per_unit)
        assert abs(t[1]) < 1e-9 and abs(t[2]) < 1e-9   # the x arrow moves along x only
        assert viewer.handle == POINT_HEAD              # the dragged handle's weight is shown
        U = viewer.current_vertices
        move = np.zeros((2, 3))
        move[:, :2], move[:, 2] = np.eye(2), t[:2]
        np.testing.assert_allclose(U, _lbs_closed_form(V, W, {POINT_HEAD: move}), atol=1e-9)
        w = W[:, POINT_HEAD]
        assert np.all(U[w > 0.9, 0] - V[w > 0.9, 0] > 0.9 * t[0])       # the head went right
        np.testing.assert_allclose(U[w == 0], V[w == 0], atol=1e-12)      # the rest stayed

        # 2. The left shin: grab its ring at the knee half-way round, drag it counter-clockwise.
        g = viewer.gizmos[BONE_SHIN]
        rest_q = np.array(g.wxyz)
        knee = np.append(rig.joints[7], 0.0)
        along = np.append(rig.joints[8] - rig.joints[7], 0.0)
        along /= np.linalg.norm(along)
        normal = np.array([-along[1], along[0], 0.0])
        half = (along + normal) / np.sqrt(2)   # the ring runs from the bone to its left normal
        camera = _camera(viewer)
        centre, out = _project(viser, camera, np.array([knee, knee + 1.5 * g.scale * half]), canvas)
        page.send(screenshot=str(shot))
        grab = _find_on_ray(imread(shot), centre, out - centre, np.linalg.norm(out - centre), _blue)
        assert grab is not None, f"no ring drawn around the knee at {centre} (see {shot})"
        r = grab - centre
        tangent = np.array([r[1], -r[0]]) / np.linalg.norm(r)   # counter-clockwise on a y-down page
        end = grab + 0.8 * np.linalg.norm(r) * tangent
        page.send(drag=[*grab, *end], steps=6)
        _wait_moved(g, np.array(g.position), rest_q)

        def drawn() -> float:
            A = viewer.transforms[BONE_SHIN]
            return float(np.arctan2(A[1, 0], A[0, 0]))

        _settle(viewer, g, lambda: abs(_wrap(drawn() - (_angle_z(g.wxyz) - _angle_z(rest_q)))) < 1e-9)
        theta = _wrap(_angle_z(g.wxyz) - _angle_z(rest_q))
        assert np.deg2rad(10) < theta < np.deg2rad(120), np.rad2deg(theta)
        assert viewer.handle == BONE_SHIN
        U = viewer.current_vertices
        want = _lbs_closed_form(V, W, {POINT_HEAD: move, BONE_SHIN: _rotation_about(rig.joints[7], theta)})
        np.testing.assert_allclose(U, want, atol=1e-9)
        foot = W[:, BONE_SHIN] > 0.9
        assert foot.sum() > 5
        # Counter-clockwise about the knee: the foot swings toward +x.
        assert np.all(U[foot, 0] > V[foot, 0])

        # 3. The panel, with the mouse: dual quaternion skinning of the same pose, then another weight.
        from bbweights.deform import dual_quaternion_skinning, identity_transforms
        from bbweights.viz.viewer import SKINNING

        page.send(choose=["Skinning", SKINNING["dqs"]])
        _wait_for(lambda: viewer.skinning == "dqs", "the skinning list")
        assert viewer.wait_idle()
        A = identity_transforms(W.shape[1], 2)
        A[POINT_HEAD], A[BONE_SHIN] = move, _rotation_about(rig.joints[7], theta)
        np.testing.assert_allclose(viewer.current_vertices, dual_quaternion_skinning(V, W, A), atol=1e-9)
        assert np.abs(viewer.current_vertices - U).max() > 1e-3   # DQS differs from LBS at the knee
        name = rig.handle_names()[1]
        page.send(choose=["Weight", name])
        _wait_for(lambda: viewer.handle == 1, "the weight list")
        assert viewer.panel.weight.value == name

        page.send(screenshot=str(shot))
        keep = os.environ.get("BBW_VIEWER_SCREENSHOT")
        if keep:
            shutil.copy(shot, keep)
    finally:
        page.close()


def test_without_viser_the_error_says_how_to_install_it(character, monkeypatch):
    import sys

    from bbweights.errors import MissingDependencyError
    from bbweights.viz.viewer import Viewer

    mesh, rig, W = character
    monkeypatch.setitem(sys.modules, "viser", None)  # makes `import viser` fail
    with pytest.raises(MissingDependencyError, match=r"pip install 'bbweights\[view\]'"):
        Viewer(mesh, rig, W, port=0)
