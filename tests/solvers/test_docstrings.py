"""The solvers' docstrings carry contracts, algorithms, invariants and stopping rules; measurements live in docs/.

House style: no timings, dated measurements or commit citations in docstrings (docs/solver-design.md,
"Experiments that did not pay, and measurements", holds them), and module docstrings fit on a screen.
"""
from __future__ import annotations

import importlib
import inspect
import re

import pytest

MODULES = ["bbweights.solvers.box_qp", "bbweights.solvers.simplex_qp", "bbweights.solvers.constrained_qp",
           "bbweights.solvers.reference", "bbweights.solvers.result", "bbweights.solvers.active_set",
           "bbweights.solvers.multiplier_flow"]

# A time (0.21 s, 80 ms, 1.6 to 2.0 s), a comparison of measured numbers, a commit hash.
MEASUREMENT = re.compile(r"\b\d+(?:\.\d+)?\s?(?:s|ms|seconds)\b(?![-\w])|\b\d[\d.,]*\s+against\s+\d|"
                         r"\b(?=[0-9a-f]*\d)(?=[0-9a-f]*[a-f])[0-9a-f]{7,40}\b")


def docstrings(module):
    """(name, docstring) of the module and of every class, function and method defined in it."""
    yield module.__name__, module.__doc__ or ""
    for name, obj in vars(module).items():
        if getattr(obj, "__module__", None) != module.__name__:
            continue
        if inspect.isclass(obj):
            yield name, obj.__doc__ or ""
            for attr, member in vars(obj).items():
                if inspect.isfunction(member):
                    yield f"{name}.{attr}", member.__doc__ or ""
        elif inspect.isfunction(obj):
            yield name, obj.__doc__ or ""


@pytest.mark.parametrize("name", MODULES)
def test_solver_docstrings_hold_no_measurements(name):
    module = importlib.import_module(name)
    found = [(where, m.group(0)) for where, doc in docstrings(module) for m in MEASUREMENT.finditer(doc)]
    assert not found, found


@pytest.mark.parametrize("name", MODULES)
def test_solver_module_docstrings_fit_on_a_screen(name):
    assert len(importlib.import_module(name).__doc__.splitlines()) <= 50


def test_the_pattern_finds_what_the_old_docstrings_held():
    for text in ("3.36 s against 3.10 s", "on the hand 11.3 against 14.8 ms", "against 72551fe (two processes",
                 "took 80 s instead of 119 s"):
        assert MEASUREMENT.search(text), text
    for text in ("1e-11 relative residual", "two rings per step", "(n, m) float", "within 1e-6 of a bound"):
        assert not MEASUREMENT.search(text), text
