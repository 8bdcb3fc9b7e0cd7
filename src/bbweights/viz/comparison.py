"""One handle's weight under several methods, side by side, with the spurious extrema marked.

The figure ``bbw compare --figure`` writes: a panel per method, all on the
weights' own scale [0, 1] with what lies outside it marked, so that negative
lobes, leaks and extra bumps can be seen against each other. Plain
matplotlib Figures, as in :mod:`.figures`.
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..errors import InputError, MeshError
from ..rig import Rig
from .figures import (CMAP, ProjectedSurface, check_inputs, draw_rig_2d, panel_figure, save_figure,
                      style_panel, boundary_faces)

__all__ = ["plot_comparison"]

MAXIMUM_STYLE = dict(marker="^", s=46, c="#ff2d95", edgecolors="black", linewidths=0.8, zorder=8)
MINIMUM_STYLE = dict(marker="v", s=46, c="#00e5ff", edgecolors="black", linewidths=0.8, zorder=8)
_ZERO_LINE = "#ff8c00"   # orange: the w = 0 isoline, drawn where a method goes negative
#: Colours of weights below 0 and above 1 (both absent from viridis); the colour scale itself is [0, 1].
UNDER_COLOUR = _ZERO_LINE
OVER_COLOUR = "#f032e6"  # magenta
_ONE_LINE = OVER_COLOUR  # the w = 1 isoline, drawn where a method exceeds 1


def plot_comparison(V: np.ndarray, elements: np.ndarray, weights: Mapping[str, np.ndarray],
                    rig: Rig | None = None, handle: int = 0, b: np.ndarray | None = None,
                    path: str | Path | None = None, view: tuple[float, float] = (20.0, -70.0),
                    ncols: int | None = None, title: str | None = None, tol: float = 1e-6):
    """Pictures of one handle's weight under several methods, one panel per method.

    2-D (triangles): the mesh coloured by the weight (viridis, Gouraud
    shading), isolines at 0.1, ..., 0.9 in white and, where the weight goes
    negative, the zero isoline in orange. 3-D (tetrahedra): the boundary
    surface coloured by the weight and shaded, as :func:`plot_weights_3d`.
    Every panel uses the same fixed colour scale, viridis on [0, 1], so a
    colour means the same weight in every panel and exact zeros are the
    scale's darkest colour whatever the other methods do; weights below 0
    are orange and above 1 magenta (beyond ``tol``), the colour bar's ends
    are extended for whichever occurs, and in 2-D the dashed isolines
    ``w = 0`` (orange) and ``w = 1`` (magenta) outline them. Spurious maxima (pink triangles up) and
    minima (cyan triangles down) of the column, as
    :func:`bbweights.analysis.spurious_maxima_minima` finds them, are marked;
    in 3-D they are seen through the surface, like the rig. The panel
    titles give their counts and the column's range.

    Parameters
    ----------
    V : (n, 2) or (n, 3) float
        Vertices (2-D meshes may carry a constant z).
    elements : (t, 3) or (t, 4) int
        Triangles or tetrahedra.
    weights : mapping of str to (n, m) float
        Each method's weights, by name, in panel order.
    rig : Rig or None
        Handles to draw (``rig.n_handles == m``); the shown one in red.
    handle : int
        The weight column shown.
    b : (k,) int or None
        Constrained vertices, whose extrema are not spurious (None: none).
    path : str, Path or None
        Where to save the picture (format from the extension). None saves nothing.
    view : (float, float)
        3-D camera elevation and azimuth in degrees.
    ncols : int or None
        Panels per row (None: all in one row up to four methods, else a near-square grid).
    title : str or None
        Figure title.
    tol : float
        Margin for counting an extremum (the table's, 1e-6: see
        :func:`bbweights.analysis.weight_properties`), and by which a weight
        may leave [0, 1] before it is coloured as out of range.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    InputError
        No methods, weights of different shapes or not finite, ``handle`` out of range.
    MeshError, RigError, FormatError
        As :func:`plot_weights_2d` and :func:`plot_weights_3d`.

    Examples
    --------
    >>> V = np.array([[0., 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]])
    >>> T = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    >>> W = {"a": np.c_[1 - V[:, 0], V[:, 0]], "b": np.c_[1 - V[:, 1], V[:, 1]]}
    >>> fig = plot_comparison(V, T, W)
    >>> [ax.get_title().splitlines()[0] for ax in fig.axes[:2]]
    ['a', 'b']
    >>> fig.axes[0].collections[0].get_clim()  # every panel's colour scale
    (0.0, 1.0)
    """
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    from matplotlib.tri import Triangulation

    from ..analysis import spurious_maxima_minima

    names = list(weights)
    if not names:
        raise InputError("weights is empty: give at least one method's weights")
    T = np.asarray(elements)
    if T.ndim != 2 or T.shape[1] not in (3, 4):
        raise MeshError(f"elements must have shape (t, 3) or (t, 4), got {T.shape}")
    dim = 2 if T.shape[1] == 3 else 3
    F = T if dim == 2 else boundary_faces(T, V)      # what is drawn: the triangles, or the tets' surface
    columns = []
    for name in names:
        Vd, F, W, rig, _ = check_inputs(V, F, weights[name], rig, [handle], dim)
        if columns and W.shape != columns[0].shape:
            raise InputError(f"weights[{name!r}] has shape {W.shape}, but weights[{names[0]!r}] has "
                             f"{columns[0].shape}")
        columns.append(W)
    b = np.zeros(0, np.int64) if b is None else np.asarray(b, dtype=np.int64)
    values = np.stack([W[:, handle] for W in columns], axis=1)
    # One fixed scale, [0, 1]: what lies beyond it by more than tol gets the under and over colours.
    norm = Normalize(0.0, 1.0)
    cmap = colormaps[CMAP].with_extremes(under=UNDER_COLOUR, over=OVER_COLOUR)
    below, above = bool(values.min() < -tol), bool(values.max() > 1.0 + tol)
    shown = np.where((values >= -tol) & (values <= 1.0 + tol), np.clip(values, 0.0, 1.0), values)

    if dim == 2:
        lo, hi = Vd.min(axis=0), Vd.max(axis=0)
        tri = Triangulation(Vd[:, 0], Vd[:, 1], F)
        where = Vd
    else:
        surface = ProjectedSurface.of(Vd, F, *view)
        lo, hi = surface.screen[:, :2].min(axis=0), surface.screen[:, :2].max(axis=0)
        where = surface.project(Vd)
    if ncols is None and len(names) <= 4:
        ncols = len(names)
    # Wider panels than the per-handle grids: there are few, and the differences are in the details.
    fig, axes, extent = panel_figure(Vd, lo, hi, len(names), ncols, title, panel_w=4.0)
    pad = 0.03 * extent.max()
    levels = np.linspace(0.1, 0.9, 9)
    for ax, name, w, c in zip(axes.flat, names, values.T, shown.T):
        if dim == 2:
            ax.tripcolor(tri, c, shading="gouraud", cmap=cmap, norm=norm, rasterized=True)
            inside = levels[(levels > w.min()) & (levels < w.max())]
            if len(inside):
                ax.tricontour(tri, w, levels=inside, colors="white", linewidths=0.6, alpha=0.7)
            if w.min() < -tol:
                ax.tricontour(tri, w, levels=[0.0], colors=_ZERO_LINE, linewidths=1.0, linestyles="--")
            if w.max() > 1.0 + tol:
                ax.tricontour(tri, w, levels=[1.0], colors=_ONE_LINE, linewidths=1.0, linestyles="--")
        else:
            surface.draw(ax, c, norm.vmin, norm.vmax, cmap=cmap)
        if rig is not None:
            draw_rig_2d(ax, rig if dim == 2 else surface.project_rig(rig), int(handle))
        # Elements as given (tets in 3-D): extrema are counted on the whole mesh, not only its surface.
        hi_, lo_ = spurious_maxima_minima(T, w, b, tol)
        ax.scatter(*where[hi_[:, 0]].T, **MAXIMUM_STYLE)
        ax.scatter(*where[lo_[:, 0]].T, **MINIMUM_STYLE)
        style_panel(ax, name, lo, hi, pad)
        ax.set_title(f"{name}\n{int(hi_.sum())} spurious max, {int(lo_.sum())} min; "
                     f"w from {w.min():.3g} to {w.max():.3g}", fontsize=9)
    used = len(names)
    for ax in axes.flat[used:]:
        ax.remove()
    extend = {(False, False): "neither", (True, False): "min", (False, True): "max", (True, True): "both"}
    fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=axes.ravel()[:used].tolist(), shrink=0.8,
                 extend=extend[below, above],
                 label="weight" if rig is None else f"weight of {rig.handle_names()[handle]}")
    handles = [Line2D([], [], linestyle="none", marker=MAXIMUM_STYLE["marker"], markerfacecolor=MAXIMUM_STYLE["c"],
                      markeredgecolor="black", label="spurious maximum"),
               Line2D([], [], linestyle="none", marker=MINIMUM_STYLE["marker"], markerfacecolor=MINIMUM_STYLE["c"],
                      markeredgecolor="black", label="spurious minimum")]
    if below:
        handles.append(Patch(facecolor=UNDER_COLOUR, edgecolor="black", label="weight < 0"))
    if above:
        handles.append(Patch(facecolor=OVER_COLOUR, edgecolor="black", label="weight > 1"))
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8, frameon=False)
    if title:
        fig.suptitle(title)
    save_figure(fig, path)
    return fig
