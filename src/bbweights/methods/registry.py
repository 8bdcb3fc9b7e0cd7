"""The weight methods by name: what each one needs, accepts and promises.

Every method is registered once, in its own module, as a :class:`Method` whose
``run`` takes a :class:`MethodInput` (the prepared mesh, the rig, its boundary
conditions and the options) and returns a :class:`WeightsResult`. The
pipeline, the CLI's ``--method`` choices and ``bbw compare`` all read this
registry, so a new method appears everywhere by registering itself.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..errors import InputError, RigError
from ..progress import Progress
from ..rig import BoundaryConditions, Rig
from .problem import WeightProblem
from .result import WeightsResult

HANDLE_KINDS = ("points", "bones", "cages")


@dataclass
class MethodInput:
    """What the pipeline hands a method.

    Attributes
    ----------
    vertices : (n, d) float
        The domain's vertices (handles embedded).
    elements : (t, d+1) int
        Its triangles (d = 2) or tetrahedra (d = 3).
    rig : Rig
        The handles, in the domain's dimension.
    conditions : BoundaryConditions
        The handle constraints ``b (k,)``, ``bc (k, m)`` on the domain.
    order : int or None
        Energy order asked for (None: the method's default).
    partition_of_unity : bool
        Asked for ``sum_j w_j = 1`` as a constraint.
    solver : str
        QP backend for constrained methods ("pdas", "clarabel", "osqp").
    options : dict
        Method-specific options (e.g. ``{"power": 2}`` for Shepard).
    progress : callable(done, total, message) or None
        Reports progress of long solves (the contract: :mod:`bbweights.progress`).
    constraints : WeightConstraints or None
        User constraints; their fixed rows are already in ``conditions``.
    """

    vertices: np.ndarray
    elements: np.ndarray
    rig: Rig
    conditions: BoundaryConditions
    order: int | None = None
    partition_of_unity: bool = False
    solver: str = "pdas"
    options: dict = field(default_factory=dict)
    progress: Progress | None = None
    constraints: object = None
    _problems: dict = field(default_factory=dict, repr=False)

    def problem(self, order: int) -> WeightProblem:
        """The k-harmonic problem of energy order ``order`` on this domain with these conditions, assembled once."""
        if order not in self._problems:
            self._problems[order] = WeightProblem.build(self.vertices, self.elements, self.conditions.b,
                                                        self.conditions.bc, order=order)
        return self._problems[order]

    @property
    def assembled(self) -> WeightProblem | None:
        """The problem :meth:`problem` assembled, where a method asked for one (of a single order); else None."""
        return next(iter(self._problems.values())) if len(self._problems) == 1 else None


@dataclass(frozen=True)
class Method:
    """A registered weight method.

    Attributes
    ----------
    name : str
        The name used by the API and ``--method``.
    run : callable(MethodInput) -> WeightsResult
    summary : str
        One line for help texts.
    orders : tuple of int
        Energy orders it accepts (empty: it has no energy order to choose).
    default_order : int or None
        The order used when none is asked for.
    handles : tuple of str
        Handle kinds it supports, from ``("points", "bones", "cages")``.
    partition_of_unity : bool
        Whether it can take partition of unity as a constraint.
    bounded : bool
        Whether it promises weights in [0, 1].
    qp : bool
        Whether it solves a QP, so that ``solver`` applies.
    normalizes : bool
        Whether ``weights`` are ``raw`` divided by their row sums (so that
        ``raw`` is worth asking for).
    constraints : tuple of str
        The user-constraint families it takes (see
        :data:`bbweights.methods.constraints.FAMILIES`).
    options : tuple of str
        Names of the method-specific options it accepts.
    """

    name: str
    run: Callable[[MethodInput], WeightsResult]
    summary: str
    orders: tuple = ()
    default_order: int | None = None
    handles: tuple = HANDLE_KINDS
    partition_of_unity: bool = False
    bounded: bool = False
    qp: bool = False
    normalizes: bool = False
    constraints: tuple = ()
    options: tuple = ()

    def refusals(self, order: int | None = None, partition_of_unity: bool = False, solver: str = "pdas",
                 options: dict | None = None, constraints=None) -> dict:
        """What this method does not take among these settings, by argument, in argument order.

        The one list of these rules: :meth:`check` raises the first, and the
        command line names its own options for the arguments (``order`` is
        ``--order``).

        Returns
        -------
        dict of str -> str
            ``{argument: message}`` for each of ``"order"``, ``"partition_of_unity"``,
            ``"solver"``, ``"options"`` and ``"constraints"`` that the method
            refuses; empty when it takes them all.

        Examples
        --------
        >>> m = Method("m", run=None, summary="", orders=(2,))
        >>> m.refusals(order=3, solver="osqp")  # doctest: +NORMALIZE_WHITESPACE
        {'order': "method 'm' takes order in (2,), got 3",
         'solver': "method 'm' solves no QP, so solver='osqp' does not apply"}
        """
        out = {}
        # A bool is an int to Python, and 2.0 == 2: only integers are orders. repr shows '2' as a string.
        integer = isinstance(order, (int, np.integer)) and not isinstance(order, (bool, np.bool_))
        if order is not None and (not integer or order not in self.orders):
            found = f"{order!r}" if integer else f"{order!r} (a {type(order).__name__})"
            out["order"] = (f"method {self.name!r} takes order in {self.orders}, got {found}" if self.orders else
                            f"method {self.name!r} has no energy order to choose (got order={found})")
        if partition_of_unity and not self.partition_of_unity:
            out["partition_of_unity"] = f"method {self.name!r} does not take partition of unity as a constraint"
        if solver != "pdas" and not self.qp:
            out["solver"] = f"method {self.name!r} solves no QP, so solver={solver!r} does not apply"
        unknown = sorted(set(options or {}) - set(self.options))
        if unknown:
            accepted = ", ".join(self.options) if self.options else "none"
            out["options"] = (f"method {self.name!r} does not take option(s) {', '.join(unknown)} "
                              f"(it takes: {accepted})")
        if constraints is not None:
            refused = [f for f in constraints.families() if f not in self.constraints]
            if refused:
                takes = ", ".join(self.constraints) if self.constraints else "none"
                out["constraints"] = (f"method {self.name!r} does not take {' or '.join(refused)} constraints "
                                      f"(it takes: {takes})")
        return out

    def check(self, rig: Rig, order: int | None = None, partition_of_unity: bool = False, solver: str = "pdas",
              options: dict | None = None, constraints=None) -> None:
        """Refuse what this method cannot do with this rig and these settings, before any work.

        Raises
        ------
        InputError
            An order, partition of unity, solver, option or constraint family
            it does not take (the first of :meth:`refusals`, in the order of
            the arguments).
        RigError
            A kind of handle it does not support.
        """
        refused = self.refusals(order, partition_of_unity, solver, options, constraints)
        if refused:
            raise InputError(next(iter(refused.values())))
        used = rig_handle_kinds(rig)
        missing = [kind for kind in used if kind not in self.handles]
        if missing:
            raise RigError(f"method {self.name!r} supports {', '.join(self.handles)} handles only, "
                           f"but the rig has {', '.join(missing)}")


def rig_handle_kinds(rig: Rig) -> tuple:
    """The handle kinds a rig uses, from ``("points", "bones", "cages")``."""
    on_cage = np.zeros(len(rig.joints), bool)
    on_cage[rig.cage_edges.ravel()] = True
    on_cage[rig.cage_faces.ravel()] = True
    kinds = []
    if np.any(~on_cage[rig.point_handles]):
        kinds.append("points")
    if len(rig.bones):
        kinds.append("bones")
    if on_cage.any():
        kinds.append("cages")
    return tuple(kinds)


_REGISTRY: dict[str, Method] = {}


def register(method: Method) -> Method:
    """Add ``method`` to the registry (its name must be new); returns it."""
    if method.name in _REGISTRY:
        raise ValueError(f"a method named {method.name!r} is already registered")
    if method.default_order is not None and method.default_order not in method.orders:
        raise ValueError(f"{method.name}: default_order {method.default_order} not in orders {method.orders}")
    _REGISTRY[method.name] = method
    return method


def get_method(name: str) -> Method:
    """The registered method called ``name``.

    Raises
    ------
    InputError
        No method has that name (the message lists those that exist).
    """
    try:
        return _REGISTRY[name]
    except KeyError:
        raise InputError(f"method must be one of {method_names()}, got {name!r}") from None


def method_names() -> tuple:
    """Names of the registered methods, in registration order."""
    return tuple(_REGISTRY)


def run_method(name: str, inp: MethodInput) -> WeightsResult:
    """Check ``inp`` against method ``name`` and run it."""
    method = get_method(name)
    method.check(inp.rig, inp.order, inp.partition_of_unity, inp.solver, inp.options, inp.constraints)
    return method.run(inp)
