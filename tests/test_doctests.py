"""The examples in the docstrings run and print what they say (one test per module)."""
import doctest
import importlib
import pkgutil

import numpy as np
import pytest

import bbweights

# Modules whose examples need what the test extras do not install.
NEEDS = {"bbweights._blender_script": "bpy (Blender's Python module)"}


def _modules() -> list[str]:
    names = [bbweights.__name__]
    for info in pkgutil.walk_packages(bbweights.__path__, prefix=bbweights.__name__ + "."):
        names.append(info.name)
    return sorted(names)


def _with_examples(name: str) -> bool:
    if name in NEEDS:
        return False
    finder = doctest.DocTestFinder(exclude_empty=True)
    return any(t.examples for t in finder.find(importlib.import_module(name)))


MODULES = [n for n in _modules() if _with_examples(n)]


def test_there_are_examples_to_run():
    # A guard against the collection silently finding nothing (a renamed package, a broken finder).
    assert len(MODULES) >= 30


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # examples that write files write them here
    module = importlib.import_module(name)
    with np.printoptions(legacy=False):
        result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE,
                                 extraglobs={"np": np}, report=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples of {name} failed (run "
    f"python -m doctest -v on the module to see them)"
