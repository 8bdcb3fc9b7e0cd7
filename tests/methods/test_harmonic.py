"""Unconstrained k-harmonic weights: libigl's igl.harmonic as oracle, and closed forms."""
from __future__ import annotations

import numpy as np
import pytest

from bbweights.domain import triangulate_outline
from bbweights.errors import InputError, RigError
from bbweights.methods import biharmonic_weights, harmonic_weights, k_harmonic_weights
from tests.conftest import as_igl, case_domain, igl_or_skip, require_data


@pytest.mark.parametrize("case", ["woody-skeleton-2d", "woody-cage-2d", "hand-skeleton-3d"])
@pytest.mark.parametrize("order", [1, 2])
def test_agrees_with_igl_harmonic(case, order):
    igl = igl_or_skip()
    require_data("cases.json")
    domain, bcs = case_domain(case)
    V, T = domain.vertices, domain.elements
    ours = k_harmonic_weights(V, T, bcs.b, bcs.bc, order=order).weights
    ref = igl.harmonic(as_igl(V), T.astype(np.int64), bcs.b.astype(np.int64), bcs.bc, order)
    assert np.abs(ours - ref).max() <= 1e-9 * max(np.abs(ref).max(), 1.0)


def strip(nx_area: float = 4e-4):
    outline = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.2], [0.0, 0.2]])
    V, F = triangulate_outline(outline, max_area=nx_area)
    left, right = np.flatnonzero(V[:, 0] <= 1e-12), np.flatnonzero(V[:, 0] >= 1 - 1e-12)
    b = np.concatenate([left, right])
    bc = np.zeros((len(b), 2))
    bc[: len(left), 0] = 1
    bc[len(left):, 1] = 1
    return V, F, b, bc


def test_strip_harmonic_is_linear():
    V, F, b, bc = strip()
    W = harmonic_weights(V, F, b, bc).weights
    np.testing.assert_allclose(W[:, 0], 1 - V[:, 0], atol=1e-9)
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-12)


def test_strip_biharmonic_converges_to_the_clamped_cubic():
    # The mixed FEM energy (L M^-1 L with the Neumann Laplacian) also penalizes the flux through the
    # fixed ends, so the limit is the clamped 1-D problem: w(0) = 1, w(1) = 0, w'(0) = w'(1) = 0,
    # whose minimizer of int w''^2 is the cubic 1 - 3x^2 + 2x^3.
    errors = []
    for area in (4e-3, 1e-3, 2.5e-4):
        V, F, b, bc = strip(area)
        W = biharmonic_weights(V, F, b, bc).weights
        x = V[:, 0]
        errors.append(np.abs(W[:, 0] - (1 - 3 * x**2 + 2 * x**3)).max())
    assert errors[-1] < 3e-4
    assert errors[0] > errors[1] > errors[2]


def annulus(a=0.3, c=1.0, n=96, area=1e-3):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.column_stack([np.cos(t), np.sin(t)])
    idx = np.column_stack([np.arange(n), (np.arange(n) + 1) % n])
    V, F = triangulate_outline(np.vstack([ring * c, ring * a]), segments=np.vstack([idx, idx + n]),
                               holes=np.array([[0.0, 0.0]]), max_area=area)
    r = np.linalg.norm(V, axis=1)
    sag = 2 * (1 - np.cos(np.pi / n))  # polygon chords dip below the circles by at most this (relative)
    inner, outer = r <= a * (1 + 1e-9), r >= c * (1 - sag)
    b = np.flatnonzero(inner | outer)
    bc = np.column_stack([inner[b], outer[b]]).astype(float)
    return V, F, b, bc, r


def radial_clamped(a, c):
    """Radial biharmonic w = A + B ln r + C r^2 + D r^2 ln r with w(a)=1, w(c)=0, w'(a)=w'(c)=0."""
    def row(r):
        return [1, np.log(r), r**2, r**2 * np.log(r)], [0, 1 / r, 2 * r, 2 * r * np.log(r) + r]
    (wa, da), (wc, dc) = row(a), row(c)
    coef = np.linalg.solve(np.array([wa, da, wc, dc]), np.array([1.0, 0, 0, 0]))
    return lambda r: coef[0] + coef[1] * np.log(r) + coef[2] * r**2 + coef[3] * r**2 * np.log(r)


def test_annulus_harmonic_matches_the_logarithm():
    V, F, b, bc, r = annulus()
    W = harmonic_weights(V, F, b, bc).weights
    assert np.abs(W[:, 0] - np.log(1.0 / r) / np.log(1.0 / 0.3)).max() < 5e-3


def test_annulus_biharmonic_approaches_the_clamped_radial_solution():
    exact = radial_clamped(0.3, 1.0)
    errs = []
    for n, area in ((64, 4e-3), (128, 1e-3), (192, 4e-4)):
        V, F, b, bc, r = annulus(n=n, area=area)
        errs.append(np.abs(biharmonic_weights(V, F, b, bc).weights[:, 0] - exact(r)).max())
    assert errs[-1] < 1e-2 and errs[0] > errs[1] > errs[2]


def test_maximum_principle_of_harmonic_weights():
    require_data("cases.json")
    domain, bcs = case_domain("woody-points-2d")
    W = harmonic_weights(domain.vertices, domain.elements, bcs.b, bcs.bc).weights
    assert W.min() >= -1e-12 and W.max() <= 1 + 1e-12


def test_component_without_a_handle_is_reported():
    V = np.array([[0., 0], [1, 0], [0, 1], [5, 5], [6, 5], [5, 6]])
    T = np.array([[0, 1, 2], [3, 4, 5]])
    with pytest.raises(RigError, match="2 connected parts and the part containing vertex 3 holds no handle"):
        harmonic_weights(V, T, [0, 1], [[1.0, 0.0], [0.0, 1.0]])
    harmonic_weights(V, T, [0, 4], [[1.0, 0.0], [0.0, 1.0]])  # a handle in each part: fine


def test_bad_constraints_are_reported():
    V = np.array([[0., 0], [1, 0], [0, 1], [1, 1]])
    T = np.array([[0, 1, 2], [1, 3, 2]])
    with pytest.raises(InputError, match="one row per entry"):
        harmonic_weights(V, T, [0, 1], [[1.0, 0.0]])
    with pytest.raises(InputError, match="refers to vertex 9"):
        harmonic_weights(V, T, [0, 9], [[1.0, 0.0], [0.0, 1.0]])
    with pytest.raises(InputError, match="twice"):
        harmonic_weights(V, T, [0, 0], [[1.0, 0.0], [0.0, 1.0]])
    with pytest.raises(InputError):
        k_harmonic_weights(V, T, [0, 3], [[1.0, 0.0], [0.0, 1.0]], order=4)
