r"""The stopping rule of our active-set solvers, written once for :class:`~.box_qp.BoxQP` and the coupled solver.

Each step of a primal-dual active-set method solves the equality-constrained
problem of its current active sets, exactly or, far from the optimum, only to
a tolerance tied to the last duality gap (a *loose* step: inexact
conjugate gradients); it then measures a certified duality gap and computes
the next active sets. :class:`ActiveSetStop` takes both and decides:

1. **Gap.** Stop once the certified relative gap

   .. math::  \frac{\max(\mathit{partial} + \tfrac12 \sum_j \delta_j' H^{-1} \delta_j,\ 0)}{\mathit{scale}}
              \ \le\ \mathtt{gap\_tol},

   ``scale`` being the energy ``|objective + offset|``. The solves
   ``H^{-1} delta`` are spared while a lower bound of the gap from the last
   ones (:class:`~.result.GapProbe`) already exceeds the tolerance; with
   ``probe_steps`` they are made afresh at least that often even so, where
   the gap (a bound, then) also sets the inner tolerance.
2. **Fixed point.** The next sets equal the current ones after an exact
   step: stop; the caller tests the KKT residual.
3. **Cycle.** After an exact step the next sets equal sets met after an
   earlier exact step: stop (``CYCLED``); the caller falls back or reports it.
4. **Loose steps** never stop on their sets: a fixed point or a repeat (of
   any earlier sets) reached through one makes every later step exact
   (``tight``) to confirm it.
5. **Cap.** The ``max_iter``-th step stops (``MAX_ITERATIONS``) unless rule
   1, 2 or 3 holds there.

On every stop but the gap's, a gap that is still a lower bound is certified.
Inner tolerance of a step: ``rtol`` once tight, else
``clip(rtol_gap * gap, rtol, rtol_loose)`` with the last gap.
"""
from __future__ import annotations

import enum
from typing import Callable

import numpy as np

from .result import GapProbe, QPStatus


class Stop(enum.Enum):
    """Why an active-set solve stopped (see :mod:`bbweights.solvers.active_set`)."""

    GAP = "the certified duality gap met its tolerance"
    FIXED_POINT = "the active sets stopped changing"
    CYCLED = "the active sets cycled"
    MAX_ITERATIONS = "the iteration cap was reached"

    @property
    def converged(self) -> bool:
        """Whether the stop is an answer (the gap, or a fixed point that the caller still tests)."""
        return self in (Stop.GAP, Stop.FIXED_POINT)

    @property
    def status(self) -> QPStatus:
        """The status of a column that stopped so without passing the optimality test."""
        return {Stop.CYCLED: QPStatus.CYCLED, Stop.MAX_ITERATIONS: QPStatus.MAX_ITERATIONS}.get(
            self, QPStatus.NUMERICAL_ERROR)


class ActiveSetStop:
    """The stopping rule's state over one active-set solve: the seen sets, the gap and its probe.

    Parameters
    ----------
    max_iter : int
        The iteration cap (at least 1).
    gap_tol : float
        Relative gap at which the solve stops.
    gap_bound : bool
        Spare the gap's solves where the probe's lower bound rules the stop out.
    rtol, rtol_loose, rtol_gap : float
        The inner solves' tolerances (see :meth:`inner_rtol`).
    probe_steps : int or None
        Make the gap's solves afresh at least every this many steps (None: only where the bound allows the stop).

    Attributes
    ----------
    gap : float
        The last relative gap (a lower bound while ``exact`` is False; ``inf`` before the first).
    reason : Stop or None
        Why the solve stopped (None while it goes on).
    probe : GapProbe or None
        The last certified gap's solves; after a stop, those of the final gap.
    """

    def __init__(self, max_iter: int, gap_tol: float, gap_bound: bool = True, rtol: float = 0.0,
                 rtol_loose: float = 0.0, rtol_gap: float = 0.0, probe_steps: int | None = None):
        self.max_iter, self.gap_tol, self.gap_bound = int(max_iter), gap_tol, gap_bound
        self.rtol, self.rtol_loose, self.rtol_gap, self.probe_steps = rtol, rtol_loose, rtol_gap, probe_steps
        self.seen: set = set()        # the sets after exact steps
        self.loose_seen: set = set()  # the sets after loose ones
        self.tight = False            # every step exact from now on
        self.probe: GapProbe | None = None
        self.gap = np.inf
        self.exact = True
        self.reason: Stop | None = None
        self._last = None             # the last gap test's terms, for a certificate made later

    def inner_rtol(self) -> float:
        """The tolerance of this step's inner solves."""
        return self.rtol if self.tight else float(np.clip(self.rtol_gap * self.gap, self.rtol, self.rtol_loose))

    def gap_met(self, it: int, partial: float, delta: np.ndarray, scale: float,
                solve: Callable[[np.ndarray], np.ndarray]) -> bool:
        """Rule 1 at step ``it``: the gap is ``(partial + 1/2 delta' H^-1 delta) / scale``; ``solve`` applies ``H^-1``.

        Returns True (``reason`` GAP) where it is at most ``gap_tol``.
        """
        self._last = (partial, delta, scale, solve, it)
        stale = self.probe_steps is not None and (self.probe is None or it - self.probe.step >= self.probe_steps)
        exact = not self.gap_bound or stale
        with np.errstate(over="ignore"):
            if not exact:
                lower = partial if self.probe is None else partial + 0.5 * self.probe.bound(delta)
                exact = lower <= self.gap_tol * scale
            self.gap = self._certified() if exact else lower / scale
        self.exact = exact
        if self.gap <= self.gap_tol:
            self.reason = Stop.GAP
            return True
        return False

    def sets_met(self, it: int, key, done: bool, loose: bool) -> bool:
        """Rules 2 to 5 at step ``it``: ``key`` identifies the next sets, ``done`` says they are the current ones.

        ``loose`` says whether this step's inner solves were looser than
        ``rtol``. Returns True where the solve stops (``reason`` says why;
        ``gap`` is then certified).
        """
        repeat = key in self.seen
        if loose and (done or repeat or key in self.loose_seen) and it < self.max_iter:
            self.tight = True
            return False
        if done and not loose:
            self.reason = Stop.FIXED_POINT
        elif repeat and not loose:
            self.reason = Stop.CYCLED
        elif it >= self.max_iter:
            self.reason = Stop.MAX_ITERATIONS
        else:
            (self.loose_seen if loose else self.seen).add(key)
            return False
        if not self.exact:  # report a certified gap, not the bound
            self.gap = self._certified()
            self.exact = True
        return True

    def _certified(self) -> float:
        partial, delta, scale, solve, it = self._last
        self.probe = GapProbe(delta, solve(delta), it)
        with np.errstate(over="ignore"):  # an energy of zero: an infinite relative gap
            return max(partial + 0.5 * self.probe.energy, 0.0) / scale
