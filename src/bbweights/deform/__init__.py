"""Deforming shapes with weights: poses of a rig, linear blend and dual quaternion skinning.

Pose a rig (one affine transform ``(d, d+1)`` per weight column: point handles
in joint order, then bones) and move the vertices::

    A = handle_transforms(rig, rotations=q)         # (m, d, d+1); q (nb, 4) x y z w
    A = read_pose("pose.dmat", rig)                 # or from a file
    U = LinearBlendSkinning(V, W).deform(A)         # (n, d), one matrix product per pose
    U = dual_quaternion_skinning(V, W, A)           # rigid transforms, no volume collapse

* :mod:`.rotations`: quaternions (``x y z w``), matrices, angles.
* :mod:`.kinematics`: :func:`forward_kinematics` down the bone hierarchy (libigl's semantics).
* :mod:`.pose`: :func:`handle_transforms`, :func:`read_pose`.
* :mod:`.lbs`: :class:`LinearBlendSkinning` (optionally top-k sparse), :func:`linear_blend_skinning`.
* :mod:`.dqs`: :class:`DualQuaternionSkinning`, :func:`dual_quaternion_skinning`.
* :mod:`.truncation`: :func:`top_k_weights`, :class:`TruncationError`.
* :mod:`.gltf_pose`: a skinned glTF asset's own animations: :func:`pose_skinned`, :func:`pose_rigid`,
  :func:`sample_local_matrices`.
* :mod:`.transforms`: checks of ``(m, d, d+1)`` transforms; :mod:`.blocks` and :mod:`.workers`:
  the fast top-k product and its threads (``benchmarks/deform.py`` measures them).
"""
from .dqs import DualQuaternionSkinning, dual_quaternion_skinning, dual_quaternions
from .gltf_pose import (animation_duration, animation_index, animation_names, joint_matrices, pose_rigid, pose_skinned,
                        sample_local_matrices)
from .kinematics import bone_order, forward_kinematics
from .lbs import LinearBlendSkinning, linear_blend_skinning
from .lbs_layout import lbs_matrix, stack_transforms
from .pose import handle_transforms, read_pose
from .rotations import angles_to_matrices, as_rotation_matrices, matrices_to_quaternions, quaternions_to_matrices
from .transforms import as_transforms, identity_transforms
from .truncation import TruncationError, top_k_weights

__all__ = [
    "quaternions_to_matrices", "matrices_to_quaternions", "angles_to_matrices", "as_rotation_matrices",
    "forward_kinematics", "bone_order",
    "handle_transforms", "read_pose",
    "identity_transforms", "as_transforms",
    "LinearBlendSkinning", "linear_blend_skinning", "lbs_matrix", "stack_transforms",
    "DualQuaternionSkinning", "dual_quaternion_skinning", "dual_quaternions",
    "top_k_weights", "TruncationError",
    "animation_names", "animation_index", "animation_duration", "sample_local_matrices", "joint_matrices",
    "pose_skinned", "pose_rigid",
]
