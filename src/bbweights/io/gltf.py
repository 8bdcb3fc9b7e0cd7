"""glTF 2.0 export of a skinned mesh: the shape's surface, one joint per weight column, the weights.

What a glTF reader finds (``m`` weight columns, ``k = min(influences, m)``):

* **scene** ``[skeleton, mesh]``: node 0 ``"skeleton"`` (no joint, at the origin) holds the joint
  hierarchy; the last node holds the mesh and the skin, at the scene root with no transform (the
  skinned mesh follows the joints only).
* **joints**: ``skin.joints[j]`` is node ``1 + j``, the joint of **weight column j** (point handles in
  joint order, then bones in edge order: the rig's column order), named ``rig.handle_names()[j]``.
  A bone's joint sits at its tail ``C[BE[e, 0]]`` and is a child of its parent bone's joint
  (:meth:`~bbweights.rig.Rig.bone_parents`), its translation relative to it; root bones and point handles
  (placed at their joint) are children of ``"skeleton"``, which is ``skin.skeleton``. Rest rotations are
  the identity, so ``inverseBindMatrices[j]`` is the translation by ``-p_j``, the inverse of joint
  ``j``'s rest global transform.
* **mesh**: one triangle primitive with ``POSITION`` (float, with min/max), ``NORMAL`` (unit,
  area-weighted; ``+z`` in 2-D), ``indices``, and ``JOINTS_s`` / ``WEIGHTS_s`` for ``s < ceil(k / 4)``:
  each vertex's ``k`` largest weights in decreasing order, renormalised to sum to one; slots past ``k``
  and slots whose weight quantizes to zero hold joint 0 and weight 0. 2-D shapes lie in ``z = 0``, their
  triangles turned to face ``+z`` (and the material is double-sided); a tet mesh exports its boundary
  triangles (:func:`bbweights.geometry.boundary_faces`). Only vertices that some triangle uses are
  written: :attr:`GltfExport.vertices` says which input rows they are, in order.
* **weights** are stored as ``unsigned_short`` normalized integers by default (``unsigned_byte`` and
  ``float`` on request), rounded by largest remainders so that the integers of each vertex sum exactly
  to 65535 (255): the stored weights sum to one without rounding error.

Files: ``.glb`` is the binary container (JSON chunk padded with spaces, BIN chunk with zeros, both to 4
bytes). ``.gltf`` is one self-contained JSON file whose buffer is embedded as a base64
``data:application/octet-stream`` URI (a third larger than ``.glb``, but no sidecar file to lose).
"""
from __future__ import annotations

import base64
import json
import os
import struct
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .._arrays import index_array
from ..errors import FormatError, InputError
from ..geometry import boundary_faces, simplex_signed_volumes
from .files import as_path, atomic_write

if TYPE_CHECKING:  # io sits below rig in the layering: the rig is only read through its public methods
    from ..rig import Rig

__all__ = ["GltfExport", "write_gltf", "write_skeleton_gltf", "skin_weights", "WEIGHT_TYPES", "GLTF_EXTENSIONS"]

#: Extensions :func:`write_gltf` writes.
GLTF_EXTENSIONS = (".glb", ".gltf")
#: Storage of the weights: glTF component type and the integer that stands for 1 (None: float).
WEIGHT_TYPES = {"unsigned_short": (5123, 65535), "unsigned_byte": (5121, 255), "float": (5126, None)}

_FLOAT, _UBYTE, _USHORT, _UINT = 5126, 5121, 5123, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
# Weights below this are reported when clipped to zero (glTF weights are non-negative); smaller ones
# are solver round-off.
_NEGATIVE_WARN = 1e-4


@dataclass(frozen=True, eq=False)
class GltfExport:
    """What :func:`write_gltf` wrote.

    Attributes
    ----------
    path : str
        The file.
    vertices : (k,) int
        Input vertex rows written, in the file's vertex order (the vertices the triangles use).
    triangles : int
        Number of triangles.
    joints : list of str
        Joint names, ``skin.joints`` order (= weight column order).
    influences : int
        Weights kept per vertex (``min(influences, m)``).
    sets : int
        Number of ``JOINTS_s`` / ``WEIGHTS_s`` attribute pairs.
    weight_type : str
        ``"unsigned_short"``, ``"unsigned_byte"`` or ``"float"``.
    max_dropped : float
        Largest share of a vertex's weight left out by keeping only ``influences`` weights (0 when
        every vertex has at most that many non-zero weights).
    min_weight : float
        Smallest input weight (negative ones are written as 0).
    """

    path: str
    vertices: np.ndarray
    triangles: int
    joints: list
    influences: int
    sets: int
    weight_type: str
    max_dropped: float
    min_weight: float


# ---------------------------------------------------------------------- weights

def skin_weights(W, influences: int = 4, weight_type: str = "unsigned_short") -> tuple[np.ndarray, np.ndarray, float]:
    """Each row's largest weights, renormalised and quantized as glTF stores them.

    Parameters
    ----------
    W : (n, m) float
        Weights, one column per joint; negative values count as 0.
    influences : int
        Weights kept per vertex (>= 1); ``k = min(influences, m)``.
    weight_type : str
        ``"unsigned_short"`` / ``"unsigned_byte"``: integers in ``[0, 65535]`` / ``[0, 255]`` whose
        rows sum exactly to that maximum (largest-remainder rounding); ``"float"``: float32 rows
        summing to one within float32 rounding.

    Returns
    -------
    joints : (n, 4 * s) int64
        Column indices of the kept weights, largest first; 0 in unused slots. ``s = ceil(k / 4)``.
    weights : (n, 4 * s) uint16, uint8 or float32
        Their weights, 0 in unused slots and where a weight rounds to 0.
    max_dropped : float
        Largest share of a row's (non-negative) weight left out.

    Raises
    ------
    InputError
        ``W`` not a finite (n, m) array, a row with no positive weight, ``influences < 1``, an unknown
        ``weight_type``.

    Examples
    --------
    >>> J, Q, dropped = skin_weights([[0.5, 0.3, 0.2]], influences=2, weight_type="unsigned_byte")
    >>> J.tolist(), Q.tolist(), round(dropped, 3)
    ([[0, 1, 0, 0]], [[159, 96, 0, 0]], 0.2)
    """
    W = np.asarray(W, dtype=float)
    if W.ndim != 2 or W.shape[1] == 0:
        raise InputError(f"W must have shape (n, m) with m >= 1, got {W.shape}")
    if not np.all(np.isfinite(W)):
        raise InputError(f"W has a NaN or infinite weight (row {int(np.flatnonzero(~np.isfinite(W).all(1))[0])})")
    if isinstance(influences, bool) or not isinstance(influences, (int, np.integer)) or influences < 1:
        raise InputError(f"influences must be an integer >= 1, got {influences!r}")
    if weight_type not in WEIGHT_TYPES:
        raise InputError(f"weight_type must be one of {', '.join(WEIGHT_TYPES)}, got {weight_type!r}")
    n, m = W.shape
    k = min(int(influences), m)
    slots = 4 * -(-k // 4)
    Wp = np.maximum(W, 0.0)
    # Largest first; the stable sort keeps the lower column first among equal weights.
    order = np.argsort(-Wp, axis=1, kind="stable")[:, :k]
    top = np.take_along_axis(Wp, order, axis=1)
    total = Wp.sum(axis=1)
    kept = top.sum(axis=1)
    empty = kept <= 0
    if empty.any():
        raise InputError(f"W: vertex {int(np.flatnonzero(empty)[0])} has no positive weight, so no joint moves it")
    max_dropped = float(np.max(1.0 - kept / total)) if k < m else 0.0
    w = top / kept[:, None]

    _, one = WEIGHT_TYPES[weight_type]
    if one is None:
        q = w.astype(np.float32)
        # The largest weight absorbs the float32 rounding of the others.
        q[:, 0] = np.float32(1.0 - q[:, 1:].astype(np.float64).sum(axis=1))
        zero = q == 0
    else:
        scaled = w * one
        q = np.floor(scaled).astype(np.int64)
        short = one - q.sum(axis=1)           # units still to hand out, 0 <= short <= k
        frac = np.where(w > 0, scaled - q, -1.0)  # slots with no weight get none
        rank = np.empty_like(q)
        np.put_along_axis(rank, np.argsort(-frac, axis=1, kind="stable"), np.arange(k)[None, :], axis=1)
        eligible = (w > 0).sum(axis=1)
        give = np.minimum(short, eligible)
        q += rank < give[:, None]
        q[:, 0] += short - give               # only reachable through round-off; keeps the sum exact
        zero = q == 0
        q = q.astype(np.uint16 if one == 65535 else np.uint8)
    joints = np.where(zero, 0, order)
    pad = slots - k
    joints = np.pad(joints, ((0, 0), (0, pad)))
    q = np.pad(q, ((0, 0), (0, pad)))
    return joints, q, max_dropped


# ---------------------------------------------------------------------- skeleton

def _skeleton(rig: "Rig", planar: bool) -> tuple[np.ndarray, np.ndarray, list]:
    """Joint positions (m, 3), parent column (m,) (-1: child of the skeleton root) and names, by column.

    With a planar (2-D) mesh the joints go to z = 0 too (a 3-column rig's z is dropped, as
    :func:`bbweights.rig.boundary_conditions` does).
    """
    C = np.asarray(rig.joints, dtype=float)
    if C.shape[1] == 2 or planar:
        C = np.column_stack([C[:, :2], np.zeros(len(C))])
    P = np.asarray(rig.point_handles)
    BE = np.asarray(rig.bones).reshape(-1, 2)
    p = len(P)
    positions = np.vstack([C[P].reshape(-1, 3), C[BE[:, 0]].reshape(-1, 3)])
    parent_bone = np.asarray(rig.bone_parents(), dtype=np.int64)
    parents = np.concatenate([np.full(p, -1), np.where(parent_bone >= 0, parent_bone + p, -1)])
    return positions, parents.astype(np.int64), list(rig.handle_names())


# ---------------------------------------------------------------------- surface

def _surface(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """(positions (k, 3), triangles into them, input rows used, planar) of a triangle or tet mesh."""
    planar = V.shape[1] == 2
    if F.shape[1] == 4:
        if planar:
            raise InputError("F: tetrahedra need 3-D vertices, but V has 2 columns")
        F = boundary_faces(F, V)
    elif planar:
        # Face +z: a viewer culls back faces, and a 2-D mesh is seen from +z.
        F = np.where((simplex_signed_volumes(V, F) < 0)[:, None], F[:, [0, 2, 1]], F)
    if len(F) == 0:
        raise InputError("F: the mesh has no triangles to export")
    used, tri = np.unique(F, return_inverse=True)
    X = V[used]
    if planar:
        X = np.column_stack([X, np.zeros(len(X))])
    return X, tri.reshape(-1, 3).astype(np.int64), used, planar


def _normals(X: np.ndarray, F: np.ndarray, planar: bool) -> np.ndarray:
    """(k, 3) unit area-weighted vertex normals; +z where they vanish (and for planar shapes)."""
    N = np.zeros_like(X)
    if not planar:
        face = np.cross(X[F[:, 1]] - X[F[:, 0]], X[F[:, 2]] - X[F[:, 0]])
        for c in range(3):
            np.add.at(N, F[:, c], face)
    length = np.linalg.norm(N, axis=1)
    ok = length > 1e-300
    N[ok] /= length[ok, None]
    N[~ok] = (0.0, 0.0, 1.0)
    return N


# ---------------------------------------------------------------------- file

class _Buffer:
    """One binary buffer: views appended at 4-byte boundaries, with their accessors."""

    def __init__(self):
        self.chunks: list[bytes] = []
        self.size = 0
        self.views: list[dict] = []
        self.accessors: list[dict] = []

    def add(self, data: np.ndarray, component: int, kind: str, target: int | None = None,
            normalized: bool = False, minmax: bool = False) -> int:
        """Append ``data`` (count, width) as a view and an accessor; the accessor's index."""
        data = np.ascontiguousarray(data)
        raw = data.tobytes()
        view = {"buffer": 0, "byteOffset": self.size, "byteLength": len(raw)}
        if target is not None:
            view["target"] = target
        if target == _ARRAY_BUFFER:
            # Vertex attributes: strides are multiples of 4 here (vec3 float, vec4 of 1/2/4 bytes).
            view["byteStride"] = data.shape[1] * data.itemsize
        self.chunks.append(raw + b"\0" * (-len(raw) % 4))
        self.size += len(self.chunks[-1])
        self.views.append(view)
        acc = {"bufferView": len(self.views) - 1, "componentType": component, "count": int(len(data)),
               "type": kind}
        if normalized:
            acc["normalized"] = True
        if minmax:
            acc["min"] = [float(v) for v in data.min(axis=0)]
            acc["max"] = [float(v) for v in data.max(axis=0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def bytes(self) -> bytes:
        return b"".join(self.chunks)


def _document(X, F, N, joints, weights, weight_type, positions, parents, names, planar,
              animations: dict | None = None) -> tuple[dict, bytes]:
    """The glTF document and buffer of one skinned mesh; ``animations`` as for :func:`write_skeleton_gltf`."""
    from .. import __version__

    buf = _Buffer()
    attributes = {
        "POSITION": buf.add(X.astype(np.float32), _FLOAT, "VEC3", _ARRAY_BUFFER, minmax=True),
        "NORMAL": buf.add(N.astype(np.float32), _FLOAT, "VEC3", _ARRAY_BUFFER),
    }
    m = len(names)
    joint_dtype, joint_type = (np.uint8, _UBYTE) if m <= 256 else (np.uint16, _USHORT)
    weight_component, one = WEIGHT_TYPES[weight_type]
    for s in range(joints.shape[1] // 4):
        cols = slice(4 * s, 4 * s + 4)
        attributes[f"JOINTS_{s}"] = buf.add(joints[:, cols].astype(joint_dtype), joint_type, "VEC4", _ARRAY_BUFFER)
        attributes[f"WEIGHTS_{s}"] = buf.add(weights[:, cols], weight_component, "VEC4", _ARRAY_BUFFER,
                                             normalized=one is not None)
    index_dtype, index_type = (np.uint16, _USHORT) if len(X) <= 65535 else (np.uint32, _UINT)
    indices = buf.add(F.reshape(-1, 1).astype(index_dtype), index_type, "SCALAR", _ELEMENT_ARRAY_BUFFER)
    # Column-major 4x4 translations by -p_j.
    ibm = np.zeros((m, 4, 4), dtype=np.float32)
    ibm[:, [0, 1, 2, 3], [0, 1, 2, 3]] = 1.0
    ibm[:, 3, :3] = -positions
    inverse_bind = buf.add(ibm.reshape(m, 16), _FLOAT, "MAT4")

    # Node 0: the skeleton root; nodes 1..m: the joints by column; node m + 1: the skinned mesh.
    nodes: list[dict] = [{"name": "skeleton", "children": []}]
    for j in range(m):
        origin = positions[parents[j]] if parents[j] >= 0 else np.zeros(3)
        node = {"name": names[j]}
        t = positions[j] - origin
        if np.any(t != 0):
            node["translation"] = [float(v) for v in t]
        nodes.append(node)
    for j in range(m):
        nodes[parents[j] + 1 if parents[j] >= 0 else 0].setdefault("children", []).append(1 + j)
    nodes.append({"name": "mesh", "mesh": 0, "skin": 0})
    anims = []
    for name, channels in (animations or {}).items():
        samplers, chans = [], []
        for j, (times, quats) in channels.items():
            times = np.asarray(times, dtype=np.float32).reshape(-1, 1)
            quats = np.asarray(quats, dtype=float).reshape(-1, 4)
            if not (0 <= int(j) < m) or len(times) != len(quats) or len(times) == 0 \
                    or np.any(np.diff(times[:, 0]) <= 0):
                raise InputError(f"animations[{name!r}][{j}]: need a joint index and increasing times, one "
                                 "quaternion per time")
            quats = (quats / np.linalg.norm(quats, axis=1, keepdims=True)).astype(np.float32)
            samplers.append({"input": buf.add(times, _FLOAT, "SCALAR", minmax=True),
                             "output": buf.add(quats, _FLOAT, "VEC4"), "interpolation": "LINEAR"})
            chans.append({"sampler": len(samplers) - 1, "target": {"node": 1 + int(j), "path": "rotation"}})
        anims.append({"name": str(name), "samplers": samplers, "channels": chans})
    doc = {
        "asset": {"version": "2.0", "generator": f"bbweights {__version__}"},
        "scene": 0,
        "scenes": [{"nodes": [0, m + 1]}],
        "nodes": nodes,
        "skins": [{"name": "rig", "joints": list(range(1, m + 1)), "skeleton": 0,
                   "inverseBindMatrices": inverse_bind}],
        "meshes": [{"name": "mesh", "primitives": [{"attributes": attributes, "indices": indices,
                                                    "material": 0, "mode": 4}]}],
        "materials": [{"name": "bbw", "doubleSided": bool(planar),
                       "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.8, 0.8, 1.0],
                                                "metallicFactor": 0.0, "roughnessFactor": 0.9}}],
        "accessors": buf.accessors,
        "bufferViews": buf.views,
        "buffers": [{"byteLength": buf.size}],
    }
    if anims:
        doc["animations"] = anims
    return doc, buf.bytes()


def _glb(doc: dict, binary: bytes) -> bytes:
    text = json.dumps(doc, separators=(",", ":"), allow_nan=False).encode("utf-8")
    text += b" " * (-len(text) % 4)
    binary += b"\0" * (-len(binary) % 4)
    total = 12 + 8 + len(text) + 8 + len(binary)
    return b"".join([struct.pack("<4sII", b"glTF", 2, total),
                     struct.pack("<I4s", len(text), b"JSON"), text,
                     struct.pack("<I4s", len(binary), b"BIN\0"), binary])


def _gltf_path(path) -> str:
    """``path`` as a string, or FormatError unless it ends in ``.glb`` or ``.gltf`` (InputError: not a path)."""
    path = as_path(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in GLTF_EXTENSIONS:
        raise FormatError(f"unknown glTF format '{ext or '(no extension)'}': supported extensions are "
                          f"{', '.join(GLTF_EXTENSIONS)}", path)
    return path


def _write_document(path: str, doc: dict, binary: bytes) -> None:
    """Write ``doc`` with its buffer ``binary`` as ``.glb``, or ``.gltf`` with a data URI, atomically."""
    if os.path.splitext(path)[1].lower() == ".glb":
        data = _glb(doc, binary)
    else:
        doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(binary).decode("ascii")
        data = json.dumps(doc, indent=1, allow_nan=False).encode("utf-8")

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            fh.write(data)

    atomic_write(path, write)


def write_gltf(path: str | os.PathLike, V, F, W, rig: "Rig", influences: int = 4,
               weight_type: str = "unsigned_short") -> GltfExport:
    """Write a skinned mesh as glTF 2.0 (``.glb`` or ``.gltf``), replacing ``path`` atomically.

    The layout (which node is which column, how weights are stored) is in the module docstring.

    Parameters
    ----------
    path : str or os.PathLike
        ``.glb`` (binary) or ``.gltf`` (JSON with the buffer embedded as a data URI).
    V : (n, 2) or (n, 3) float
        Vertex positions; 2-D ones are written with z = 0.
    F : (f, 3) int or (t, 4) int
        Triangles, or tetrahedra whose boundary triangles are exported.
    W : (n, m) float
        Weights, one row per vertex of ``V``, one column per handle of ``rig`` in its column order.
    rig : Rig
        The handles: one joint per weight column. A 2-D rig, or any rig with 2-D vertices, gets
        z = 0.
    influences : int
        Weights kept per vertex, the largest, renormalised; more than 4 go into ``JOINTS_1`` /
        ``WEIGHTS_1`` and so on.
    weight_type : str
        ``"unsigned_short"`` (default), ``"unsigned_byte"`` or ``"float"``: see :func:`skin_weights`.

    Returns
    -------
    GltfExport

    Raises
    ------
    InputError
        Shapes that do not match (``W``'s rows and ``V``, ``W``'s columns and the rig's handles),
        non-finite positions or weights, no triangles, a vertex with no positive weight,
        ``influences < 1``, an unknown ``weight_type``.
    FormatError
        An extension other than ``.glb`` / ``.gltf``, or the file cannot be written.

    Warns
    -----
    UserWarning
        Weights below -1e-4, which are written as 0 (glTF weights are non-negative).

    Examples
    --------
    >>> import tempfile, os
    >>> from bbweights.rig import Rig
    >>> rig = Rig(joints=[[0, 0], [1, 0]])                  # two point handles
    >>> V = [[0, 0], [1, 0], [0, 1]]
    >>> W = [[1, 0], [0, 1], [0.5, 0.5]]
    >>> out = write_gltf(os.path.join(tempfile.mkdtemp(), "tri.glb"), V, [[0, 1, 2]], W, rig)
    >>> out.joints, out.influences, out.sets
    (['handle 0 (point, joint 0)', 'handle 1 (point, joint 1)'], 2, 1)
    """
    path = _gltf_path(path)
    V = np.asarray(V, dtype=float)
    if V.ndim != 2 or V.shape[1] not in (2, 3) or len(V) == 0:
        raise InputError(f"V must have shape (n, 2) or (n, 3) with n >= 1, got {V.shape}")
    if not np.all(np.isfinite(V)):
        raise InputError(f"V: vertex {int(np.flatnonzero(~np.isfinite(V).all(1))[0])} has a NaN or infinite "
                         "coordinate")
    F = np.asarray(F)
    if F.ndim != 2 or F.shape[1] not in (3, 4):
        raise InputError(f"F must have shape (f, 3) (triangles) or (t, 4) (tetrahedra), got {F.shape}")
    F = index_array(F, "F", F.shape[1], len(V))
    W = np.asarray(W, dtype=float)
    m = rig.n_handles
    if W.ndim != 2 or W.shape != (len(V), m):
        got = f"{W.shape[0]} x {W.shape[1]}" if W.ndim == 2 else f"shape {W.shape}"
        raise InputError(f"W is {got}, but the mesh has {len(V)} vertices and the rig {m} handles "
                         "(point handles, then bones): expected one row per vertex, one column per handle")
    if m > 65536:
        raise InputError(f"glTF joint indices are at most 16-bit: the rig has {m} handles, more than 65536")

    X, tri, used, planar = _surface(V, F)
    Wu = W[used]
    joints, weights, dropped = skin_weights(Wu, influences, weight_type)
    low = float(Wu.min())
    if low < -_NEGATIVE_WARN:
        warnings.warn(f"weights down to {low:.3g} are negative; glTF weights are non-negative, so they are "
                      "written as 0", UserWarning, stacklevel=2)
    positions, parents, names = _skeleton(rig, planar)
    doc, binary = _document(X, tri, _normals(X, tri, planar), joints, weights, weight_type, positions,
                            parents, names, planar)

    _write_document(path, doc, binary)
    return GltfExport(path=path, vertices=used, triangles=int(len(tri)), joints=names,
                      influences=min(int(influences), m), sets=joints.shape[1] // 4, weight_type=weight_type,
                      max_dropped=dropped, min_weight=low)


def write_skeleton_gltf(path: str | os.PathLike, V, F, joints, parents, names, W, animations: dict | None = None,
                        influences: int = 4) -> str:
    """Write a triangle mesh skinned to a joint hierarchy (a character's skeleton), with rotation animations.

    Unlike :func:`write_gltf` (one joint per weight column of a rig), the skin here is the skeleton
    itself, laid out as there: node ``1 + j`` is joint ``j`` at ``joints[j]``, a child of node
    ``1 + parents[j]`` (of the scene's root node 0 for roots), its translation relative to its parent;
    rest rotations are the identity, so inverse bind matrices are translations by ``-joints[j]``. The
    last node holds the mesh and the skin.

    Parameters
    ----------
    path : str or os.PathLike
        ``.glb`` or ``.gltf`` (buffer embedded as a data URI).
    V : (n, 3) float
        Vertices, in the skeleton's frame (bind pose = rest pose).
    F : (f, 3) int
        Triangles.
    joints : (k, 3) float
        Joint positions.
    parents : (k,) int
        Parent joint of each, -1 for roots; parents come before their children.
    names : sequence of str
        Joint names.
    W : (n, k) float
        Skin weights per vertex and joint (the ``influences`` largest are kept, renormalised).
    animations : dict or None
        ``{name: {joint: (times (t,), quaternions (t, 4) x y z w)}}``: LINEAR rotation channels.
    influences : int
        Weights kept per vertex.

    Returns
    -------
    str
        The path written.

    Raises
    ------
    InputError
        Shapes that do not agree, parents after their children, bad animation keys.
    FormatError
        An extension other than ``.glb`` / ``.gltf``, or the file cannot be written.
    """
    path = _gltf_path(path)
    V = np.asarray(V, dtype=float)
    C = np.asarray(joints, dtype=float)
    parents = np.asarray(parents, dtype=np.int64)
    k = len(C)
    if V.ndim != 2 or V.shape[1] != 3 or C.shape != (k, 3) or parents.shape != (k,) or len(names) != k:
        raise InputError(f"V must be (n, 3), joints (k, 3), parents (k,) and names k long; got {V.shape}, "
                         f"{C.shape}, {parents.shape} and {len(names)} names")
    if np.any(parents >= np.arange(k)):
        raise InputError("parents: every joint's parent must come before it (or be -1)")
    F = index_array(np.asarray(F), "F", 3, len(V))
    W = np.asarray(W, dtype=float)
    if W.shape != (len(V), k):
        raise InputError(f"W must have shape {(len(V), k)}, got {W.shape}")
    J, Q, _ = skin_weights(W, influences)
    doc, binary = _document(V, F, _normals(V, F, False), J, Q, "unsigned_short", C, parents,
                            [str(n) for n in names], False, animations)
    _write_document(path, doc, binary)
    return path
