"""Solves with a few entries held at given values, through the factorization of the whole matrix.

An active-set step solves ``H_FF x_F = -(f_F + H_FA c_A)`` on the free
entries ``F`` with the others ``A`` held at ``c_A``. Where ``A`` is small (a
weight that covers nearly the whole shape), the free block is nearly all of
``H``, and factoring it costs as much as factoring ``H``. With ``H``'s
factorization made once, the same ``x`` is::

    x = z + K mu,   z = -H^{-1} f,   K = H^{-1} E_A,   (H^{-1})_AA mu = c_A - z_A,

``E_A`` the identity's columns of ``A`` and ``mu`` the held entries'
multipliers (``(H x + f)_A = mu``, zero on ``F``): one solve with ``H`` per
held entry, each kept for the later steps of the same column, and a dense
``|A|``-by-``|A|`` system. ``(H^{-1})_AA`` is symmetric positive definite (a
principal block of an inverse of such a matrix).
"""
from __future__ import annotations

import numpy as np

#: Held entries whose solves with ``H`` are kept for one column (their memory: ``n`` floats each).
HELD_MAX_ENTRIES = 256
#: Matrices whose factorization CHOLMOD counts at fewer operations are left to the free blocks' own
#: factorizations (about a millisecond or less each: woody's 2-D matrices count 7e6, the hand's 2.3e8).
HELD_MIN_FLOPS = 1e7


class HeldEntries:
    """One column's solves with entries held, made with ``factor``, the factorization of the whole ``H``.

    A step is solved here only where it pays: where its held entries whose
    solves are not kept yet would cost, one solve each (about four
    operations per entry of the factor), no more than one factorization of
    ``H`` (CHOLMOD's counts, from ``factor``), where at most ``max_entries``
    solves would then be kept (and no more than take the factor's own memory,
    its entries over ``n``), and where that factorization counts at least
    ``min_flops``. Otherwise :meth:`solve` says None at once,
    before any work.

    Parameters
    ----------
    factor : Factorization
        Of the whole ``(n, n)`` matrix ``H``; one that does not tell its
        counts (not CHOLMOD's, called directly) solves nothing here.
    f : (n,) float
        The column's linear term.
    max_entries : int
        The most held entries whose solves are kept (:data:`HELD_MAX_ENTRIES`).
    min_flops : float or None
        The least operations ``factor`` must have counted; None:
        :data:`HELD_MIN_FLOPS`.

    Examples
    --------
    A dense matrix (its factor's operations, about ``n / 6`` per entry, pay
    for a few held entries):

    >>> import scipy.sparse as sp
    >>> from bbweights.solvers.factorization import factorize
    >>> H = sp.csr_matrix(np.eye(60) * 60 + 1)
    >>> f = -np.arange(60.0)
    >>> x = HeldEntries(factorize(H), f, min_flops=0).solve(np.array([0, 7]), np.array([0.0, 1.0]))
    >>> free = np.setdiff1d(np.arange(60), [0, 7])
    >>> x[[0, 7]].tolist(), bool(np.abs((H @ x + f)[free]).max() < 1e-12)
    ([0.0, 1.0], True)
    >>> HeldEntries(factorize(H), f).solve(np.array([0, 7]), np.array([0.0, 1.0])) is None  # too cheap to factor
    True
    """

    def __init__(self, factor, f: np.ndarray, max_entries: int = HELD_MAX_ENTRIES,
                 min_flops: float | None = None):
        self.factor = factor
        self.f = np.asarray(f, dtype=float)
        self.n = len(self.f)
        flops, entries = factor.flops, factor.entries
        min_flops = HELD_MIN_FLOPS if min_flops is None else min_flops
        self.max_new = int(flops / (4.0 * entries)) if flops and entries and flops >= min_flops else -1
        # The kept solves take no more memory than the factor itself (which a free block's factor, nearly
        # all of H, would take too).
        self.max_entries = int(min(max_entries, entries // max(self.n, 1))) if entries else 0
        self._z = None  # -H^{-1} f, made on first use
        self._slot = np.full(self.n, -1, dtype=np.int64)  # each entry's column of _K, -1 where not made
        self._K = np.empty((self.n, 0))

    @property
    def may_apply(self) -> bool:
        """Whether any step can be solved here (False: ``factor`` too cheap, or its counts not told)."""
        return self.max_new >= 0 and self.max_entries > 0

    def solve(self, held: np.ndarray, values: np.ndarray) -> np.ndarray | None:
        """``(n,)``: the solution with ``x[held] = values`` and ``(H x + f)`` zero elsewhere, or None.

        None where the step does not pay here (see the class), or where the
        held entries' system does not factor (rounding on nearly dependent
        columns): solve that step another way.
        """
        held = np.asarray(held, dtype=np.int64)
        new = held[self._slot[held] < 0]
        if new.size > self.max_new or self._K.shape[1] + new.size > self.max_entries:
            return None
        if self._z is None:
            # Unrefined, as the active-set steps' block solves: the certified gap sees any error that matters.
            self._z = self.factor.solve(-self.f, refine=0)
        if new.size:
            E = np.zeros((self.n, new.size))
            E[new, np.arange(new.size)] = 1.0
            self._slot[new] = self._K.shape[1] + np.arange(new.size)
            self._K = np.hstack([self._K, self.factor.solve(E, refine=0)])
        if held.size == 0:
            return self._z.copy()
        K = self._K[:, self._slot[held]]
        S = K[held]
        try:
            C = np.linalg.cholesky(0.5 * (S + S.T))
        except np.linalg.LinAlgError:
            return None
        values = np.asarray(values, dtype=float)
        mu = np.linalg.solve(C.T, np.linalg.solve(C, values - self._z[held]))
        x = self._z + K @ mu
        x[held] = values
        return x
