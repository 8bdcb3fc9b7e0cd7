"""The quadratic problem behind every k-harmonic weight method.

With the energy matrix ``Q (n, n)`` of order 1, 2 or 3
(:func:`bbweights.fem.k_harmonic_energy`) and known values ``bc (k, m)`` at the
vertices ``b (k,)``, the unknowns are the other vertices ``I``; for each handle
column ``j``::

    1/2 w' Q w  =  1/2 x' H x + f_j' x + const,   H = Q_II,  f_j = Q_Ib bc_j.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..errors import InputError, RigError
from ..fem import cotangent_laplacian, k_harmonic_energy, mass_matrix
from ..geometry import connected_parts, reached_vertices


@dataclass(frozen=True)
class WeightProblem:
    """Energy and handle constraints of a k-harmonic weight problem.

    Attributes
    ----------
    Q : (n, n) sparse
        The energy matrix of order ``order``.
    b : (k,) int
        Constrained vertices.
    bc : (k, m) float
        Their values.
    free : (n - k,) int
        The unknown vertices.
    H : (n - k, n - k) sparse
        ``Q`` restricted to the unknowns.
    F : (n - k, m) float
        Linear terms ``Q_Ib bc``.
    order : int
        Order of the energy (1 harmonic, 2 biharmonic, 3 triharmonic).
    laplacian : (L (n - k, n - k) sparse, m (n - k,) float) or None
        For ``order = 2``, the splitting ``H = (-Lc) M^-1 (-Lc)`` restricted to the
        unknowns: ``L`` is ``-Lc`` (cotangent Laplacian, positive
        semi-definite) on the unknowns' rows and columns, ``m`` their lumped
        masses. :class:`~bbweights.solvers.box_qp.BoxQP` preconditions large
        free blocks with it. None for other orders.
    """

    Q: sp.csr_matrix
    b: np.ndarray
    bc: np.ndarray
    free: np.ndarray
    H: sp.csr_matrix
    F: np.ndarray
    order: int
    laplacian: tuple[sp.csr_matrix, np.ndarray] | None = None
    _fill_order: list = field(default_factory=list, init=False, repr=False, compare=False)

    @classmethod
    def build(cls, V: np.ndarray, T: np.ndarray, b: np.ndarray, bc: np.ndarray, order: int = 2) -> "WeightProblem":
        """Assemble the problem of order ``order`` on mesh ``(V (n, d), T (t, d+1))`` with constraints ``(b, bc)``.

        Raises
        ------
        InputError
            ``order`` not 1, 2 or 3 (an int); ``b`` and ``bc`` disagree in shape,
            ``b`` is out of range or repeated.
        RigError
            No handle constrains some connected component of the mesh (its
            weights would be undefined), or no vertex is constrained at all.
        """
        if isinstance(order, (bool, np.bool_)) or not isinstance(order, (int, np.integer)) or order not in (1, 2, 3):
            integer = isinstance(order, (int, np.integer)) and not isinstance(order, (bool, np.bool_))
            found = f"{order!r}" if integer else f"{order!r} (a {type(order).__name__})"
            raise InputError(f"order must be 1, 2 or 3 (harmonic, biharmonic, triharmonic), got {found}")
        V = np.asarray(V, dtype=float)
        T = np.asarray(T, dtype=np.int64)
        n = len(V)
        b = np.asarray(b, dtype=np.int64).ravel()
        bc = np.asarray(bc, dtype=float)
        if bc.ndim == 1:
            bc = bc[:, None]
        if bc.shape[0] != len(b):
            raise InputError(f"bc must have one row per entry of b ({len(b)}), got shape {bc.shape}")
        if len(b) == 0:
            raise RigError("no mesh vertex is constrained by a handle")
        if b.min() < 0 or b.max() >= n:
            raise InputError(f"b refers to vertex {int(b.max() if b.max() >= n else b.min())}, "
                             f"but the mesh has vertices 0..{n - 1}")
        if len(np.unique(b)) != len(b):
            raise InputError("b lists a vertex twice")
        if not np.all(np.isfinite(bc)):
            raise InputError("bc holds NaN or infinite values")
        L = cotangent_laplacian(V, T)
        # Every connected component needs a constrained vertex, else Q_II is singular there. L's entries
        # are the mesh's edges (a zero cotangent weight may drop one: the elements' own graph decides then).
        if not reached_vertices(L, b).all():
            _check_components(T, n, b)
        M = mass_matrix(V, T) if order > 1 else None
        Q = sp.csr_matrix(k_harmonic_energy(None, None, order=order, L=L, M=M))
        mask = np.ones(n, bool)
        mask[b] = False
        free = np.flatnonzero(mask)
        Qf = Q[free]
        split = None
        if order == 2:
            split = (sp.csr_matrix(-L)[free][:, free], M.diagonal()[free])
        return cls(Q=Q, b=b, bc=bc, free=free, H=sp.csr_matrix(Qf[:, free]), F=Qf[:, b] @ bc, order=int(order),
                   laplacian=split)

    @property
    def n(self) -> int:
        """Number of mesh vertices."""
        return self.Q.shape[0]

    @property
    def m(self) -> int:
        """Number of handle columns."""
        return self.bc.shape[1]

    def fill_order(self, options=None) -> np.ndarray | None:
        """The fill-reducing order of ``H`` for CHOLMOD's factorization, made on the first call and kept.

        :func:`~bbweights.solvers.ordering.fill_order`: METIS's nested
        dissection for large 3-D problems, None where CHOLMOD orders ``H`` by
        itself, and None for solver ``options`` (any of the solvers' option
        classes; None: the defaults) whose ``linear_solver`` is not CHOLMOD
        (SuperLU orders by itself). The solvers take it (``order=``) instead
        of ordering ``H`` again, so that a problem solved more than once (the
        weights, then their re-solve with a limited support) is ordered once.
        """
        if options is not None and options.linear_solver != "cholmod":
            return None
        if not self._fill_order:
            from ..solvers.ordering import fill_order

            self._fill_order.append(fill_order(self.H))
        return self._fill_order[0]

    def assemble(self, X: np.ndarray) -> np.ndarray:
        """(n, m) full weights from the unknowns' values ``X (n - k, m)``."""
        W = np.empty((self.n, self.m))
        W[self.b] = self.bc
        W[self.free] = X
        return W

    @property
    def fixed_energy(self) -> np.ndarray:
        """(m,) the constant ``1/2 bc_j' Q_bb bc_j``: energy = reduced objective + this."""
        Qbb = self.Q[self.b][:, self.b]
        return 0.5 * np.einsum("ij,ij->j", self.bc, Qbb @ self.bc)

    def energy(self, W: np.ndarray) -> np.ndarray:
        """(m,) energies ``1/2 w_j' Q w_j`` of the columns of ``W (n, m)``."""
        return 0.5 * np.einsum("ij,ij->j", W, self.Q @ W)


def _check_components(T: np.ndarray, n: int, b: np.ndarray) -> None:
    """Raise RigError where a connected part of the mesh ``(n vertices, T)`` holds no vertex of ``b``."""
    ncomp, label = connected_parts(T, n)
    lonely = ~np.isin(label, label[b])
    if lonely.any():
        raise RigError(f"the mesh has {ncomp} connected parts and the part containing vertex "
                       f"{int(np.flatnonzero(lonely)[0])} holds no handle, so its weights are undefined")


def renamed_order(order, k, function: str, default=None):
    """The energy order of a call to ``function`` that may still use ``k``, the order's old name.

    ``k=`` is accepted, with a DeprecationWarning, for one release (in the
    public entry points only: :func:`~bbweights.pipeline.compute_weights` and
    :func:`~bbweights.methods.bounded_biharmonic_weights`); ``order`` is left
    as it is when ``k`` is None. ``default`` is ``order``'s default, so that
    an ``order`` other than it given together with ``k`` is refused.

    Raises
    ------
    InputError
        ``k`` and an ``order`` other than ``default`` both given.
    """
    if k is None:
        return order
    if order != default:
        raise InputError(f"{function}: order={order!r} and k={k!r} both give the energy order; k is its old "
                         "name: give order only")
    warnings.warn(f"{function}(k=...) is deprecated: the energy order is called order now (k goes in the next "
                  f"release); use order={k!r}", DeprecationWarning, stacklevel=3)
    return k
