"""Deform a picture: mesh its silhouette, compute weights of a rig, skin the mesh, re-render the texture.

Coordinates are pixel coordinates of the input picture: x to the right, y
down, the origin at the top-left corner of the top-left pixel, so pixel
``(row i, column j)`` has its centre at ``(j + 0.5, i + 0.5)``. Rigs for
pictures are drawn in these coordinates (a ``.tgf`` file's z column must be
constant and is ignored). Because y points down, a rotation by a positive
angle about z (counter-clockwise in the usual y-up view) turns the picture
clockwise on the screen.

The steps (:class:`ImageDeformer` runs the first three once, ``deform`` the
last two per pose):

1. silhouette: alpha above a threshold, or colours away from the background
   colour of an opaque picture (:func:`bbweights.domain.foreground_mask`);
   traced and simplified to polygons (:func:`bbweights.domain.trace_silhouette`);
2. a triangle mesh of it with the rig's handles embedded
   (:func:`bbweights.domain.triangulate_outline`);
3. weights of the rig on the mesh (:func:`bbweights.pipeline.compute_weights`);
4. linear blend skinning of the mesh vertices;
5. rasterization of the deformed triangles (:func:`rasterize_triangles`): each
   output pixel centre gets the rest position its triangle's barycentric
   coordinates interpolate, and the input picture is sampled there
   (:func:`sample_bilinear`, premultiplied alpha). Where the deformed mesh
   folds onto itself the layers are composited, the parts that moved most in
   front (:func:`composite_fragments`). Where no triangle covers a pixel the
   output is transparent (or the background colour).
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from .._arrays import concatenated_ranges, runs, unique_rows
from ..errors import FormatError, InputError, RigError
from ..rig import Rig

__all__ = ["DeformedImage", "ImageDeformer", "composite_fragments", "deform_image", "rasterize_triangles",
           "read_png",
           "sample_bilinear", "write_png"]

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# Candidate (triangle, pixel) pairs handled at once by the rasterizer (memory ~ 100 bytes each).
_CHUNK = 2_000_000
# Pixel centres this close (in barycentric units) outside a triangle still count as inside,
# so that rounding never opens a crack along a shared edge.
_EDGE_SLACK = 1e-9
# Default mesh resolution: about this many triangles' worth of largest area over the silhouette.
DEFAULT_TRIANGLES = 1500


# ------------------------------------------------------------------ files

def read_png(path) -> np.ndarray:
    """A PNG picture as (h, w, 4) uint8 RGBA (grey, palette and RGB pictures converted, opaque).

    Raises
    ------
    FormatError
        The file cannot be read or is not a PNG.

    Examples
    --------
    >>> import tempfile
    >>> f = os.path.join(tempfile.mkdtemp(), "a.png")
    >>> write_png(f, np.zeros((2, 3, 4), np.uint8))
    >>> read_png(f).shape
    (2, 3, 4)
    """
    from PIL import Image, UnidentifiedImageError

    path = os.fspath(path)
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
    except OSError as exc:
        raise FormatError(f"cannot read the picture: {exc.strerror or exc}", path) from exc
    if head != PNG_SIGNATURE:
        raise FormatError("not a PNG picture (it lacks the PNG signature)", path)
    try:
        with Image.open(path) as im:
            im.load()
            return np.array(im.convert("RGBA"), dtype=np.uint8)
    except (OSError, UnidentifiedImageError, ValueError) as exc:
        raise FormatError(f"cannot decode the PNG picture: {exc}", path) from exc


def write_png(path, image) -> None:
    """Write (h, w, 4) or (h, w, 3) uint8 as a PNG file.

    Raises
    ------
    InputError
        Not an (h, w, 3|4) uint8 array.
    FormatError
        The file cannot be written.
    """
    from PIL import Image

    A = np.asarray(image)
    if A.ndim != 3 or A.shape[2] not in (3, 4) or A.dtype != np.uint8 or min(A.shape[:2]) < 1:
        raise InputError(f"image must be (h, w, 3) or (h, w, 4) uint8, got {A.shape} {A.dtype}")
    path = os.fspath(path)
    try:
        Image.fromarray(np.ascontiguousarray(A), "RGBA" if A.shape[2] == 4 else "RGB").save(path, format="PNG")
    except OSError as exc:
        raise FormatError(f"cannot write the picture: {exc.strerror or exc}", path) from exc


# ------------------------------------------------------------------ rendering

def rasterize_triangles(V: np.ndarray, F: np.ndarray, shape: tuple[int, int]
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every (pixel, triangle) pair whose pixel centre lies in the triangle, with its barycentric coordinates.

    Pixel ``(i, j)`` of an ``(h, w)`` picture is sampled at its centre
    ``(j + 0.5, i + 0.5)`` and numbered ``i * w + j``. A centre on an edge
    shared by two triangles (within rounding) is reported for both, so no
    crack opens; where a deformed mesh folds onto itself a pixel is reported
    once per layer. Degenerate triangles are skipped.

    Parameters
    ----------
    V : (n, 2) float
        Vertices in pixel coordinates (x right, y down); any orientation.
    F : (f, 3) int
        Triangles.
    shape : (int, int)
        Height and width of the picture.

    Returns
    -------
    pixel : (k,) int
        Flat pixel indices, grouped by triangle.
    triangle : (k,) int
        The triangle of each pair.
    bary : (k, 3) float
        Barycentric coordinates of the pixel centre in it.

    Examples
    --------
    >>> pixel, tri, bary = rasterize_triangles(np.array([[0., 0], [4, 0], [0, 4]]), [[0, 1, 2]], (4, 4))
    >>> len(pixel)  # the pixel centres with x + y <= 4
    10
    """
    V = np.asarray(V, dtype=float)
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    H, W = int(shape[0]), int(shape[1])
    parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    if len(F) and H > 0 and W > 0:
        P = V[F]                                                    # (f, 3, 2)
        e1, e2 = P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]
        det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        # Pixel-centre index ranges of each bounding box, clipped to the picture.
        lo = np.maximum(np.ceil(P.min(axis=1) - 0.5), 0).astype(np.int64)
        hi = np.minimum(np.floor(P.max(axis=1) - 0.5), [W - 1, H - 1]).astype(np.int64)
        nx, ny = hi[:, 0] - lo[:, 0] + 1, hi[:, 1] - lo[:, 1] + 1
        size = np.abs(P - P[:, :1]).max(axis=(1, 2))
        ok = (nx > 0) & (ny > 0) & (np.abs(det) > 1e-12 * size * size)
        counts = np.where(ok, nx * ny, 0)
        inv = np.zeros((len(F), 4))
        inv[ok] = np.stack([e2[ok, 1], -e2[ok, 0], -e1[ok, 1], e1[ok, 0]], axis=1) / det[ok, None]
        live = np.flatnonzero(counts)
        ends = np.cumsum(counts[live])
        start = 0
        while start < len(live):
            # A chunk of triangles whose candidate pixels fit the budget (at least one triangle).
            base = ends[start - 1] if start else 0
            stop = max(int(np.searchsorted(ends, base + _CHUNK, side="right")), start + 1)
            ts = live[start:stop]
            c = counts[ts]
            t = np.repeat(ts, c)
            local = concatenated_ranges(0, c)
            ix = lo[t, 0] + local % nx[t]
            iy = lo[t, 1] + local // nx[t]
            dx = ix + 0.5 - P[t, 0, 0]
            dy = iy + 0.5 - P[t, 0, 1]
            l1 = inv[t, 0] * dx + inv[t, 1] * dy
            l2 = inv[t, 2] * dx + inv[t, 3] * dy
            inside = (l1 >= -_EDGE_SLACK) & (l2 >= -_EDGE_SLACK) & (l1 + l2 <= 1 + _EDGE_SLACK)
            l1, l2 = l1[inside], l2[inside]
            parts.append(((iy * W + ix)[inside], t[inside], np.column_stack([1.0 - l1 - l2, l1, l2])))
            start = stop
    if not parts:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3))
    return (np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts]),
            np.vstack([p[2] for p in parts]))


def composite_fragments(pixel: np.ndarray, colour: np.ndarray, priority: np.ndarray, n_pixels: int
                        ) -> np.ndarray:
    """Composite premultiplied RGBA fragments per pixel, highest priority in front ("over").

    Parameters
    ----------
    pixel : (k,) int
        Flat pixel index of each fragment.
    colour : (k, 4) float
        Premultiplied RGBA.
    priority : (k,) float
        Front-to-back order within a pixel (higher in front; ties: later fragments in front).
    n_pixels : int

    Returns
    -------
    (n_pixels, 4) float
        Premultiplied RGBA, transparent where no fragment falls.

    Examples
    --------
    >>> out = composite_fragments(np.array([0, 0]), np.array([[0., 0, 0.5, 0.5], [1., 0, 0, 1]]),
    ...                           np.array([1.0, 0.0]), 1)
    >>> out.tolist()  # half-transparent blue over opaque red
    [[0.5, 0.0, 0.5, 1.0]]
    """
    out = np.zeros((n_pixels, 4))
    if len(pixel) == 0:
        return out
    colour = np.asarray(colour, dtype=float)
    # Most pixels have one fragment: those are copied, the rest sorted front to back.
    single = np.bincount(pixel, minlength=n_pixels)[pixel] == 1
    out[pixel[single]] = colour[single]
    many = np.flatnonzero(~single)
    if len(many) == 0:
        return out
    order = many[np.lexsort((-many, -np.asarray(priority, dtype=float)[many], pixel[many]))]
    pix, col = pixel[order], colour[order]
    start, run = runs(pix)
    rank = np.arange(len(pix)) - start[run]  # each fragment's place, front to back, among its pixel's
    transmit = np.ones(n_pixels)
    # A loop over depth layers (rarely more than two), each vectorised over pixels.
    for r in range(int(rank.max()) + 1):
        sel = rank == r
        p, c = pix[sel], col[sel]
        out[p] += transmit[p, None] * c
        transmit[p] *= 1.0 - c[:, 3]
    return out


def sample_bilinear(image: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Bilinear samples of a picture at points in pixel coordinates; transparent black outside.

    Parameters
    ----------
    image : (h, w, c) float
        Values at the pixel centres (premultiplied alpha for RGBA, so that
        colours of transparent pixels do not bleed).
    X : (k, 2) float
        Points, x right and y down; pixel ``(i, j)``'s centre is
        ``(j + 0.5, i + 0.5)``.

    Returns
    -------
    (k, c) float
        Exactly the pixel's value at a pixel centre.

    Examples
    --------
    >>> img = np.arange(4.0).reshape(2, 2, 1)
    >>> sample_bilinear(img, [[0.5, 0.5], [1.0, 0.5], [1.5, 1.5]]).ravel().tolist()
    [0.0, 0.5, 3.0]
    """
    A = np.asarray(image, dtype=float)
    # One transparent pixel of padding: points beyond the picture fade out over half a pixel.
    return _sample_padded(np.pad(A, ((1, 1), (1, 1), (0, 0))), X)


def _sample_padded(Ap: np.ndarray, X) -> np.ndarray:
    """:func:`sample_bilinear` of a picture given with one pixel of transparent padding around it."""
    X = np.asarray(X, dtype=float).reshape(-1, 2)
    h, w = Ap.shape[0] - 2, Ap.shape[1] - 2
    u = np.clip(X[:, 0] + 0.5, 0.0, w + 1.0)
    v = np.clip(X[:, 1] + 0.5, 0.0, h + 1.0)
    j0 = np.minimum(np.floor(u).astype(np.int64), w)
    i0 = np.minimum(np.floor(v).astype(np.int64), h)
    fu = (u - j0)[:, None]
    fv = (v - i0)[:, None]
    return ((1 - fv) * ((1 - fu) * Ap[i0, j0] + fu * Ap[i0, j0 + 1])
            + fv * ((1 - fu) * Ap[i0 + 1, j0] + fu * Ap[i0 + 1, j0 + 1]))


def _to_uint8(premultiplied: np.ndarray, fill: np.ndarray | None) -> np.ndarray:
    """(h, w, 4) premultiplied float -> straight-alpha uint8, composited over ``fill`` when given."""
    rgb, a = premultiplied[..., :3], premultiplied[..., 3:]
    if fill is not None:
        rgb = rgb + (1.0 - a) * fill
        a = np.ones_like(a)
    else:
        rgb = np.divide(rgb, a, out=np.zeros_like(rgb), where=a > 1e-12)
    out = np.concatenate([rgb, a], axis=-1)
    return np.clip(np.rint(out * 255.0), 0, 255).astype(np.uint8)


@dataclass(frozen=True)
class DeformedImage:
    """A picture rendered from a deformed mesh.

    Attributes
    ----------
    image : (H, W, 4) uint8
        RGBA, straight (not premultiplied) alpha.
    origin : (2,) float
        Pixel coordinates, in the input's frame, of the output's top-left
        corner: ``(0, 0)`` unless the canvas was fitted to the deformed shape.
    vertices : (n, 2) float
        The deformed mesh vertices in the input's frame.
    covered : (H, W) bool
        Pixels whose centre some deformed triangle covers.
    """

    image: np.ndarray
    origin: np.ndarray
    vertices: np.ndarray
    covered: np.ndarray


class ImageDeformer:
    """A picture meshed along its silhouette with weights of a rig, ready to be posed.

    Parameters
    ----------
    image : (h, w, 4), (h, w, 3) or (h, w) uint8
        The picture (see :func:`read_png`).
    rig : Rig
        Handles in the picture's pixel coordinates (x right, y down, origin
        at the top-left corner); 3-D joints must have constant z.
    method : str
        Weight method (:func:`bbweights.methods.method_names`).
    threshold : float
        Pictures with transparency: alpha above this is the figure.
    background : None, str or (3,) float
        Opaque pictures: the background colour (None: the corners' colour).
    tolerance : float
        Opaque pictures: colour distance (0..1, largest channel) from the
        background above which a pixel is the figure.
    simplify : float
        Outline simplification tolerance in pixels (Douglas-Peucker).
    margin : float
        Pixels the figure is grown by before tracing, so that the mesh
        covers its anti-aliased edge.
    keep : {"largest", "all"}
        Mesh the largest connected part of the figure, or all parts (each
        then needs a handle).
    max_area : float or None
        Largest triangle area in square pixels; None means the silhouette's
        area / 1500 (a few thousand triangles).
    min_angle : float
        Smallest triangle angle in degrees (Triangle's quality bound).
    top_k : int or None
        Skin with each vertex's ``top_k`` largest weights only
        (:class:`bbweights.deform.LinearBlendSkinning`); None keeps all.
    weights_options : dict or None
        Passed to :func:`bbweights.pipeline.compute_weights` (``order``,
        ``solver``, ``progress``, ``stage``, ...).

    Attributes
    ----------
    image : (h, w, 4) uint8
    background : (3,) float or None
        The background colour of an opaque picture; None with transparency.
    silhouette : Silhouette
    vertices : (n, 2) float
        Rest mesh vertices (outline points, then handle points, then Steiner points).
    triangles : (t, 3) int
    weights : (n, m) float
    rig_weights : RigWeights
    rig : Rig
        The rig in 2-D.

    Raises
    ------
    MeshError
        No silhouette found.
    RigError
        A handle outside the silhouette.
    InputError
        Bad options.

    Examples
    --------
    >>> from bbweights.examples import gingerbread_image
    >>> ex = gingerbread_image(96)
    >>> d = ImageDeformer(ex.image, ex.rig)
    >>> out = d.deform(d.identity())
    >>> out.image.shape == ex.image.shape
    True
    """

    def __init__(self, image, rig: Rig, *, method: str = "bbw", threshold: float = 0.5, background=None,
                 tolerance: float = 0.1, simplify: float = 1.0, margin: float = 2.0, keep: str = "largest",
                 max_area: float | None = None, min_angle: float = 30.0, top_k: int | None = None,
                 weights_options: dict | None = None):
        from ..domain import triangulate_outline
        from ..domain.silhouette import foreground_mask, trace_silhouette
        from ..io import MeshData
        from ..pipeline import compute_weights

        A = np.asarray(image)
        if A.ndim == 2:
            A = A[:, :, None]
        if A.ndim != 3 or A.shape[2] not in (1, 3, 4) or A.dtype != np.uint8:
            raise InputError(f"image must be an (h, w), (h, w, 3) or (h, w, 4) uint8 array, got "
                             f"{A.shape} {A.dtype}")
        if A.shape[2] == 1:
            A = np.repeat(A, 3, axis=2)
        if A.shape[2] == 3:
            A = np.concatenate([A, np.full(A.shape[:2] + (1,), 255, np.uint8)], axis=2)
        self.image = A
        self.rig = _rig_2d(rig)
        fg, bg = foreground_mask(A, threshold=threshold, background=background, tolerance=tolerance)
        self.background = bg
        self.silhouette = trace_silhouette(fg, simplify=simplify, margin=margin, keep=keep)
        if max_area is None:
            max_area = max(self.silhouette.area / DEFAULT_TRIANGLES, 1.0)
        V, F = triangulate_outline(self.silhouette.outline, self.silhouette.segments, rig=self.rig,
                                   max_area=max_area, min_angle=min_angle)
        if len(self.silhouette.loops) > 1:
            _check_every_part_has_a_handle(V, F, self.rig)
        self.rig_weights = compute_weights(MeshData(vertices=V, triangles=F), self.rig, method,
                                           **dict(weights_options or {}))
        self.vertices = self.rig_weights.domain.vertices
        self.triangles = self.rig_weights.domain.elements
        self.weights = self.rig_weights.weights
        T = A.astype(float) / 255.0
        if bg is not None:
            # An opaque picture: the figure is what differs from the background, so the
            # background becomes transparent (it is filled in again when rendering).
            T[:, :, 3] = fg
        T[:, :, :3] *= T[:, :, 3:]
        self._texture = np.pad(T, ((1, 1), (1, 1), (0, 0)))  # premultiplied, padded for sampling
        from .lbs import LinearBlendSkinning

        self._skinning = LinearBlendSkinning(self.vertices, self.weights, top_k=top_k)

    def identity(self) -> np.ndarray:
        """(m, 2, 3) identity transforms: the rest pose."""
        from .transforms import identity_transforms

        return identity_transforms(self.rig.n_handles, 2)

    def deform(self, transforms, *, fit: bool = False, fill="auto") -> DeformedImage:
        """Render the picture with the handles moved by ``transforms``.

        Parameters
        ----------
        transforms : (m, 2, 3) or (m, 3, 3) float
            One affine transform per weight column (point handles, then
            bones), in pixel coordinates, e.g. from
            :func:`bbweights.deform.read_pose` or
            :func:`bbweights.deform.handle_transforms`.
        fit : bool
            Size the canvas to the deformed shape's bounds (see
            ``DeformedImage.origin``) instead of the input's size.
        fill : "auto", "transparent", str or (3,) float
            Where nothing covers: "auto" is transparent for a picture with
            transparency and its background colour for an opaque one; or a
            colour (see :func:`bbweights.domain.parse_colour`) the result is
            composited over.

        Returns
        -------
        DeformedImage

        Raises
        ------
        InputError
            Transforms of the wrong shape or not finite; a bad ``fill``.
        """
        from ..domain.silhouette import parse_colour
        from .transforms import as_transforms

        T = as_transforms(transforms, self.rig.n_handles, 2)
        if isinstance(fill, str) and fill == "auto":
            colour = self.background
        elif isinstance(fill, str) and fill == "transparent":
            colour = None
        else:
            colour = parse_colour(fill)
        Vd = np.asarray(self._skinning.deform(T), dtype=float)
        h, w = self.image.shape[:2]
        if fit:
            lo = np.floor(Vd.min(axis=0))
            hi = np.ceil(Vd.max(axis=0))
            origin = lo
            shape = (int(hi[1] - lo[1]), int(hi[0] - lo[0]))
        else:
            origin = np.zeros(2)
            shape = (h, w)
        pixel, tri, bary = rasterize_triangles(Vd - origin, self.triangles, shape)
        rest = np.einsum("kc,kcd->kd", bary, self.vertices[self.triangles[tri]])
        # A centre on a shared edge comes once per triangle: the same point of the picture twice.
        shared = np.flatnonzero(np.bincount(pixel, minlength=shape[0] * shape[1])[pixel] > 1)
        key = np.column_stack([pixel[shared], np.rint(rest[shared] * 1e4).astype(np.int64)])
        _, once = unique_rows(key, return_index=True)
        keep = np.ones(len(pixel), bool)
        keep[shared] = False
        keep[shared[once]] = True
        pixel, tri, rest = pixel[keep], tri[keep], rest[keep]
        # Where the shape folds onto itself, the parts that moved most are in front.
        moved = np.linalg.norm(Vd - self.vertices, axis=1)[self.triangles].mean(axis=1)
        out = composite_fragments(pixel, _sample_padded(self._texture, rest), moved[tri],
                                  shape[0] * shape[1])
        covered = np.zeros(shape[0] * shape[1], bool)
        covered[pixel] = True
        out, covered = out.reshape(shape + (4,)), covered.reshape(shape)
        return DeformedImage(image=_to_uint8(out, colour), origin=origin, vertices=Vd, covered=covered)


def _check_every_part_has_a_handle(V: np.ndarray, F: np.ndarray, rig: Rig) -> None:
    """Raise RigError if a connected part of the mesh holds no handle (its weights would be undefined)."""
    from ..geometry import connected_parts
    from ..rig import boundary_conditions

    k, label = connected_parts(F, len(V))
    if k == 1:
        return
    held = np.zeros(k, bool)
    held[label[boundary_conditions(V, rig, warn_partial=False).b]] = True
    if not held.all():
        part = int(np.flatnonzero(~held)[0])
        x, y = V[label == part].mean(axis=0)
        raise RigError(f"rig: {int((~held).sum())} of the {k} separate parts of the figure hold no handle "
                       f"(one is around pixel ({x:.0f}, {y:.0f})): give each part a handle, or mesh only the "
                       f"largest part (keep='largest')")


def _rig_2d(rig: Rig) -> Rig:
    if not isinstance(rig, Rig):
        raise RigError(f"rig must be a bbweights.rig.Rig, got {type(rig).__name__}")
    if rig.dim == 2:
        return rig
    z = rig.joints[:, 2]
    if np.ptp(z) > 1e-9 * max(1.0, float(np.abs(rig.joints).max())):
        raise RigError(f"a rig for a picture must be planar, but its joints' z ranges over {np.ptp(z):.6g}")
    return Rig(joints=rig.joints[:, :2], bones=rig.bones, cage_edges=rig.cage_edges,
               pseudo_edges=rig.pseudo_edges)


def deform_image(image, rig: Rig, transforms, *, fit: bool = False, fill="auto", **options) -> DeformedImage:
    """One call: mesh ``image``'s silhouette, compute weights of ``rig`` and render it posed by ``transforms``.

    ``options`` go to :class:`ImageDeformer`; ``fit`` and ``fill`` to
    :meth:`ImageDeformer.deform`. To render several poses, build the
    :class:`ImageDeformer` once.

    Examples
    --------
    >>> from bbweights.examples import gingerbread_image
    >>> ex = gingerbread_image(96)
    >>> A = np.zeros((ex.rig.n_handles, 2, 3)); A[:, 0, 0] = A[:, 1, 1] = 1; A[:, 0, 2] = 5
    >>> out = deform_image(ex.image, ex.rig, A)
    >>> bool((out.image[:, 5:] == ex.image[:, :-5]).mean() > 0.95)
    True
    """
    return ImageDeformer(image, rig, **options).deform(transforms, fit=fit, fill=fill)
