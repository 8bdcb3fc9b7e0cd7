"""Before/after pictures of a deformed 2-D or 3-D shape: the rest shape and its poses side by side.

Drawn like the weight maps of :mod:`bbweights.viz.figures` (flat 2-D meshes
with Gouraud shading and isolines; 3-D surfaces projected, depth-sorted and
shaded), coloured by a weight so that one sees which part followed which
handle, with the rig at rest and posed on top.
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..errors import InputError, MeshError
from ..geometry import boundary_faces, bounding_box_diagonal
from ..rig import Rig
from .figures import (CMAP, PLAIN, ProjectedSurface, as_index_array, check_inputs, check_view, draw_rig_2d,
                      finish_figure, panel_figure, panel_names, save_figure, style_panel)
from .image import posed_rig

__all__ = ["plot_deformation"]

_LEVELS = np.linspace(0.1, 0.9, 9)


def _posed_panels(V_posed, shape) -> dict[str, np.ndarray]:
    """``{panel title: (n, d) float}`` from one posed array or a mapping of them, checked against ``shape``."""
    items = V_posed.items() if isinstance(V_posed, Mapping) else [("posed", V_posed)]
    panels = {}
    for name, U in items:
        U = np.asarray(U, dtype=float)
        if U.shape != shape:
            raise MeshError(f"the posed vertices ({name!r}) must have the rest vertices' shape {shape}, "
                            f"got {U.shape}")
        if not np.all(np.isfinite(U)):
            raise MeshError(f"the posed vertices ({name!r}) have a NaN or infinite coordinate")
        panels[str(name)] = U
    if not panels:
        raise InputError("V_posed is an empty mapping: give at least one posed shape")
    return panels


def _is_flat(arrays, V) -> bool:
    """True when every array has 2 columns, or 3 with one constant z (a 2-D shape stored in 3-D)."""
    if V.shape[1] == 2:
        return True
    tol = 1e-9 * max(bounding_box_diagonal(V), np.finfo(float).tiny)
    return all(np.ptp(X[:, 2]) <= tol and abs(X[0, 2] - V[0, 2]) <= tol for X in arrays)


def plot_deformation(V: np.ndarray, F: np.ndarray, V_posed, W: np.ndarray | None = None,
                     rig: Rig | None = None, transforms: np.ndarray | None = None, handle: int | None = None,
                     path: str | Path | None = None, title: str | None = None,
                     view: tuple[float, float] = (20.0, -70.0)):
    """A shape at rest and deformed, side by side on the same axes, coloured by a weight, with the rig.

    One panel for the rest shape, then one per posed shape (e.g. linear blend
    and dual quaternion skinning of the same pose), all framed alike so that
    what moved is where it moved to. With weights, the surface is coloured by
    one handle's weight (``handle``) or by the sum of the weights of the
    handles the pose moves (those whose transform is not the identity), so
    the blend between what stays and what follows shows; without, one plain
    colour. 2-D meshes are drawn flat (Gouraud shading, isolines at 0.1, ...,
    0.9); 3-D shapes as their boundary surface in orthographic projection,
    depth-sorted and shaded as :func:`bbweights.viz.plot_weights_3d` draws
    them. The rig is drawn at rest in the first panel and, given
    ``transforms``, posed (:func:`bbweights.viz.posed_rig`) in the others.

    Parameters
    ----------
    V : (n, 2) or (n, 3) float
        Rest vertices. Three columns with one constant z and triangles are a
        2-D shape, unless a posed shape leaves that plane.
    F : (f, 3) int or (t, 4) int
        Triangles (a 2-D mesh or a 3-D surface), or tetrahedra, whose boundary
        faces (:func:`bbweights.geometry.boundary_faces`) are drawn.
    V_posed : (n, d) float, or mapping of str to (n, d) float
        The deformed vertices (same rows as ``V``), or several, keyed by their
        panel titles in panel order. A single array is titled "posed".
    W : (n, m) float or None
        Weights at the vertices, one column per handle. None colours the
        shape plainly.
    rig : Rig or None
        The handles (``rig.n_handles == m`` when ``W`` is given). None draws none.
    transforms : (m, d, d+1) float or None
        The pose the posed shapes come from (``d`` = 2 for a 2-D shape, 3 for
        a 3-D one): draws the posed rig and, with ``W`` and no ``handle``,
        chooses the moved handles whose weights colour the shape.
    handle : int or None
        Colour by this weight column (its handle drawn in red). None colours
        by the moved handles' weights summed (needs ``transforms``).
    path : str, Path or None
        Where to save a PNG (120 dpi, tight bounding box). None saves nothing.
    title : str or None
        Figure title.
    view : (float, float)
        3-D camera elevation and azimuth in degrees (``Axes3D.view_init``'s convention).

    Returns
    -------
    matplotlib.figure.Figure
        ``1 + len(V_posed)`` panels (then the colour bar when ``W`` is given),
        not attached to pyplot.

    Raises
    ------
    MeshError
        Bad ``V``, ``F`` or posed vertices (shapes, indices, NaN).
    InputError
        ``W`` of the wrong shape, a bad ``handle``, ``transforms`` or ``view``,
        or ``W`` with neither ``handle`` nor ``transforms``.
    RigError
        A rig whose handle count differs from ``W``'s columns or ``transforms``.
    FormatError
        ``path`` cannot be written.

    See Also
    --------
    bbweights.deform.LinearBlendSkinning, bbweights.deform.dual_quaternion_skinning : the posed shapes.
    bbweights.viz.plot_image_pose : the same for pictures.

    Examples
    --------
    A square whose right half follows a handle moved up by 0.5:

    >>> from bbweights.deform import linear_blend_skinning
    >>> V = np.array([[0., 0], [1, 0], [1, 1], [0, 1]])
    >>> W = np.column_stack([1 - V[:, 0], V[:, 0]])
    >>> A = np.array([[[1., 0, 0], [0, 1, 0]], [[1, 0, 0], [0, 1, 0.5]]])
    >>> U = linear_blend_skinning(V, W, A)
    >>> fig = plot_deformation(V, [[0, 1, 2], [0, 2, 3]], U, W, transforms=A)
    >>> [ax.get_title() for ax in fig.axes[:2]]
    ['rest', 'posed']
    """
    from matplotlib.tri import Triangulation

    V = np.asarray(V, dtype=float)
    if V.ndim != 2 or V.shape[1] not in (2, 3) or len(V) == 0:
        raise MeshError(f"V must have shape (n, 2) or (n, 3), got {V.shape}")
    if not np.all(np.isfinite(V)):
        raise MeshError("V has a NaN or infinite coordinate")
    panels = _posed_panels(V_posed, V.shape)
    F = np.asarray(F)
    if F.ndim != 2 or F.shape[1] not in (3, 4):
        raise MeshError(f"F must have shape (f, 3) (triangles) or (t, 4) (tetrahedra), got {F.shape}")
    tets = F.shape[1] == 4
    if tets:
        if V.shape[1] != 3:
            raise MeshError(f"tetrahedra need 3-D vertices, got V of shape {V.shape}")
        F = boundary_faces(as_index_array(F, "F", 4, len(V)), V)
    dim = 3 if tets or not _is_flat(panels.values(), V) else 2

    # Weights and rig are checked by the weight maps' validator; without W, a
    # zero column per handle stands in so that the same checks apply.
    m = rig.n_handles if isinstance(rig, Rig) else (np.shape(transforms) or (1,))[0]
    _, F, Wc, rig, cols = check_inputs(V, F, np.zeros((len(V), m)) if W is None else W, rig,
                                         None if handle is None else [handle], dim)
    if dim == 3 and len(F) == 0:
        raise MeshError("F has no faces: there is no surface to draw")
    m = Wc.shape[1]
    A = None
    if transforms is not None:
        from ..deform.transforms import as_transforms, identity_transforms

        A = as_transforms(transforms, m, dim, "transforms")
        moved = np.flatnonzero(np.abs(A - identity_transforms(m, dim)).max(axis=(1, 2)) > 1e-12)
    if W is None:
        w, label = None, None
    elif handle is not None:
        j = int(cols[0])
        w, label = Wc[:, j], f"weight of {panel_names(rig, cols)[0]}"
    elif A is not None:
        w, label = Wc[:, moved].sum(axis=1), "moved handles' weight"
    else:
        raise InputError("W is given but neither handle nor transforms: say which weight colours the shape "
                         "(handle=column) or give the pose (transforms=) to colour by the moved handles")
    highlight = -1 if handle is None else int(cols[0])
    rigs = [rig] + [posed_rig(rig, A) if rig is not None and A is not None else None] * len(panels)
    shapes = [V] + list(panels.values())
    names = ["rest"] + list(panels)

    if dim == 2:
        screens = [X[:, :2] for X in shapes]
    else:
        elev, azim = check_view(view)
        surfaces = [ProjectedSurface.of(X, F, elev, azim) for X in shapes]
        screens = [s.screen[:, :2] for s in surfaces]
    everything = np.vstack(screens)
    lo, hi = everything.min(axis=0), everything.max(axis=0)
    fig, axes, extent = panel_figure(everything, lo, hi, len(shapes), len(shapes), title, panel_w=3.4)
    pad = 0.03 * extent.max()
    for k, (ax, X, name, drawn) in enumerate(zip(axes.flat, screens, names, rigs)):
        if dim == 2:
            tri = Triangulation(X[:, 0], X[:, 1], F)
            if w is None:
                ax.tripcolor(tri, np.zeros(len(X)), shading="gouraud", cmap=_plain_cmap(), rasterized=True)
            else:
                ax.tripcolor(tri, w, shading="gouraud", cmap=CMAP, vmin=0.0, vmax=1.0, rasterized=True)
                inside = _LEVELS[(_LEVELS > w.min()) & (_LEVELS < w.max())]
                if len(inside):
                    ax.tricontour(tri, w, levels=inside, colors="white", linewidths=0.6, alpha=0.7)
        else:
            surfaces[k].draw(ax, w)
            if drawn is not None:
                drawn = surfaces[k].project_rig(drawn)
        if drawn is not None:
            draw_rig_2d(ax, drawn, highlight)
        style_panel(ax, name, lo, hi, pad)
    if w is None:
        if title:
            fig.suptitle(title)
        save_figure(fig, path)
        return fig
    return finish_figure(fig, axes, len(shapes), title, path, label=label)


def _plain_cmap():
    from matplotlib.colors import ListedColormap

    return ListedColormap([PLAIN])
