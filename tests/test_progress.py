"""The progress callback: one type for every layer, and messages that say what they count."""
from __future__ import annotations

import re

import numpy as np
import pytest

from bbweights.domain import triangulate_outline
from bbweights.io import MeshData
from bbweights.pipeline import compute_weights
from bbweights.progress import Progress
from bbweights.rig import Rig


def test_one_progress_type_for_solvers_methods_and_pipeline():
    import bbweights.methods.registry
    import bbweights.pipeline
    import bbweights.solvers.box_qp
    import bbweights.solvers.constrained_qp
    import bbweights.solvers.simplex_qp

    for module in (bbweights.solvers.box_qp, bbweights.solvers.constrained_qp, bbweights.solvers.simplex_qp,
                   bbweights.methods.registry, bbweights.pipeline):
        assert module.Progress is Progress, module.__name__


def _messages(**kwargs) -> list[tuple[int, int, str]]:
    rig = Rig(joints=[[0.25, 0.5], [0.75, 0.5], [0.5, 0.15], [0.5, 0.85]], bones=[[2, 3]])
    V, F = triangulate_outline(np.array([[0., 0], [1, 0], [1, 1], [0, 1]]), rig=rig, max_area=0.004)
    calls = []
    compute_weights(MeshData(V, F), rig, "bbw", progress=lambda *a: calls.append(a), **kwargs)
    assert calls
    return calls


# The solvers' messages follow the contract: a message starts with what done/total count.
@pytest.mark.parametrize("kwargs", [{}, {"partition_of_unity": True}], ids=["per-handle", "coupled"])
def test_progress_messages_name_what_they_count(kwargs):
    for done, total, message in _messages(**kwargs):
        assert 0 <= done <= total
        assert f"{done}/{total}" not in message, message                # the count is not repeated
        # It starts with what done and total count (so that "done/total message" reads on its own).
        assert re.match(r"(columns|active-set steps|handles|problems)\b", message), message
