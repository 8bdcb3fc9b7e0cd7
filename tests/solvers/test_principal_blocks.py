"""Principal blocks: the submatrices in the given order, stacked on a diagonal, or their upper triangles."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from bbweights.solvers.factorization import factorize
from bbweights.solvers.principal_blocks import PrincipalBlocks

from .test_factorization import biharmonic_block, cholmod_path  # noqa: F401  (both ways to CHOLMOD, as there)


@pytest.mark.parametrize("with_rank", [True, False])
def test_principal_blocks_are_the_submatrices_in_the_given_order(with_rank):
    rng = np.random.default_rng(4)
    A = biharmonic_block()
    n = A.shape[0]
    rank = rng.permutation(n) if with_rank else None
    blocks = PrincipalBlocks(A, rank)
    for _ in range(3):
        mask = rng.random(n) < 0.4
        idx, sub = blocks.take(mask)
        assert np.array_equal(np.sort(idx), np.flatnonzero(mask))
        if with_rank:
            assert np.all(np.diff(rank[idx]) > 0)
        else:
            assert np.all(np.diff(idx) > 0)
        np.testing.assert_array_equal(sub.toarray(), A.toarray()[np.ix_(idx, idx)])
        assert sub.has_sorted_indices
        sub_unsorted = sp.csr_matrix(A[idx][:, idx])
        b = rng.standard_normal(idx.size)  # the sorted path (CHOLMOD's upper triangle) solves alike
        np.testing.assert_allclose(factorize(sub, natural_order=with_rank).solve(b),
                                   np.linalg.solve(sub_unsorted.toarray(), b), rtol=1e-8,
                                   atol=1e-10 * np.abs(np.linalg.solve(sub.toarray(), b)).max())


def blocks_and_masks(seed: int, with_rank: bool, fractions: list[float]):
    """PrincipalBlocks of the biharmonic block (a random order or none) and random masks, one column per fraction."""
    rng = np.random.default_rng(seed)
    A = biharmonic_block()
    n = A.shape[0]
    blocks = PrincipalBlocks(A, rng.permutation(n) if with_rank else None)
    return blocks, rng.random((n, len(fractions))) < fractions


@pytest.mark.parametrize("with_rank", [True, False])
def test_stacked_principal_blocks_are_the_blocks_on_a_diagonal(with_rank):
    blocks, masks = blocks_and_masks(8, with_rank, [0.3, 0.0, 0.6, 1.0])  # an empty block among them
    rows, cols, B = blocks.take_stacked(masks)
    taken = [blocks.take(masks[:, c]) for c in range(4)]
    np.testing.assert_array_equal(rows, np.concatenate([idx for idx, _ in taken]))
    np.testing.assert_array_equal(cols, np.repeat(np.arange(4), masks.sum(axis=0)))
    np.testing.assert_array_equal(B.toarray(), sp.block_diag([sub for _, sub in taken]).toarray())
    assert B.has_canonical_format and B.has_sorted_indices
    # The flags are set, not computed: the arrays must deserve them (scipy checks them afresh here).
    assert sp.csr_matrix((B.data, B.indices.copy(), B.indptr.copy()), shape=B.shape).has_canonical_format
    rows, cols, B = blocks.take_stacked(masks[:, :0])
    assert B.shape == (0, 0) and rows.size == cols.size == 0


@pytest.mark.parametrize("with_rank", [True, False])
def test_upper_blocks_are_the_upper_triangles_of_the_blocks(with_rank):
    blocks, masks = blocks_and_masks(11, with_rank, [0.3, 0.7, 1.0])
    for c in range(3):
        idx, sub = blocks.take(masks[:, c])
        idx_u, up = blocks.take(masks[:, c], upper=True)
        np.testing.assert_array_equal(idx_u, idx)
        np.testing.assert_array_equal(up.toarray(), np.triu(sub.toarray()))
        assert up.has_sorted_indices
    rows, cols, B = blocks.take_stacked(masks)
    rows_u, cols_u, B_u = blocks.take_stacked(masks, upper=True)
    np.testing.assert_array_equal(rows_u, rows)
    np.testing.assert_array_equal(cols_u, cols)
    np.testing.assert_array_equal(B_u.toarray(), np.triu(B.toarray()))
    assert B_u.has_canonical_format


@pytest.mark.parametrize("with_rank", [True, False])
def test_a_blocks_factorization_solves_that_block(with_rank, cholmod_path):  # noqa: F811
    from bbweights.solvers import cholmod as direct

    blocks, masks = blocks_and_masks(13, with_rank, [0.3, 0.8, 1.0, 0.0])  # an empty block among them
    rng = np.random.default_rng(2)
    for c in range(masks.shape[1]):
        idx, fac = blocks.factor(masks[:, c])
        idx_t, sub = blocks.take(masks[:, c])
        np.testing.assert_array_equal(idx, idx_t)
        # CHOLMOD took the block itself where it is called directly and the order is known: no scipy block.
        by_cholmod = with_rank and cholmod_path == "direct"
        assert (fac._A is None) == by_cholmod and fac.refine == 0
        if idx.size:
            assert fac.mode == "supernodal"
            assert isinstance(fac._cholmod, direct.Factor) == (cholmod_path == "direct")
        b = rng.standard_normal(idx.size)
        dense = sub.toarray()
        x = fac.solve(b)
        np.testing.assert_allclose(x, np.linalg.solve(dense, b) if idx.size else b, rtol=1e-6,
                                   atol=1e-9 * np.abs(x).max(initial=1.0))
        # Its matrix, made where it is asked for: the block's upper triangle, and products with the whole block.
        np.testing.assert_array_equal(fac.A.toarray(), np.triu(dense))
        np.testing.assert_allclose(fac.product(b), dense @ b, rtol=1e-12, atol=1e-12 * np.abs(dense).max(initial=1.0))


def test_a_block_past_the_asked_operation_count_is_declined(cholmod_path):  # noqa: F811
    blocks, masks = blocks_and_masks(14, True, [0.7])
    idx, fac = blocks.factor(masks[:, 0], max_flops=0.0)
    assert idx.size and (fac is None) == (cholmod_path == "direct")  # through cvxopt there is no count
    assert blocks.factor(masks[:, 0], max_flops=1e300)[1] is not None


def test_an_indefinite_block_is_refused_and_the_others_factor(cholmod_path):  # noqa: F811
    from bbweights.errors import SolverError

    A = biharmonic_block().tolil()
    A[3, 3] = -1.0
    n = A.shape[0]
    blocks = PrincipalBlocks(sp.csr_matrix(A), np.random.default_rng(5).permutation(n))
    mask = np.ones(n, dtype=bool)
    with pytest.raises(SolverError, match="not positive definite"):
        blocks.factor(mask)
    mask[3] = False
    idx, fac = blocks.factor(mask)
    b = np.ones(idx.size)
    np.testing.assert_allclose(fac.solve(b), np.linalg.solve(A.toarray()[np.ix_(idx, idx)], b), rtol=1e-6)
