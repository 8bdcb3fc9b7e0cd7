r"""Non-negative multipliers of glued order and bound constraints, found as a maximum flow.

In the constrained solver (:mod:`~.constrained_qp`) an active constraint
``x[u] >= x[d]`` is an edge ``u -> d`` of the active graph, an active lower
bound an edge ``i -> ground`` and an active upper bound ``ground -> i``
(every fixed value is one *ground* node: its equation is the sum of the
others). Stationarity asks for multipliers ``lambda_e >= 0`` with

.. math::  r_i = \sum_{e = (i, \cdot)} \lambda_e - \sum_{e = (\cdot, i)} \lambda_e

at every unknown ``i`` of the graph, ``r`` the gradient: a flow along the
edges with supply ``r_i`` at each unknown. Where the graph has cycles
(glued plateaus, several bounds in one group), such multipliers are not
unique, and the minimum-norm solution of these equations, which the solver
takes first, can be negative where non-negative ones exist. This module
decides which by a maximum flow (``scipy.sparse.csgraph.maximum_flow``,
Dinic's method): a source feeds each ``r_i > 0``, each ``r_i < 0`` drains to a
sink, the edges are uncapacitated, and the multipliers exist exactly when
the flow carries every supply.

Where it cannot, the nodes reachable from the source in the residual graph
form a set ``W`` closed along the edges (no edge leaves it) whose supply
exceeds what can drain from it: moving ``W`` down against the rest lowers the
energy and breaks only the active edges that enter ``W``. Those edges, the
minimum cut's, are what the solver releases; it is the block analogue of
releasing one negative multiplier, and it is what keeps glued plateaus from
trading constraints back and forth step after step.

Capacities are integers (32-bit): the supplies are scaled so that their
absolute values sum to ``2**28`` and rounded, so a first flow is exact to
about ``2**-28`` of the total supply, and a deficit within the rounding of
the supplies (a few units per square root of the nodes) is no deficit. A
second flow routes what the first left over, the rounding's residual, in
the residual network (an edge's multiplier may shrink down to zero), so
the multipliers balance ``r`` to about ``2**-56`` of the total supply.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

# The supplies' absolute values sum to this many capacity units; uncapacitated edges get INFINITE units,
# more than the whole flow (at most 2**29 with the ground's supply) and within scipy's 32-bit capacities.
SUPPLY_UNITS = 2 ** 28
INFINITE = 2 ** 30


@dataclass(frozen=True)
class FlowMultipliers:
    """Multipliers from a maximum flow on an active constraint graph.

    Attributes
    ----------
    lam : (p,) float
        Non-negative multipliers of the edges given (0 for edges not given).
    release : (p,) bool
        The minimum cut's edges, to release, where the supply cannot all
        drain (``deficit`` above the rounding); all False where it can.
    deficit : float
        Supply the flow could not carry, in the units of ``r``.
    """

    lam: np.ndarray
    release: np.ndarray
    deficit: float


def flow_multipliers(n: int, r: np.ndarray, edges: np.ndarray, use: np.ndarray,
                     free_group: np.ndarray | None = None) -> FlowMultipliers:
    """Non-negative multipliers with ``C' lambda = r`` on the edges ``edges[use]``, or the cut to release.

    Parameters
    ----------
    n : int
        Number of unknowns; edge ends ``>= n`` are fixed values (the ground).
    r : (n,) float
        The gradient to balance at each unknown.
    edges : (p, 2) int
        Rows ``(up, down)``: the constraint ``x[up] >= x[down]``.
    use : (p,) bool
        The active edges to take.
    free_group : (n,) int or None
        For unknowns in groups that touch no fixed value, a label per group
        (-1 elsewhere): their supplies are rounded to sum to zero in each, as
        the exact ones do, so that rounding alone makes no deficit there.

    Returns
    -------
    FlowMultipliers
    """
    p = len(edges)
    lam = np.zeros(p)
    release = np.zeros(p, bool)
    at = np.flatnonzero(use)
    ends = edges[at]
    nodes = np.unique(ends[ends < n])
    k = len(nodes)
    if not k:
        return FlowMultipliers(lam, release, 0.0)
    ground = k
    pos = np.full(n, ground, dtype=np.int64)
    pos[nodes] = np.arange(k)
    a = np.where(ends[:, 0] < n, pos[np.minimum(ends[:, 0], n - 1)], ground)
    b = np.where(ends[:, 1] < n, pos[np.minimum(ends[:, 1], n - 1)], ground)
    # One network edge per distinct (a, b); a repeated constraint's multiplier goes to its first copy.
    key = a * (k + 1) + b
    _, first, copy_of = np.unique(key, return_index=True, return_inverse=True)
    ua, ub = a[first], b[first]
    groups = None if free_group is None else free_group[nodes]
    supply = r[nodes]
    carried, short, reached = _route(k, ua, ub, np.zeros(len(ua)), supply, groups, cut=True)
    if reached is not None:
        below, above = reached
        release[at] = (~below[a] & below[b]) | (above[a] & ~above[b])
    else:
        # The rounding's residual, routed once more: exact to the square of the first flow's rounding.
        left = supply - np.bincount(ua, carried, k + 1)[:k] + np.bincount(ub, carried, k + 1)[:k]
        if np.abs(left).sum() > 0:
            carried = carried + _route(k, ua, ub, carried, left, groups, cut=False)[0]
            carried = np.maximum(carried, 0.0)
    lam[at] = np.where(first[copy_of] == np.arange(len(at)), carried[copy_of], 0.0)
    return FlowMultipliers(lam, release, short)


def _route(k: int, ua: np.ndarray, ub: np.ndarray, shrink: np.ndarray, supply: np.ndarray,
           groups: np.ndarray | None, cut: bool):
    """One maximum flow: ``supply (k,)`` at nodes ``0..k-1`` (node ``k`` the ground), edges ``ua -> ub``.

    Every edge is uncapacitated forward and may carry ``shrink`` (its
    multiplier so far) backward. Returns ``(change, short, reached)``: each
    edge's change of multiplier, the supply not carried (in ``supply``'s
    units), and, where ``cut`` and that exceeds the rounding, the masks of
    the nodes reached from the source and of those reaching the sink in the
    residual graph (else None).
    """
    from scipy.sparse.csgraph import breadth_first_order, maximum_flow

    source, sink = k + 1, k + 2  # node k is the ground
    total = float(np.abs(supply).sum())
    if total == 0.0:
        return np.zeros(len(ua)), 0.0, None
    scale = SUPPLY_UNITS / total
    units = np.rint(supply * scale).astype(np.int64)
    if groups is not None and (groups >= 0).any():
        # Each free group's rounded supplies made to sum to zero, at its largest supply.
        members = np.flatnonzero(groups >= 0)
        ids, local = np.unique(groups[members], return_inverse=True)
        excess = np.bincount(local, weights=units[members], minlength=len(ids)).astype(np.int64)
        order = np.lexsort((-np.abs(units[members]), local))
        heads = members[order[np.r_[0, np.flatnonzero(np.diff(local[order])) + 1]]]
        units[heads] -= excess
    units = np.append(units, -units.sum())  # the ground's supply
    nodes = np.arange(k + 1)
    src, snk = nodes[units > 0], nodes[units < 0]
    back = np.minimum(np.floor(shrink * scale), INFINITE).astype(np.int64)
    rows = np.concatenate([ua, ub, np.full(len(src), source), snk])
    cols = np.concatenate([ub, ua, src, np.full(len(snk), sink)])
    caps = np.concatenate([np.full(len(ua), INFINITE), back, units[src], -units[snk]])
    net = sp.csr_array((caps, (rows, cols)), shape=(k + 3, k + 3))  # repeated entries summed
    net.data = np.minimum(net.data, INFINITE)
    net = sp.csr_array(net, dtype=np.int32)
    net.eliminate_zeros()
    result = maximum_flow(net, source, sink)
    flow = result.flow.tocsr()
    # The net flow along each edge; where the reverse edge exists too, a backward flow is its own.
    net_flow = np.asarray(flow[ua, ub]).ravel().astype(float)
    pair = np.sort(ua * (k + 3) + ub)
    query = ub * (k + 3) + ua
    reverse = pair[np.minimum(np.searchsorted(pair, query), len(pair) - 1)] == query
    change = np.where(net_flow > 0, net_flow, np.where(reverse, 0.0, net_flow)) / scale
    short_units = int(units[units > 0].sum()) - int(result.flow_value)
    if not cut or short_units <= 4 * np.sqrt(k) + 4:
        return change, max(short_units, 0) / scale, None
    # The residual graph: spare capacity forward, carried flow backward; source and sink edges with only
    # a rounding's spare (2 units) left out, so that the cuts follow the real deficit.
    spare = (net - flow.astype(np.int64)).tocoo()
    end_spare = np.zeros(k + 3, np.int64)
    end_spare[src] = units[src] - np.asarray(flow[np.full(len(src), source), src]).ravel()
    end_spare[snk] = -units[snk] - np.asarray(flow[snk, np.full(len(snk), sink)]).ravel()
    dead = end_spare <= 2
    ok = (spare.data > 0) & ~((spare.row == source) & dead[spare.col]) & ~((spare.col == sink) & dead[spare.row])
    residual = sp.csr_array((np.ones(int(ok.sum()), np.int8), (spare.row[ok], spare.col[ok])), shape=(k + 3, k + 3))
    below = np.zeros(k + 3, bool)  # reached from the source: the supply that cannot drain, to move down
    below[breadth_first_order(residual, source, directed=True, return_predecessors=False)] = True
    above = np.zeros(k + 3, bool)  # reaching the sink: the demand that cannot be met, to move up
    above[breadth_first_order(residual.T.tocsr(), sink, directed=True, return_predecessors=False)] = True
    return change, short_units / scale, (below, above)
