"""The console script's lean scipy import: the same namespaces as scipy's own import, fewer modules loaded.

Each check runs in a fresh interpreter, since this one imported scipy long ago.
"""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

# Prints what scipy's copy of the numpy namespace holds (each name and the id-independent identity of its
# value: the module name, or the qualified name of what it refers to), which numpy submodules are loaded
# right after the import, and whether numpy's own __all__ and dir are as before.
PROBE = r"""
import json, sys
import numpy as np
names_before, dir_before = list(np.__all__), sorted(dir(np))
if sys.argv[1] == "lean":
    from bbweights.cli._startup import import_scipy_sparse
    import_scipy_sparse()
else:
    import scipy.sparse
loaded = sorted(m for m in sys.modules if m.startswith("numpy.") and m.count(".") == 1)
import scipy.sparse as sparse
c = sys.modules["scipy._lib.array_api_compat.numpy"]
def ident(v):
    return getattr(v, "__name__", None) if type(v).__name__ == "module" else type(v).__qualname__
names = sorted(dir(c))
print(json.dumps(dict(loaded=loaded, names=names, all=sorted(c.__all__),
                      values={n: [ident(getattr(c, n)), getattr(c, n) is getattr(np, n, None)] for n in names},
                      numpy_all_kept=np.__all__ == names_before, numpy_dir_kept=sorted(dir(np)) == dir_before,
                      works=float(sparse.identity(3, format="csr").sum()))))
"""


def _probe(how: str) -> dict:
    p = subprocess.run([sys.executable, "-c", PROBE, how], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


@pytest.fixture(scope="module")
def plain():
    return _probe("plain")


@pytest.fixture(scope="module")
def lean():
    return _probe("lean")


def test_the_lean_import_loads_fewer_numpy_submodules(plain, lean):
    assert set(lean["loaded"]) < set(plain["loaded"])
    assert "numpy.f2py" in plain["loaded"] and "numpy.f2py" not in lean["loaded"]
    assert "numpy.testing" not in lean["loaded"]


def test_scipys_copy_of_numpy_ends_up_the_same(plain, lean):
    assert lean["names"] == plain["names"]
    assert lean["all"] == plain["all"]
    assert lean["values"] == plain["values"]  # resolved on first use, to the same objects
    assert lean["works"] == plain["works"] == 3.0


def test_numpy_itself_is_left_as_it_was(lean):
    assert lean["numpy_all_kept"] and lean["numpy_dir_kept"]


def test_a_process_that_holds_scipy_is_left_alone():
    import numpy as np

    from bbweights.cli._startup import import_scipy_sparse

    before = list(np.__all__)
    import_scipy_sparse()  # scipy is imported in this process: nothing to do
    assert np.__all__ == before
