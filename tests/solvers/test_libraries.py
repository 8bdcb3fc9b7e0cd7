"""The CHOLMOD backend's libraries: cvxopt's OpenBLAS runs this CPU's kernels, and a user's choice stands."""
from __future__ import annotations

import pytest

from bbweights.solvers.cpu import OPENBLAS_CORES, openblas_core


def test_the_best_kernel_family_the_flags_allow_is_chosen():
    skylake, haswell = (need for _, need in OPENBLAS_CORES)
    assert openblas_core(skylake | haswell | {"sse3"}) == "SkylakeX"
    assert openblas_core(haswell | {"avx512f"}) == "Haswell"  # not every AVX-512 flag SkylakeX needs
    assert openblas_core(frozenset({"sse3", "avx"})) is None


def _blas_core_in_fresh_process(env):
    import json
    import os
    import subprocess
    import sys

    code = ("import json, os; from bbweights.solvers.libraries import blas_core; "
            "print(json.dumps([blas_core(), os.environ.get('OPENBLAS_CORETYPE')]))")
    full = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"} | env
    out = subprocess.run([sys.executable, "-c", code], env=full, capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def test_cholmod_blas_runs_the_kernels_of_this_cpu():
    # cvxopt's OpenBLAS 0.3.15 falls back to its SSE3 kernels on CPUs newer than it; the backend tells
    # it which family to run, only for its own import, and leaves a user's choice alone.
    expected = openblas_core()
    if expected is None:
        pytest.skip("no AVX2 or AVX-512 CPU flags in /proc/cpuinfo")
    core, left = _blas_core_in_fresh_process({})
    if core is None:
        pytest.skip("cvxopt's OpenBLAS does not report its kernels")
    assert core == expected
    assert left is None  # the variable is removed again after the import
    assert _blas_core_in_fresh_process({"OPENBLAS_CORETYPE": "Haswell"}) == ["Haswell", "Haswell"]


def test_cvxopts_cholmod_options_are_set_for_one_factorization_and_restored(monkeypatch):
    import numpy as np
    import scipy.sparse as sp
    from cvxopt import cholmod

    from bbweights import runtime
    from bbweights.solvers import cholmod as direct
    from bbweights.solvers.factorization import factorize

    monkeypatch.setattr(direct, "available", lambda: False)  # through cvxopt's wrappers
    monkeypatch.setattr(cholmod, "options", {"print": 0})  # a user's own setting
    seen = []
    real = cholmod.symbolic
    monkeypatch.setattr(cholmod, "symbolic", lambda *a, **k: (seen.append(dict(cholmod.options)), real(*a, **k))[1])
    A = sp.csr_matrix(np.array([[4.0, 1, 0], [1, 4, 1], [0, 1, 4]]))
    factorize(A, mode="supernodal", natural_order=True).solve(np.ones(3))
    assert seen == [{"print": 0, "supernodal": 2, "nmethods": 1}]  # the user's, and ours for the call
    assert cholmod.options == {"print": 0}  # as found
    with pytest.raises(ValueError, match="among"):
        with runtime.cvxopt_cholmod_options(cholmod, postorder=False):
            pass


def test_cvxopt_is_imported_with_the_kernels_asked_for_and_the_environment_left_as_found():
    import json
    import os
    import subprocess
    import sys

    code = ("import json, os, sys; from bbweights import runtime; runtime.import_cvxopt('Haswell'); "
            "from bbweights.solvers.libraries import blas_core; "
            "print(json.dumps([blas_core(), os.environ.get('OPENBLAS_CORETYPE')]))")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    core, left = json.loads(out.stdout)
    if core is None:
        pytest.skip("cvxopt's OpenBLAS does not report its kernels")
    assert core == "Haswell" and left is None
