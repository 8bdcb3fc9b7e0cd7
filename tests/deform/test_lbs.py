"""Linear blend skinning: closed forms, libigl's lbs_matrix, top-k truncation, threads, float32."""
from __future__ import annotations

import numpy as np
import pytest

from bbweights.deform import (LinearBlendSkinning, handle_transforms, identity_transforms, lbs_matrix,
                              linear_blend_skinning, stack_transforms, top_k_weights)
from bbweights.errors import InputError
from tests.conftest import igl_or_skip

from .conftest import hand, random_rotations


def random_case(rng, n=200, m=6, d=3, zeros=0):
    V = rng.normal(size=(n, d))
    W = rng.random((n, m))
    if zeros:  # knock out `zeros` weights per row, so k = m - zeros loses nothing
        drop = np.argsort(rng.random((n, m)), axis=1)[:, :zeros]
        np.put_along_axis(W, drop, 0.0, axis=1)
    W /= W.sum(axis=1, keepdims=True)
    A = np.zeros((m, d, d + 1))
    A[:, :, :d] = random_rotations(rng, m)[:, :d, :d] if d == 3 else \
        np.array([[[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]] for t in rng.random(m) * 6])
    A[:, :, d] = rng.normal(size=(m, d))
    return V, W, A


def per_handle(V, W, A):
    """The definition, one handle at a time."""
    return sum(W[:, [j]] * (V @ A[j, :, :-1].T + A[j, :, -1]) for j in range(len(A)))


@pytest.mark.parametrize("d", [2, 3])
def test_matches_the_definition_and_libigl(d):
    rng = np.random.default_rng(d)
    V, W, A = random_case(rng, d=d)
    expected = per_handle(V, W, A)
    np.testing.assert_allclose(LinearBlendSkinning(V, W).deform(A), expected, atol=1e-13)
    np.testing.assert_allclose(linear_blend_skinning(V, W, A), expected, atol=1e-13)
    H = np.concatenate([A, np.broadcast_to(np.eye(d + 1)[d], (len(A), 1, d + 1))], axis=1)  # homogeneous
    np.testing.assert_allclose(linear_blend_skinning(V, W, H), expected, atol=1e-13)
    igl = igl_or_skip()
    M = igl.lbs_matrix(V, W)
    np.testing.assert_allclose(lbs_matrix(V, W), M, atol=0)
    np.testing.assert_allclose(M @ stack_transforms(A), expected, atol=1e-13)
    np.testing.assert_allclose(lbs_matrix(V, top_k_weights(W, W.shape[1])).toarray(), M, atol=1e-15)


def test_hand_lbs_matrix_against_libigl():
    igl = igl_or_skip()
    mesh, rig, W, _ = hand()
    V = mesh.vertices
    A = handle_transforms(rig, rotations=random_rotations(np.random.default_rng(5), len(rig.bones)))
    np.testing.assert_allclose(LinearBlendSkinning(V, W).deform(A), igl.lbs_matrix(V, W) @ stack_transforms(A),
                               atol=1e-12)


def test_identity_pose_reproduces_the_rest_shape():
    mesh, rig, W, _ = hand()
    V = mesh.vertices
    for top_k in (None, 4):
        U = LinearBlendSkinning(V, W, top_k=top_k).deform(identity_transforms(rig.n_handles, 3))
        # Exact up to the rounding of summing m weighted copies of each point (a few ulps per term).
        np.testing.assert_allclose(U, V, rtol=0, atol=4 * rig.n_handles * np.finfo(float).eps * np.abs(V).max())


def test_top_k_at_or_above_m_equals_full_and_loses_nothing_when_rows_are_sparse():
    rng = np.random.default_rng(7)
    V, W, A = random_case(rng, m=6, zeros=2)
    full = per_handle(V, W, A)
    np.testing.assert_array_equal(top_k_weights(W, 6).toarray(), W)
    np.testing.assert_array_equal(top_k_weights(W, 60).toarray(), W)
    for k in (4, 5, 6, 10):  # 4 non-zero weights per row: nothing is dropped
        lbs = LinearBlendSkinning(V, W, top_k=k)
        np.testing.assert_allclose(lbs.deform(A), full, atol=1e-13)
        assert lbs.truncation_error(A).max < 1e-13


def test_top_k_keeps_the_largest_weights_renormalised():
    W = np.array([[0.1, 0.5, 0.15, 0.25], [0.4, 0.3, 0.2, 0.1]])
    S = top_k_weights(W, 2).toarray()
    np.testing.assert_allclose(S, [[0, 0.5 / 0.75, 0, 0.25 / 0.75], [0.4 / 0.7, 0.3 / 0.7, 0, 0]])
    assert top_k_weights(W, 2).nnz == 4
    with pytest.raises(InputError, match="top_k must be a positive integer"):
        LinearBlendSkinning(np.zeros((2, 2)), W, top_k=0)


def test_truncation_error_closed_form():
    # Vertex 1 has weights (0.6, 0.4); k = 1 keeps handle 0 only. Handle 1 moves by (1, 0):
    # full LBS moves the vertex by 0.4, truncated by 0. Diagonal of the rest shape: sqrt(4 + 1).
    V = np.array([[0., 0], [1, 0], [2, 1]])
    W = np.array([[1., 0], [0.6, 0.4], [0, 1]])
    A = identity_transforms(2, 2)
    A[1, 0, 2] = 1.0
    err = LinearBlendSkinning(V, W, top_k=1).truncation_error(A)
    assert err.max == pytest.approx(0.4) and err.mean == pytest.approx(0.4 / 3)
    assert err.max_relative == pytest.approx(0.4 / np.sqrt(5))


@pytest.mark.parametrize("blocked", [True, False])
def test_threads_float32_and_out(monkeypatch, blocked):
    from bbweights.deform import blocks

    monkeypatch.setattr(LinearBlendSkinning, "THREAD_MIN_ROWS", 10)
    monkeypatch.setattr(blocks, "MIN_MEAN_BLOCK_ROWS", 1 if blocked else 10**9)
    rng = np.random.default_rng(3)
    V, W, A = random_case(rng, n=1001, m=8)
    one = LinearBlendSkinning(V, W, top_k=3, threads=1).deform(A)
    three = LinearBlendSkinning(V, W, top_k=3, threads=3)
    assert three.threads == 3 and three._product.blocked == blocked
    np.testing.assert_allclose(one, per_handle(V, top_k_weights(W, 3).toarray(), A), atol=1e-13)
    np.testing.assert_array_equal(three.deform(A), one)  # the same rows, split
    out = np.empty_like(one)
    assert three.deform(A, out=out) is out
    np.testing.assert_array_equal(out, one)
    f32 = LinearBlendSkinning(V, W, top_k=3, dtype=np.float32)
    U32 = f32.deform(A)
    assert U32.dtype == np.float32
    np.testing.assert_allclose(U32, one, atol=2e-6 * np.abs(one).max())
    assert f32.truncation_error(A).max >= LinearBlendSkinning(V, W, top_k=3).truncation_error(A).max - 1e-5
    np.testing.assert_allclose(LinearBlendSkinning(V, W, dtype=np.float32).deform(A), per_handle(V, W, A),
                               atol=2e-6 * np.abs(one).max())
    with pytest.raises(InputError, match="out must be"):
        three.deform(A, out=np.empty((1001, 3), np.float32))


@pytest.mark.parametrize("args, match", [
    ((np.zeros((3, 2)), np.ones((4, 1))), r"W must have one row per vertex, shape \(3, m\)"),
    ((np.zeros((3, 4)), np.ones((3, 1))), r"V must have shape \(n, 2\) or \(n, 3\)"),
    ((np.array([[0., np.nan]]), np.ones((1, 1))), "V row 0 has a NaN"),
    ((np.zeros((1, 2)), np.array([[np.inf]])), "W row 0 has a NaN or infinite"),
])
def test_bad_inputs(args, match):
    with pytest.raises(InputError, match=match):
        LinearBlendSkinning(*args)


def test_bad_transforms():
    lbs = LinearBlendSkinning(np.zeros((2, 2)), np.ones((2, 1)))
    with pytest.raises(InputError, match=r"shape \(1, 2, 3\) or \(1, 3, 3\)"):
        lbs.deform(np.zeros((2, 2, 3)))
    with pytest.raises(InputError, match="only affine transforms"):
        lbs.deform(np.ones((1, 3, 3)))
    with pytest.raises(InputError, match=r"transforms\[0\] has a NaN"):
        lbs.deform(np.full((1, 2, 3), np.nan))


@pytest.mark.parametrize("k", [1, 4, 8])
def test_hand_top_k_blocks_match_the_sparse_definition(monkeypatch, k):
    from bbweights.deform import blocks

    monkeypatch.setattr(blocks, "MIN_MEAN_BLOCK_ROWS", 1)
    mesh, rig, W, _ = hand()
    V = mesh.vertices
    A = handle_transforms(rig, rotations=random_rotations(np.random.default_rng(k), len(rig.bones)))
    lbs = LinearBlendSkinning(V, W, top_k=k)
    assert 1 < lbs._product.n_blocks < len(V) / 4  # vertices really share their handle sets
    expected = per_handle(V, top_k_weights(W, k).toarray(), A)
    np.testing.assert_allclose(lbs.deform(A), expected, atol=1e-13)
    np.testing.assert_allclose(lbs.matrix @ stack_transforms(A), expected, atol=1e-13)
    err = lbs.truncation_error(A)
    moved = np.linalg.norm(expected - per_handle(V, W, A), axis=1)
    assert err.max == pytest.approx(moved.max(), abs=1e-13) and err.mean == pytest.approx(moved.mean(), abs=1e-13)


def test_dense_blend_in_chunks_on_threads(monkeypatch):
    monkeypatch.setattr(LinearBlendSkinning, "THREAD_MIN_ROWS", 10)
    monkeypatch.setattr(LinearBlendSkinning, "DENSE_CHUNK_ROWS", 97)
    rng = np.random.default_rng(11)
    V, W, A = random_case(rng, n=1000, m=7)
    lbs = LinearBlendSkinning(V, W, threads=2)
    assert lbs.threads == 2 and len(lbs._runs) == 11
    np.testing.assert_allclose(lbs.deform(A), per_handle(V, W, A), atol=1e-13)


def test_one_big_block_is_shared_by_the_threads(monkeypatch):
    from bbweights.deform import blocks

    monkeypatch.setattr(LinearBlendSkinning, "THREAD_MIN_ROWS", 10)
    monkeypatch.setattr(blocks, "MIN_MEAN_BLOCK_ROWS", 1)
    monkeypatch.setattr(blocks, "PIECE_ROWS", 50)
    rng = np.random.default_rng(12)
    V, W, A = random_case(rng, n=1000, m=5)
    W[:, :3] += 1  # every vertex's 3 largest weights are columns 0-2: one block
    W /= W.sum(axis=1, keepdims=True)
    lbs = LinearBlendSkinning(V, W, top_k=3, threads=2)
    assert lbs._product.n_blocks == 1 and len(lbs._product._piece_runs) == 2
    np.testing.assert_allclose(lbs.deform(A), per_handle(V, top_k_weights(W, 3).toarray(), A), atol=1e-13)
