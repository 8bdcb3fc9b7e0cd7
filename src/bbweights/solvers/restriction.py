"""A QP's bounds and order constraints restricted to a region of its unknowns, the rest held at given values.

With the unknowns outside ``region`` held at ``x``, a constraint
``x[u] >= x[v]`` between two unknowns of the region stays an order
constraint; one with ``v`` outside becomes the lower bound ``x[u] >= x[v]``,
one with ``u`` outside the upper bound ``x[v] <= x[u]``; one with both ends
outside is a constant. :class:`Restriction` keeps, for each constraint of the
region, the constraint of the whole problem it came from, so that the
region's multipliers can be read as multipliers of the whole problem, and
:class:`RegionSolve` applies the whole matrix's inverse to the region's
vectors, so that the region's duality gap is the whole problem's.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Restriction:
    """The region's constraints (see the module), and where each came from.

    Attributes
    ----------
    rows : (k,) int
        The region's unknowns, in increasing order; the region's unknown ``i`` is ``rows[i]``.
    lo, hi : (k,) float
        Their bounds, tightened by the order constraints that cross the region's boundary.
    order : (q, 2) int
        The order constraints inside the region, over its unknowns.
    order_from : (q,) int
        Each one's row in the whole problem's ``order``.
    lo_from, hi_from : (k,) int
        The whole problem's order row that sets each bound, where a crossing
        constraint is tighter than the unknown's own bound; -1 where the
        unknown's own bound holds.
    """

    rows: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    order: np.ndarray
    order_from: np.ndarray
    lo_from: np.ndarray
    hi_from: np.ndarray


def _tightest(at: np.ndarray, value: np.ndarray, own: np.ndarray, crossing: np.ndarray, upper: bool):
    """Each unknown's bound from ``own`` and the crossing constraints (unknown ``at``, ``value``): (bound, from).

    ``crossing`` are the constraints' rows in the whole problem; the
    tightest wins (the lowest for ``upper``), the unknown's own bound on ties.
    """
    bound = own.copy()
    (np.minimum if upper else np.maximum).at(bound, at, value)
    source = np.full(len(own), -1, dtype=np.int64)
    sets = value == bound[at]
    tighter = sets & (value < own[at] if upper else value > own[at])
    source[at[tighter]] = crossing[tighter]  # any one of those that tie with each other
    return bound, source


def restrict(lo: np.ndarray, hi: np.ndarray, order: np.ndarray, x: np.ndarray, region: np.ndarray) -> Restriction:
    """The constraints ``lo <= x <= hi``, ``x[u] >= x[v]`` on ``region``, the other unknowns held at ``x``.

    Parameters
    ----------
    lo, hi : (n,) float
        Bounds (infinite for none).
    order : (p, 2) int
        Rows ``(u, v)``: ``x[u] >= x[v]``.
    x : (n,) float
        The values the unknowns outside the region are held at.
    region : (n,) bool
        The unknowns kept.

    Returns
    -------
    Restriction
        Its bounds may cross (``lo > hi``) where the held values leave an
        unknown of the region no admissible value.

    Examples
    --------
    Unknowns 0 and 1 kept, 2 held at 0.5 below unknown 1:

    >>> r = restrict(np.zeros(3), np.ones(3), np.array([[0, 1], [1, 2]]), np.full(3, 0.5),
    ...              np.array([True, True, False]))
    >>> r.order.tolist(), r.lo.tolist(), r.lo_from.tolist()
    ([[0, 1]], [0.0, 0.5], [-1, 1])
    """
    region = np.asarray(region, dtype=bool)
    rows = np.flatnonzero(region)
    at = np.full(len(region), -1, dtype=np.int64)
    at[rows] = np.arange(len(rows))
    order = np.asarray(order, dtype=np.int64).reshape(-1, 2)
    u, v = order[:, 0], order[:, 1]
    inside = region[u] & region[v]
    below = np.flatnonzero(region[u] & ~region[v])  # x[u] >= a held value: a lower bound
    above = np.flatnonzero(~region[u] & region[v])  # x[v] <= a held value: an upper bound
    lo_r, lo_from = _tightest(at[u[below]], x[v[below]], np.asarray(lo, dtype=float)[rows], below, upper=False)
    hi_r, hi_from = _tightest(at[v[above]], x[u[above]], np.asarray(hi, dtype=float)[rows], above, upper=True)
    kept = np.flatnonzero(inside)
    return Restriction(rows=rows, lo=lo_r, hi=hi_r, order=at[order[kept]].reshape(-1, 2), order_from=kept,
                       lo_from=lo_from, hi_from=hi_from)


class RegionSolve:
    """``b -> (H^-1 [b; 0])[rows]``: the whole matrix's solve for vectors that vanish outside a region.

    With a region's Lagrangian gradient ``r`` (zero outside it),
    ``r' (H^-1)_RR r`` is the whole problem's gap term, not the region's own
    ``r' H_RR^-1 r`` (which can be smaller: ``(H^-1)_RR - H_RR^-1`` is
    positive semi-definite). Reads only ``factor.solve``.

    Parameters
    ----------
    factor
        The whole matrix's factorization (its ``solve`` takes ``(n,)`` or ``(n, k)``).
    rows : (k,) int
        The region's unknowns.
    n : int
        The whole problem's size.
    """

    def __init__(self, factor, rows: np.ndarray, n: int):
        self._factor, self._rows, self._n = factor, np.asarray(rows, dtype=np.int64), int(n)

    def solve(self, b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, dtype=float)
        whole = np.zeros((self._n,) + b.shape[1:])
        whole[self._rows] = b
        return self._factor.solve(whole)[self._rows]


__all__ = ["RegionSolve", "Restriction", "restrict"]
