"""The process-wide settings (bbweights.runtime): none at import, the console script's applied by it alone.

The lean scipy import gives the same namespaces as scipy's own import with
fewer modules loaded, on the releases it was checked on. Each check runs in a
fresh interpreter, since this one imported scipy long ago.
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
    from bbweights.runtime import import_scipy_sparse
    lean = import_scipy_sparse()
else:
    lean = None
    import scipy.sparse
loaded = sorted(m for m in sys.modules if m.startswith("numpy.") and m.count(".") == 1)
import scipy.sparse as sparse
c = sys.modules["scipy._lib.array_api_compat.numpy"]
def ident(v):
    return getattr(v, "__name__", None) if type(v).__name__ == "module" else type(v).__qualname__
names = sorted(dir(c))
print(json.dumps(dict(lean=lean, loaded=loaded, names=names, all=sorted(c.__all__),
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


def _tested_here() -> bool:
    import numpy
    import scipy

    from bbweights.runtime import lean_scipy_import_applies

    return lean_scipy_import_applies(numpy.__version__, scipy.__version__)


def test_the_lean_import_loads_fewer_numpy_submodules(plain, lean):
    if not _tested_here():
        assert lean["lean"] is False and lean["loaded"] == plain["loaded"]  # a plain import elsewhere
        pytest.skip("the lean scipy import is not checked on these numpy and scipy releases")
    assert lean["lean"] is True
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
    import scipy.sparse  # noqa: F401

    from bbweights.runtime import import_scipy_sparse

    before = list(np.__all__)
    assert import_scipy_sparse() is False  # scipy is imported in this process: nothing to do
    assert np.__all__ == before


def test_the_lean_import_is_taken_only_on_the_releases_it_was_checked_on():
    from bbweights.runtime import LEAN_SCIPY_IMPORT_TESTED, lean_scipy_import_applies

    numpy_version, scipy_version = sorted(LEAN_SCIPY_IMPORT_TESTED)[0]
    assert lean_scipy_import_applies(numpy_version + ".7", scipy_version + ".0rc1")
    assert not lean_scipy_import_applies("1.26.4", scipy_version + ".0")
    major, minor = scipy_version.split(".")
    assert not lean_scipy_import_applies(numpy_version + ".0", f"{major}.{int(minor) + 1}.0")


# What importing the package, its CLI and its solvers changes outside them: nothing.
UNTOUCHED = r"""
import gc, json, os, sys
import numpy as np
def state():
    return dict(environ=dict(os.environ), numpy_all=list(np.__all__), numpy_dir=sorted(dir(np)),
                frozen=gc.get_freeze_count(), gc=gc.isenabled(), thresholds=gc.get_threshold(),
                cvxopt="cvxopt" in sys.modules, scipy_sparse="scipy.sparse" in sys.modules)
before = state()
import bbweights, bbweights.cli, bbweights.runtime, bbweights.pipeline
import bbweights.solvers.factorization, bbweights.solvers.box_qp, bbweights.solvers.parallel
after = state()
after.pop("scipy_sparse"); before.pop("scipy_sparse")  # the solvers need scipy.sparse: an import, not a change
print(json.dumps(dict(same=before == after, diff=[k for k in before if before[k] != after[k]])))
"""


def test_importing_the_package_changes_nothing_process_wide():
    p = subprocess.run([sys.executable, "-c", UNTOUCHED], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["same"], out["diff"]


# The console script applies its settings: at exit, the objects are frozen and (on the checked releases)
# numpy's lazily loaded submodules were never loaded.
CONSOLE = r"""
import atexit, gc, json, sys
atexit.register(lambda: print(json.dumps(dict(frozen=gc.get_freeze_count() > 0,
                                              f2py="numpy.f2py" in sys.modules)), file=sys.stderr))
sys.argv = ["bbw", "methods"]
from bbweights.cli import run
run()
"""


def test_the_console_script_applies_its_settings():
    p = subprocess.run([sys.executable, "-c", CONSOLE], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stderr.strip().splitlines()[-1])
    assert out["frozen"]
    assert out["f2py"] is not _tested_here()
