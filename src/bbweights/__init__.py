"""bbweights: bounded biharmonic and related deformation weights.

``import bbweights as bbw`` is enough for the common work; the subpackages
hold the rest (:mod:`bbweights.domain`, :mod:`bbweights.methods`,
:mod:`bbweights.io`, :mod:`bbweights.deform`, :mod:`bbweights.analysis`):

* weights: :func:`compute_weights` (mesh file or data and rig in, :class:`RigWeights`
  out), meshed as :class:`MeshingOptions` say (:func:`prepare_domain` alone);
  the methods on arrays: :func:`bounded_biharmonic_weights`, :func:`monotonic_weights`,
  :func:`harmonic_weights`, :func:`biharmonic_weights`, :func:`k_harmonic_weights`,
  :func:`shepard_weights`, :func:`natural_neighbor_weights`, :func:`mean_value_weights`;
  :func:`compare_methods`;
* handles: :class:`Rig` (``Rig.from_file``), :func:`boundary_conditions`;
* files: :func:`read_mesh`, :func:`write_mesh`, :func:`read_tgf`, :func:`write_tgf`,
  :func:`read_matrix`, :func:`write_matrix`, :func:`read_pose`, :func:`write_gltf`, :class:`GltfAsset`;
* deforming: :func:`handle_transforms`, :func:`forward_kinematics`, :class:`LinearBlendSkinning`,
  :func:`linear_blend_skinning`, :class:`DualQuaternionSkinning`, :func:`dual_quaternion_skinning`,
  :class:`ImageDeformer`; :func:`rebind` (new weights for a skinned glTF);
* the exception tree, :class:`BBWError` and below (:mod:`bbweights.errors`).

Each name is imported when first used, so ``import bbweights`` (and the
start of the ``bbw`` command) loads none of numpy, scipy or the solvers.

Examples
--------
>>> import bbweights as bbw
>>> mesh = bbw.MeshData([[0., 0], [1, 0], [1, 1], [0, 1]], triangles=[[0, 1, 2], [0, 2, 3]])
>>> rw = bbw.compute_weights(mesh, bbw.Rig(joints=[[0., 0], [1, 1]]), "harmonic")
>>> rw.weights[[0, 2]].tolist()
[[1.0, 0.0], [0.0, 1.0]]
"""
from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING

__version__ = "0.1.0"

# Each public name and the module (relative to this package) that defines it.
_HOMES = {
    ".pipeline": ("compute_weights", "RigWeights"),
    ".domain": ("prepare_domain", "Domain", "MeshingOptions"),
    ".rig": ("Rig", "BoundaryConditions", "boundary_conditions"),
    ".methods": ("bounded_biharmonic_weights", "monotonic_weights", "harmonic_weights", "biharmonic_weights",
                 "k_harmonic_weights", "shepard_weights", "natural_neighbor_weights", "mean_value_weights",
                 "method_names", "WeightsResult"),
    ".analysis": ("compare_methods",),
    ".io": ("MeshData", "read_mesh", "write_mesh", "read_tgf", "write_tgf", "read_matrix", "write_matrix",
            "write_gltf", "GltfAsset"),
    ".deform": ("read_pose", "handle_transforms", "forward_kinematics", "LinearBlendSkinning",
                "linear_blend_skinning", "DualQuaternionSkinning", "dual_quaternion_skinning"),
    ".deform.image": ("ImageDeformer",),
    ".rebind": ("rebind",),
    ".errors": ("BBWError", "InputError", "MeshError", "RigError", "SolverError", "ConvergenceError",
                "InfeasibleError", "FormatError", "MissingDependencyError", "ResourceError"),
}
_HOME = {name: module for module, names in _HOMES.items() for name in names}

__all__ = ["__version__", *_HOME]


def __getattr__(name: str):
    """Import a public name on first use (PEP 562) and keep it here."""
    module = _HOME.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list:
    return sorted(set(globals()) | set(__all__))


class _Package(types.ModuleType):
    """This package's module type: a public name that is also a submodule's name stays the public name.

    ``bbweights.rebind`` is the function :func:`bbweights.rebind.rebind`, as if
    ``from .rebind import rebind`` had run here; importing the submodule
    ``bbweights.rebind`` (which makes it an attribute of its package) leaves it
    so. The submodule is ``sys.modules["bbweights.rebind"]``, and ``from
    bbweights.rebind import ...`` imports from it as usual.
    """

    def __setattr__(self, name: str, value) -> None:
        if name in _HOME and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package

if TYPE_CHECKING:  # for type checkers and editors, which do not run __getattr__
    from .analysis import compare_methods
    from .deform import (DualQuaternionSkinning, LinearBlendSkinning, dual_quaternion_skinning, forward_kinematics,
                         handle_transforms, linear_blend_skinning, read_pose)
    from .deform.image import ImageDeformer
    from .domain import Domain, MeshingOptions, prepare_domain
    from .errors import (BBWError, ConvergenceError, FormatError, InfeasibleError, InputError, MeshError,
                         MissingDependencyError, ResourceError, RigError, SolverError)
    from .io import (GltfAsset, MeshData, read_matrix, read_mesh, read_tgf, write_gltf, write_matrix, write_mesh,
                     write_tgf)
    from .methods import (WeightsResult, biharmonic_weights, bounded_biharmonic_weights, harmonic_weights,
                          k_harmonic_weights, mean_value_weights, method_names, monotonic_weights,
                          natural_neighbor_weights, shepard_weights)
    from .pipeline import RigWeights, compute_weights
    from .rebind import rebind
    from .rig import BoundaryConditions, Rig, boundary_conditions
