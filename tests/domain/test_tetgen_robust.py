"""TetGen's volume: crashes become errors, the same shape gives the same volume, parts without a handle."""
import os
import signal
import subprocess
import sys
import tempfile
import warnings

import numpy as np
import pytest

from bbweights.domain import prepare_domain, tetrahedralize_surface
from bbweights.domain import tetgen_call
from bbweights.domain.tetrahedralize import _without_flat
from bbweights.errors import MeshError, RigError
from bbweights.examples import limb_3d
from bbweights.io.mesh import MeshData, read_mesh, write_mesh
from bbweights.pipeline import compute_weights
from bbweights.rig import Rig

from tests.conftest import DATA

BUNNY, BUNNY_RIG = DATA / "big-buck-bunny.obj", DATA / "big-buck-bunny.tgf"


def _bunny():
    if not BUNNY.exists() or not BUNNY_RIG.exists():
        pytest.skip(f"big-buck-bunny.obj/.tgf not found in {DATA}")
    m = read_mesh(BUNNY)
    return m.vertices, m.triangles, Rig.from_file(BUNNY_RIG)


def _two_copies(V, F, shift):
    """Two copies of ``(V, F)``, the second moved along x by ``shift`` times the shape's largest extent."""
    d = float(np.ptp(V, axis=0).max())
    return np.vstack([V, V + [shift * d, 0.0, 0.0]]), np.vstack([F, F + len(V)])


def _quiet(fn, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*args, **kwargs)


def test_a_crash_inside_tetgen_becomes_a_mesh_error(monkeypatch):
    """TetGen runs in a forked child: a segmentation fault there is our error, and this process goes on."""
    def crash(points, faces, switches):
        os.kill(os.getpid(), signal.SIGSEGV)

    monkeypatch.setattr(tetgen_call, "_tetgen", crash)
    ex = limb_3d(12, 12, 3)
    with pytest.raises(MeshError, match=r"TetGen crashed while tetrahedralizing the surface .*SIGSEGV"):
        tetrahedralize_surface(ex.vertices, ex.faces, ex.rig)


def test_tetgen_refusals_keep_their_message():
    # Two nested copies of a box's faces with one face missing: TetGen's own complaint comes through.
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    with pytest.raises(MeshError, match="TetGen failed to tetrahedralize the points"):
        tetgen_call.run_tetgen(V, np.array([[0, 1, 2], [0, 1, 2]]), "pQ", "the points")


def test_tetgen_leaves_no_files_behind(tmp_path, monkeypatch):
    """TetGen writes the facets it skipped into its working directory: the child's own, removed after."""
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    box = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                    [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    c, s = np.cos(0.5), np.sin(0.5)
    turned = (corners - 0.5) @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T * 0.8 + [0.8, 0.6, 0.7]
    work, temp = tmp_path / "work", tmp_path / "temp"
    work.mkdir()
    temp.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.setattr(tempfile, "tempdir", str(temp))
    # Two interpenetrating boxes: TetGen refuses them, and skips facets on the way.
    with pytest.raises(MeshError, match="self-intersections"):
        tetgen_call.run_tetgen(np.vstack([corners, turned]), np.vstack([box, box + 8]), "pQ", "two boxes")
    assert list(work.iterdir()) == [] and list(temp.iterdir()) == []


def test_overlapping_copies_of_the_bunny_never_kill_the_process(tmp_path):
    """Two interpenetrating bunnies crash TetGen itself (exit 139 or 134 in-process); we give an error."""
    V, F, rig = _bunny()
    V2, F2 = _two_copies(V, F, 0.1)
    # TetGen on the raw input, as the old code called it: the child dies, this process does not.
    with pytest.raises(MeshError, match="TetGen"):
        tetgen_call.run_tetgen(V2, F2, "pq2YQ", "the surface")
    # The surface is refused before TetGen sees it.
    with pytest.raises(MeshError, match="pairs of the surface's triangles intersect"):
        tetrahedralize_surface(V2, F2, rig)
    obj = tmp_path / "two.obj"
    write_mesh(obj, V2, F2)
    for command in (["weights", str(obj), "--handles", str(BUNNY_RIG), "--domain", "tetgen",
                     "-o", str(tmp_path / "w.dmat")],
                    ["compare", str(obj), "--handles", str(BUNNY_RIG), "--domain", "tetgen", "--methods", "bbw",
                     "--json", str(tmp_path / "c.json")]):
        r = subprocess.run([sys.executable, "-c", "from bbweights.cli import run; run()", *command, "--quiet"],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("bbw: error:") and "intersect" in lines[0], r.stderr
    assert not (tmp_path / "w.dmat").exists() and not (tmp_path / "c.json").exists()


def _same_volume(a, b, scale=1.0, shift=0.0):
    np.testing.assert_array_equal(a.tetrahedra, b.tetrahedra)
    np.testing.assert_array_equal(a.embedded, b.embedded)
    np.testing.assert_allclose(b.vertices, a.vertices * scale + shift, rtol=0, atol=1e-12 * abs(scale))


def test_the_same_bunny_gets_the_same_volume():
    """Scaled by 1e12 or 1e-12, moved, faces reversed or reordered, 1e-13 of noise: the same tetrahedra."""
    V, F, rig = _bunny()
    base = _quiet(tetrahedralize_surface, V, F, rig)
    for s in (1e12, 1e-12):
        scaled = _quiet(tetrahedralize_surface, V * s, F, Rig(joints=rig.joints * s, bones=rig.bones))
        _same_volume(base, scaled, scale=s)
    t = np.array([3.0, -7.0, 11.0])
    _same_volume(base, _quiet(tetrahedralize_surface, V + t, F, Rig(joints=rig.joints + t, bones=rig.bones)),
                 shift=t)
    _same_volume(base, _quiet(tetrahedralize_surface, V, F[:, ::-1], rig))
    perm = np.random.default_rng(1).permutation(len(F))
    _same_volume(base, _quiet(tetrahedralize_surface, V, np.roll(F[perm], 1, axis=1), rig))
    noisy = V * (1 + 1e-13 * np.random.default_rng(2).standard_normal(V.shape))
    m = _quiet(tetrahedralize_surface, noisy, F, rig)
    np.testing.assert_array_equal(m.tetrahedra, base.tetrahedra)


def test_the_same_bunny_gets_the_same_weights():
    """Weights, not only volumes: reversed faces equal to 1e-9, 1e-13 of noise moves none by 1e-3."""
    V, F, rig = _bunny()
    def weights(V, F):
        return _quiet(compute_weights, MeshData(vertices=V, triangles=F), rig).weights[:len(V)]

    W = weights(V, F)
    assert np.abs(weights(V, F[:, ::-1]) - W).max() <= 1e-9
    noisy = V * (1 + 1e-13 * np.random.default_rng(3).standard_normal(V.shape))
    assert np.abs(weights(noisy, F) - W).max() <= 1e-3


def test_a_part_without_a_handle():
    """Two separate limbs, the rig in one: TetGen's volume is refused like a 2-D mesh's; auto carves."""
    ex = limb_3d(12, 12, 3)
    V, F = _two_copies(ex.vertices, ex.faces, 3.0)
    with pytest.raises(RigError, match=r"the volume has 2 separate parts and one of them holds no handle"):
        _quiet(prepare_domain, MeshData(vertices=V, triangles=F), ex.rig, domain="tetgen")
    d = _quiet(prepare_domain, MeshData(vertices=V, triangles=F), ex.rig)
    assert d.source == "carved" and "separate parts" in d.report["tetgen_refused"]
    r = _quiet(compute_weights, d)
    W = r.domain.on_input(r.weights) if r.weights.shape[0] != len(V) else r.weights
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-9)
    assert W.min() >= -1e-12


def test_flat_tetrahedra_are_left_out():
    T = np.array([[0, 1, 2, 3], [1, 2, 3, 4], [0, 1, 2, 4]])
    np.testing.assert_array_equal(_without_flat(T, np.array([False, True, False]), 5, "pq"), T[[0, 2]])
    with pytest.raises(MeshError, match="TetGen made 1 flat tetrahedra"):
        _without_flat(T[:2], np.array([False, True]), 5, "pq")


def test_a_volume_bound_too_fine_for_this_machine_is_refused_before_tetgen(monkeypatch):
    from bbweights import resources
    from bbweights.errors import ResourceError

    ex = limb_3d(12, 12, 3)
    with pytest.raises(ResourceError, match=r"TetGen's volume of about [\d,]+ tetrahedra .* needs about"):
        tetrahedralize_surface(ex.vertices, ex.faces, ex.rig, switches="pq2a1e-15Y")
    # The estimate is close to what TetGen makes: refused just below it, accepted above.
    m = tetrahedralize_surface(ex.vertices, ex.faces, ex.rig, switches="pq2a1e-4Y")
    need = len(m.tetrahedra) * 200
    monkeypatch.setattr(resources, "available_memory", lambda: need // 4)
    with pytest.raises(ResourceError):
        tetrahedralize_surface(ex.vertices, ex.faces, ex.rig, switches="pq2a1e-4Y")
    monkeypatch.setattr(resources, "available_memory", lambda: need * 4)
    tetrahedralize_surface(ex.vertices, ex.faces, ex.rig, switches="pq2a1e-4Y")


@pytest.mark.parametrize("scale", [1e-3, 1e4])
def test_the_volume_bound_is_in_the_inputs_units(scale):
    """The same bound relative to the size gives the same tetrahedra at any scale, as switches or max_volume."""
    ex = limb_3d(12, 12, 3)
    base = tetrahedralize_surface(ex.vertices, ex.faces, switches="pq2a0.0002Y")
    assert len(base.tetrahedra) > 1.5 * len(tetrahedralize_surface(ex.vertices, ex.faces).tetrahedra)
    V = ex.vertices * scale
    bound = 2e-4 * scale ** 3
    for m in (tetrahedralize_surface(V, ex.faces, switches=f"pq2a{bound!r}Y"),
              tetrahedralize_surface(V, ex.faces, max_volume=bound)):
        _same_volume(base, m, scale=scale)
