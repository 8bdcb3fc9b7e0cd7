"""Static pictures of weight fields: one panel per handle, the rig drawn on top.

matplotlib is imported inside the functions so that ``import bbweights`` stays
light. The figures are plain :class:`matplotlib.figure.Figure` objects built
without pyplot: nothing is shown and no global figure state is touched; save
them with ``path=`` or ``fig.savefig``.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .._arrays import index_array
from ..errors import FormatError, InputError, MeshError, RigError
from ..geometry import boundary_faces, bounding_box_diagonal
from ..rig import Rig

__all__ = ["plot_weights_2d", "plot_weights_3d", "boundary_faces"]

#: Panels drawn when ``handles`` is None and the weights have more columns.
MAX_DEFAULT_PANELS = 12
CMAP = "viridis"
_HIGHLIGHT = "#ff3b30"   # red: absent from viridis, so the current handle stands out
_BONE = "#f2f2f2"
PLAIN = "#c9a27e"       # a shape drawn without weights: a light clay colour
_DPI = 120

# ------------------------------------------------------------------ validation

def as_index_array(A, name: str, cols: int, n: int | None) -> np.ndarray:
    if A is None or np.asarray(A).ndim != 2:
        raise MeshError(f"{name} must have shape (k, {cols}), got {np.shape(A)}")
    return index_array(A, name, cols, n, error=MeshError)


def check_inputs(V, F, W, rig: Rig | None, handles, dim: int):
    """Validated ``(V (n, dim), F, W (n, m), rig, chosen columns)``; never copies needlessly or writes."""
    V = np.asarray(V, dtype=float)
    if V.ndim != 2 or V.shape[1] not in ((2, 3) if dim == 2 else (3,)) or len(V) == 0:
        want = "(n, 2) or (n, 3) with constant z" if dim == 2 else "(n, 3)"
        raise MeshError(f"V must have shape {want}, got {V.shape}")
    if not np.all(np.isfinite(V)):
        raise MeshError(f"V has NaN or infinite coordinates (vertex {int(np.flatnonzero(~np.isfinite(V).all(1))[0])})")
    if dim == 2 and V.shape[1] == 3:
        if np.ptp(V[:, 2]) > 1e-9 * max(bounding_box_diagonal(V), np.finfo(float).tiny):
            raise MeshError("V has 3 columns but its z coordinates are not constant: "
                            "use plot_weights_3d for 3-D shapes")
        V = V[:, :2]
    F = as_index_array(F, "F", 3, len(V))
    W = np.asarray(W, dtype=float)
    if W.ndim == 1:
        W = W[:, None]
    if W.ndim != 2 or W.shape[0] != len(V):
        raise InputError(f"W must have shape (n, m) with n = {len(V)} rows (one per vertex), got {W.shape}")
    if not np.all(np.isfinite(W)):
        raise InputError("W has NaN or infinite values")
    m = W.shape[1]
    if rig is not None:
        if not isinstance(rig, Rig):
            raise RigError(f"rig must be a bbweights.rig.Rig or None, got {type(rig).__name__}")
        if dim == 3 and rig.dim != 3:
            raise RigError(f"rig is {rig.dim}-D but the shape is 3-D")
        if rig.n_handles != m:
            raise RigError(f"rig has {rig.n_handles} handles but W has {m} columns")
    if handles is None:
        cols = np.arange(min(m, MAX_DEFAULT_PANELS))
    else:
        cols = np.atleast_1d(np.asarray(handles))
        if cols.ndim != 1 or cols.size == 0 or not np.issubdtype(cols.dtype, np.integer):
            raise InputError(f"handles must be a non-empty sequence of column indices, got {handles!r}")
        if cols.min() < 0 or cols.max() >= m:
            raise InputError(f"handles must be column indices in 0..{m - 1}, got {cols.tolist()}")
    return V, F, W, rig, cols.astype(np.int64)


def panel_grid(k: int, ncols: int | None, aspect: float) -> tuple[int, int]:
    """Rows and columns for ``k`` panels of height/width ``aspect``, near-square overall."""
    if ncols is None:
        ncols = int(np.ceil(np.sqrt(k * aspect)))
    elif int(ncols) != ncols or ncols < 1:
        raise InputError(f"ncols must be a positive integer or None, got {ncols!r}")
    ncols = int(min(max(ncols, 1), k))
    return int(np.ceil(k / ncols)), ncols


def panel_names(rig: Rig | None, cols: np.ndarray) -> list[str]:
    """Panel titles: :meth:`Rig.handle_names`, or ``"handle j"`` (the same numbering) without a rig."""
    names = rig.handle_names() if rig is not None else None
    return [names[j] if names else f"handle {j}" for j in cols]


def save_figure(fig, path) -> None:
    if path is None:
        return
    try:
        fig.savefig(Path(path), dpi=_DPI, bbox_inches="tight")
    except OSError as exc:
        raise FormatError(f"cannot write the figure ({exc.strerror or exc})", path=str(path)) from exc


def _scalar_mappable():
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    return ScalarMappable(norm=Normalize(0.0, 1.0), cmap=CMAP)


# ------------------------------------------------------------------ 2-D

def style_panel(ax, name: str, lo, hi, pad: float) -> None:
    """Title, framing and no axes: a weight map is a picture, not a plot."""
    ax.set_title(name, fontsize=9)
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    for spine in ax.spines.values():
        spine.set_visible(False)


def finish_figure(fig, axes, used: int, title, path, label: str = "weight"):
    """Drop unused panels, add the shared colour bar and title, save when asked."""
    for ax in axes.flat[used:]:
        ax.remove()
    fig.colorbar(_scalar_mappable(), ax=axes.ravel()[:used].tolist(), shrink=0.8, label=label)
    if title:
        fig.suptitle(title)
    save_figure(fig, path)
    return fig


def draw_rig_2d(ax, rig: Rig, column: int) -> None:
    import matplotlib.patheffects as pe

    C = rig.joints[:, :2]
    P = rig.point_handles
    outline = [pe.Stroke(linewidth=5.5, foreground="black"), pe.Normal()]
    for a, b in rig.cage_edges:
        ax.plot(*C[[a, b]].T, color=_BONE, lw=1.2, zorder=3,
                path_effects=[pe.Stroke(linewidth=2.5, foreground="black"), pe.Normal()])
    for e, (a, b) in enumerate(rig.bones):
        current = column == len(P) + e
        ax.plot(*C[[a, b]].T, color=_HIGHLIGHT if current else _BONE, lw=3.5, zorder=5 if current else 4,
                solid_capstyle="round", path_effects=outline)
    if len(rig.bones):
        ends = np.unique(rig.bones.ravel())
        ax.scatter(*C[ends].T, s=14, c="black", zorder=6, linewidths=0)
    if len(P):
        colors = [_HIGHLIGHT if column == i else "white" for i in range(len(P))]
        ax.scatter(*C[P].T, s=[70 if column == i else 36 for i in range(len(P))], c=colors,
                   edgecolors="black", linewidths=1.0, zorder=7)


def plot_weights_2d(V: np.ndarray, F: np.ndarray, W: np.ndarray, rig: Rig | None = None,
                    handles: Sequence[int] | None = None, path: str | Path | None = None,
                    ncols: int | None = None, title: str | None = None):
    """A grid of pictures of 2-D weight fields, one panel per handle, with the rig on top.

    Each panel colours the mesh by one weight column (viridis, 0 to 1, Gouraud
    shading), draws isolines at 0.1, 0.2, ..., 0.9 and the rig: bones as thick
    lines, point handles as dots, cage edges as thin lines, the panel's own
    handle in red. All panels share one colour bar.

    Parameters
    ----------
    V : (n, 2) float, or (n, 3) float with constant z
        Mesh vertices.
    F : (f, 3) int
        Triangles (0-based indices into ``V``).
    W : (n, m) float or (n,) float
        Weights, one column per handle (libigl's order: point handles, then
        bones). Values outside [0, 1] are clipped by the colour scale only.
    rig : Rig or None
        Handles to draw; ``rig.n_handles`` must equal ``m``. None draws none.
    handles : sequence of int or None
        Columns to show, in panel order. None means all columns, at most the
        first 12.
    path : str, Path or None
        Where to save a PNG (120 dpi, tight bounding box). None saves nothing.
    ncols : int or None
        Panels per row. None picks a near-square grid.
    title : str or None
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not attached to pyplot; nothing is shown).

    Raises
    ------
    MeshError
        Bad ``V`` or ``F`` shapes, indices or coordinates.
    InputError
        ``W`` of the wrong shape or not finite, bad ``handles`` or ``ncols``.
    RigError
        ``rig`` whose handle count differs from ``W``'s columns.
    FormatError
        ``path`` cannot be written.

    Examples
    --------
    >>> V = np.array([[0., 0.], [1., 0.], [0., 1.]])
    >>> fig = plot_weights_2d(V, [[0, 1, 2]], np.eye(3))
    >>> len(fig.axes)  # three panels and the colour bar
    4
    """
    from matplotlib.tri import Triangulation

    V, F, W, rig, cols = check_inputs(V, F, W, rig, handles, dim=2)
    lo, hi = V.min(axis=0), V.max(axis=0)
    fig, axes, extent = panel_figure(V, lo, hi, len(cols), ncols, title)
    tri = Triangulation(V[:, 0], V[:, 1], F)
    levels = np.linspace(0.1, 0.9, 9)
    pad = 0.03 * extent.max()
    for ax, j, name in zip(axes.flat, cols, panel_names(rig, cols)):
        w = W[:, j]
        ax.tripcolor(tri, w, shading="gouraud", cmap=CMAP, vmin=0.0, vmax=1.0, rasterized=True)
        inside = levels[(levels > w.min()) & (levels < w.max())]
        if len(inside):
            ax.tricontour(tri, w, levels=inside, colors="white", linewidths=0.6, alpha=0.7)
        if rig is not None:
            draw_rig_2d(ax, rig, int(j))
        style_panel(ax, name, lo, hi, pad)
    return finish_figure(fig, axes, len(cols), title, path)


# ------------------------------------------------------------------ 3-D

def check_view(view) -> tuple[float, float]:
    """(elevation, azimuth) in degrees from ``view``, or InputError."""
    try:
        elev, azim = (float(x) for x in view)
    except (TypeError, ValueError):
        raise InputError(f"view must be a pair (elevation, azimuth) in degrees, got {view!r}") from None
    if not (np.isfinite(elev) and np.isfinite(azim)):
        raise InputError(f"view must be finite angles, got {view!r}")
    return elev, azim


def _camera(elev: float, azim: float) -> np.ndarray:
    """(3, 3) rows: screen right, screen up and towards the viewer, for ``elev``, ``azim`` degrees.

    The same convention as ``Axes3D.view_init``: azimuth about +z from +x,
    elevation above the xy plane, +z up on the screen.
    """
    e, a = np.deg2rad(elev), np.deg2rad(azim)
    return np.array([[-np.sin(a), np.cos(a), 0.0],
                     [-np.sin(e) * np.cos(a), -np.sin(e) * np.sin(a), np.cos(e)],
                     [np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)]])


def plot_weights_3d(V: np.ndarray, F_surface: np.ndarray, W: np.ndarray, rig: Rig | None = None,
                    handles: Sequence[int] | None = None, path: str | Path | None = None,
                    view: tuple[float, float] = (20.0, -70.0), ncols: int | None = None,
                    title: str | None = None):
    """Pictures of 3-D weight fields on a shape's boundary surface, one panel per handle.

    The surface is drawn in orthographic projection with the painter's
    algorithm (faces sorted by depth) on plain 2-D axes, so the framing is
    tight and the aspect equal. Each face is coloured by the mean weight of its
    corners (viridis, 0 to 1) times a Lambert shade from a light near the
    viewer (two-sided, so the surface's orientation does not matter). The rig
    is drawn on top, seen through the surface: bones as lines, point handles
    as dots, the panel's own handle in red (``benchmarks/quick_steps.py``
    times a 10,000-face figure).

    Parameters
    ----------
    V : (n, 3) float
        Vertices (of a tet mesh or of the surface itself).
    F_surface : (f, 3) int
        Boundary triangles indexing ``V``, e.g. :func:`boundary_faces` of the tets.
    W : (n, m) float or (n,) float
        Weights at the vertices, one column per handle.
    rig : Rig or None
        3-D handles to draw; ``rig.n_handles`` must equal ``m``. None draws none.
    handles : sequence of int or None
        Columns to show. None means all columns, at most the first 12.
    path : str, Path or None
        Where to save a PNG (120 dpi, tight bounding box). None saves nothing.
    view : (float, float)
        Camera elevation and azimuth in degrees (``Axes3D.view_init``'s convention).
    ncols : int or None
        Panels per row. None picks a near-square grid.
    title : str or None
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    MeshError
        Bad ``V`` or ``F_surface`` shapes, indices or coordinates, or no faces.
    InputError
        ``W`` of the wrong shape or not finite, bad ``handles``, ``ncols`` or ``view``.
    RigError
        A rig that is not 3-D or whose handle count differs from ``W``'s columns.
    FormatError
        ``path`` cannot be written.

    Examples
    --------
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> F = boundary_faces([[0, 1, 2, 3]], V)
    >>> fig = plot_weights_3d(V, F, V[:, :2])
    >>> len(fig.axes)  # two panels and the colour bar
    3
    """
    V, F, W, rig, cols = check_inputs(V, F_surface, W, rig, handles, dim=3)
    elev, azim = check_view(view)
    if len(F) == 0:
        raise MeshError("F_surface is empty: there is no surface to draw")

    surface = ProjectedSurface.of(V, F, elev, azim)
    lo, hi = surface.screen[:, :2].min(axis=0), surface.screen[:, :2].max(axis=0)
    fig, axes, extent = panel_figure(V, lo, hi, len(cols), ncols, title)
    pad = 0.03 * extent.max()
    for ax, j, name in zip(axes.flat, cols, panel_names(rig, cols)):
        surface.draw(ax, W[:, j])
        if rig is not None:
            draw_rig_2d(ax, surface.project_rig(rig), int(j))
        style_panel(ax, name, lo, hi, pad)
    return finish_figure(fig, axes, len(cols), title, path)


def panel_figure(V: np.ndarray, lo: np.ndarray, hi: np.ndarray, k: int, ncols: int | None, title,
                  panel_w: float = 2.8):
    """A constrained-layout Figure with ``k`` panels ``panel_w`` inches wide framing ``lo..hi``.

    Returns (fig, axes (r, c), extent).
    """
    from matplotlib.figure import Figure

    extent = np.maximum(hi - lo, 1e-12 * max(bounding_box_diagonal(V), np.finfo(float).tiny))
    aspect = float(np.clip(extent[1] / extent[0], 0.25, 4.0))
    nrows, ncols = panel_grid(k, ncols, aspect)
    fig = Figure(figsize=(panel_w * ncols + 0.8, panel_w * aspect * nrows + (0.5 if title else 0.2)),
                 layout="constrained")
    return fig, fig.subplots(nrows, ncols, squeeze=False), extent


class ProjectedSurface:
    """A surface seen by an orthographic camera, faces sorted far to near and shaded (painter's algorithm)."""

    def __init__(self, R, screen, faces, shade):
        self.R, self.screen, self.faces, self.shade = R, screen, faces, shade

    @classmethod
    def of(cls, V: np.ndarray, F: np.ndarray, elev: float, azim: float) -> "ProjectedSurface":
        R = _camera(elev, azim)
        S = V @ R.T                                            # screen x, screen y, depth
        order = np.argsort(S[F, 2].mean(axis=1), kind="stable")  # far faces first
        Fo = F[order]
        P = V[Fo]
        normal = np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
        length = np.linalg.norm(normal, axis=1)
        normal /= np.where(length > 0, length, 1.0)[:, None]
        # Light a little above and to the left of the eye, so silhouettes and creases read.
        light = R.T @ np.array([-0.5, 0.7, 0.6])
        shade = 0.25 + 0.75 * np.abs(normal @ (light / np.linalg.norm(light)))
        return cls(R, S, Fo, shade)

    def draw(self, ax, w: np.ndarray | None, vmin: float = 0.0, vmax: float = 1.0, cmap=None) -> None:
        """Faces coloured by the mean of ``w (n,)`` at their corners on ``[vmin, vmax]`` (None: one
        plain colour), shaded.

        ``cmap`` None: viridis, values outside the range clipped to its ends; a Colormap: its own
        under and over colours for them (as :func:`bbweights.viz.plot_comparison` marks them)."""
        from matplotlib import colormaps
        from matplotlib.collections import PolyCollection
        from matplotlib.colors import to_rgba

        if w is None:
            colors = np.tile(to_rgba(PLAIN), (len(self.faces), 1))
        else:
            t = (w[self.faces].mean(axis=1) - vmin) / max(vmax - vmin, np.finfo(float).tiny)
            colors = colormaps[CMAP](np.clip(t, 0.0, 1.0)) if cmap is None else cmap(t)
        colors[:, :3] *= self.shade[:, None]
        # Edges in the face colour close the hairline seams antialiasing leaves between faces.
        ax.add_collection(PolyCollection(self.screen[self.faces][:, :, :2], facecolors=colors,
                                         edgecolors=colors, linewidths=0.3, rasterized=True, zorder=1))

    def project(self, X: np.ndarray) -> np.ndarray:
        """(k, 2) screen positions of points ``X (k, 3)``."""
        return np.asarray(X, dtype=float) @ self.R[:2].T

    def project_rig(self, rig: Rig) -> Rig:
        """The rig on the screen (2-D joints), for :func:`draw_rig_2d`."""
        return Rig(joints=self.project(rig.joints), bones=rig.bones, cage_edges=rig.cage_edges,
                   pseudo_edges=rig.pseudo_edges)


# ------------------------------------------------------------------ meshes
