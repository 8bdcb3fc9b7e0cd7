"""The viewer's scene: the shape drawn in weight bands, the skeleton, and the camera that frames them.

viser meshes have one colour each, so a weight field is drawn as bands: the
faces are split by their mean weight into :data:`LEVELS` levels of a
perceptual colormap, one mesh per level (a stepped colour scale, which also
reads as iso-lines of the weight). Everything here is drawn in 3-D scene
coordinates: a 2-D shape lies in the plane z = 0.
"""
from __future__ import annotations

import numpy as np

from ..errors import InputError

__all__ = ["LEVELS", "COLORMAP", "band_colors", "face_bands", "shown_surface", "frame_camera", "ShapeScene"]

#: Colour levels of the weight bands.
LEVELS = 32
#: The colormap of the weight bands (perceptually uniform).
COLORMAP = "viridis"
# Neither in viridis nor among the gizmos' axis colours (red, green, blue).
SKELETON_COLOR = (235, 235, 235)
SELECTED_COLOR = (20, 20, 20)   # the chosen bone: dark on its own bright weight


def band_colors(levels: int = LEVELS, colormap: str = COLORMAP) -> np.ndarray:
    """(levels, 3) uint8: the colour of each weight band, sampled at the band centres.

    Band ``k`` holds the faces whose mean weight lies in ``[k, k+1) / levels``
    (weight 1 in the last band).

    Examples
    --------
    >>> band_colors(4).shape
    (4, 3)
    """
    from matplotlib import colormaps

    rgba = colormaps[colormap]((np.arange(levels) + 0.5) / levels)
    return np.round(rgba[:, :3] * 255).astype(np.uint8)


def face_bands(values: np.ndarray, levels: int = LEVELS) -> np.ndarray:
    """(f,) int: the band of each face value ``(f,) float`` (clipped to [0, 1]).

    Examples
    --------
    >>> face_bands(np.array([-0.5, 0.0, 0.49, 0.5, 1.0, 2.0]), 2).tolist()
    [0, 0, 0, 1, 1, 1]
    """
    return np.minimum((np.clip(values, 0.0, 1.0) * levels).astype(np.int64), levels - 1)


def shown_surface(mesh) -> tuple[np.ndarray, np.ndarray, int]:
    """``(V (n, 3) rest positions in the scene, F (f, 3) drawn triangles, d)`` of a MeshData.

    A tet mesh is drawn by its boundary, a 2-D mesh flat at z = 0.

    Raises
    ------
    InputError
        The mesh has neither triangles nor tetrahedra.
    """
    from .figures import boundary_faces

    if mesh.is_volume:
        V = mesh.vertices
        return V, boundary_faces(mesh.tetrahedra, V), 3
    if len(mesh.triangles) == 0:
        raise InputError(f"the mesh{' ' + mesh.path if mesh.path else ''} has no triangles or tetrahedra to show")
    if mesh.dim == 2:
        V = np.column_stack([mesh.vertices[:, :2], np.zeros(len(mesh.vertices))])
        return V, mesh.triangles, 2
    return mesh.vertices, mesh.triangles, 3


def frame_camera(server, V3: np.ndarray, dim: int) -> None:
    """Point the page's initial camera at the shape ``V3 (n, 3)``, its largest side facing the camera.

    It looks along the shape's thinnest axis (z for a flat shape), with y up
    (z when looking along y) and the third axis pointing right; the page
    orbits about that up direction.
    """
    lo, hi = V3.min(axis=0), V3.max(axis=0)
    centre, diag = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    axis = 2 if dim == 2 else int(np.argmin(hi - lo))
    up = 2 if axis == 1 else 1
    side = 1.0 if axis == 2 else -1.0
    server.scene.set_up_direction("+" + "xyz"[up])
    fov = np.deg2rad(50.0)
    # Far enough to fit the shape's width on a canvas of aspect 0.85 (the panel takes a side) and its height.
    extent = hi - lo
    across = extent[3 - axis - up]
    distance = 0.55 * max(across / 0.85, extent[up]) / np.tan(fov / 2) + 0.5 * extent[axis]
    camera = server.initial_camera
    camera.fov = fov
    camera.look_at = tuple(centre)
    camera.up = tuple(np.eye(3)[up])
    camera.position = tuple(centre + side * np.eye(3)[axis] * distance)
    camera.near = 1e-3 * diag
    camera.far = 100.0 * diag


class ShapeScene:
    """The shape, coloured by one weight column in bands, and the posed skeleton, on a viser server.

    Not thread-safe: the caller serialises calls (the viewer holds its lock).

    Parameters
    ----------
    server : viser.ViserServer
    faces : (f, 3) int
        The triangles drawn.
    rig : Rig
        The handles, in the shape's dimension (its bones are drawn as lines).
    dim : int
        The shape's dimension (2: drawn flat, both sides; 3: front faces).
    extent : float
        The shape's diagonal (a flat skeleton is lifted off the shape by 1e-3 of it).

    Attributes
    ----------
    face_bands : (f,) int
        Each face's band in the column shown.
    """

    def __init__(self, server, faces: np.ndarray, rig, dim: int, extent: float):
        self.server, self.faces, self.rig, self.dim = server, faces, rig, dim
        self.palette = band_colors()
        self.face_bands = np.zeros(len(faces), np.int64)
        self.opacity = 1.0
        self._lift = 1e-3 * extent if dim == 2 else 0.0
        self._bands: list[tuple[object, np.ndarray]] = []  # (viser mesh, the scene vertices it holds)
        self._skeleton = None

    @property
    def face_colors(self) -> np.ndarray:
        """(f, 3) uint8: each face's colour on the page (its weight band's colour)."""
        return self.palette[self.face_bands]

    def draw_skeleton(self, A: np.ndarray) -> None:
        """Draw the bones (if any) posed by the handle transforms ``A (m, d, d+1)``."""
        if len(self.rig.bones):
            self._skeleton = self.server.scene.add_line_segments(
                "/skeleton", self.bone_segments(A), colors=SKELETON_COLOR, thickness=3.0, thickness_units="screen")

    def bone_segments(self, A: np.ndarray) -> np.ndarray:
        """(nb, 2, 3) float32: the posed bones' end points (in front of a flat shape)."""
        d, BE = self.dim, self.rig.bones
        ends = self.rig.joints[BE]                                             # (nb, 2, d)
        posed = np.einsum("eij,ekj->eki", A[-len(BE):, :, :d], ends) + A[-len(BE):, None, :, d]
        out = np.zeros((len(BE), 2, 3), dtype=np.float32)
        out[:, :, :d] = posed
        out[:, :, 2] += self._lift
        return out

    def show_weight(self, W: np.ndarray, j: int, V3: np.ndarray) -> None:
        """Split the faces into bands of column ``j`` of ``W (n, m)`` and redraw them at ``V3 (n, 3)``.

        The bones of column ``j`` (if it is a bone handle) are drawn dark.
        """
        bands = face_bands(W[self.faces, j].mean(axis=1), LEVELS)
        self.face_bands = bands
        with self.server.atomic():
            for mesh, _ in self._bands:
                mesh.remove()
            self._bands = []
            for k in np.unique(bands):
                Fk = self.faces[bands == k]
                ids, local = np.unique(Fk, return_inverse=True)
                mesh = self.server.scene.add_mesh_simple(
                    f"/shape/band{k:02d}", V3[ids], local.reshape(-1, 3), color=tuple(self.palette[k]),
                    side="double" if self.dim == 2 else "front", cast_shadow=False, receive_shadow=False,
                    opacity=self._shown_opacity())
                self._bands.append((mesh, ids))
        if self._skeleton is not None:
            p = len(self.rig.point_handles)
            colors = np.tile(np.array(SKELETON_COLOR, np.uint8), (len(self.rig.bones), 2, 1))
            selected = np.flatnonzero(self.rig.bone_groups == j - p) if j >= p else []
            colors[selected] = SELECTED_COLOR
            self._skeleton.colors = colors

    def move(self, V3: np.ndarray, A: np.ndarray) -> None:
        """Move the drawn shape to ``V3 (n, 3)`` and the skeleton to the pose ``A (m, d, d+1)``."""
        with self.server.atomic():
            for mesh, ids in self._bands:
                mesh.vertices = V3[ids]
            if self._skeleton is not None:
                self._skeleton.points = self.bone_segments(A)

    def set_opacity(self, opacity: float) -> None:
        """Draw the shape with this opacity (1: opaque)."""
        self.opacity = float(opacity)
        for mesh, _ in self._bands:
            mesh.opacity = self._shown_opacity()

    def _shown_opacity(self) -> float | None:
        return None if self.opacity >= 1.0 else self.opacity
