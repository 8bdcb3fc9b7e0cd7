"""compute_weights' arguments: meshing options apart from solver options, and ``order`` (``k``'s new name)."""
import warnings

import numpy as np
import pytest

from bbweights.analysis import compare_methods
from bbweights.domain import MeshingOptions, triangulate_outline
from bbweights.errors import InputError
from bbweights.io import MeshData
from bbweights.pipeline import SOLVER_ARGUMENTS, compute_weights
from bbweights.rig import Rig

SQUARE = np.array([[0., 0], [1, 0], [1, 1], [0, 1]])


@pytest.fixture(scope="module")
def coarse():
    """A square meshed coarsely with two point handles in it, which ``remesh`` re-triangulates finer."""
    rig = Rig(joints=[[0.3, 0.4], [0.7, 0.6]])
    V, F = triangulate_outline(SQUARE, rig=rig, max_area=0.05)
    return MeshData(V, F), rig


def test_meshing_options_as_an_object_a_dict_or_keywords_give_the_same_weights(coarse):
    mesh, rig = coarse
    by_object = compute_weights(mesh, rig, meshing=MeshingOptions(remesh=True, max_area=0.01))
    by_dict = compute_weights(mesh, rig, meshing={"remesh": True, "max_area": 0.01})
    by_keywords = compute_weights(mesh, rig, remesh=True, max_area=0.01)
    assert by_object.domain.source == "remeshed" and len(by_object.domain.vertices) > len(mesh.vertices)
    for other in (by_dict, by_keywords):
        np.testing.assert_array_equal(other.domain.vertices, by_object.domain.vertices)
        np.testing.assert_array_equal(other.weights, by_object.weights)
    plain = compute_weights(mesh, rig, meshing=MeshingOptions())
    np.testing.assert_array_equal(plain.weights, compute_weights(mesh, rig).weights)
    assert plain.domain.source == "given"


def test_meshing_options_given_both_ways_are_refused_naming_the_keywords(coarse):
    mesh, rig = coarse
    with pytest.raises(InputError, match=r"^max_area: meshing options go either in meshing= or in keywords"):
        compute_weights(mesh, rig, meshing=MeshingOptions(remesh=True), max_area=0.01)
    with pytest.raises(InputError, match=r"^remesh, max_area: meshing options go either"):
        compute_weights(mesh, rig, meshing={"remesh": True, "max_area": 0.01}, remesh=True, max_area=0.01)
    with pytest.raises(InputError, match="^samples_per_bone: meshing options go either"):
        compare_methods(mesh, rig, ["harmonic"], meshing=MeshingOptions(), samples_per_bone=4)


@pytest.mark.parametrize("name", SOLVER_ARGUMENTS)
def test_a_solver_argument_is_not_a_meshing_option(coarse, name):
    mesh, rig = coarse
    with pytest.raises(InputError, match=rf"^meshing: '{name}' is a solver argument, not a meshing option "
                                         r"\(meshing takes: remesh, max_area, "):
        compute_weights(mesh, rig, meshing={name: 3})
    with pytest.raises(InputError, match=rf"^meshing: '{name}' is a solver argument"):
        compare_methods(mesh, rig, ["harmonic"], meshing={name: 3})
    with pytest.raises(TypeError, match=name):
        MeshingOptions(**{name: 3})


@pytest.mark.parametrize("name", MeshingOptions.names())
def test_a_meshing_option_is_not_a_method_option(coarse, name):
    mesh, rig = coarse
    with pytest.raises(InputError, match=rf"^options: '{name}' is a meshing option, not an option of method "
                                         rf"'bbw': give it in meshing=MeshingOptions\({name}=\.\.\.\)"):
        compute_weights(mesh, rig, options={name: 1})


def test_a_solver_argument_is_not_a_method_option_either(coarse):
    mesh, rig = coarse
    with pytest.raises(InputError, match=r"^options: 'solver' is an argument of compute_weights itself, not an "
                                         r"option of method 'bbw': give it as solver=\.\.\."):
        compute_weights(mesh, rig, options={"solver": "osqp"})
    # The method's own options still go there, and unknown ones are the method's to refuse.
    kept = compute_weights(mesh, rig, options={"normalize": False})
    np.testing.assert_array_equal(kept.result.weights, kept.result.raw)  # not normalized
    with pytest.raises(InputError, match=r"method 'bbw' does not take option\(s\) power"):
        compute_weights(mesh, rig, options={"power": 2})


def test_meshing_options_do_not_apply_to_a_domain_in_either_form(coarse):
    mesh, rig = coarse
    domain = compute_weights(mesh, rig, "harmonic").domain
    for kwargs in ({"meshing": MeshingOptions(remesh=True)}, {"meshing": {"remesh": True}}, {"remesh": True}):
        with pytest.raises(InputError, match="^remesh: meshing options do not apply to a Domain"):
            compute_weights(domain, None, "harmonic", **kwargs)
    compute_weights(domain, None, "harmonic", meshing=MeshingOptions())  # the defaults: nothing asked


def test_the_energy_order_is_order(coarse):
    mesh, rig = coarse
    third = compute_weights(mesh, rig, order=3)
    assert third.result.info["order"] == 3
    assert compute_weights(mesh, rig).result.info["order"] == 2  # the method's default
    with pytest.raises(InputError, match=r"method 'harmonic' has no energy order to choose \(got order=3\)"):
        compute_weights(mesh, rig, "harmonic", order=3)
    with pytest.raises(InputError, match=r"method 'bbw' takes order in \(2, 3\), got 1"):
        compute_weights(mesh, rig, order=1)


def test_the_old_name_k_works_for_one_release_with_a_warning(coarse):
    mesh, rig = coarse
    with pytest.warns(DeprecationWarning, match=r"compute_weights\(k=\.\.\.\) is deprecated: the energy order is "
                                                r"called order now .*use order=3") as caught:
        old = compute_weights(mesh, rig, k=3)
    assert caught[0].filename == __file__  # the warning points at the caller
    np.testing.assert_array_equal(old.weights, compute_weights(mesh, rig, order=3).weights)
    with pytest.raises(InputError, match="compute_weights: order=3 and k=3 both give the energy order"):
        compute_weights(mesh, rig, order=3, k=3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        compute_weights(mesh, rig, order=2)  # no warning without k
