"""Figures for picture deformation: weight maps over the picture, and the picture before and after a pose.

Pictures and rigs are in pixel coordinates (x right, y down, origin at the
top-left corner), drawn the way the picture looks: y grows downward.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import InputError, RigError
from ..rig import Rig
from .figures import CMAP, check_inputs, draw_rig_2d, finish_figure, panel_grid, panel_names, save_figure

__all__ = ["plot_image_weights", "plot_image_pose", "posed_rig"]


def _as_rgba(image, name: str = "image") -> np.ndarray:
    A = np.asarray(image)
    if A.ndim == 2:
        A = np.repeat(A[:, :, None], 3, axis=2)
    if A.ndim != 3 or A.shape[2] not in (3, 4) or min(A.shape[:2]) < 1:
        raise InputError(f"{name} must have shape (h, w), (h, w, 3) or (h, w, 4), got {A.shape}")
    A = A.astype(float) / 255.0 if np.issubdtype(A.dtype, np.integer) else A.astype(float)
    if A.shape[2] == 3:
        A = np.concatenate([A, np.ones(A.shape[:2] + (1,))], axis=2)
    return A


def _frame(ax, lo, hi, name: str | None) -> None:
    """Picture framing: y down, equal aspect, no axes."""
    if name:
        ax.set_title(name, fontsize=9)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(hi[1], lo[1])
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    for spine in ax.spines.values():
        spine.set_visible(False)


def _checkerboard(ax, lo, hi, cell: float) -> None:
    """Light checkerboard behind transparent pixels, as picture editors show it."""
    nx = max(int(np.ceil((hi[0] - lo[0]) / cell)), 1)
    ny = max(int(np.ceil((hi[1] - lo[1]) / cell)), 1)
    board = 0.93 + 0.05 * ((np.add.outer(np.arange(ny), np.arange(nx)) % 2) == 0)
    ax.imshow(board, cmap="gray", vmin=0, vmax=1, extent=(lo[0], lo[0] + nx * cell, lo[1] + ny * cell, lo[1]),
              interpolation="nearest", zorder=0)


def plot_image_weights(image, V: np.ndarray, F: np.ndarray, W: np.ndarray, rig: Rig | None = None,
                       handles: Sequence[int] | None = None, path: str | Path | None = None,
                       ncols: int | None = None, title: str | None = None):
    """Weight maps over a picture, one panel per handle, with the rig on top.

    Each panel shows one weight column in viridis (0 to 1) at every pixel the
    mesh covers, interpolated linearly in its triangles and blended with the
    picture in grey so that its features show through, isolines at 0.1, ...,
    0.9 and the rig with the panel's own handle in red. All panels share one
    colour bar.

    Parameters
    ----------
    image : (h, w, 4), (h, w, 3) or (h, w) uint8 or float
        The picture.
    V : (n, 2) float
        Mesh vertices in the picture's pixel coordinates (x right, y down).
    F : (f, 3) int
        Triangles.
    W : (n, m) or (n,) float
        Weights at the vertices.
    rig : Rig or None
        Handles to draw (``rig.n_handles == m``).
    handles : sequence of int or None
        Columns to show; None: all, at most the first 12.
    path : str, Path or None
        Where to save a PNG (120 dpi). None saves nothing.
    ncols : int or None
        Panels per row; None picks a near-square grid.
    title : str or None
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    MeshError, InputError, RigError, FormatError
        As :func:`bbweights.viz.plot_weights_2d`; a bad ``image``.

    Examples
    --------
    >>> img = np.zeros((4, 4, 4), np.uint8)
    >>> fig = plot_image_weights(img, np.array([[0., 0], [4, 0], [0, 4]]), [[0, 1, 2]], np.eye(3))
    >>> len(fig.axes)  # three panels and the colour bar
    4
    """
    from matplotlib import colormaps
    from matplotlib.figure import Figure
    from matplotlib.tri import Triangulation

    from ..deform.image import rasterize_triangles

    A = _as_rgba(image)
    V, F, W, rig, cols = check_inputs(V, F, W, rig, handles, dim=2)
    h, w = A.shape[:2]
    grey = 0.6 + 0.4 * (A[:, :, :3] @ np.array([0.299, 0.587, 0.114]))
    # The weights at every pixel centre the mesh covers, from the mesh's own barycentric coordinates.
    pixel, tri, bary = rasterize_triangles(V, F, (h, w))
    Wpix = np.full((h * w, len(cols)), np.nan)
    Wpix[pixel] = np.einsum("kc,kcj->kj", bary, W[F[tri]][:, :, cols])
    covered = np.zeros(h * w, bool)
    covered[pixel] = True
    cmap = colormaps[CMAP]
    lo = np.minimum(V.min(axis=0), 0.0)
    hi = np.maximum(V.max(axis=0), [w, h])
    aspect = float(np.clip((hi[1] - lo[1]) / max(hi[0] - lo[0], 1e-12), 0.25, 4.0))
    nrows, ncols = panel_grid(len(cols), ncols, aspect)
    panel_w = 2.8
    fig = Figure(figsize=(panel_w * ncols + 0.8, panel_w * aspect * nrows + (0.5 if title else 0.2)),
                 layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    tri_obj = Triangulation(V[:, 0], V[:, 1], F)
    levels = np.linspace(0.1, 0.9, 9)
    for k, (ax, j, name) in enumerate(zip(axes.flat, cols, panel_names(rig, cols))):
        # Weight colours over the greyed picture where the mesh is, the picture's alpha outside.
        colour = cmap(np.clip(np.nan_to_num(Wpix[:, k]), 0.0, 1.0))[:, :3].reshape(h, w, 3)
        mix = np.where(covered.reshape(h, w, 1), 0.25 * grey[:, :, None] + 0.75 * colour,
                       grey[:, :, None])
        alpha = np.maximum(A[:, :, 3], covered.reshape(h, w))
        ax.imshow(np.dstack([mix, alpha]), extent=(0, w, h, 0), interpolation="bilinear", zorder=1)
        wj = W[:, j]
        inside = levels[(levels > wj.min()) & (levels < wj.max())]
        if len(inside):
            ax.tricontour(tri_obj, wj, levels=inside, colors="white", linewidths=0.6, alpha=0.7, zorder=3)
        if rig is not None:
            draw_rig_2d(ax, rig, int(j))
        _frame(ax, lo, hi, name)
    return finish_figure(fig, axes, len(cols), title, path)


def posed_rig(rig: Rig, transforms: np.ndarray) -> Rig:
    """The rig's handles moved by their transforms, each bone by its own (for drawing).

    Parameters
    ----------
    rig : Rig
        2-D or 3-D handles.
    transforms : (m, d, d+1) float
        One affine transform per weight column (point handles, then bones),
        ``d`` the rig's dimension, or 2 on a 3-D rig (a ``.tgf`` rig posed in
        its xy plane, which drops z).

    Returns
    -------
    Rig
        ``d``-D joints: the moved point handles, then both ends of every moved
        bone (bones do not share joints, so poses that are not forward
        kinematics still draw each bone where its transform puts it); the same
        weight columns in the same order.

    Raises
    ------
    RigError
        Transforms of the wrong shape.

    Examples
    --------
    >>> rig = Rig(joints=[[0., 0], [1, 0]], bones=[[0, 1]])
    >>> posed_rig(rig, [[[1, 0, 2.0], [0, 1, 0]]]).joints.tolist()
    [[2.0, 0.0], [3.0, 0.0]]
    """
    T = np.asarray(transforms, dtype=float)
    d = T.shape[1] if T.ndim == 3 else -1
    if d not in (2, 3) or d > rig.dim or T.shape != (rig.n_handles, d, d + 1):
        dims = "2, 3" if rig.dim == 3 else "2"
        raise RigError(f"transforms must have shape ({rig.n_handles}, d, d + 1) with d in ({dims}) "
                       f"(one per weight column of this {rig.dim}-D rig), got {T.shape}")
    C = rig.joints[:, :d]
    P = rig.point_handles
    p = len(P)

    def move(A, X):  # A (k, d, d+1) applied to X (k, d)
        return np.einsum("kij,kj->ki", A[:, :, :d], X) + A[:, :, d]

    points = move(T[:p], C[P])
    ends = np.stack([move(T[p:], C[rig.bones[:, 0]]), move(T[p:], C[rig.bones[:, 1]])], axis=1).reshape(-1, d)
    bones = p + np.arange(2 * len(rig.bones)).reshape(-1, 2)
    new_index = np.full(len(C), -1)
    new_index[P] = np.arange(p)
    cage = new_index[rig.cage_edges] if len(rig.cage_edges) else None
    return Rig(joints=np.vstack([points, ends]), bones=bones, cage_edges=cage)


def plot_image_pose(before, after, rig: Rig | None = None, transforms: np.ndarray | None = None,
                    after_origin=(0.0, 0.0), path: str | Path | None = None, title: str | None = None):
    """The picture at rest and deformed, side by side, with the rig at rest and posed.

    Parameters
    ----------
    before : (h, w, 4), (h, w, 3) or (h, w) uint8 or float
        The input picture.
    after : (H, W, 4), (H, W, 3) or (H, W) uint8 or float
        The deformed picture.
    rig : Rig or None
        2-D handles in the input's pixel coordinates; None draws none.
    transforms : (m, 2, 3) float or None
        The pose, to draw the posed rig; None draws the rig at rest only.
    after_origin : (2,) float
        Where ``after``'s top-left corner lies in the input's frame (a fitted canvas).
    path : str, Path or None
        Where to save a PNG (120 dpi). None saves nothing.
    title : str or None
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> img = np.zeros((4, 4, 4), np.uint8)
    >>> len(plot_image_pose(img, img).axes)
    2
    """
    from matplotlib.figure import Figure

    B = _as_rgba(before, "before")
    A = _as_rgba(after, "after")
    o = np.asarray(after_origin, dtype=float).reshape(2)
    h, w = B.shape[:2]
    H, W = A.shape[:2]
    lo = np.minimum([0.0, 0.0], o)
    hi = np.maximum([w, h], o + [W, H])
    aspect = float(np.clip((hi[1] - lo[1]) / max(hi[0] - lo[0], 1e-12), 0.25, 4.0))
    panel_w = 3.6
    fig = Figure(figsize=(2 * panel_w, panel_w * aspect + (0.5 if title else 0.3)), layout="constrained")
    axes = fig.subplots(1, 2, squeeze=False)
    cell = max(hi[0] - lo[0], hi[1] - lo[1]) / 24
    for ax, picture, extent, name, drawn in (
            (axes[0, 0], B, (0, w, h, 0), "rest", rig),
            (axes[0, 1], A, (o[0], o[0] + W, o[1] + H, o[1]), "posed",
             posed_rig(rig, transforms) if rig is not None and transforms is not None else None)):
        _checkerboard(ax, lo, hi, cell)
        ax.imshow(picture, extent=extent, interpolation="bilinear", zorder=1)
        if drawn is not None:
            draw_rig_2d(ax, drawn, -1)
        _frame(ax, lo, hi, name)
    if title:
        fig.suptitle(title)
    save_figure(fig, path)
    return fig
