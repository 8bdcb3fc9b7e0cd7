"""Whole glTF 2.0 assets as read: accessors, the node hierarchy, skins, and a rewrite with new skin weights.

:class:`GltfAsset` reads a ``.glb`` or a ``.gltf`` (buffers embedded as data URIs or in files beside it)
and decodes what rebinding needs, following the glTF 2.0 specification:

* **accessors** (:meth:`GltfAsset.accessor`): byte strides, matrix columns on 4-byte boundaries, sparse
  substitution over a buffer view or zeros, normalized integers (``c / (2^b - 1)`` unsigned,
  ``max(c / (2^(b-1) - 1), -1)`` signed), ``KHR_mesh_quantization``'s integer attributes.
* **nodes**: local matrices from ``translation`` / ``rotation`` / ``scale`` (``T R S``) or ``matrix``,
  global ones down the hierarchy, the parent of each node and which nodes the default scene holds.
* **skins** (:class:`Skin`) and **skinned primitives** (:class:`SkinnedPrimitive`): bind-space positions
  (with the default morph weights applied), triangles (strips and fans converted), every
  ``JOINTS_s`` / ``WEIGHTS_s`` set. A skinned vertex lands in world space at
  ``sum_i w_i G(joint_i) IBM_i v``: the skinned mesh node's own transform is not used.
* **rigid primitives** (:class:`RigidPrimitive`): meshes on nodes without a skin, placed by their node.

:meth:`GltfAsset.write_skin_weights` writes a copy of the asset in which only the skin weights of the
skinned primitives change; everything else (nodes, names, other attributes, morph targets, materials,
images, animations, extras, extensions, the bytes of every other accessor) is kept.
"""
from __future__ import annotations

import base64
import copy
import json
import os
import struct
import sys
import urllib.parse
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import FormatError, InputError
from ..geometry import quaternion_matrices
from .gltf import WEIGHT_TYPES, skin_weights
from .files import as_path, atomic_write

__all__ = ["GltfAsset", "Skin", "SkinnedPrimitive", "RigidPrimitive", "RebindReport", "SUPPORTED_EXTENSIONS"]

_COMPONENTS = {5120: ("i1", 1), 5121: ("u1", 1), 5122: ("<i2", 2), 5123: ("<u2", 2), 5125: ("<u4", 4),
               5126: ("<f4", 4)}
# type -> (columns, components per column)
_TYPES = {"SCALAR": (1, 1), "VEC2": (1, 2), "VEC3": (1, 3), "VEC4": (1, 4), "MAT2": (2, 2), "MAT3": (3, 3),
          "MAT4": (4, 4)}
_SPARSE_INDEX = (5121, 5123, 5125)
_FLOAT, _UBYTE, _USHORT = 5126, 5121, 5123
_ARRAY_BUFFER = 34962
_TRIANGLES, _STRIP, _FAN = 4, 5, 6
_MODE_NAMES = {0: "points", 1: "lines", 2: "line loop", 3: "line strip"}
_GLB_MAGIC, _JSON_CHUNK, _BIN_CHUNK = b"glTF", 0x4E4F534A, 0x004E4942

#: Required extensions that :class:`GltfAsset` reads: ``KHR_mesh_quantization`` (integer attributes,
#: decoded) and extensions that do not change geometry (materials, textures, lights, metadata).
#: ``KHR_materials_*`` is accepted as a family.
SUPPORTED_EXTENSIONS = ("KHR_mesh_quantization", "KHR_texture_transform", "KHR_materials_*", "KHR_lights_punctual",
                        "KHR_texture_basisu", "EXT_texture_webp", "EXT_texture_avif", "KHR_xmp_json_ld",
                        "KHR_node_visibility")
# Extensions known to hold no accessor or buffer view index, or whose indices the rewrite renumbers:
# with only these in the file, accessors and buffer views freed by a rewrite are reused or removed.
_RENUMBER_SAFE = set(SUPPORTED_EXTENSIONS) | {"KHR_draco_mesh_compression", "EXT_mesh_gpu_instancing",
                                              "KHR_materials_variants", "KHR_animation_pointer",
                                              "EXT_meshopt_compression", "KHR_lights_punctual"}


def _supported(name: str, allowed) -> bool:
    return any(name == a or (a.endswith("*") and name.startswith(a[:-1])) for a in allowed)


# ---------------------------------------------------------------------- results

@dataclass(frozen=True, eq=False)
class Skin:
    """One ``skins[i]`` entry.

    Attributes
    ----------
    index : int
        Position in ``skins``.
    name : str
        Its name (``"skin i"`` when unnamed).
    joints : (k,) int64
        Node index of each joint; ``JOINTS_s`` values index this array.
    inverse_bind : (k, 4, 4) float64
        Inverse bind matrices (row-major; the identity where the file has none).
    skeleton : int or None
        The ``skeleton`` node, if given.
    """

    index: int
    name: str
    joints: np.ndarray
    inverse_bind: np.ndarray
    skeleton: int | None


@dataclass(frozen=True, eq=False)
class SkinnedPrimitive:
    """One triangle primitive of a skinned mesh node of the default scene (arrays are read-only).

    Attributes
    ----------
    node, mesh, primitive, skin : int
        Node index, mesh index, primitive index within the mesh, skin index.
    positions : (n, 3) float64
        ``POSITION`` in the mesh's bind space, the node's (else the mesh's) default morph weights applied.
    triangles : (f, 3) int64
        Triangles into ``positions`` (strips and fans converted, their degenerate stitching triangles
        dropped); vertices no triangle uses keep their rows.
    joints : (n, 4 s) int64
        ``JOINTS_0 .. JOINTS_{s-1}`` side by side: indices into the skin's ``joints``.
    weights : (n, 4 s) float64
        ``WEIGHTS_0 .. WEIGHTS_{s-1}``, decoded (normalized integers as fractions).
    n_joints : int
        ``len(skin.joints)``: the columns of :meth:`dense_weights`.
    targets : (t, n, 3) float64
        Morph target ``POSITION`` displacements (``(0, n, 3)`` without targets).
    morph_weights : (t,) float64
        The default morph weights applied in ``positions``.
    node_name, mesh_name : str
        Names for messages (``"node 3"`` / ``"mesh 0"`` when unnamed).
    """

    node: int
    mesh: int
    primitive: int
    skin: int
    positions: np.ndarray
    triangles: np.ndarray
    joints: np.ndarray
    weights: np.ndarray
    n_joints: int
    targets: np.ndarray
    morph_weights: np.ndarray
    node_name: str
    mesh_name: str

    @property
    def label(self) -> str:
        """``mesh 'name' primitive p (node 'name')``, for messages."""
        return f"mesh '{self.mesh_name}' primitive {self.primitive} (node {self.node} '{self.node_name}')"

    @property
    def sets(self) -> int:
        """Number of ``JOINTS_s`` / ``WEIGHTS_s`` pairs."""
        return self.joints.shape[1] // 4

    def dense_weights(self) -> np.ndarray:
        """(n, n_joints) float64: the file's weights scattered into one column per skin joint.

        Weights of a joint named twice in a vertex's slots add up.
        """
        n = len(self.positions)
        W = np.zeros((n, self.n_joints))
        rows = np.repeat(np.arange(n), self.joints.shape[1])
        np.add.at(W, (rows, self.joints.ravel()), self.weights.ravel())
        return W


@dataclass(frozen=True, eq=False)
class RigidPrimitive:
    """One triangle primitive of a mesh node of the default scene that has no skin (arrays read-only).

    Attributes
    ----------
    node, mesh, primitive : int
        Node index, mesh index, primitive index within the mesh.
    positions : (n, 3) float64
        ``POSITION`` in the mesh's space, default morph weights applied.
    triangles : (f, 3) int64
        As for :class:`SkinnedPrimitive`.
    targets : (t, n, 3) float64
        Morph target ``POSITION`` displacements.
    morph_weights : (t,) float64
        The default morph weights applied in ``positions``.
    world : (n, 3) float64
        ``positions`` placed by the node's global matrix at rest (the nodes' own transforms).
    node_name, mesh_name : str
    """

    node: int
    mesh: int
    primitive: int
    positions: np.ndarray
    triangles: np.ndarray
    targets: np.ndarray
    morph_weights: np.ndarray
    world: np.ndarray
    node_name: str
    mesh_name: str

    @property
    def label(self) -> str:
        return f"mesh '{self.mesh_name}' primitive {self.primitive} (node {self.node} '{self.node_name}')"


@dataclass(frozen=True)
class RebindReport:
    """What :meth:`GltfAsset.write_skin_weights` wrote.

    Attributes
    ----------
    path : str
        The asset written.
    buffer_path : str or None
        The ``.bin`` written beside it (a ``.gltf`` whose input keeps its buffer in an external file).
    primitives : list of str
        Labels of the primitives whose weights were replaced, in :meth:`GltfAsset.skinned_primitives` order.
    sets : list of int
        ``JOINTS_s`` / ``WEIGHTS_s`` pairs written per primitive.
    max_dropped : list of float
        Per primitive, the largest share of a vertex's weight left out by keeping ``influences`` weights.
    influences : int
    weight_type : str
    bytes_added : int
        Bytes appended to the binary buffer.
    """

    path: str
    buffer_path: str | None
    primitives: list = field(default_factory=list)
    sets: list = field(default_factory=list)
    max_dropped: list = field(default_factory=list)
    influences: int = 4
    weight_type: str = "unsigned_short"
    bytes_added: int = 0


# ---------------------------------------------------------------------- small helpers

def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def trs_matrices(translation, rotation, scale) -> np.ndarray:
    """(k, 4, 4) matrices ``T R S`` of glTF translations (k, 3), rotations (k, 4) ``x y z w`` and scales (k, 3).

    Rotations are normalised first.

    Raises
    ------
    InputError
        A zero or non-finite rotation quaternion.

    Examples
    --------
    >>> s = np.sqrt(0.5)
    >>> trs_matrices([[1, 2, 3]], [[0, 0, s, s]], [[2, 2, 2]])[0].round(12) + 0.0
    array([[ 0., -2.,  0.,  1.],
           [ 2.,  0.,  0.,  2.],
           [ 0.,  0.,  2.,  3.],
           [ 0.,  0.,  0.,  1.]])
    """
    t = np.asarray(translation, dtype=float).reshape(-1, 3)
    q = np.asarray(rotation, dtype=float).reshape(-1, 4)
    s = np.asarray(scale, dtype=float).reshape(-1, 3)
    with np.errstate(over="ignore"):  # a huge component gives an infinite norm, refused below
        norm = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(~(norm > 1e-12) | ~np.isfinite(norm))
    if len(bad):
        raise InputError(f"rotation {int(bad[0])} is {q[bad[0]].tolist()}: a rotation must be a non-zero "
                         "quaternion x y z w")
    M = np.zeros((len(t), 4, 4))
    M[:, :3, :3] = quaternion_matrices(q / norm[:, None]) * s[:, None, :]
    M[:, :3, 3] = t
    M[:, 3, 3] = 1.0
    return M


def _parse_data_uri(uri: str, what: str, path: str) -> bytes:
    head, comma, payload = uri.partition(",")
    if not comma:
        raise FormatError(f"{what}: broken data URI (no ',' after the media type)", path)
    if head.endswith(";base64"):
        try:
            return base64.b64decode(payload, validate=True)
        except ValueError as exc:
            raise FormatError(f"{what}: broken data URI, its base64 payload does not decode ({exc})", path) from exc
    return urllib.parse.unquote_to_bytes(payload)


def _is_relative_file(uri: str) -> bool:
    if uri.startswith("data:"):
        return False
    parsed = urllib.parse.urlparse(uri)
    return not parsed.scheme and not parsed.netloc and not uri.startswith("/")


def _uri_file(uri: str, folder: str) -> str:
    return os.path.normpath(os.path.join(folder, urllib.parse.unquote(uri)))


def _triangles(indices: np.ndarray, mode: int) -> np.ndarray:
    """(f, 3) triangles of an index list of a triangle, strip or fan primitive."""
    n = len(indices)
    if mode == _TRIANGLES:
        return indices[: n - n % 3].reshape(-1, 3)
    if n < 3:
        return np.zeros((0, 3), dtype=np.int64)
    i = np.arange(n - 2)
    if mode == _STRIP:
        # p_i = {v_i, v_(i + 1 + i%2), v_(i + 2 - i%2)}
        F = np.stack([indices[i], indices[i + 1 + i % 2], indices[i + 2 - i % 2]], axis=1)
    else:
        # p_i = {v_(i+1), v_(i+2), v_0}
        F = np.stack([indices[i + 1], indices[i + 2], np.full(n - 2, indices[0])], axis=1)
    keep = (F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])
    return F[keep]


def _shown(value, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _name(item: dict, default: str) -> str:
    """``item["name"]`` where it is a non-empty string, else ``default``."""
    name = item.get("name")
    return name if isinstance(name, str) and name else default


def _is_index(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _is_number(value) -> bool:
    """A JSON number that converts to a double (JSON integers may have any number of digits)."""
    return isinstance(value, float) or (isinstance(value, int) and not isinstance(value, bool)
                                        and abs(value) <= sys.float_info.max)


# Most zeros an accessor without a bufferView may ask for (count * components), beyond the file's own
# size: such an accessor is a base for sparse values or a morph target over real data, never larger.
_MAX_ZEROS = 2 ** 24


def _check_document(doc: dict, path: str) -> None:
    """Refuse, with FormatError naming the JSON path, values the reader uses whose type glTF 2.0 forbids.

    Checked: the top-level arrays are arrays of objects; indices (buffers, buffer views, accessors,
    nodes, meshes, skins) are integers >= 0 naming an existing item; counts, offsets and lengths are
    integers >= 0; component types, accessor types and primitive modes are known; node transforms are
    3, 4, 3 or 16 numbers; morph weights are numbers. Not checked: names (a non-string name is
    replaced by ``"node i"`` etc.) and what only writing or animation sampling reads. Ranges inside
    buffers and the skins' joints are checked where they are decoded.
    """
    def fail(where: str, expected: str, value) -> None:
        raise FormatError(f"{where} must be {expected}, got {_shown(value)}", path)

    def at(where: str, key: str) -> str:
        return f"{where}.{key}" if where else key

    def items(name: str) -> list:
        value = doc.get(name, [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            fail(name, "an array of objects", value)
        return value

    arrays = {name: items(name) for name in ("buffers", "bufferViews", "accessors", "nodes", "scenes", "skins",
                                               "meshes")}

    def index(obj: dict, key: str, where: str, into: str | None = None, required: bool = False) -> None:
        if key not in obj:
            if required:
                fail(at(where, key), "given", None)
            return
        v = obj[key]
        if into is None:
            if not _is_index(v):
                fail(at(where, key), "an integer >= 0", v)
        elif not _is_index(v) or v >= len(arrays[into]):
            fail(at(where, key), f"an index into the {len(arrays[into])} {into}", v)

    def indices(value, where: str, into: str) -> None:
        if not isinstance(value, list) or not all(_is_index(v) and v < len(arrays[into]) for v in value):
            fail(where, f"an array of indices into the {len(arrays[into])} {into}", value)

    def numbers(obj: dict, key: str, where: str, length: int | None = None) -> None:
        if key in obj:
            v = obj[key]
            if not isinstance(v, list) or not all(map(_is_number, v)) or (length is not None and len(v) != length):
                fail(f"{where}.{key}", f"an array of {length or 'some'} numbers", v)

    def one_of(obj: dict, key: str, where: str, allowed, required: bool = True) -> None:
        if key not in obj and not required:
            return
        v = obj.get(key)
        if isinstance(v, bool) or v not in allowed:
            fail(f"{where}.{key}", f"one of {', '.join(map(str, allowed))}", v)

    for key in ("extensionsUsed", "extensionsRequired"):
        value = doc.get(key, [])
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            fail(key, "an array of strings", value)
    if arrays["scenes"]:
        index(doc, "scene", "", "scenes")
    for i, buf in enumerate(arrays["buffers"]):
        if "uri" in buf and not isinstance(buf["uri"], str):
            fail(f"buffers[{i}].uri", "a string", buf["uri"])
        index(buf, "byteLength", f"buffers[{i}]", required=True)
    for i, view in enumerate(arrays["bufferViews"]):
        where = f"bufferViews[{i}]"
        index(view, "buffer", where, "buffers", required=True)
        index(view, "byteOffset", where)
        index(view, "byteLength", where, required=True)
        index(view, "byteStride", where)  # 0 (not glTF's) reads as tightly packed, as an absent stride
    size = sum(b["byteLength"] for b in arrays["buffers"])
    for i, acc in enumerate(arrays["accessors"]):
        where = f"accessors[{i}]"
        one_of(acc, "componentType", where, tuple(_COMPONENTS))
        one_of(acc, "type", where, tuple(_TYPES))
        index(acc, "count", where, required=True)
        index(acc, "bufferView", where, "bufferViews")
        index(acc, "byteOffset", where)
        if not isinstance(acc.get("normalized", False), bool):
            fail(f"{where}.normalized", "true or false", acc["normalized"])
        columns, rows = _TYPES[acc["type"]]
        if "bufferView" not in acc and acc["count"] * columns * rows > max(_MAX_ZEROS, size):
            fail(f"{where}.count", f"at most {max(_MAX_ZEROS, size) // (columns * rows)} for an accessor without "
                 "a bufferView (its zeros would outgrow the file's buffers)", acc["count"])
        if "sparse" in acc:
            sparse = acc["sparse"]
            if not isinstance(sparse, dict) or not all(isinstance(sparse.get(k), dict) for k in ("indices", "values")):
                fail(f"{where}.sparse", "an object with 'count', 'indices' and 'values'", sparse)
            index(sparse, "count", f"{where}.sparse", required=True)
            for part in ("indices", "values"):
                index(sparse[part], "bufferView", f"{where}.sparse.{part}", "bufferViews", required=True)
                index(sparse[part], "byteOffset", f"{where}.sparse.{part}")
            one_of(sparse["indices"], "componentType", f"{where}.sparse.indices", _SPARSE_INDEX)
    for i, node in enumerate(arrays["nodes"]):
        where = f"nodes[{i}]"
        if "children" in node:
            indices(node["children"], f"{where}.children", "nodes")
        for key, length in (("translation", 3), ("rotation", 4), ("scale", 3), ("matrix", 16), ("weights", None)):
            numbers(node, key, where, length)
        index(node, "mesh", where, "meshes")
        index(node, "skin", where, "skins")
    for i, scene in enumerate(arrays["scenes"]):
        if "nodes" in scene:
            indices(scene["nodes"], f"scenes[{i}].nodes", "nodes")
    for i, skin in enumerate(arrays["skins"]):
        index(skin, "inverseBindMatrices", f"skins[{i}]", "accessors")
    for i, mesh in enumerate(arrays["meshes"]):
        numbers(mesh, "weights", f"meshes[{i}]")
        prims = mesh.get("primitives")
        if not isinstance(prims, list) or not all(isinstance(p, dict) for p in prims):
            fail(f"meshes[{i}].primitives", "an array of objects", prims)
        for p, prim in enumerate(prims):
            where = f"meshes[{i}].primitives[{p}]"
            targets = prim.get("targets", [])
            if not isinstance(targets, list):
                fail(f"{where}.targets", "an array of objects", targets)
            for key, value in [("attributes", prim.get("attributes", {}))] + [
                    (f"targets[{t}]", target) for t, target in enumerate(targets)]:
                if not isinstance(value, dict):
                    fail(f"{where}.{key}", "an object of accessor indices", value)
                for name in value:
                    index(value, name, f"{where}.{key}", "accessors")
            index(prim, "indices", where, "accessors")
            one_of(prim, "mode", where, tuple(range(7)), required=False)


# ---------------------------------------------------------------------- the asset

class GltfAsset:
    """A glTF 2.0 asset as read: the JSON document, its buffers and what they decode to.

    Read one with :meth:`read`. Decoded arrays are cached and returned read-only, except
    :meth:`accessor`, which returns a fresh copy.

    Attributes
    ----------
    path : str
        The file read.
    document : dict
        The JSON document (not to be modified: :meth:`write_skin_weights` copies it).
    buffers : list of bytes
        Each ``buffers[i]``'s bytes (a ``.glb``'s BIN chunk for a buffer without ``uri``).
    binary : bool
        True for a ``.glb``.
    skins : list of Skin
    node_names : list of str
        ``nodes[i].name``, or ``"node i"``.
    parents : (nodes,) int64
        The parent of each node, -1 for roots.
    in_scene : (nodes,) bool
        Whether the node belongs to the default scene (``scene``, else scene 0; every node when the
        file has no scenes).

    Examples
    --------
    >>> import os, tempfile
    >>> from bbweights.rig import Rig
    >>> from bbweights.io.gltf import write_gltf
    >>> path = os.path.join(tempfile.mkdtemp(), "tri.glb")
    >>> _ = write_gltf(path, [[0, 0], [1, 0], [0, 1]], [[0, 1, 2]], [[1, 0], [0, 1], [0.5, 0.5]],
    ...                Rig(joints=[[0, 0], [1, 0]]))
    >>> asset = GltfAsset.read(path)
    >>> [p.label for p in asset.skinned_primitives()]
    ["mesh 'mesh' primitive 0 (node 3 'mesh')"]
    >>> asset.skinned_primitives()[0].dense_weights().round(3).tolist()
    [[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]]
    """

    def __init__(self, path: str, document: dict, buffers: list, binary: bool, extra_chunks: list | None = None):
        self.path = path
        self.document = document
        self.buffers = buffers
        self.binary = binary
        self._extra_chunks = extra_chunks or []
        self._cache: dict[int, np.ndarray] = {}
        self._skinned: list | None = None
        self._rigid: list | None = None
        nodes = document.get("nodes", [])
        self.node_names = [_name(n, f"node {i}") for i, n in enumerate(nodes)]
        self.parents, self._levels = self._hierarchy()
        self.in_scene = self._scene_mask()
        self.skins = [self._skin(i) for i in range(len(document.get("skins", [])))]

    # ------------------------------------------------------------------ reading

    @classmethod
    def read(cls, path: str | os.PathLike) -> "GltfAsset":
        """Read a ``.glb`` or ``.gltf`` file.

        Parameters
        ----------
        path : str or os.PathLike
            A GLB container (recognised by its magic), or glTF JSON whose buffers are data URIs or
            files relative to it.

        Returns
        -------
        GltfAsset

        Raises
        ------
        FormatError
            Not glTF 2.0 (bad magic, truncated GLB, chunk lengths that do not add up, bad JSON); a
            value of the wrong type or an index to nothing (the message names its JSON path); a
            required extension not decoded here (see ``SUPPORTED_EXTENSIONS``); a missing external
            buffer or a broken data URI; a buffer shorter than its ``byteLength``; a node hierarchy
            with a cycle or a node with two parents; an unreadable skin's inverse bind matrices.
        InputError
            A skin whose joints are not nodes, or whose inverse bind matrices are not invertible;
            ``path`` is not a path.
        """
        path = as_path(path)
        try:
            with open(path, "rb") as fh:
                data = fh.read()
        except OSError as exc:
            raise FormatError(f"cannot read the file: {exc.strerror or exc}", path) from exc
        extra: list = []
        bin_chunk = None
        if data[:4] == _GLB_MAGIC:
            document, bin_chunk, extra = cls._parse_glb(data, path)
            binary = True
        else:
            if path.lower().endswith(".glb"):
                raise FormatError(f"not a GLB file: it starts with {data[:4]!r}, not the magic b'glTF'", path)
            try:
                document = json.loads(data.decode("utf-8-sig"))
            # ValueError: also an integer of over 4300 digits; RecursionError: arrays nested too deep.
            except (ValueError, RecursionError) as exc:
                raise FormatError(f"not glTF: the file is neither GLB nor JSON ({exc})", path) from exc
            binary = False
        if not isinstance(document, dict) or not isinstance(document.get("asset"), dict):
            raise FormatError("not glTF: the JSON has no 'asset' object", path)
        version = str(document["asset"].get("version", ""))
        if version.split(".")[0] != "2":
            raise FormatError(f"not glTF 2.0: asset.version is {version!r}", path)
        _check_document(document, path)
        for name in document.get("extensionsRequired", []):
            if not _supported(name, SUPPORTED_EXTENSIONS):
                raise FormatError(f"the asset requires the extension {name}, which bbweights does not decode "
                                  f"(supported: {', '.join(SUPPORTED_EXTENSIONS)})", path)
        try:
            buffers = cls._load_buffers(document, bin_chunk, path)
            return cls(path, document, buffers, binary, extra)
        except (KeyError, TypeError, IndexError, ValueError, AttributeError) as exc:
            if isinstance(exc, InputError):
                raise
            raise FormatError(f"malformed glTF document: {exc!r}", path) from exc

    @staticmethod
    def _parse_glb(data: bytes, path: str) -> tuple[dict, bytes | None, list]:
        if len(data) < 12:
            raise FormatError(f"truncated GLB: {len(data)} bytes, shorter than the 12-byte header", path)
        _, version, length = struct.unpack_from("<4sII", data, 0)
        if version != 2:
            raise FormatError(f"GLB version {version}: only version 2 (glTF 2.0) is supported", path)
        if length != len(data):
            what = "truncated GLB" if length > len(data) else "GLB with trailing bytes"
            raise FormatError(f"{what}: the header says {length} bytes, the file has {len(data)}", path)
        chunks = []
        at = 12
        while at < length:
            if at + 8 > length:
                raise FormatError(f"GLB chunk lengths do not add up: a chunk header at byte {at} runs past "
                                  f"the end ({length} bytes)", path)
            size, kind = struct.unpack_from("<II", data, at)
            if at + 8 + size > length:
                raise FormatError(f"GLB chunk lengths do not add up: the chunk at byte {at} holds {size} bytes, "
                                  f"past the end of the file ({length} bytes)", path)
            chunks.append((kind, data[at + 8:at + 8 + size]))
            at += 8 + size
        if not chunks or chunks[0][0] != _JSON_CHUNK:
            raise FormatError("GLB without a JSON chunk first", path)
        try:
            document = json.loads(chunks[0][1].rstrip(b"\0").decode("utf-8"))
        except (ValueError, RecursionError) as exc:  # as for .gltf
            raise FormatError(f"the GLB's JSON chunk does not parse: {exc}", path) from exc
        bin_chunk = chunks[1][1] if len(chunks) > 1 and chunks[1][0] == _BIN_CHUNK else None
        extra = [c for c in chunks[1:] if c[1] is not bin_chunk]
        return document, bin_chunk, extra

    @staticmethod
    def _load_buffers(document: dict, bin_chunk: bytes | None, path: str) -> list:
        folder = os.path.dirname(os.path.abspath(path))
        out = []
        for i, buf in enumerate(document.get("buffers", [])):
            what = f"buffers[{i}]"
            uri = buf.get("uri")
            if uri is None:
                if i != 0 or bin_chunk is None:
                    raise FormatError(f"{what} has no uri and is not the GLB's BIN chunk", path)
                data = bin_chunk
            elif uri.startswith("data:"):
                data = _parse_data_uri(uri, what, path)
            elif _is_relative_file(uri):
                file = _uri_file(uri, folder)
                try:
                    with open(file, "rb") as fh:
                        data = fh.read()
                except OSError as exc:
                    raise FormatError(f"{what}: cannot read its external file {file} ({exc.strerror or exc})",
                                      path) from exc
            else:
                raise FormatError(f"{what}: only data URIs and relative file names are read, got uri {uri!r}",
                                  path)
            length = buf.get("byteLength")
            if not isinstance(length, int) or length > len(data):
                raise FormatError(f"{what}: byteLength {length!r} but its data holds {len(data)} bytes", path)
            out.append(data)
        return out

    # ------------------------------------------------------------------ accessors

    def accessor(self, index: int) -> np.ndarray:
        """Decode ``accessors[index]``.

        Parameters
        ----------
        index : int

        Returns
        -------
        (count, width) ndarray
            float64 for float and normalized integer components, else int64. ``width`` is the number
            of components (16 for ``MAT4``, column-major as stored).

        Raises
        ------
        InputError
            ``index`` is not an accessor.
        FormatError
            A view or range outside its buffer, an unknown component type or type, a bad sparse part.
        """
        accessors = self.document.get("accessors", [])
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not 0 <= index < len(accessors):
            raise InputError(f"accessor index must be an integer in [0, {len(accessors)}), got {index!r}")
        index = int(index)
        if index not in self._cache:
            try:
                self._cache[index] = _readonly(self._decode(index))
            except (KeyError, TypeError, IndexError, ValueError, AttributeError) as exc:
                if isinstance(exc, InputError):
                    raise
                raise FormatError(f"accessors[{index}] is malformed: {exc!r}", self.path) from exc
        return self._cache[index].copy()

    def _cached(self, index: int) -> np.ndarray:
        self.accessor(index)
        return self._cache[int(index)]

    def _view_bytes(self, view_index: int, what: str) -> tuple[bytes, int, int, int | None]:
        """(buffer, start, end, byteStride) of a buffer view, checked against its buffer."""
        view = self.document["bufferViews"][view_index]
        buf = view["buffer"]
        if not 0 <= buf < len(self.buffers):
            raise FormatError(f"{what}: bufferViews[{view_index}] names buffer {buf}, which does not exist",
                              self.path)
        start = view.get("byteOffset", 0)
        end = start + view["byteLength"]
        if end > len(self.buffers[buf]):
            raise FormatError(f"{what}: bufferViews[{view_index}] covers bytes [{start}, {end}) of buffers[{buf}], "
                              f"which holds {len(self.buffers[buf])}", self.path)
        return self.buffers[buf], start, end, view.get("byteStride")

    def _read_elements(self, view_index: int, offset: int, count: int, dtype: np.dtype, columns: int,
                       rows: int, what: str, strided: bool = True) -> np.ndarray:
        """(count, columns * rows) elements from a buffer view, honouring strides and column padding."""
        size = dtype.itemsize
        column_bytes = rows * size
        column_stride = column_bytes if columns == 1 else -(-column_bytes // 4) * 4
        element = columns * column_stride
        data, start, end, stride = self._view_bytes(view_index, what)
        stride = stride if (strided and stride) else element
        if stride < element:
            raise FormatError(f"{what}: byteStride {stride} is smaller than its {element}-byte elements", self.path)
        first = start + offset
        last = first + (stride * (count - 1) + element if count else 0)
        if offset < 0 or last > end:
            raise FormatError(f"{what} reads bytes [{first}, {last}) outside its buffer view {view_index}, "
                              f"which covers [{start}, {end})", self.path)
        if count == 0:
            return np.zeros((0, columns * rows), dtype=dtype)
        raw = np.frombuffer(data, dtype=np.uint8, count=last - first, offset=first)
        rows_bytes = np.lib.stride_tricks.as_strided(raw, shape=(count, element), strides=(stride, 1))
        if column_stride != column_bytes:
            keep = (np.arange(columns)[:, None] * column_stride + np.arange(column_bytes)[None, :]).ravel()
            rows_bytes = rows_bytes[:, keep]
        return np.ascontiguousarray(rows_bytes).view(dtype).reshape(count, columns * rows)

    def _decode(self, index: int) -> np.ndarray:
        acc = self.document["accessors"][index]
        what = f"accessors[{index}]"
        component = acc["componentType"]
        if component not in _COMPONENTS or acc["type"] not in _TYPES:
            raise FormatError(f"{what}: unknown componentType {component!r} or type {acc['type']!r}", self.path)
        dtype = np.dtype(_COMPONENTS[component][0])
        columns, rows = _TYPES[acc["type"]]
        count = int(acc["count"])
        if "bufferView" in acc:
            out = self._read_elements(acc["bufferView"], acc.get("byteOffset", 0), count, dtype, columns, rows, what)
        else:
            out = np.zeros((count, columns * rows), dtype=dtype)
        sparse = acc.get("sparse")
        if sparse and sparse.get("count", 0) > 0:
            k = int(sparse["count"])
            idx_part, val_part = sparse["indices"], sparse["values"]
            if idx_part["componentType"] not in _SPARSE_INDEX:
                raise FormatError(f"{what}: sparse index componentType {idx_part['componentType']} is not an "
                                  "unsigned byte, short or int", self.path)
            idx = self._read_elements(idx_part["bufferView"], idx_part.get("byteOffset", 0), k,
                                      np.dtype(_COMPONENTS[idx_part["componentType"]][0]), 1, 1,
                                      f"{what}.sparse.indices", strided=False).ravel().astype(np.int64)
            if len(idx) and (idx.max() >= count or np.any(np.diff(idx) <= 0)):
                raise FormatError(f"{what}: sparse indices must increase strictly and stay below count {count}",
                                  self.path)
            values = self._read_elements(val_part["bufferView"], val_part.get("byteOffset", 0), k, dtype, columns,
                                         rows, f"{what}.sparse.values", strided=False)
            out = out.copy()
            out[idx] = values
        if acc.get("normalized"):
            if dtype.kind == "f" or component == 5125:
                raise FormatError(f"{what}: normalized is only allowed for byte and short components", self.path)
            bits = 8 * dtype.itemsize
            if dtype.kind == "u":
                return out.astype(np.float64) / (2.0 ** bits - 1)
            return np.maximum(out.astype(np.float64) / (2.0 ** (bits - 1) - 1), -1.0)
        with np.errstate(invalid="ignore"):  # a signalling NaN in the file becomes a quiet one
            return out.astype(np.float64 if dtype.kind == "f" else np.int64)

    # ------------------------------------------------------------------ nodes

    def _hierarchy(self) -> tuple[np.ndarray, list]:
        nodes = self.document.get("nodes", [])
        n = len(nodes)
        parents = np.full(n, -1, dtype=np.int64)
        for i, node in enumerate(nodes):
            for c in node.get("children", []):
                if not isinstance(c, int) or not 0 <= c < n:
                    raise FormatError(f"nodes[{i}] has child {c!r}, which is not a node", self.path)
                if parents[c] >= 0:
                    raise FormatError(f"nodes[{c}] has two parents ({parents[c]} and {i}); glTF nodes form "
                                      "a forest", self.path)
                parents[c] = i
        levels = []
        level = np.flatnonzero(parents < 0)
        seen = np.zeros(n, dtype=bool)
        while len(level):
            seen[level] = True
            levels.append(level)
            level = np.flatnonzero(np.isin(parents, level) & ~seen)
        if not seen.all():
            raise FormatError(f"the node hierarchy has a cycle through nodes[{int(np.flatnonzero(~seen)[0])}]",
                              self.path)
        return _readonly(parents), levels

    def _scene_mask(self) -> np.ndarray:
        scenes = self.document.get("scenes", [])
        n = len(self.parents)
        if not scenes:
            return _readonly(np.ones(n, dtype=bool))
        scene = self.document.get("scene", 0)
        if not isinstance(scene, int) or not 0 <= scene < len(scenes):
            raise FormatError(f"scene {scene!r} is not one of the {len(scenes)} scenes", self.path)
        mask = np.zeros(n, dtype=bool)
        roots = np.asarray(scenes[scene].get("nodes", []), dtype=np.int64)
        if len(roots) and (roots.min() < 0 or roots.max() >= n):
            raise FormatError(f"scenes[{scene}] lists a node that does not exist", self.path)
        mask[roots] = True
        for level in self._levels[1:]:
            mask[level] |= mask[self.parents[level]]
        return _readonly(mask)

    @property
    def default_scene(self) -> int | None:
        """The scene :attr:`in_scene` describes (None when the file has no scenes)."""
        return self.document.get("scene", 0) if self.document.get("scenes") else None

    def node_trs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The nodes' own transforms.

        Returns
        -------
        translation : (nodes, 3) float64
        rotation : (nodes, 4) float64
            ``x y z w`` as stored (not normalised).
        scale : (nodes, 3) float64
        matrix : (nodes, 4, 4) float64
            The node's ``matrix`` (row-major), NaN for nodes given as TRS.
        """
        nodes = self.document.get("nodes", [])
        n = len(nodes)
        t = np.array([node.get("translation", [0.0, 0.0, 0.0]) for node in nodes], dtype=float).reshape(n, 3)
        r = np.array([node.get("rotation", [0.0, 0.0, 0.0, 1.0]) for node in nodes], dtype=float).reshape(n, 4)
        s = np.array([node.get("scale", [1.0, 1.0, 1.0]) for node in nodes], dtype=float).reshape(n, 3)
        m = np.full((n, 4, 4), np.nan)
        has = [i for i, node in enumerate(nodes) if "matrix" in node]
        if has:
            m[has] = np.array([nodes[i]["matrix"] for i in has], dtype=float).reshape(-1, 4, 4).transpose(0, 2, 1)
        return t, r, s, m

    def local_matrices(self, overrides: dict | None = None) -> np.ndarray:
        """Each node's local matrix: ``T R S`` of its (overridden) TRS, or its ``matrix``.

        Parameters
        ----------
        overrides : dict or None
            ``{"translation": (nodes (k,), values (k, 3)), "rotation": (..., (k, 4) x y z w),
            "scale": (..., (k, 3))}``: values replacing the nodes' own (e.g. an animation's). None: none.

        Returns
        -------
        (nodes, 4, 4) float64

        Raises
        ------
        InputError
            Overrides of a node given as a ``matrix`` (glTF forbids animating those), bad shapes, a
            zero rotation.
        """
        t, r, s, m = self.node_trs()
        for path, (nodes, values) in (overrides or {}).items():
            width = {"translation": 3, "rotation": 4, "scale": 3}.get(path)
            if width is None:
                raise InputError(f"overrides: unknown path {path!r}; expected translation, rotation or scale")
            nodes = np.asarray(nodes, dtype=np.int64).reshape(-1)
            values = np.asarray(values, dtype=float)
            if values.shape != (len(nodes), width) or (len(nodes) and (nodes.min() < 0 or nodes.max() >= len(t))):
                raise InputError(f"overrides[{path!r}] must be node indices (k,) and values (k, {width}), got "
                                 f"{nodes.shape} and {values.shape}")
            fixed = nodes[~np.isnan(m[nodes, 0, 0])]
            if len(fixed):
                raise InputError(f"overrides[{path!r}]: node {int(fixed[0])} '{self.node_names[fixed[0]]}' is "
                                 "given as a matrix, and glTF forbids animating such nodes")
            {"translation": t, "rotation": r, "scale": s}[path][nodes] = values
        with np.errstate(over="ignore"):  # a huge component gives an infinite norm, refused below
            norm = np.linalg.norm(r, axis=1)
        bad = np.flatnonzero(~(norm > 1e-12) | ~np.isfinite(norm) | ~np.isfinite(t).all(1) | ~np.isfinite(s).all(1))
        if len(bad):
            i = int(bad[0])
            raise InputError(f"node {i} '{self.node_names[i]}' has translation {t[i].tolist()}, rotation "
                             f"{r[i].tolist()}, scale {s[i].tolist()}: expected finite values and a non-zero "
                             "rotation quaternion x y z w")
        L = trs_matrices(t, r, s)
        fixed = ~np.isnan(m[:, 0, 0])
        L[fixed] = m[fixed]
        return L

    def global_matrices(self, local: np.ndarray | None = None) -> np.ndarray:
        """Each node's global matrix: its ancestors' local matrices composed from its root down.

        Parameters
        ----------
        local : (nodes, 4, 4) float or None
            Local matrices (e.g. :func:`bbweights.deform.gltf_pose.sample_local_matrices`); None uses
            :meth:`local_matrices`.

        Returns
        -------
        (nodes, 4, 4) float64
            For every node, in or out of the default scene (see :attr:`in_scene`).

        Raises
        ------
        InputError
            ``local`` of the wrong shape.
        """
        L = self.local_matrices() if local is None else np.asarray(local, dtype=float)
        if L.shape != (len(self.parents), 4, 4):
            raise InputError(f"local must have shape ({len(self.parents)}, 4, 4), got {L.shape}")
        G = L.copy()
        for level in self._levels[1:]:
            G[level] = G[self.parents[level]] @ L[level]
        return G

    # ------------------------------------------------------------------ skins

    def _skin(self, index: int) -> Skin:
        skin = self.document["skins"][index]
        name = _name(skin, f"skin {index}")
        joints = skin.get("joints")
        n = len(self.parents)
        if (not isinstance(joints, list) or not joints
                or not all(isinstance(j, int) and not isinstance(j, bool) and 0 <= j < n for j in joints)):
            raise InputError(f"skin {index} '{name}': its joints must be a non-empty list of node indices in "
                             f"[0, {n}), got {joints!r}")
        joints = np.asarray(joints, dtype=np.int64)
        k = len(joints)
        if "inverseBindMatrices" in skin:
            acc = self.document["accessors"][skin["inverseBindMatrices"]]
            data = self._cached(skin["inverseBindMatrices"])
            if acc["type"] != "MAT4" or len(data) < k:
                raise FormatError(f"skin {index} '{name}': inverseBindMatrices must be {k} or more MAT4, got "
                                  f"{len(data)} {acc['type']}", self.path)
            ibm = data[:k].reshape(k, 4, 4).transpose(0, 2, 1).astype(float)
        else:
            ibm = np.broadcast_to(np.eye(4), (k, 4, 4)).copy()
        finite = np.isfinite(ibm).reshape(k, -1).all(axis=1)
        sv = np.full((k, 3), np.nan)
        sv[finite] = np.linalg.svd(ibm[finite, :3, :3], compute_uv=False)
        bad = np.flatnonzero(~finite | ~(sv[:, -1] > 1e-12 * np.maximum(sv[:, 0], 1e-300)))
        if len(bad):
            j = int(bad[0])
            raise InputError(f"skin {index} '{name}': the inverse bind matrix of joint {j} (node {joints[j]} "
                             f"'{self.node_names[joints[j]]}') is not invertible")
        off = np.abs(ibm[:, 3] - [0, 0, 0, 1]).max(axis=1)
        bad = np.flatnonzero(off > 1e-6)
        if len(bad):
            j = int(bad[0])
            raise InputError(f"skin {index} '{name}': the inverse bind matrix of joint {j} has last row "
                             f"{ibm[j, 3].tolist()}, not 0 0 0 1 (an affine matrix)")
        ibm[:, 3] = (0.0, 0.0, 0.0, 1.0)
        skeleton = skin.get("skeleton")
        return Skin(index=index, name=name, joints=_readonly(joints), inverse_bind=_readonly(ibm),
                    skeleton=skeleton if isinstance(skeleton, int) else None)

    # ------------------------------------------------------------------ primitives

    def _mesh_name(self, mesh: int) -> str:
        return _name(self.document["meshes"][mesh], f"mesh {mesh}")

    def _geometry(self, node: int, mesh: int, p: int) -> tuple | None:
        """(positions, triangles, targets, morph weights) of a primitive, or None (with a warning) if it
        is not made of triangles."""
        prim = self.document["meshes"][mesh]["primitives"][p]
        label = f"mesh '{self._mesh_name(mesh)}' primitive {p} (node {node} '{self.node_names[node]}')"
        mode = prim.get("mode", _TRIANGLES)
        if mode not in (_TRIANGLES, _STRIP, _FAN):
            warnings.warn(f"{label} is made of {_MODE_NAMES.get(mode, f'mode {mode}')}, not triangles: skipped",
                          UserWarning, stacklevel=3)
            return None
        if "POSITION" not in prim.get("attributes", {}):
            raise FormatError(f"{label} has no POSITION attribute", self.path)
        X = self._cached(prim["attributes"]["POSITION"])
        if X.shape[1] != 3:
            raise FormatError(f"{label}: POSITION must be VEC3, got {X.shape[1]} components", self.path)
        n = len(X)
        indices = self._cached(prim["indices"]).ravel() if "indices" in prim else np.arange(n)
        if indices.dtype.kind != "i":
            raise FormatError(f"{label}: its indices must be unsigned integers, got a {indices.dtype} accessor "
                              f"(accessors[{prim['indices']}] is normalized or float)", self.path)
        if len(indices) and (indices.min() < 0 or indices.max() >= n):
            bad = int(indices.max() if indices.max() >= n else indices.min())
            raise FormatError(f"{label}: an index is {bad}, but POSITION has {n} vertices", self.path)
        F = _triangles(np.asarray(indices, dtype=np.int64), mode)
        targets = np.zeros((len(prim.get("targets", [])), n, 3))
        for t, target in enumerate(prim.get("targets", [])):
            if "POSITION" in target:
                D = self._cached(target["POSITION"])
                if D.shape != (n, 3):
                    raise FormatError(f"{label}: morph target {t} POSITION must be {n} VEC3 like the primitive's, "
                                      f"got {D.shape[0]} rows of {D.shape[1]}", self.path)
                targets[t] = D
        weights = np.concatenate([self.morph_weights(node, mesh), np.zeros(len(targets))])[:len(targets)]
        positions = X.astype(float) + np.einsum("t,tnc->nc", weights, targets)
        return positions, F, targets, weights

    def morph_weights(self, node: int, mesh: int | None = None) -> np.ndarray:
        """(t,) float64: a mesh node's default morph weights (``node.weights``, else ``mesh.weights``, else 0).

        ``t`` is the largest target count of the mesh's primitives.
        """
        mesh = self.document["nodes"][node].get("mesh") if mesh is None else mesh
        if mesh is None:
            return np.zeros(0)
        m = self.document["meshes"][mesh]
        t = max((len(p.get("targets", [])) for p in m["primitives"]), default=0)
        w = np.asarray(self.document["nodes"][node].get("weights", m.get("weights", [])), dtype=float).ravel()
        return np.concatenate([w, np.zeros(t)])[:t]

    def skinned_primitives(self) -> list:
        """The triangle primitives of the default scene's skinned mesh nodes.

        Order: nodes in index order, then primitives in order. A node needs both ``mesh`` and ``skin``;
        skinned nodes outside the default scene are left out.

        Returns
        -------
        list of SkinnedPrimitive

        Raises
        ------
        InputError
            The asset has no skinned mesh in its default scene.
        FormatError
            A primitive without POSITION, indices past its vertices, joint indices past its skin's
            joints, ``JOINTS_s`` without ``WEIGHTS_s``.

        Warns
        -----
        UserWarning
            A points or lines primitive of a skinned node, which is skipped.
        """
        if self._skinned is None:
            out = []
            nodes = self.document.get("nodes", [])
            for i, node in enumerate(nodes):
                if "mesh" not in node or "skin" not in node or not self.in_scene[i]:
                    continue
                mesh, skin = node["mesh"], node["skin"]
                if not 0 <= skin < len(self.skins):
                    raise FormatError(f"nodes[{i}] names skin {skin}, which does not exist", self.path)
                for p, prim in enumerate(self.document["meshes"][mesh]["primitives"]):
                    geometry = self._geometry(i, mesh, p)
                    if geometry is None:
                        continue
                    X, F, targets, mw = geometry
                    J, W = self._skin_attributes(prim, len(X), len(self.skins[skin].joints),
                                                 f"mesh '{self._mesh_name(mesh)}' primitive {p}")
                    out.append(SkinnedPrimitive(
                        node=i, mesh=mesh, primitive=p, skin=skin, positions=_readonly(X), triangles=_readonly(F),
                        joints=_readonly(J), weights=_readonly(W), n_joints=len(self.skins[skin].joints),
                        targets=_readonly(targets), morph_weights=_readonly(mw), node_name=self.node_names[i],
                        mesh_name=self._mesh_name(mesh)))
            self._skinned = out
        if not self._skinned:
            raise InputError(f"{self.path} has no skin: no node of its default scene has both a mesh and a skin; "
                             "to weight an unskinned mesh use `bbw weights MESH --handles RIG.tgf`")
        return list(self._skinned)

    def _skin_attributes(self, prim: dict, n: int, k: int, label: str) -> tuple[np.ndarray, np.ndarray]:
        attributes = prim.get("attributes", {})
        J, W = [], []
        s = 0
        while f"JOINTS_{s}" in attributes or f"WEIGHTS_{s}" in attributes:
            if f"JOINTS_{s}" not in attributes or f"WEIGHTS_{s}" not in attributes:
                raise FormatError(f"{label} has only one of JOINTS_{s} and WEIGHTS_{s}", self.path)
            j, w = self._cached(attributes[f"JOINTS_{s}"]), self._cached(attributes[f"WEIGHTS_{s}"])
            if j.shape != (n, 4) or w.shape != (n, 4):
                raise FormatError(f"{label}: JOINTS_{s} / WEIGHTS_{s} must be {n} VEC4, got {j.shape} and "
                                  f"{w.shape}", self.path)
            if j.dtype.kind != "i":
                raise FormatError(f"{label}: JOINTS_{s} must hold unsigned integers, got a {j.dtype} accessor "
                                  "(normalized or float)", self.path)
            if len(j) and (j.min() < 0 or j.max() >= k):
                bad = int(j.max() if j.max() >= k else j.min())
                raise FormatError(f"{label}: JOINTS_{s} holds joint {bad}, but the skin has {k} joints", self.path)
            J.append(j.astype(np.int64))
            W.append(w.astype(float))
            s += 1
        if not J:
            return np.zeros((n, 0), dtype=np.int64), np.zeros((n, 0))
        return np.hstack(J), np.hstack(W)

    def rigid_primitives(self) -> list:
        """The triangle primitives of the default scene's mesh nodes without a skin, placed at rest.

        Order as :meth:`skinned_primitives`. ``world`` places the positions with the nodes' own
        transforms; :func:`bbweights.deform.gltf_pose.pose_rigid` poses them.

        Returns
        -------
        list of RigidPrimitive (possibly empty)

        Warns
        -----
        UserWarning
            A points or lines primitive, which is skipped.
        """
        if self._rigid is None:
            out = []
            G = self.global_matrices()
            for i, node in enumerate(self.document.get("nodes", [])):
                if "mesh" not in node or "skin" in node or not self.in_scene[i]:
                    continue
                mesh = node["mesh"]
                for p in range(len(self.document["meshes"][mesh]["primitives"])):
                    geometry = self._geometry(i, mesh, p)
                    if geometry is None:
                        continue
                    X, F, targets, mw = geometry
                    world = X @ G[i, :3, :3].T + G[i, :3, 3]
                    out.append(RigidPrimitive(node=i, mesh=mesh, primitive=p, positions=_readonly(X),
                                              triangles=_readonly(F), targets=_readonly(targets),
                                              morph_weights=_readonly(mw), world=_readonly(world),
                                              node_name=self.node_names[i], mesh_name=self._mesh_name(mesh)))
            self._rigid = out
        return list(self._rigid)

    # ------------------------------------------------------------------ writing

    def write_skin_weights(self, path: str | os.PathLike, weights: list, influences: int = 4,
                           weight_type: str = "unsigned_short") -> RebindReport:
        """Write a copy of the asset whose skinned primitives carry new skin weights.

        Only the ``JOINTS_s`` / ``WEIGHTS_s`` attributes of :meth:`skinned_primitives` change: as many
        sets as ``influences`` needs, old sets past them removed from the primitive. The new data goes
        in new buffer views appended to buffer 0 (a ``.glb``'s BIN chunk; for a ``.gltf`` whose buffer 0
        is an external file, a new ``.bin`` named after ``path`` beside it; a data URI stays a data
        URI). Accessors and buffer views that only the old weights used are reused for the new ones
        and the rest removed (indices renumbered), unless the file holds an extension not known to be
        free of such indices, when they are left in place. Relative URIs of external files are
        rewritten to reach the same files from ``path``'s folder. ``.glb`` / ``.gltf`` follows
        ``path``'s extension (a ``.gltf`` written as ``.glb`` also moves its data-URI images into
        buffer views; a ``.glb`` written as ``.gltf`` gets a data-URI buffer). Written atomically; the
        input files are never modified.

        Parameters
        ----------
        path : str or os.PathLike
            The output ``.glb`` or ``.gltf``; not the input file nor one of its external files.
        weights : list of (n_i, k_i) float
            One array per :meth:`skinned_primitives` entry: a row per vertex, a column per joint of the
            primitive's skin (``skin.joints`` order). Each row's ``influences`` largest weights are
            kept, renormalised and quantized by :func:`bbweights.io.gltf.skin_weights`.
        influences : int
            Weights kept per vertex (``ceil(influences / 4)`` sets).
        weight_type : str
            ``"unsigned_short"``, ``"unsigned_byte"`` (normalized integers whose rows sum exactly to
            the maximum) or ``"float"``.

        Returns
        -------
        RebindReport

        Raises
        ------
        InputError
            ``path`` equal to an input file, another extension than ``.glb`` / ``.gltf``, a wrong number
            or shape of weight arrays, non-finite weights, a vertex with no positive weight, two nodes
            sharing a mesh given different weights, bad ``influences`` / ``weight_type``.
        FormatError
            A primitive stored with Draco compression (its weights cannot be replaced), or the file
            cannot be written.

        Examples
        --------
        >>> import os, tempfile
        >>> from bbweights.rig import Rig
        >>> from bbweights.io.gltf import write_gltf
        >>> folder = tempfile.mkdtemp()
        >>> _ = write_gltf(os.path.join(folder, "tri.glb"), [[0, 0], [1, 0], [0, 1]], [[0, 1, 2]],
        ...                [[1, 0], [0, 1], [0.5, 0.5]], Rig(joints=[[0, 0], [1, 0]]))
        >>> asset = GltfAsset.read(os.path.join(folder, "tri.glb"))
        >>> report = asset.write_skin_weights(os.path.join(folder, "rebound.glb"), [[[1, 0], [1, 0], [0, 1]]])
        >>> report.sets, GltfAsset.read(report.path).skinned_primitives()[0].dense_weights().tolist()
        ([1], [[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
        """
        out_path = as_path(path)
        ext = os.path.splitext(out_path)[1].lower()
        out_folder = os.path.dirname(os.path.abspath(out_path))
        in_folder = os.path.dirname(os.path.abspath(self.path))
        inputs = {os.path.abspath(self.path)} | set(self._external_files())
        if os.path.abspath(out_path) in inputs or os.path.exists(out_path) and any(
                os.path.exists(f) and os.path.samefile(out_path, f) for f in inputs):
            raise InputError(f"path {out_path!r} is an input file of the asset: write the rebound asset elsewhere")
        if ext not in (".glb", ".gltf"):
            raise InputError(f"path must end in .glb or .gltf, got {out_path!r}")
        prims = self.skinned_primitives()
        if not isinstance(weights, (list, tuple)) or len(weights) != len(prims):
            got = len(weights) if isinstance(weights, (list, tuple)) else type(weights).__name__
            raise InputError(f"weights must be a list of {len(prims)} arrays, one per skinned primitive, got {got}")
        if weight_type not in WEIGHT_TYPES:
            raise InputError(f"weight_type must be one of {', '.join(WEIGHT_TYPES)}, got {weight_type!r}")

        # Pack every primitive's weights; a mesh shared by several nodes must get the same ones.
        packed: dict[tuple[int, int], tuple] = {}
        sets, dropped = [], []
        for i, (prim, W) in enumerate(zip(prims, weights)):
            W = np.asarray(W, dtype=float) if not hasattr(W, "toarray") else W.toarray()
            n, k = len(prim.positions), prim.n_joints
            if W.shape != (n, k):
                raise InputError(f"weights[{i}] for {prim.label} must have shape ({n}, {k}) (a row per vertex, a "
                                 f"column per joint of skin {prim.skin}), got {W.shape}")
            try:
                J, Q, d = skin_weights(W, influences, weight_type)
            except InputError as exc:
                raise InputError(f"weights[{i}] for {prim.label}: {exc}") from None
            key = (prim.mesh, prim.primitive)
            if key in packed and not (np.array_equal(packed[key][0], J) and np.array_equal(packed[key][1], Q)):
                raise InputError(f"weights[{i}] for {prim.label}: the mesh is shared with node {packed[key][2]}, "
                                 "which was given other weights; a mesh's weights are stored once")
            packed.setdefault(key, (J, Q, prim.node))
            ext_ = self.document["meshes"][prim.mesh]["primitives"][prim.primitive].get("extensions", {})
            if "KHR_draco_mesh_compression" in ext_:
                raise FormatError(f"{prim.label} is Draco-compressed: its skin weights cannot be replaced",
                                  self.path)
            sets.append(J.shape[1] // 4)
            dropped.append(float(d))

        doc = copy.deepcopy(self.document)
        buffer0 = bytearray(self.buffers[0]) if self.buffers else bytearray()
        rewrite = _Rewrite(doc, buffer0, self._renumber_safe())
        added = rewrite.replace(packed, weight_type)
        if ext == ".glb" and not self.binary:
            # A GLB's images belong in its buffer: data URIs move into buffer views.
            for image in doc.get("images", []):
                uri = image.get("uri")
                if isinstance(uri, str) and uri.startswith("data:"):
                    media = uri[5:].partition(",")[0].split(";")[0]
                    image["bufferView"] = rewrite.append_raw(_parse_data_uri(uri, "image", self.path))
                    image["mimeType"] = image.get("mimeType", media or "image/png")
                    del image["uri"]
            added = len(buffer0) - len(self.buffers[0] if self.buffers else b"")
        if not doc.get("buffers"):
            doc["buffers"] = [{"byteLength": 0}]
        doc["buffers"][0]["byteLength"] = len(buffer0)

        # Containers and URIs.
        buffer_path = None
        files: list[tuple[str, bytes]] = []
        for i, buf in enumerate(doc.get("buffers", [])[1:], start=1):
            self._move_uri(buf, in_folder, out_folder)
        for image in doc.get("images", []):
            self._move_uri(image, in_folder, out_folder)
        uri0 = self.document["buffers"][0].get("uri") if self.document.get("buffers") else None
        if ext == ".glb":
            doc["buffers"][0].pop("uri", None)
            data = _glb_bytes(doc, bytes(buffer0), self._extra_chunks if self.binary else [])
        else:
            if uri0 is not None and _is_relative_file(uri0):
                root = os.path.splitext(os.path.basename(out_path))[0]
                buffer_path = os.path.join(out_folder, root + ".bin")
                if os.path.abspath(buffer_path) in inputs:
                    raise InputError(f"path {out_path!r} would write its buffer to {buffer_path}, an input file of "
                                     "the asset: choose another name")
                doc["buffers"][0]["uri"] = urllib.parse.quote(root + ".bin")
                files.append((buffer_path, bytes(buffer0)))
            else:
                doc["buffers"][0]["uri"] = ("data:application/octet-stream;base64,"
                                            + base64.b64encode(bytes(buffer0)).decode("ascii"))
            data = json.dumps(doc, indent=1, ensure_ascii=False).encode("utf-8")
        files.append((out_path, data))
        written = []
        try:
            for file, content in files:
                atomic_write(file, lambda tmp, content=content: _write_bytes(tmp, content))
                written.append(file)
        except FormatError:
            for file in written:
                try:
                    os.unlink(file)
                except OSError:
                    pass
            raise
        return RebindReport(path=out_path, buffer_path=buffer_path, primitives=[p.label for p in prims], sets=sets,
                            max_dropped=dropped, influences=int(influences), weight_type=weight_type,
                            bytes_added=added)

    def _external_files(self) -> list:
        folder = os.path.dirname(os.path.abspath(self.path))
        out = []
        for item in self.document.get("buffers", []) + self.document.get("images", []):
            uri = item.get("uri")
            if isinstance(uri, str) and _is_relative_file(uri):
                out.append(_uri_file(uri, folder))
        return out

    @staticmethod
    def _move_uri(item: dict, in_folder: str, out_folder: str) -> None:
        uri = item.get("uri")
        if isinstance(uri, str) and _is_relative_file(uri) and in_folder != out_folder:
            rel = os.path.relpath(_uri_file(uri, in_folder), out_folder).replace(os.sep, "/")
            item["uri"] = urllib.parse.quote(rel)

    def _renumber_safe(self) -> bool:
        names: set = set(self.document.get("extensionsUsed", []))

        def walk(obj) -> None:
            if isinstance(obj, dict):
                for key, value in obj.items():
                    if key == "extensions" and isinstance(value, dict):
                        names.update(value)
                    if key != "extras":
                        walk(value)
            elif isinstance(obj, list):
                for value in obj:
                    walk(value)

        walk(self.document)
        return all(_supported(name, _RENUMBER_SAFE) for name in names)


def _write_bytes(path: str, data: bytes) -> None:
    with open(path, "wb") as fh:
        fh.write(data)


def _glb_bytes(doc: dict, binary: bytes, extra_chunks: list) -> bytes:
    text = json.dumps(doc, separators=(",", ":"), ensure_ascii=False).encode("utf-8")
    text += b" " * (-len(text) % 4)
    binary += b"\0" * (-len(binary) % 4)
    parts = [struct.pack("<II", len(text), _JSON_CHUNK), text, struct.pack("<II", len(binary), _BIN_CHUNK), binary]
    for kind, chunk in extra_chunks:
        parts += [struct.pack("<II", len(chunk), kind), chunk]
    body = b"".join(parts)
    return struct.pack("<4sII", _GLB_MAGIC, 2, 12 + len(body)) + body


# ---------------------------------------------------------------------- the rewrite

def _accessor_refs(doc: dict):
    """Yield (container, key) for every accessor index the document holds (known places)."""
    for mesh in doc.get("meshes", []):
        for prim in mesh.get("primitives", []):
            attrs = prim.get("attributes", {})
            for key in attrs:
                yield attrs, key
            if "indices" in prim:
                yield prim, "indices"
            for target in prim.get("targets", []):
                for key in target:
                    yield target, key
    for skin in doc.get("skins", []):
        if "inverseBindMatrices" in skin:
            yield skin, "inverseBindMatrices"
    for anim in doc.get("animations", []):
        for sampler in anim.get("samplers", []):
            for key in ("input", "output"):
                if key in sampler:
                    yield sampler, key
    for node in doc.get("nodes", []):
        inst = node.get("extensions", {}).get("EXT_mesh_gpu_instancing", {}).get("attributes", {})
        for key in inst:
            yield inst, key


def _view_refs(doc: dict):
    """Yield (container, key) for every buffer view index the document holds (known places)."""
    for acc in doc.get("accessors", []):
        if "bufferView" in acc:
            yield acc, "bufferView"
        sparse = acc.get("sparse")
        if sparse:
            for part in ("indices", "values"):
                if "bufferView" in sparse.get(part, {}):
                    yield sparse[part], "bufferView"
    yield from _other_view_refs(doc)


def _other_view_refs(doc: dict):
    """Yield (container, key) for the buffer view indices held outside accessors."""
    for image in doc.get("images", []):
        if "bufferView" in image:
            yield image, "bufferView"
    for mesh in doc.get("meshes", []):
        for prim in mesh.get("primitives", []):
            draco = prim.get("extensions", {}).get("KHR_draco_mesh_compression")
            if draco and "bufferView" in draco:
                yield draco, "bufferView"


class _Rewrite:
    """Puts new JOINTS / WEIGHTS data into a copied document and its buffer 0."""

    def __init__(self, doc: dict, buffer0: bytearray, renumber: bool):
        self.doc, self.buffer0, self.renumber = doc, buffer0, renumber
        doc.setdefault("accessors", [])
        doc.setdefault("bufferViews", [])

    def _append(self, data: np.ndarray) -> dict:
        raw = np.ascontiguousarray(data).tobytes()
        self.buffer0.extend(b"\0" * (-len(self.buffer0) % 4))
        view = {"buffer": 0, "byteOffset": len(self.buffer0), "byteLength": len(raw),
                "byteStride": data.shape[1] * data.itemsize, "target": _ARRAY_BUFFER}
        self.buffer0.extend(raw)
        return view

    def append_raw(self, raw: bytes) -> int:
        """Append ``raw`` as a buffer view without target or stride; its index."""
        self.buffer0.extend(b"\0" * (-len(self.buffer0) % 4))
        self.doc["bufferViews"].append({"buffer": 0, "byteOffset": len(self.buffer0), "byteLength": len(raw)})
        self.buffer0.extend(raw)
        return len(self.doc["bufferViews"]) - 1

    def replace(self, packed: dict, weight_type: str) -> int:
        doc = self.doc
        start = len(self.buffer0)
        weight_component, one = WEIGHT_TYPES[weight_type]
        meshes = doc["meshes"]
        # The old skin attributes of the primitives rewritten, and who else uses their accessors.
        rewritten = {key for key in packed}
        old: set = set()
        for (m, p) in rewritten:
            attrs = meshes[m]["primitives"][p]["attributes"]
            old |= {a for name, a in attrs.items() if name.startswith(("JOINTS_", "WEIGHTS_"))}
        kept_users: set = set()
        for container, key in _accessor_refs(doc):
            owner = next(((m, p) for (m, p) in rewritten if meshes[m]["primitives"][p]["attributes"] is container),
                         None)
            if owner is not None and key.startswith(("JOINTS_", "WEIGHTS_")):
                continue
            kept_users.add(container[key])
        free = sorted(a for a in old if a not in kept_users) if self.renumber else []
        old_views = {doc["accessors"][a].get("bufferView") for a in free}
        for a in free:
            sparse = doc["accessors"][a].get("sparse", {})
            old_views |= {sparse.get(part, {}).get("bufferView") for part in ("indices", "values")}
        old_views.discard(None)

        # New accessors: reuse a freed index of the same attribute name first, then any freed one.
        made: dict[bytes, int] = {}
        slots = {}
        for (m, p) in rewritten:
            attrs = meshes[m]["primitives"][p]["attributes"]
            for name, a in attrs.items():
                if a in free and name.startswith(("JOINTS_", "WEIGHTS_")):
                    slots.setdefault(name, [])
                    if a not in slots[name]:
                        slots[name].append(a)
        pool = list(free)
        new_views: list[dict] = []
        new_accessors: dict[int, dict] = {}
        for (m, p), (J, Q, _) in packed.items():
            attrs = meshes[m]["primitives"][p]["attributes"]
            k_max = int(J.max(initial=0))
            jdtype, jcomp = (np.uint8, _UBYTE) if k_max < 256 else (np.uint16, _USHORT)
            for name in [n for n in attrs if n.startswith(("JOINTS_", "WEIGHTS_"))]:
                del attrs[name]
            for s in range(J.shape[1] // 4):
                cols = slice(4 * s, 4 * s + 4)
                for name, data, comp, norm in ((f"JOINTS_{s}", J[:, cols].astype(jdtype), jcomp, False),
                                               (f"WEIGHTS_{s}", np.ascontiguousarray(Q[:, cols]), weight_component,
                                                one is not None)):
                    fingerprint = f"{name}:{comp}:".encode() + data.tobytes()
                    if fingerprint in made:
                        attrs[name] = made[fingerprint]
                        continue
                    acc = {"componentType": comp, "count": int(len(data)), "type": "VEC4"}
                    if norm:
                        acc["normalized"] = True
                    same = [a for a in slots.get(name, []) if a in pool]
                    if same:
                        index = same[0]
                        if "name" in doc["accessors"][index]:
                            acc["name"] = doc["accessors"][index]["name"]
                    elif pool:
                        index = pool[0]
                    else:
                        index = len(doc["accessors"]) + sum(1 for i in new_accessors if i >= len(doc["accessors"]))
                    if index in pool:
                        pool.remove(index)
                    new_views.append(self._append(data))
                    acc["bufferView"] = ("new", len(new_views) - 1)
                    new_accessors[index] = acc
                    made[fingerprint] = index
                    attrs[name] = index
        n_old = len(doc["accessors"])
        for index in sorted(new_accessors):
            if index < n_old:
                doc["accessors"][index] = new_accessors[index]
            else:
                doc["accessors"].append(new_accessors[index])

        # Buffer views: freed ones (no remaining user) take the new views, the others are appended.
        leaving = set(pool)
        used_views = set()
        for i, acc in enumerate(doc["accessors"]):
            if i in leaving:
                continue
            sparse = acc.get("sparse", {})
            used_views |= {acc.get("bufferView"), sparse.get("indices", {}).get("bufferView"),
                           sparse.get("values", {}).get("bufferView")}
        used_views |= {c[k] for c, k in _other_view_refs(doc)}
        view_pool = sorted(v for v in old_views if v not in used_views)
        placed = []
        for view in new_views:
            if view_pool:
                v = view_pool.pop(0)
                doc["bufferViews"][v] = view
            else:
                doc["bufferViews"].append(view)
                v = len(doc["bufferViews"]) - 1
            placed.append(v)
        for acc in new_accessors.values():
            acc["bufferView"] = placed[acc["bufferView"][1]]

        # Remove what is left unused (accessor slots not refilled, views not refilled).
        self._remove("accessors", sorted(pool), _accessor_refs)
        self._remove("bufferViews", view_pool, _view_refs)
        return len(self.buffer0) - start

    def _remove(self, kind: str, indices: list, refs) -> None:
        if not indices:
            return
        items = self.doc[kind]
        gone = np.zeros(len(items), dtype=bool)
        gone[indices] = True
        new_index = np.cumsum(~gone) - 1
        for container, key in list(refs(self.doc)):
            container[key] = int(new_index[container[key]])
        self.doc[kind] = [item for i, item in enumerate(items) if not gone[i]]
