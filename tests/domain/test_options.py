"""MeshingOptions: the meshing options as one object, and the keywords as a shorthand for it, never both."""
from types import SimpleNamespace

import numpy as np
import pytest

from bbweights.domain import DOMAINS, MeshingOptions, meshing_options, prepare_domain
from bbweights.errors import InputError
from bbweights.rig import Rig

SQUARE = SimpleNamespace(vertices=np.array([[0., 0], [1, 0], [1, 1], [0, 1]]),
                         triangles=np.array([[0, 1, 2], [0, 2, 3]]), tetrahedra=None)
INSIDE = Rig(joints=[[0.3, 0.4], [0.7, 0.6]])  # off the square's vertices: only a remesh embeds them


def test_the_defaults_are_what_prepare_domain_does_unasked():
    m = MeshingOptions()
    assert m.changed() == ()
    assert (m.remesh, m.max_area, m.switches, m.samples_per_bone, m.max_volume, m.domain, m.resolution) == \
        (False, None, "pq2Y", 10, None, "auto", None)
    assert MeshingOptions.names() == ("remesh", "max_area", "switches", "samples_per_bone", "max_volume", "domain",
                                      "resolution")
    assert MeshingOptions(domain="volume", samples_per_bone=4).changed() == ("samples_per_bone", "domain")


def test_a_bad_domain_or_an_unknown_name_is_refused_by_name():
    with pytest.raises(InputError, match=r"domain must be one of auto, tetgen, volume, surface, got 'solid'"):
        MeshingOptions(domain="solid")
    assert DOMAINS == ("auto", "tetgen", "volume", "surface")
    with pytest.raises(InputError, match=r"^meshing: 'solver' is not a meshing option \(they are: remesh, "):
        MeshingOptions.from_dict({"solver": "osqp"})
    with pytest.raises(InputError, match=r"^meshing: 'order', 'k' are not meshing options"):
        MeshingOptions.from_dict({"remesh": True, "order": 3, "k": 3})
    with pytest.raises(TypeError):  # the constructor's own error, as for any dataclass
        MeshingOptions(solver="osqp")


def test_meshing_options_takes_one_way_or_the_other():
    assert meshing_options() == MeshingOptions()
    assert meshing_options(None, remesh=True, max_area=None) == MeshingOptions(remesh=True)
    assert meshing_options({"remesh": True}) == MeshingOptions(remesh=True)
    given = MeshingOptions(domain="surface")
    assert meshing_options(given, remesh=None, domain=None) is given  # None: not given
    with pytest.raises(InputError, match=r"^max_area, domain: meshing options go either in meshing= or in "
                                         r"keywords, not both"):
        meshing_options(given, max_area=0.1, domain="surface")  # even where they agree
    with pytest.raises(InputError, match="^remesh: meshing options go either"):
        meshing_options({"max_area": 0.1}, remesh=False)
    with pytest.raises(InputError, match="meshing must be a MeshingOptions, a dict of its fields or None, got str"):
        meshing_options("volume")


def test_prepare_domain_takes_the_options_as_an_object_or_as_keywords():
    by_keywords = prepare_domain(SQUARE, INSIDE, remesh=True, max_area=0.05)
    by_object = prepare_domain(SQUARE, INSIDE, meshing=MeshingOptions(remesh=True, max_area=0.05))
    by_dict = prepare_domain(SQUARE, INSIDE, meshing={"remesh": True, "max_area": 0.05})
    assert by_keywords.source == by_object.source == by_dict.source == "remeshed"
    np.testing.assert_array_equal(by_object.vertices, by_keywords.vertices)
    np.testing.assert_array_equal(by_dict.elements, by_keywords.elements)
    assert prepare_domain(SQUARE, INSIDE).source == "given"
    with pytest.raises(InputError, match="^max_area: meshing options go either in meshing= or in keywords"):
        prepare_domain(SQUARE, INSIDE, meshing=MeshingOptions(remesh=True), max_area=0.05)
    with pytest.raises(InputError, match="domain='volume' applies to 3-D triangle surfaces"):
        prepare_domain(SQUARE, INSIDE, meshing=MeshingOptions(domain="volume"))
