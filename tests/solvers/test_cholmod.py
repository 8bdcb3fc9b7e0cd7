"""CHOLMOD called directly: the same factorizations as through cvxopt, a safe fallback, and thread safety."""
from __future__ import annotations

import ctypes

import numpy as np
import pytest
import scipy.sparse as sp

from bbweights.errors import SolverError
from bbweights.solvers import cholmod as direct
from bbweights.solvers.factorization import factorize

from .test_factorization import _factor_nnz, _is_ldl, biharmonic_block, wide_spd_block

pytestmark = pytest.mark.skipif(not direct.available(), reason="CHOLMOD cannot be called directly with this cvxopt build")


def test_both_paths_to_cholmod_factor_alike(monkeypatch):
    rng = np.random.default_rng(8)
    for A in (biharmonic_block(), wide_spd_block()):
        B = rng.standard_normal((A.shape[0], 2))
        f = factorize(A, refine=0)
        assert isinstance(f._cholmod, direct.Factor)
        perm, X, ldl = f.permutation(), f.solve(B), _is_ldl(f)
        with monkeypatch.context() as m:
            m.setattr(direct, "available", lambda: False)
            g = factorize(A, refine=0)
            assert not isinstance(g._cholmod, direct.Factor)
            # The same order and kind: the same factorization, only called differently.
            assert np.array_equal(g.permutation(), perm)
            np.testing.assert_allclose(g.solve(B), X, rtol=1e-10, atol=1e-13 * np.abs(X).max())
            assert _is_ldl(g) == ldl


def test_an_unexpected_cholmod_layout_falls_back_to_cvxopt_with_a_warning(monkeypatch):
    # A cvxopt build with another CHOLMOD: its cholmod_common would not read back the documented defaults.
    monkeypatch.setattr(direct, "_lib", direct._lib)  # restored as found at the end
    monkeypatch.setattr(direct, "_usable", None)
    monkeypatch.setattr(direct, "_defaults_match", lambda c: False)
    with pytest.warns(RuntimeWarning, match="through cvxopt's wrappers.*defaults"):
        assert not direct.available()
    A = biharmonic_block()
    f = factorize(A)
    assert not isinstance(f._cholmod, direct.Factor)
    b = np.ones(A.shape[0])
    np.testing.assert_allclose(A @ f.solve(b), b, atol=1e-8)
    monkeypatch.undo()
    direct._usable = None
    assert direct.available()  # found again with the real check


def test_the_declared_structures_read_the_known_factor():
    direct.verify_layout()  # raises LayoutError, naming what differs, otherwise


def _swapped(struct, a: str, b: str):
    """``struct`` declared with the fields ``a`` and ``b`` (of one C type) in each other's place."""
    names = [n for n, _ in struct._fields_]
    i, j = names.index(a), names.index(b)
    names[i], names[j] = names[j], names[i]
    return type("Swapped", (ctypes.Structure,), {"_fields_": [(n, t) for n, (_, t) in zip(names, struct._fields_)]})


@pytest.mark.parametrize("fields", [("minor", "nzmax"), ("xsize", "ssize"), ("is_ll", "xtype")])
def test_a_misdeclared_factor_is_caught_by_the_layout_check(monkeypatch, fields):
    monkeypatch.setattr(direct, "_FactorHead", _swapped(direct._FactorHead, *fields))
    with pytest.raises(direct.LayoutError, match="do not read as declared"):
        direct.verify_layout()


def test_a_failed_layout_check_falls_back_to_cvxopt_with_a_warning(monkeypatch):
    monkeypatch.setattr(direct, "_lib", direct._lib)  # restored as found at the end
    monkeypatch.setattr(direct, "_usable", None)
    monkeypatch.setattr(direct, "_FactorHead", _swapped(direct._FactorHead, "minor", "nzmax"))
    with pytest.warns(RuntimeWarning, match="first failed column"):
        assert not direct.available()
    assert direct._lib is None
    f = factorize(biharmonic_block())
    assert not isinstance(f._cholmod, direct.Factor)
    monkeypatch.undo()
    direct._usable = None
    assert direct.available()


def test_a_threads_common_is_finished_when_the_thread_ends():
    # Each thread that calls CHOLMOD gets its own cholmod_common; its workspace is freed when it ends.
    import gc
    import threading

    A = wide_spd_block()
    seen = []

    def work():
        f = direct.Factor(A, None, simplicial=False)
        f.solve(np.ones(A.shape[0]))
        del f
        common = direct._state.common
        seen.append((common.finalizer, common.buffer, common.head.memory_inuse))

    thread = threading.Thread(target=work)
    thread.start()
    thread.join()
    del thread
    gc.collect()
    finalizer, buffer, in_use = seen[0]
    assert in_use > 0  # CHOLMOD's workspace, allocated in the thread's common
    assert not finalizer.alive  # cholmod_l_finish ran ...
    assert direct._Common.from_buffer(buffer).memory_inuse == 0  # ... and gave the workspace back
    assert direct._state.common.finalizer.alive  # this thread's own common is untouched


def test_direct_cholmod_factors_side_by_side_in_threads():
    # cvxopt's wrappers hold the GIL; called directly, CHOLMOD runs in threads, each with its own common.
    from concurrent.futures import ThreadPoolExecutor

    A = wide_spd_block()
    rng = np.random.default_rng(9)
    Bs = [rng.standard_normal(A.shape[0]) for _ in range(8)]
    ref = [np.linalg.solve(A.toarray(), b) for b in Bs]

    def work(k):
        f = factorize(A, refine=0, mode="supernodal" if k % 2 else "simplicial")
        return f.solve(Bs[k])

    with ThreadPoolExecutor(4) as pool:
        out = list(pool.map(work, range(8)))
    for x, r in zip(out, ref):
        np.testing.assert_allclose(x, r, rtol=1e-7, atol=1e-10 * np.abs(r).max())


def test_the_declared_common_reads_back_cholmods_defaults():
    c = direct._Common.from_buffer(direct._new_common(direct._lib))
    assert direct._defaults_match(c)
    c.maxrank = 4  # one field off (as in another layout): refused
    assert not direct._defaults_match(c)


def test_a_dropped_factor_gives_its_memory_back():
    _, common = direct._common()
    A = wide_spd_block()
    # CHOLMOD keeps the workspace of a thread's first factorization in its common until the thread ends:
    # made first, so that only the factor itself is counted (the test no longer depends on running after others).
    direct.Factor(A, None, simplicial=False).solve(np.ones(A.shape[0]))
    before = common.memory_inuse
    f = direct.Factor(A, None, simplicial=False)
    f.solve(np.ones(A.shape[0]))
    assert common.memory_inuse > before + 8 * _factor_nnz(factorize(A))  # the factor's values at least
    del f
    assert common.memory_inuse == before


def test_a_block_taken_by_cholmod_keeps_only_its_factor():
    # CHOLMOD's copy of the block is freed once it is factored: the factor holds what the same block's factor
    # made from scipy's copy holds, and nothing once it is dropped.
    A = wide_spd_block()
    n = A.shape[0]
    source = direct.BlockSource(sp.triu(A, format="csr"))
    rows = np.arange(0, n, 2)
    source.factor(rows).solve(np.ones(rows.size))  # the thread's workspace, made first (as above)
    _, common = direct._common()
    before = common.memory_inuse
    f = source.factor(rows)
    held = common.memory_inuse - before
    expected = direct.Factor(sp.csr_matrix(A[rows][:, rows]), None, simplicial=False, as_is=True)
    assert held > 0 and common.memory_inuse - before == 2 * held
    b = np.arange(rows.size, dtype=float)
    np.testing.assert_array_equal(f.solve(b), expected.solve(b))  # the same factor, bit for bit
    np.testing.assert_allclose(f.solve(b), np.linalg.solve(A.toarray()[np.ix_(rows, rows)], b), rtol=1e-8)
    del f, expected
    assert common.memory_inuse == before
    with pytest.raises(direct.Declined):
        source.factor(rows, max_flops=0.0)
    assert common.memory_inuse == before


@pytest.mark.parametrize("simplicial", [True, False])
def test_an_indefinite_matrix_is_refused_in_either_mode(simplicial):
    A = wide_spd_block().tolil()
    A[5, 5] = -1.0
    with pytest.raises(SolverError, match="not positive definite"):
        direct.Factor(sp.csr_matrix(A), None, simplicial=simplicial)
    # ... and the refusal leaves nothing behind in the common
    _, common = direct._common()
    before = common.memory_inuse
    with pytest.raises(SolverError):
        direct.Factor(sp.csr_matrix(A), np.arange(A.shape[0]), simplicial=simplicial)
    assert common.memory_inuse == before


def test_unsorted_rows_and_duplicate_entries_are_read_as_scipy_reads_them():
    A = wide_spd_block()
    rng = np.random.default_rng(10)
    # Every row's entries twice, as halves, in a shuffled order: CSR arrays as scipy keeps them unsummed.
    counts = np.diff(A.indptr)
    row_of = np.repeat(np.arange(A.shape[0]), counts)
    key = np.lexsort((rng.random(2 * A.nnz), np.tile(row_of, 2)))
    data, indices = np.tile(A.data / 2, 2)[key], np.tile(A.indices, 2)[key]
    M = sp.csr_matrix((data, indices, np.concatenate([[0], np.cumsum(2 * counts)])), shape=A.shape)
    assert not M.has_sorted_indices and not M.has_canonical_format
    np.testing.assert_array_equal(M.toarray(), A.toarray())
    b = rng.standard_normal(A.shape[0])
    for simplicial in (True, False):
        x = direct.Factor(M, None, simplicial=simplicial).solve(b)
        np.testing.assert_allclose(x, np.linalg.solve(A.toarray(), b), rtol=1e-8)


def test_a_factorization_outside_the_asked_operation_counts_is_declined():
    A = wide_spd_block()
    f = direct.Factor(A, None, simplicial=False)
    assert f.flops > 0
    # CHOLMOD's count grows with the matrix: the leading block takes fewer operations.
    half = A.shape[0] // 2
    assert direct.Factor(sp.csr_matrix(A[:half, :half]), None, simplicial=False).flops < f.flops
    _, common = direct._common()
    before = common.memory_inuse
    with pytest.raises(direct.Declined) as declined:
        direct.Factor(A, None, simplicial=False, min_flops=2 * f.flops)
    assert declined.value.flops == f.flops and common.memory_inuse == before  # nothing kept
    assert factorize(A, min_flops=2 * f.flops) is None
    with pytest.raises(direct.Declined) as declined:  # at least max_flops: declined as too costly
        direct.Factor(A, None, simplicial=False, max_flops=f.flops)
    assert declined.value.flops == f.flops and common.memory_inuse == before
    assert factorize(A, max_flops=0.5 * f.flops) is None
    b = np.ones(A.shape[0])
    for g in (factorize(A, min_flops=0.5 * f.flops, refine=0), factorize(A, max_flops=2 * f.flops, refine=0),
              factorize(A, min_flops=0.5 * f.flops, max_flops=2 * f.flops, refine=0)):
        np.testing.assert_allclose(g.solve(b), np.linalg.solve(A.toarray(), b), rtol=1e-8)


def test_the_cvxopt_path_factors_whatever_the_operation_count(monkeypatch):
    monkeypatch.setattr(direct, "available", lambda: False)  # no count there: the bounds are ignored
    A = wide_spd_block()
    assert factorize(A, min_flops=1e300) is not None
    assert factorize(A, max_flops=0.0) is not None


@pytest.mark.parametrize("simplicial", [True, False])
def test_a_matrix_in_a_fill_reducing_order_is_factored_as_it_is(simplicial):
    # A principal block taken in a fill-reducing order, as the active-set solvers take their free blocks.
    A = biharmonic_block()
    order = direct.Factor(A, None, simplicial=False).permutation()  # CHOLMOD's AMD
    keep = np.sort(np.random.default_rng(11).permutation(A.shape[0])[: 3 * A.shape[0] // 4])
    rows = order[np.isin(order, keep)]
    B = sp.csr_matrix(A[rows][:, rows])
    B.sort_indices()
    _, common = direct._common()
    before = (common.method[0].ordering, common.nmethods, common.postorder)
    f = direct.Factor(B, None, simplicial=simplicial, as_is=True)
    assert (common.method[0].ordering, common.nmethods, common.postorder) == before  # settings restored
    np.testing.assert_array_equal(f.permutation(), np.arange(B.shape[0]))  # no order, not even a postorder
    given = direct.Factor(B, np.arange(B.shape[0]), simplicial=simplicial)
    assert f.flops == pytest.approx(given.flops, rel=0.05)  # the order is good as it is: no more fill
    assert f.flops < 0.5 * direct.Factor(B[::-1][:, ::-1].tocsr(), np.arange(B.shape[0]), simplicial).flops
    b = np.random.default_rng(12).standard_normal(B.shape[0])
    x = np.linalg.solve(B.toarray(), b)
    np.testing.assert_allclose(f.solve(b), x, rtol=1e-6, atol=1e-9 * np.abs(x).max())
