"""Weights on a triangle surface itself (``domain="surface"``): sheets that enclose no volume.

Oracles: libigl's ``bbw`` on the same surface with the same boundary conditions (an independent
solver of the same problem), and constructions whose answers are known (a card no handle reaches
takes the weights of the nearest point of the others; a handle nowhere near gets a zero column).
"""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from bbweights.domain import prepare_domain
from bbweights.errors import RigError
from bbweights.io import MeshData
from bbweights.pipeline import compute_weights
from bbweights.rig import Rig

from ..conftest import igl_or_skip


def sheet(nx=30, ny=12, x0=0.0, z=0.0):
    """A curved cloth strip: a grid in x, y bent along a parabola in z, (nx * ny) vertices."""
    x, y = np.meshgrid(np.linspace(0, 1.5, nx), np.linspace(0, 0.5, ny), indexing="ij")
    V = np.column_stack([x.ravel() + x0, y.ravel(), z + 0.3 * (x.ravel() - 0.75) ** 2])
    i = np.arange(nx - 1)[:, None] * ny + np.arange(ny - 1)[None, :]
    i = i.ravel()
    F = np.vstack([np.column_stack([i, i + ny, i + 1]), np.column_stack([i + 1, i + ny, i + ny + 1])])
    return V, F


def bone_rig(x0=0.0):
    """Two bones running along the strip's middle line (on the sheet)."""
    xs = np.array([0.1, 0.75, 1.4])
    C = np.column_stack([xs + x0, np.full(3, 0.25), 0.3 * (xs - 0.75) ** 2])
    return Rig(joints=C, bones=[[0, 1], [1, 2]])


def test_surface_weights_match_libigl_on_the_same_conditions():
    igl = igl_or_skip()
    V, F = sheet()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rw = compute_weights(MeshData(vertices=V, triangles=F), bone_rig(), domain="surface")
    d = rw.domain
    assert d.source == "surface" and d.elements.shape[1] == 3 and len(d.vertices) == len(V)
    c = rw.conditions
    assert len(c.b) >= 10  # the vertices along both bones
    raw = igl.bbw(d.vertices, d.elements.astype(np.int64), c.b.astype(np.int64), c.bc, max_iter=100)
    W_igl = raw / raw.sum(axis=1, keepdims=True)
    assert np.abs(rw.weights - d.on_input(W_igl)).max() < 2e-3
    assert rw.weights.min() >= 0 and np.allclose(rw.weights.sum(axis=1), 1)


def test_cards_no_handle_reaches_take_the_nearest_weights():
    # Two strips side by side (hair cards); only the first carries the bones.
    V1, F1 = sheet()
    V2, F2 = sheet(x0=0.0, z=0.15)
    V = np.vstack([V1, V2])
    F = np.vstack([F1, F2 + len(V1)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = prepare_domain(MeshData(vertices=V, triangles=F), bone_rig(), domain="surface")
        rw = compute_weights(d, None)
    assert d.report["dropped_pieces"] == 1 and d.report["projected"] == len(V2)
    W = rw.weights
    assert W.min() >= 0 and np.allclose(W.sum(axis=1), 1)
    # The second card lies 0.15 above the first: its vertices take the weights just below them.
    below = np.linalg.norm(V2[:, None, :2] - V1[None, :, :2], axis=2).argmin(axis=1)
    assert np.abs(W[len(V1):] - W[below]).max() < 0.05


def test_a_handle_far_from_the_sheet_gets_a_zero_column():
    V, F = sheet()
    rig = bone_rig()
    far = Rig(joints=np.vstack([rig.joints, [[5.0, 5, 5]]]), bones=rig.bones)
    with pytest.warns(UserWarning, match=r"handle 0 \(point, joint 3\) .* no vertex of the surface: its weight column is zero"):
        rw = compute_weights(MeshData(vertices=V, triangles=F), far, domain="surface")
    assert rw.weights.shape[1] == 3 and np.all(rw.weights[:, 0] == 0)
    with pytest.raises(RigError, match="no handle comes within"):
        compute_weights(MeshData(vertices=V, triangles=F), Rig(joints=[[5.0, 5, 5]]), domain="surface")


def test_surface_domain_refuses_a_resolution():
    from bbweights.errors import InputError

    V, F = sheet()
    with pytest.raises(InputError, match="resolution applies to volumes"):
        prepare_domain(MeshData(vertices=V, triangles=F), bone_rig(), domain="surface", resolution=0.02)
