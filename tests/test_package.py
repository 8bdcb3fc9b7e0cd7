"""``import bbweights as bbw``: the main entry points at the top, each imported on first use."""
import importlib
import subprocess
import sys
import types

import pytest

import bbweights


def _fresh(code: str) -> str:
    """What ``code`` prints in a fresh interpreter (this one imported everything long ago)."""
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    return p.stdout.strip()


def test_every_public_name_is_its_home_modules_object():
    assert len(set(bbweights.__all__)) == len(bbweights.__all__)
    for name in bbweights.__all__:
        if name == "__version__":
            continue
        home = importlib.import_module(bbweights._HOME[name], "bbweights")
        assert getattr(bbweights, name) is getattr(home, name), name
    assert set(bbweights.__all__) <= set(dir(bbweights))
    assert {"compute_weights", "prepare_domain", "MeshingOptions", "Rig", "bounded_biharmonic_weights",
            "harmonic_weights", "biharmonic_weights", "monotonic_weights", "shepard_weights",
            "natural_neighbor_weights", "mean_value_weights", "read_mesh", "write_mesh", "read_tgf", "read_matrix",
            "write_matrix", "read_pose", "linear_blend_skinning", "LinearBlendSkinning", "dual_quaternion_skinning",
            "DualQuaternionSkinning", "write_gltf", "GltfAsset", "rebind", "InputError"} <= set(bbweights.__all__)


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="module 'bbweights' has no attribute 'bounded_weights'"):
        bbweights.bounded_weights  # noqa: B018


def test_importing_the_package_loads_no_numpy():
    # What keeps `bbw --help` quick: names are imported when first used.
    assert _fresh("import sys, bbweights; print('numpy' in sys.modules, 'scipy' in sys.modules)") == "False False"
    assert _fresh("import sys, bbweights as bbw; bbw.Rig; print('numpy' in sys.modules)") == "True"


def test_rebind_stays_the_function_when_its_submodule_is_imported():
    # Importing bbweights.rebind makes the submodule an attribute of the package; the function wins, as
    # `from .rebind import rebind` in the package would make it.
    code = ("import sys, types, bbweights.rebind, bbweights as bbw; from bbweights.rebind import character; "
            "print(isinstance(bbw.rebind, types.FunctionType), bbw.rebind is sys.modules['bbweights.rebind'].rebind)")
    assert _fresh(code) == "True True"
    assert isinstance(bbweights.rebind, types.FunctionType)
