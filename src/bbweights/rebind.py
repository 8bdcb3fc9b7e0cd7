"""Rebinding a skinned glTF character: its skeleton as a rig, new weights for all its skinned parts.

The shape is every skinned primitive of the default scene, in bind space,
weighted together on one domain (messy meshes get a carved volume: see
:func:`bbweights.domain.prepare_domain`). The rig comes from the skins:

* **joints**: the joints of the skins the skinned primitives use, each once;
  a joint sits at its bind position, the origin of the inverse of its inverse
  bind matrix, in the bind space of the first skinned primitive's skin
  (other skins are brought there through a joint they share);
* **handles**: one weight column per joint. A joint's handle is the segments
  from it to its child joints (the nearest joints below it in the node
  hierarchy); a joint with several children owns all of them, so a hip or a
  hand is one handle. Segments of zero length are left out;
* **leaf joints** (no child joint) come in two kinds. An *end site* (a
  marker such as ``HeadTop_End``, which no animation moves and the asset's
  own weights do not use) gets a zero column. A leaf that deforms (animated,
  or weighted in the asset: a head, a hand, a tail tip modelled without an
  end site) gets a segment from it onward along its parent's direction, half
  as long as its parent's segment, so that the part beyond it follows it;
* **zero columns**: end sites, joints whose name matches ``exclude``
  (helpers, twist or IK targets, weapons) and joints whose segments all lie
  outside the shape get weight zero everywhere. A column of a joint that a
  primitive's skin does not list is zero on that primitive;
* parts of a segment outside the shape are clipped, with a warning naming it
  (the skeleton sticks out of the mesh there).

Weights are then limited to ``influences`` per vertex by re-solving
(:func:`bbweights.methods.influences.limit_influences`) and written into a
copy of the asset in which only the skin weights change
(:meth:`bbweights.io.gltf_asset.GltfAsset.write_skin_weights`).
"""
from __future__ import annotations

import re
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .errors import InputError, RigError
from .io.gltf_asset import GltfAsset
from .rig import Rig

#: Joint positions closer than this fraction of the skeleton's size make a segment of zero length.
ZERO_SEGMENT = 1e-6
#: Skins that disagree about a shared joint's bind placement by more than this (relative) are refused.
SKIN_TOLERANCE = 1e-4
#: A deforming leaf joint's segment: this fraction of its parent's segment, onward.
LEAF_SEGMENT = 0.5


@dataclass(frozen=True)
class SkeletonRig:
    """A glTF skeleton as a rig.

    Attributes
    ----------
    rig : Rig
        Bone handles only (grouped per joint), in bind space, named by joint.
    joints : (k,) int
        Node index of each joint, in the order of the weight columns the
        asset gets (the first skin's joints, then other skins' new ones).
    names : list of str
        Each joint's node name.
    positions : (k, 3) float
        Bind positions.
    handle_joint : (m,) int
        The joint (an index into ``joints``) of each of ``rig``'s columns.
    zero : dict of int -> str
        Joints whose column is zero, with the reason.
    """

    rig: Rig
    joints: np.ndarray
    names: list
    positions: np.ndarray
    handle_joint: np.ndarray
    zero: dict = field(default_factory=dict)

    def expand(self, W: np.ndarray) -> np.ndarray:
        """``(n, k)``: weights ``W (n, m)`` of the rig's columns spread over every joint (zero elsewhere)."""
        out = np.zeros((W.shape[0], len(self.joints)))
        out[:, self.handle_joint] = W
        return out


@dataclass(frozen=True)
class Character:
    """The skinned primitives of an asset as one shape in bind space, with its skeleton.

    Attributes
    ----------
    asset : GltfAsset
    primitives : list of SkinnedPrimitive
    vertices : (n, 3) float
        All primitives' vertices, primitive after primitive, in the reference bind space.
    triangles : (f, 3) int
        Their triangles.
    offsets : (p + 1,) int
        Primitive ``i``'s vertices are rows ``offsets[i]:offsets[i + 1]``.
    skeleton : SkeletonRig
    skin_columns : list of (k_i,) int
        For each primitive, the joint (index into ``skeleton.joints``) of each of its skin's joints.
    allowed : (n, k) bool
        Whether each joint may weight each vertex (it is in the vertex's skin).
    """

    asset: GltfAsset
    primitives: list
    vertices: np.ndarray
    triangles: np.ndarray
    offsets: np.ndarray
    skeleton: SkeletonRig
    skin_columns: list
    allowed: np.ndarray

    @property
    def height(self) -> float:
        """The extent of the vertices along their longest axis (the scale of the report's distances)."""
        return float(np.ptp(self.vertices, axis=0).max())

    def per_primitive(self, W: np.ndarray) -> list:
        """Joint weights ``W (n, k)`` split into each primitive's rows and its skin's columns."""
        return [W[a:b][:, cols] for a, b, cols in zip(self.offsets[:-1], self.offsets[1:], self.skin_columns)]

    def joint_weights(self) -> np.ndarray:
        """``(n, k)``: the asset's own skin weights on every vertex, by joint."""
        W = np.zeros((len(self.vertices), len(self.skeleton.joints)))
        for prim, a, cols in zip(self.primitives, self.offsets[:-1], self.skin_columns):
            W[a:a + len(prim.positions)][:, cols] = prim.dense_weights()
        return W


def _bind_transforms(asset: GltfAsset, skins: list) -> dict:
    """For each skin used, the affine (4, 4) matrix from its bind space into the first one's."""
    ref = asset.skins[skins[0]]
    ref_ibm = {int(j): m for j, m in zip(ref.joints, ref.inverse_bind)}
    out = {skins[0]: np.eye(4)}
    for s in skins[1:]:
        skin = asset.skins[s]
        shared = [(int(j), m) for j, m in zip(skin.joints, skin.inverse_bind) if int(j) in ref_ibm]
        if not shared:
            raise InputError(f"skin {s} '{skin.name}' shares no joint with skin {skins[0]} '{ref.name}', so their "
                             "parts cannot be placed in one bind space")
        Ms = np.stack([np.linalg.inv(ref_ibm[j]) @ m for j, m in shared])
        M = Ms[0]
        scale = max(1.0, float(np.abs(M[:3, 3]).max()))
        if np.abs(Ms - M).max() > SKIN_TOLERANCE * scale:
            raise InputError(f"skin {s} '{skin.name}' and skin {skins[0]} '{ref.name}' place their shared joints "
                             "differently (they were bound in different poses)")
        out[s] = M
    return out


def skeleton_rig(asset: GltfAsset, exclude: str | None = None, primitives: list | None = None) -> SkeletonRig:
    """The rig of an asset's skeleton: one handle per joint with child joints (see the module docstring).

    Parameters
    ----------
    asset : GltfAsset
    exclude : str or None
        A regular expression: joints whose name it matches (``re.search``) get zero columns.
    primitives : list of SkinnedPrimitive or None
        The primitives whose skins make the skeleton (default: all skinned ones).

    Returns
    -------
    SkeletonRig

    Raises
    ------
    InputError
        No skinned primitive, an invalid ``exclude``, skins bound in different poses.
    RigError
        No joint left with a segment (every joint an end site or excluded).
    """
    prims = asset.skinned_primitives() if primitives is None else primitives
    if exclude is not None:
        try:
            pattern = re.compile(exclude)
        except re.error as exc:
            raise InputError(f"exclude: {exclude!r} is not a regular expression ({exc})") from None
    skins = list(dict.fromkeys(p.skin for p in prims))
    M = _bind_transforms(asset, skins)
    joints, position = [], {}
    for s in skins:
        skin = asset.skins[s]
        for j, ibm in zip(skin.joints, skin.inverse_bind):
            j = int(j)
            if j not in position:
                joints.append(j)
                position[j] = (M[s] @ np.linalg.inv(ibm))[:3, 3]
    joints = np.asarray(joints, dtype=np.int64)
    index = {j: i for i, j in enumerate(joints)}
    names = [asset.node_names[j] for j in joints]
    P = np.stack([position[j] for j in joints])
    # Each joint's parent joint: its nearest ancestor among the joints.
    parent = np.full(len(joints), -1, dtype=np.int64)
    for i, j in enumerate(joints):
        a = int(asset.parents[j])
        while a >= 0 and a not in index:
            a = int(asset.parents[a])
        parent[i] = index.get(a, -1)
    # Joints that coincide (siblings modelled at one point) are placed exactly together, so their
    # segments' samples become shared vertices instead of slivers a rounding error apart.
    size = max(float(np.ptp(P, axis=0).max()), 1e-300)
    from .domain.soup import weld_vertices

    rep = weld_vertices(P, ZERO_SEGMENT * size)
    first = np.zeros(int(rep.max()) + 1, dtype=np.int64)
    first[rep[::-1]] = np.arange(len(P))[::-1]
    P = P[first[rep]]
    zero = {}
    excluded = np.zeros(len(joints), dtype=bool)
    if exclude is not None:
        excluded = np.array([bool(pattern.search(n)) for n in names])
    segments = []  # (parent joint, child joint); a child index >= len(joints) is a leaf's extension
    for c in np.flatnonzero(parent >= 0):
        p = int(parent[c])
        if not excluded[p] and np.linalg.norm(P[c] - P[p]) > ZERO_SEGMENT * size:
            segments.append((p, int(c)))
    has_child = np.zeros(len(joints), dtype=bool)
    has_child[parent[parent >= 0]] = True
    deforming = _deforming_joints(asset, prims, joints)
    tips = []
    for i in np.flatnonzero(~has_child & deforming & ~excluded & (parent >= 0)):
        along = P[i] - P[parent[i]]
        length = np.linalg.norm(along)
        if length > ZERO_SEGMENT * size:
            segments.append((int(i), len(joints) + len(tips)))
            tips.append(P[i] + LEAF_SEGMENT * along)
    owners = sorted({p for p, _ in segments})
    for i in range(len(joints)):
        if excluded[i]:
            zero[i] = "excluded"
        elif not has_child[i] and i not in owners:
            zero[i] = "an end site (no child joint, not animated, not weighted in the asset)"
        elif i not in owners:
            zero[i] = "its child joints sit where it does (no segment of positive length)"
    if not owners:
        raise RigError("the skeleton has no joint with a child joint at a distance (every joint is an end site"
                       + (" or excluded)" if exclude is not None else ")"))
    group = {p: g for g, p in enumerate(owners)}
    BE = np.asarray(segments, dtype=np.int64)
    PT = np.vstack([P, np.asarray(tips).reshape(-1, 3)])
    all_names = names + [f"{names[p]} (tip)" for p, c in segments if c >= len(joints)]
    used = np.unique(BE.ravel())
    new = np.full(len(PT), -1, dtype=np.int64)
    new[used] = np.arange(len(used))
    rig = Rig(joints=PT[used], bones=new[BE], bone_groups=[group[p] for p, _ in segments],
              joint_names=[all_names[i] for i in used])
    return SkeletonRig(rig=rig, joints=joints, names=names, positions=P, handle_joint=np.asarray(owners),
                       zero=zero)


def _deforming_joints(asset: GltfAsset, prims: list, joints: np.ndarray) -> np.ndarray:
    """(k,) bool: joints an animation drives or the asset's own weights use."""
    index = {int(j): i for i, j in enumerate(joints)}
    out = np.zeros(len(joints), dtype=bool)
    for anim in asset.document.get("animations", []):
        for ch in anim.get("channels", []):
            node = ch.get("target", {}).get("node")
            if node in index and ch["target"].get("path") in ("translation", "rotation", "scale"):
                out[index[node]] = True
    for prim in prims:
        if prim.weights.size:
            w = np.bincount(prim.joints.ravel(), weights=prim.weights.ravel(), minlength=prim.n_joints)
            skin = asset.skins[prim.skin].joints
            out[[index[int(j)] for j in skin[w > 0]]] = True
    return out


def character(asset: GltfAsset, exclude: str | None = None) -> Character:
    """All skinned primitives of ``asset`` as one shape in bind space, with the skeleton's rig.

    Raises
    ------
    InputError
        No skinned primitive (see :meth:`GltfAsset.skinned_primitives`), skins bound differently.
    """
    prims = asset.skinned_primitives()
    skeleton = skeleton_rig(asset, exclude, prims)
    skins = list(dict.fromkeys(p.skin for p in prims))
    M = _bind_transforms(asset, skins)
    index = {int(j): i for i, j in enumerate(skeleton.joints)}
    V, F, offsets, cols = [], [], [0], []
    for prim in prims:
        X = prim.positions @ M[prim.skin][:3, :3].T + M[prim.skin][:3, 3]
        F.append(prim.triangles + offsets[-1])
        V.append(X)
        offsets.append(offsets[-1] + len(X))
        cols.append(np.array([index[int(j)] for j in asset.skins[prim.skin].joints], dtype=np.int64))
    n = offsets[-1]
    allowed = np.zeros((n, len(skeleton.joints)), dtype=bool)
    for a, b, c in zip(offsets[:-1], offsets[1:], cols):
        allowed[a:b][:, c] = True
    return Character(asset=asset, primitives=prims, vertices=np.vstack(V), triangles=np.vstack(F),
                     offsets=np.asarray(offsets), skeleton=skeleton, skin_columns=cols, allowed=allowed)


@dataclass(frozen=True)
class Rebinding:
    """New weights for a character's skinned primitives, and how they were made.

    Attributes
    ----------
    character : Character
    rig_weights : RigWeights
        The weights on the domain (:func:`bbweights.pipeline.compute_weights`).
    limit : InfluenceLimit
        The weights limited to ``influences`` per vertex, re-solved.
    weights : (n, k) float
        Final weights of every vertex, by joint (``character.skeleton.joints``).
    timings : dict
        Seconds per stage.
    """

    character: Character
    rig_weights: object
    limit: object
    weights: np.ndarray
    timings: dict = field(default_factory=dict)

    @property
    def per_primitive(self) -> list:
        """The final weights split per skinned primitive, columns in its skin's joint order."""
        return self.character.per_primitive(self.weights)

    def write(self, path, weight_type: str = "unsigned_short"):
        """Write the asset with these weights (:meth:`GltfAsset.write_skin_weights`); returns its report."""
        return self.character.asset.write_skin_weights(path, self.per_primitive, influences=self.limit.influences,
                                                       weight_type=weight_type)


def rebind(asset, method: str = "bbw", influences: int = 4, exclude: str | None = None, domain: str | None = None,
           resolution=None, samples_per_bone: int | None = None, progress=None,
           stage: Callable[[str], None] | None = None, *, meshing=None) -> Rebinding:
    """Compute new skin weights for every skinned primitive of a glTF asset (see the module docstring).

    Parameters
    ----------
    asset : GltfAsset, str or Path
        The asset, or its file.
    method : str
        A weight method (:func:`bbweights.methods.method_names`) that takes bones.
    influences : int
        Weights per vertex at most (the re-solve of :func:`~bbweights.methods.influences.limit_influences`).
    exclude : str or None
        Joints whose name this regular expression matches get zero columns.
    domain, resolution, samples_per_bone
        Meshing options, as for :func:`bbweights.pipeline.compute_weights`
        (None: not given, the default).
    progress, stage
        Progress callbacks, as for :func:`bbweights.pipeline.compute_weights`.
    meshing : MeshingOptions, dict or None
        The meshing options as one object instead (:class:`~bbweights.domain.MeshingOptions`),
        as for :func:`bbweights.pipeline.compute_weights`.

    Returns
    -------
    Rebinding

    Raises
    ------
    InputError, MeshError, RigError, FormatError, ConvergenceError
        As the stages' functions.
    """
    from .io import MeshData
    from .methods.influences import limit_influences
    from .pipeline import compute_weights

    say = stage or (lambda s: None)
    timings = {}
    t = time.perf_counter()
    if not isinstance(asset, GltfAsset):
        say(f"reading {asset}")
        asset = GltfAsset.read(asset)
    ch = character(asset, exclude)
    sk = ch.skeleton
    timings["read"] = time.perf_counter() - t
    say(f"{len(ch.primitives)} skinned primitive(s), {len(ch.vertices):,} vertices, {len(ch.triangles):,} "
        f"triangles; {len(sk.joints)} joints, {sk.rig.n_handles} with segments "
        f"({len(sk.zero)} zero columns: {_reasons(sk.zero)})")
    rw = compute_weights(MeshData(vertices=ch.vertices, triangles=ch.triangles), sk.rig, method, meshing=meshing,
                         domain=domain, resolution=resolution, samples_per_bone=samples_per_bone,
                         progress=progress, stage=stage)
    timings.update(rw.timings)
    t = time.perf_counter()
    allowed = ch.allowed[:, sk.handle_joint]
    if rw.columns is not None and not allowed[:, rw.columns].any(axis=1).all():
        i = int(np.flatnonzero(~allowed[:, rw.columns].any(axis=1))[0])
        prim = ch.primitives[int(np.searchsorted(ch.offsets, i, side="right")) - 1]
        raise RigError(f"{prim.label}: none of its skin's joints weights any part of the shape")
    say(f"limiting to {influences} influences per vertex")
    limit = limit_influences(rw, influences, allowed=allowed, progress=progress)
    timings["influences"] = time.perf_counter() - t
    return Rebinding(character=ch, rig_weights=rw, limit=limit, weights=sk.expand(limit.weights), timings=timings)


def _reasons(zero: dict) -> str:
    counts: dict = {}
    for why in zero.values():
        counts[why.split(" (")[0]] = counts.get(why.split(" (")[0], 0) + 1
    return ", ".join(f"{n} {w}" for w, n in counts.items()) or "none"


def weight_stats(W: np.ndarray, tol: float = 1e-3) -> dict:
    """Vertices with no weight and rows not summing to one (within ``tol``) of weights ``W (n, k)``."""
    total = np.clip(W, 0.0, None).sum(axis=1)
    return {"unweighted_vertices": int((total <= 1e-9).sum()),
            "rows_not_summing_to_one": int((np.abs(W.sum(axis=1) - 1.0) > tol).sum()),
            "min_weight": float(W.min()), "max_weight": float(W.max())}


def across_gaps(rebinding: Rebinding) -> np.ndarray:
    """(n, k) bool: which mesh vertices lie across a gap from each joint's handle.

    The gap test of :func:`bbweights.analysis.gap_vertices` on the domain of
    the new weights (near the handle in space, far from it along the domain),
    carried to the mesh: a vertex is across a gap when every domain vertex it
    takes its weights from is.
    """
    from .analysis import gap_vertices

    rw = rebinding.rig_weights
    dom = rw.domain
    gap = gap_vertices(dom.vertices, dom.elements, rw.conditions.handle_vertices)
    n = dom.n_input
    if dom.transfer is None:
        near = ~gap[:n]
    else:
        R = (dom.transfer > 0).astype(np.float64)
        near = np.asarray(R @ (~gap).astype(np.float64)) > 0
    out_solved = ~near
    cols = np.arange(rw.rig.n_handles) if rw.columns is None else rw.columns
    out = np.zeros((n, len(rebinding.character.skeleton.joints)), dtype=bool)
    out[:, rebinding.character.skeleton.handle_joint[cols]] = out_solved
    return out


def leak(W: np.ndarray, gaps: np.ndarray, names: list) -> dict:
    """The largest weight a joint puts on a vertex across a gap from it (:func:`across_gaps`)."""
    L = np.where(gaps, np.clip(W, 0.0, None), 0.0)
    per_joint = L.max(axis=0, initial=0.0)
    j = int(np.argmax(per_joint)) if per_joint.size else 0
    return {"max_leak": float(per_joint.max(initial=0.0)), "worst_joint": names[j] if per_joint.size else None,
            "vertices_with_leak_over_0.05": int((L > 0.05).any(axis=1).sum())}


def sample_times(asset, per_animation: int = 4, animations: int | None = None) -> list:
    """``[(animation name, time)]``: ``per_animation`` times spread over each animation (keyframes' span)."""
    from .deform.gltf_pose import animation_duration, animation_names

    out = []
    for a, name in list(enumerate(animation_names(asset)))[:animations]:
        t0, t1 = animation_duration(asset, a)
        for t in np.linspace(t0, t1, per_animation + 1)[1:] if t1 > t0 else [t0]:
            out.append((name, float(t)))
    return out


def deformation_difference(asset, W_a: list, W_b: list, times: list, height: float) -> list:
    """Per ``(animation, time)``: max and mean distance between the poses of weights ``W_a`` and ``W_b``, over ``height``."""
    from .deform.gltf_pose import pose_skinned

    out = []
    for name, t in times:
        A = np.vstack(pose_skinned(asset, name, t, weights=W_a))
        B = np.vstack(pose_skinned(asset, name, t, weights=W_b))
        d = np.linalg.norm(A - B, axis=1) / height
        out.append({"animation": name, "time": t, "max": float(d.max()), "mean": float(d.mean())})
    return out


def rebind_report(rebinding: Rebinding, others: dict | None = None, times: list | None = None) -> dict:
    """The JSON report's comparison: the input's weights, ours and any ``others`` (name -> (n, k) weights).

    For each: :func:`weight_stats`, the :func:`leak` across gaps and, against
    the input's weights, the :func:`deformation_difference` at ``times``
    (default :func:`sample_times`).
    """
    ch = rebinding.character
    names = ch.skeleton.names
    gaps = across_gaps(rebinding)
    times = sample_times(ch.asset) if times is None else times
    given = ch.joint_weights()
    sets = {"input": given, "bbweights": rebinding.weights, **(others or {})}
    out = {}
    for label, W in sets.items():
        entry = {**weight_stats(W), **leak(W, gaps, names)}
        if label != "input" and times:
            entry["deformation_vs_input"] = deformation_difference(ch.asset, ch.per_primitive(given),
                                                                   ch.per_primitive(W), times, ch.height)
        out[label] = entry
    return out


def rest_soup(asset: GltfAsset) -> tuple[np.ndarray, np.ndarray, Rig]:
    """Every triangle mesh of the default scene at rest, skinned and rigid, as one soup, with the skeleton.

    For weighting a character whose parts are partly rigid (the robot's limbs hang from its joints
    without a skin) as a whole: the vertices in world space at rest
    (:func:`~bbweights.deform.gltf_pose.pose_skinned` and
    :func:`~bbweights.deform.gltf_pose.pose_rigid` with no animation), and a rig with one bone per
    joint and child joint of the skins (a ``.tgf`` can hold it), joints at their rest world positions;
    siblings at one point give one bone.

    Returns
    -------
    V : (n, 3) float
    F : (f, 3) int
    rig : Rig

    Raises
    ------
    InputError
        No skin, or no joint with a child at a distance.
    """
    from .deform.gltf_pose import pose_rigid, pose_skinned

    parts = [(X, p.triangles) for X, p in zip(pose_skinned(asset), asset.skinned_primitives())]
    parts += [(X, p.triangles) for X, p in zip(pose_rigid(asset), asset.rigid_primitives())]
    offsets = np.cumsum([0] + [len(X) for X, _ in parts])
    V = np.vstack([X for X, _ in parts])
    F = np.vstack([T + o for (_, T), o in zip(parts, offsets[:-1])])
    joints = np.unique(np.concatenate([s.joints for s in asset.skins]))
    C = asset.global_matrices()[joints, :3, 3]
    index = {int(j): i for i, j in enumerate(joints)}
    size = max(float(np.ptp(C, axis=0).max()), 1e-300)
    bones = {}
    for i, j in enumerate(joints):
        p = int(asset.parents[j])
        while p >= 0 and p not in index:
            p = int(asset.parents[p])
        if p >= 0 and np.linalg.norm(C[i] - C[index[p]]) > ZERO_SEGMENT * size:
            bones.setdefault((index[p], tuple(np.round(C[i] / (ZERO_SEGMENT * size)))), (index[p], i))
    if not bones:
        raise InputError("the skeleton has no joint with a child joint at a distance")
    BE = np.array(list(bones.values()))
    used = np.unique(BE.ravel())
    new = np.full(len(C), -1, dtype=np.int64)
    new[used] = np.arange(len(used))
    return V, F, Rig(joints=C[used], bones=new[BE], joint_names=[asset.node_names[joints[u]] for u in used])
