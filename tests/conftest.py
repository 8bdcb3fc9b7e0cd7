"""Fixtures shared by the test suite: the real data in ../shared/data, loaded once per session."""
from __future__ import annotations

import json
import warnings
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def require_data(*names: str) -> Path:
    """The shared data folder, or skip the test with the reason."""
    for name in names:
        if not (DATA / name).exists():
            pytest.skip(f"shared test data {DATA / name} is absent")
    return DATA


def shared_file(name: str) -> Path:
    """The path of one shared data file, or skip the test with the reason."""
    return require_data(name) / name


def shared_cases() -> dict:
    """The cases of ../shared/data/cases.json (empty if the data is absent)."""
    path = DATA / "cases.json"
    return json.loads(path.read_text()) if path.exists() else {}


def case_names(requested: list[str] | None = None) -> list[str]:
    """The shared cases' names (all where ``requested`` is None), each checked against cases.json.

    Raises ValueError for a name that is not a case, naming the known ones (none where the data is absent).
    """
    known = list(shared_cases())
    names = known if requested is None else list(requested)
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f"unknown case{'s' if len(unknown) > 1 else ''} {', '.join(unknown)}; known: "
                         + (", ".join(known) if known else f"none ({DATA / 'cases.json'} is absent)"))
    return names


@lru_cache(maxsize=None)
def case_domain(name: str):
    """(Domain, BoundaryConditions) of a shared case, built by our pipeline's own stages."""
    from bbweights.domain import prepare_domain
    from bbweights.io import read_mesh
    from bbweights.rig import Rig, boundary_conditions

    case = shared_cases()[name]
    mesh = read_mesh(DATA / case.get("mesh", case.get("surface")))
    rig = Rig.from_file(DATA / case["handles"])
    tet = case.get("tetgen", {})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        domain = prepare_domain(mesh, rig, switches=tet.get("switches", "pq2Y").replace("Q", ""),
                                samples_per_bone=tet.get("samples_per_bone", 10))
    return domain, boundary_conditions(domain.vertices, domain.rig)


def igl_or_skip():
    """libigl's Python module (a test dependency), or skip."""
    return pytest.importorskip("igl", reason="libigl (pip install 'bbweights[test]') is the oracle here")


def as_igl(V: np.ndarray) -> np.ndarray:
    """libigl's boundary conditions are 3-D only: pad 2-D vertices with z = 0."""
    return np.hstack([V, np.zeros((len(V), 1))]) if V.shape[1] == 2 else np.ascontiguousarray(V, float)
