"""The contact sheet of a rebound glTF character: its animation with the old weights and the new, and major joints' weights.

Rows: the character at a few times of an animation posed with the input's
own weights, the same poses with the new weights (coloured by how far each
vertex moved from where the input's weights put it, 0 to 5 % of the
height), then the new weights of a few major joints on the character at
rest. glTF is y-up; the pictures look at the character's front (along -z).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .figures import ProjectedSurface, save_figure

__all__ = ["plot_rebind_sheet"]

#: Differences drawn at full colour in the "new weights" row, relative to the height.
DIFFERENCE_SCALE = 0.05


def _z_up(P: np.ndarray) -> np.ndarray:
    """glTF's y-up points in the z-up frame the projection expects: (x, y, z) -> (x, -z, y)."""
    return np.stack([P[:, 0], -P[:, 2], P[:, 1]], axis=1)


def major_joints(weights: np.ndarray, count: int) -> np.ndarray:
    """The ``count`` columns of ``weights (n, k)`` with the largest total weight."""
    return np.argsort(-weights.sum(axis=0), kind="stable")[:count]


def plot_rebind_sheet(rebinding, path: str | Path | None = None, animation=None, times: int = 4, joints: int = 4,
                      view: tuple[float, float] = (10.0, -90.0)):
    """Draw the contact sheet of a :class:`~bbweights.rebind.Rebinding` (module docstring).

    Parameters
    ----------
    rebinding : Rebinding
    path : str, Path or None
        Where to save a PNG (None: not saved).
    animation : str, int or None
        The animation to play; None: the first one (the rest pose only, without animations).
    times : int
        Poses per row, spread over the animation.
    joints : int
        Joints whose new weights are drawn (those with the most weight).
    view : (float, float)
        Camera elevation and azimuth in degrees, about the character's up axis.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    InputError
        An unknown animation.
    FormatError
        ``path`` cannot be written.
    """
    from matplotlib.figure import Figure

    from ..deform.gltf_pose import animation_duration, animation_index, animation_names, pose_skinned

    ch = rebinding.character
    asset = ch.asset
    F = ch.triangles
    names = animation_names(asset)
    if animation is None and names:
        animation = 0
    poses = []
    if animation is not None:
        a = animation_index(asset, animation)
        t0, t1 = animation_duration(asset, a)
        for t in np.linspace(t0, t1, times + 1)[1:] if t1 > t0 else [t0]:
            old = np.vstack(pose_skinned(asset, a, float(t)))
            new = np.vstack(pose_skinned(asset, a, float(t), weights=rebinding.per_primitive))
            poses.append((f"{names[a]} {t:.2f} s", old, new))
    rest = np.vstack(pose_skinned(asset, None))
    height = float(np.ptp(rest, axis=0).max())
    cols = max(len(poses), joints, 1)
    rows = (2 if poses else 0) + 1
    fig = Figure(figsize=(2.6 * cols, 2.9 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    elev, azim = view

    def draw(ax, X, w, title, vmax=1.0):
        surf = ProjectedSurface.of(_z_up(X), F, elev, azim)
        surf.draw(ax, w, 0.0, vmax)
        lo, hi = surf.screen[:, :2].min(axis=0), surf.screen[:, :2].max(axis=0)
        pad = 0.04 * float((hi - lo).max())
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_aspect("equal")
        ax.set_axis_off()
        ax.set_title(title, fontsize=8)

    for c, (title, old, new) in enumerate(poses):
        draw(axes[0, c], old, None, f"input weights\n{title}")
        moved = np.linalg.norm(new - old, axis=1) / max(height, 1e-300)
        draw(axes[1, c], new, moved, f"new weights (moved {moved.max():.1%} at most)\n{title}", DIFFERENCE_SCALE)
    W = rebinding.weights
    for c, j in enumerate(major_joints(W, joints)):
        draw(axes[rows - 1, c], rest, W[:, j], f"weight of {ch.skeleton.names[j]}")
    for r in range(rows):
        for c in range(cols):
            if not axes[r, c].has_data():
                axes[r, c].remove()
    fig.suptitle(f"{Path(asset.path).name}: {len(ch.vertices):,} vertices, {len(ch.skeleton.joints)} joints, "
                 f"{rebinding.limit.influences} influences", fontsize=10)
    save_figure(fig, path)
    return fig
