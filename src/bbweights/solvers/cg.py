"""Preconditioned conjugate gradients for a symmetric positive definite operator."""
from __future__ import annotations

from typing import Callable

import numpy as np


def conjugate_gradients(apply, b: np.ndarray, x0: np.ndarray, precondition, rtol: float,
                        max_iter: int, reduce: float = 1.0, r0: np.ndarray | None = None,
                        on_update: Callable[[float], None] | None = None) -> tuple[np.ndarray, int, bool]:
    """Preconditioned conjugate gradients for an SPD operator: ``(x, iterations, converged)``.

    ``apply(v)`` and ``precondition(r)`` map ``(n,)`` vectors to ``(n,)``
    vectors (``precondition`` SPD too); the iterations start from ``x0`` and
    stop once ``||b - A x|| <= rtol ||b||`` and ``<= reduce ||b - A x0||``
    (a loose ``rtol`` then still improves on a warm start), or after
    ``max_iter`` of them. The preconditioner is not applied after the last update.

    ``r0``, where the caller has it, is ``b - A x0`` (it saves one product).
    ``on_update(alpha)`` is called after each update ``x += alpha p``, ``p``
    being the vector of the last ``apply``: a caller whose ``apply`` computes
    more than ``A p`` can so follow ``x`` (the coupled solver keeps the
    primal iterate that belongs to it without another solve).
    """
    x = np.array(x0, dtype=float)
    r = b - apply(x) if r0 is None else np.array(r0, dtype=float)
    nb = max(float(np.linalg.norm(b)), 1e-300)
    # Never below what double precision reaches, so that a start that is already exact converges.
    stop = max(min(rtol * nb, reduce * float(np.linalg.norm(r))), 1e-14 * nb)
    if np.linalg.norm(r) <= stop:
        return x, 0, True
    z = precondition(r)
    p = z.copy()
    rz = r @ z
    for k in range(1, max_iter + 1):
        Ap = apply(p)
        alpha = rz / (p @ Ap)
        x += alpha * p
        if on_update is not None:
            on_update(alpha)
        r -= alpha * Ap
        if np.linalg.norm(r) <= stop:
            return x, k, True
        z = precondition(r)
        rz_new = r @ z
        p = z + (rz_new / rz) * p
        rz = rz_new
    return x, max_iter, False
