"""Tests of the weight figures (per handle, and the methods side by side) and of boundary_faces."""
from __future__ import annotations

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.image import imread  # noqa: E402

from bbweights.errors import FormatError, InputError, MeshError, RigError  # noqa: E402
from bbweights.examples import character_2d, limb_3d  # noqa: E402
from bbweights.rig import Rig  # noqa: E402
from bbweights.viz import boundary_faces, plot_weights_2d, plot_weights_3d  # noqa: E402
from bbweights.viz.comparison import OVER_COLOUR, UNDER_COLOUR, plot_comparison  # noqa: E402

RED = np.array([1.0, 0x3B / 255, 0x30 / 255])   # the highlight colour


def _segment_distances(X: np.ndarray, rig: Rig) -> np.ndarray:
    """(n, m) distances from points to each handle, in weight-column order."""
    C = rig.joints
    cols = [np.linalg.norm(X - C[p], axis=1) for p in rig.point_handles]
    for a, b in rig.bones:
        ab = C[b] - C[a]
        t = np.clip((X - C[a]) @ ab / (ab @ ab), 0, 1)
        cols.append(np.linalg.norm(X - (C[a] + t[:, None] * ab), axis=1))
    return np.column_stack(cols)


def _synthetic_weights(X: np.ndarray, rig: Rig) -> np.ndarray:
    """Smooth weights in [0, 1] that sum to one: normalised inverse fourth powers of distances."""
    inv = 1.0 / np.maximum(_segment_distances(X, rig), 1e-9) ** 4
    return inv / inv.sum(axis=1, keepdims=True)


@pytest.fixture(scope="module")
def character_mesh():
    triangle = pytest.importorskip("triangle")
    ex = character_2d()
    t = triangle.triangulate({"vertices": ex.outline, "segments": ex.outline_edges}, "pq30a0.004")
    V, F = t["vertices"], t["triangles"]
    return V, F, _synthetic_weights(V, ex.rig), ex.rig


@pytest.fixture(scope="module")
def limb():
    ex = limb_3d()
    return ex.vertices, ex.faces, _synthetic_weights(ex.vertices, ex.rig), ex.rig


def _read_png(path):
    assert path.exists() and path.stat().st_size > 5000
    img = imread(str(path))
    assert img.ndim == 3 and img.shape[2] in (3, 4)
    return img


def _n_colours(img) -> int:
    return len(np.unique((img[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0))


def _has_colour(img, rgb, tol=0.04) -> bool:
    return bool((np.abs(img[..., :3] - rgb).max(axis=2) < tol).sum() > 20)


# ---------------------------------------------------------------- 2-D

def test_plot_2d_writes_a_png_of_all_handles(character_mesh, tmp_path):
    V, F, W, rig = character_mesh
    path = tmp_path / "w.png"
    fig = plot_weights_2d(V, F, W, rig=rig, path=path, title="character")
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 11 + 1              # 4 x 3 grid (the empty slot removed) and the colour bar
    titles = [ax.get_title() for ax in fig.axes[:11]]
    assert titles == rig.handle_names()
    img = _read_png(path)
    h, w = img.shape[:2]
    assert 800 <= w <= 2500 and 600 <= h <= 2500
    assert _n_colours(img) > 200, "a picture, not a blank"
    assert _has_colour(img, RED), "the current handle is highlighted"
    assert fig._suptitle.get_text() == "character"


def test_plot_2d_does_not_mutate_inputs(character_mesh, tmp_path):
    V, F, W, rig = character_mesh
    copies = [a.copy() for a in (V, F, W, rig.joints, rig.bones)]
    frozen = [a.copy() for a in (V, F, W)]
    for a in frozen:
        a.flags.writeable = False           # any write raises
    plot_weights_2d(*frozen, rig=rig, handles=[0, 3], path=tmp_path / "a.png")
    for a, b in zip((V, F, W, rig.joints, rig.bones), copies):
        np.testing.assert_array_equal(a, b)


def test_plot_2d_handles_ncols_and_defaults(character_mesh, tmp_path):
    V, F, W, rig = character_mesh
    fig = plot_weights_2d(V, F, W, rig=rig, handles=[2, 0], ncols=2)
    assert [ax.get_title() for ax in fig.axes[:2]] == [rig.handle_names()[2], rig.handle_names()[0]]
    assert len(fig.axes) == 3
    # Without a rig, more than 12 columns: the first 12 are shown, named by column as handle names are.
    W15 = np.tile(W, (1, 2))[:, :15]
    fig = plot_weights_2d(V, F, W15)
    assert len(fig.axes) == 13 and fig.axes[11].get_title() == "handle 11"
    # 1-D weights and (n, 3) vertices with z = 0 (as OBJ files store 2-D meshes).
    fig = plot_weights_2d(np.column_stack([V, np.zeros(len(V))]), F, W[:, 1], path=tmp_path / "one.png")
    assert len(fig.axes) == 2
    img = _read_png(tmp_path / "one.png")
    assert _n_colours(img) > 100 and not _has_colour(img, RED)


def test_plot_2d_point_handles_and_cages(tmp_path):
    # A square with four corner point handles joined by cage edges; weights bilinear.
    triangle = pytest.importorskip("triangle")
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]])
    t = triangle.triangulate({"vertices": sq}, "qa0.002")
    V, F = t["vertices"], t["triangles"]
    x, y = V.T
    W = np.column_stack([(1 - x) * (1 - y), x * (1 - y), x * y, (1 - x) * y])
    rig = Rig(joints=0.1 + 0.8 * sq, cage_edges=[[0, 1], [1, 2], [2, 3], [3, 0]])
    plot_weights_2d(V, F, W, rig=rig, path=tmp_path / "cage.png")
    img = _read_png(tmp_path / "cage.png")
    assert _has_colour(img, RED)


def test_plot_2d_validation(character_mesh, tmp_path):
    V, F, W, rig = character_mesh
    with pytest.raises(InputError, match="W must have shape"):
        plot_weights_2d(V, F, W[:-1])
    with pytest.raises(InputError, match="NaN"):
        plot_weights_2d(V, F, np.where(W > 0.5, np.nan, W))
    with pytest.raises(RigError, match="11 handles but W has 3 columns"):
        plot_weights_2d(V, F, W[:, :3], rig=rig)
    with pytest.raises(InputError, match="handles must be column indices in 0..10"):
        plot_weights_2d(V, F, W, handles=[11])
    with pytest.raises(InputError, match="handles must be a non-empty"):
        plot_weights_2d(V, F, W, handles=[])
    with pytest.raises(InputError, match="ncols"):
        plot_weights_2d(V, F, W, ncols=0)
    with pytest.raises(MeshError, match="F refer to vertex"):
        plot_weights_2d(V, F + len(V), W)
    with pytest.raises(MeshError, match="F must have shape"):
        plot_weights_2d(V, F[:, :2], W)
    with pytest.raises(MeshError, match="z coordinates are not constant"):
        plot_weights_2d(np.column_stack([V, V[:, 0]]), F, W)
    with pytest.raises(MeshError, match="NaN or infinite"):
        plot_weights_2d(np.where(V > 0.5, np.inf, V), F, W)
    with pytest.raises(RigError, match="rig must be"):
        plot_weights_2d(V, F, W, rig="skeleton")
    with pytest.raises(FormatError, match="cannot write"):
        plot_weights_2d(V, F, W, handles=[0], path=tmp_path / "missing" / "dir" / "w.png")


# ---------------------------------------------------------------- 3-D

def test_plot_3d_writes_a_png(limb, tmp_path):
    V, F, W, rig = limb
    path = tmp_path / "w3.png"
    copies = [a.copy() for a in (V, F, W)]
    fig = plot_weights_3d(V, F, W, rig=rig, path=path, title="limb")
    for a, b in zip((V, F, W), copies):
        np.testing.assert_array_equal(a, b)
    assert isinstance(fig, Figure)
    assert [ax.get_title() for ax in fig.axes[:3]] == rig.handle_names()
    img = _read_png(path)
    h, w = img.shape[:2]
    assert 400 <= w <= 2500 and 250 <= h <= 2500
    assert _n_colours(img) > 200
    assert _has_colour(img, RED)


def test_plot_3d_shading_and_views(limb, tmp_path):
    V, F, W, rig = limb
    # A constant weight: the colour varies only through the shading, so many shades must appear.
    plot_weights_3d(V, F, np.ones((len(V), 1)), path=tmp_path / "flat.png", view=(10, -90))
    img = _read_png(tmp_path / "flat.png")
    assert _n_colours(img) > 50
    # Seen along the limb's plane normal (+y) and from above, the picture's aspect differs.
    a = plot_weights_3d(V, F, W, handles=[0], view=(0, -90)).axes[0]
    b = plot_weights_3d(V, F, W, handles=[0], view=(90, -90)).axes[0]
    ha = np.ptp(a.get_ylim()) / np.ptp(a.get_xlim())
    hb = np.ptp(b.get_ylim()) / np.ptp(b.get_xlim())
    assert ha > 2 * hb      # the bend rises in z: tall from the front, flat from above


def test_plot_3d_ten_thousand_faces(tmp_path):
    # Its time is benchmarks/quick_steps.py's (no wall-clock limit here).
    ex = limb_3d(n_around=60, n_along=80)
    assert len(ex.faces) > 10_000
    W = _synthetic_weights(ex.vertices, ex.rig)
    fig = plot_weights_3d(ex.vertices, ex.faces, W, rig=ex.rig, path=tmp_path / "big.png")
    assert [ax.get_title() for ax in fig.axes[:3]] == ex.rig.handle_names()
    assert len(fig.axes[0].collections[0].get_paths()) == len(ex.faces)   # every face drawn
    img = _read_png(tmp_path / "big.png")
    assert _n_colours(img) > 200 and _has_colour(img, RED)


def test_plot_3d_points_rig(tmp_path):
    ex = limb_3d()
    rig = Rig(joints=[[0.2, 0, 0], [1.8, 0, 0.6]])
    W = _synthetic_weights(ex.vertices, rig)
    plot_weights_3d(ex.vertices, ex.faces, W, rig=rig, handles=[1], path=tmp_path / "p.png")
    assert _has_colour(_read_png(tmp_path / "p.png"), RED)


def test_plot_3d_validation(limb):
    V, F, W, rig = limb
    with pytest.raises(MeshError, match=r"V must have shape \(n, 3\)"):
        plot_weights_3d(V[:, :2], F, W)
    with pytest.raises(MeshError, match="empty"):
        plot_weights_3d(V, np.zeros((0, 3), int), W)
    with pytest.raises(InputError, match="view must be"):
        plot_weights_3d(V, F, W, view=(10,))
    with pytest.raises(InputError, match="view must be"):
        plot_weights_3d(V, F, W, view=(np.nan, 0))
    with pytest.raises(RigError, match="2-D but the shape is 3-D"):
        plot_weights_3d(V, F, W[:, :1], rig=Rig(joints=[[0.0, 0.0]]))
    with pytest.raises(RigError, match="3 handles but W has 2 columns"):
        plot_weights_3d(V, F, W[:, :2], rig=rig)
    with pytest.raises(InputError, match="W must have shape"):
        plot_weights_3d(V, F, W.T)


# ---------------------------------------------------------------- methods side by side (bbw compare --figure)

def _colorbar(fig):
    return next(ax._colorbar for ax in fig.axes if getattr(ax, "_colorbar", None) is not None)


def test_comparison_gives_every_panel_the_scale_0_to_1_and_marks_what_leaves_it(character_mesh):
    from matplotlib.colors import to_rgba

    V, F, W, rig = character_mesh
    # "wide" goes below 0 and above 1 (as biharmonic weights do); "bounded" does not, and has exact zeros.
    bounded = np.where(W < 1e-3, 0.0, W)
    wide = 1.6 * W - 0.3
    fig = plot_comparison(V, F, {"bounded": bounded, "wide": wide}, rig=rig, handle=3)
    panels = fig.axes[:2]
    for ax in panels:
        mesh = ax.collections[0]
        assert mesh.get_clim() == (0.0, 1.0)          # each panel: the weights' own range, not the union's
        assert mesh.cmap.get_under() == pytest.approx(to_rgba(UNDER_COLOUR))
        assert mesh.cmap.get_over() == pytest.approx(to_rgba(OVER_COLOUR))
    # An exact zero is the darkest colour of the scale, whatever the other panel does.
    bounded_mesh = panels[0].collections[0]
    assert bounded_mesh.norm(0.0) == 0.0 and (bounded_mesh.get_array() == 0).sum() > 0
    assert np.all((bounded_mesh.get_array() >= 0) & (bounded_mesh.get_array() <= 1))
    # The wide panel's values below 0 and above 1 keep their value, so they take the under and over colours.
    shown = panels[1].collections[0].get_array()
    assert wide[:, 3].min() < 0 and wide[:, 3].max() > 1
    assert shown.min() == pytest.approx(wide[:, 3].min()) and shown.max() == pytest.approx(wide[:, 3].max())
    assert _colorbar(fig).extend == "both"
    assert "w from -0.3 to 1.3" in panels[1].get_title()
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "weight < 0" in labels and "weight > 1" in labels
    assert _colorbar(fig).ax.get_ylabel() == f"weight of {rig.handle_names()[3]}"


def test_comparison_of_bounded_weights_extends_nothing_and_ignores_rounding(character_mesh):
    V, F, W, rig = character_mesh
    rounded = W.copy()
    rounded[0, 0] = -1e-12                       # rounding below 0: not out of range
    fig = plot_comparison(V, F, {"a": W, "b": rounded}, rig=rig, handle=0)
    assert _colorbar(fig).extend == "neither"
    assert fig.axes[1].collections[0].get_array().min() == 0.0
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels == ["spurious maximum", "spurious minimum"]
    only_low = plot_comparison(V, F, {"a": W - 0.1}, handle=0)
    assert _colorbar(only_low).extend == "min"


def test_comparison_3d_colours_faces_out_of_range_with_the_marks():
    from matplotlib.colors import to_rgb

    V, T = _grid_tets(2)
    x = V[:, 0] / 2
    W = {"low": np.c_[x - 0.5, 1.5 - x]}          # column 0 from -0.5 to 0.5
    fig = plot_comparison(V, T, W, handle=0)
    assert _colorbar(fig).extend == "min"
    faces = fig.axes[0].collections[0]
    colors = faces.get_facecolors()[:, :3]
    under = np.array(to_rgb(UNDER_COLOUR))
    # Shading scales a face's colour: an out-of-range face's colour is proportional to the mark's.
    marked = np.abs(colors[:, 0] * under[1] - colors[:, 1] * under[0]) < 1e-9
    marked &= colors[:, 2] < 1e-9
    assert marked.sum() > 0 and (~marked).sum() > 0   # x < 1 (w < 0) is marked, the rest is not


# ---------------------------------------------------------------- boundary_faces

def _grid_tets(n: int):
    """A cube of n^3 cells, each split into 6 positively oriented tets around its main diagonal."""
    g = np.arange(n + 1)
    V = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3).astype(float)
    idx = np.arange((n + 1) ** 3).reshape(n + 1, n + 1, n + 1)
    c = [idx[i:i + n, j:j + n, k:k + n].ravel() for i in (0, 1) for j in (0, 1) for k in (0, 1)]
    # Corner c[4i+2j+k] is at offset (i, j, k); paths from (0,0,0) to (1,1,1) along the axes.
    paths = [(4, 6), (4, 5), (2, 6), (2, 3), (1, 5), (1, 3)]
    T = np.vstack([np.column_stack([c[0], c[a], c[b], c[7]]) for a, b in paths])
    vol = np.linalg.det(V[T[:, 1:]] - V[T[:, :1]])
    T[vol < 0] = T[vol < 0][:, [0, 2, 1, 3]]
    return V, T


def _volume_of_surface(V, F):
    return np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6


def _canonical(F):
    """Rotate each triangle so its smallest index comes first (keeps orientation)."""
    F = np.asarray(F)
    r = np.argmin(F, axis=1)
    rows = np.arange(len(F))[:, None]
    F = F[rows, (r[:, None] + np.arange(3)) % 3]
    return F[np.lexsort(F.T[::-1])]


def test_boundary_faces_single_tet():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    B = boundary_faces([[0, 1, 2, 3]], V)
    assert B.shape == (4, 3)
    np.testing.assert_allclose(_volume_of_surface(V, B), 1 / 6)
    # An inverted tet still gives outward faces when V is known, inward ones when it is not.
    np.testing.assert_allclose(_volume_of_surface(V, boundary_faces([[0, 2, 1, 3]], V)), 1 / 6)
    np.testing.assert_allclose(_volume_of_surface(V, boundary_faces([[0, 2, 1, 3]])), -1 / 6)


def test_boundary_faces_grid_matches_libigl():
    V, T = _grid_tets(3)
    B = boundary_faces(T, V)
    assert len(B) == 6 * 9 * 2
    np.testing.assert_allclose(_volume_of_surface(V, B), 27.0)
    on_box = np.any((V[B] == 0) | (V[B] == 3), axis=2).all(axis=1)
    assert on_box.all()
    igl = pytest.importorskip("igl")
    ref = igl.boundary_facets(T)
    ref = ref[0] if isinstance(ref, tuple) else ref
    np.testing.assert_array_equal(_canonical(B), _canonical(ref))


def test_boundary_faces_of_tetgen_limb():
    tetgen = pytest.importorskip("tetgen")
    ex = limb_3d(n_around=16, n_along=20, n_cap=4)
    nodes, elems = tetgen.TetGen(ex.vertices, ex.faces).tetrahedralize()[:2]
    B = boundary_faces(elems, nodes)
    tet_volume = np.abs(np.linalg.det(nodes[elems[:, 1:]] - nodes[elems[:, :1]])).sum() / 6
    np.testing.assert_allclose(_volume_of_surface(nodes, B), tet_volume, rtol=1e-9)
    # TetGen splits boundary faces; its new points lie on them up to rounding.
    np.testing.assert_allclose(tet_volume, _volume_of_surface(ex.vertices, ex.faces), rtol=1e-5)


def test_boundary_faces_validation():
    with pytest.raises(MeshError, match=r"T must have shape \(k, 4\)"):
        boundary_faces([[0, 1, 2]])
    with pytest.raises(MeshError, match="T refer to vertex 4"):
        boundary_faces([[0, 1, 2, 4]], np.zeros((4, 3)))
    with pytest.raises(MeshError, match="T refer to vertex -1"):
        boundary_faces([[0, 1, 2, -1]])
    with pytest.raises(MeshError, match="integer"):
        boundary_faces([[0, 1, 2, 3.5]])
    with pytest.raises(MeshError, match=r"V must have shape \(n, 3\)"):
        boundary_faces([[0, 1, 2, 3]], np.zeros((4, 2)))
    assert boundary_faces(np.zeros((0, 4), int)).shape == (0, 3)
