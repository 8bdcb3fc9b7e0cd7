"""From a shape and a rig to weights: the steps the command line runs, as one call.

mesh file or MeshData  ->  Domain (validated, meshed with the handles in it)
                        ->  boundary conditions (b, bc)
                        ->  a weight method  ->  RigWeights (rows of the input mesh)
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .domain import Domain, MeshingOptions, meshing_options, prepare_domain
from .methods import MethodInput, WeightsResult, get_method
from .methods.constraints import WeightConstraints
from .methods.problem import WeightProblem, renamed_order
from .progress import Progress
from .rig import BoundaryConditions, Rig, boundary_conditions


@dataclass(frozen=True)
class RigWeights:
    """Weights of a rig on a shape, with everything that produced them.

    Attributes
    ----------
    domain : Domain
        The mesh the weights were computed on (:meth:`Domain.on_input` carries
        values on it to the input mesh's vertices).
    rig : Rig
        The handles, in the domain's dimension: ``m`` weight columns.
    conditions : BoundaryConditions
        The handle constraints on the domain, in the columns of ``solved``.
    result : WeightsResult
        The method's output on the whole domain, one column per handle of
        ``solved``.
    timings : dict
        Seconds per stage ("domain", "conditions", "solve", "transfer").
    columns : (s,) int or None
        The rig's column of each of ``result``'s columns; the other columns
        belong to handles with nothing in the domain, whose weights are zero.
        None: all ``m`` columns were solved.
    solved : Rig or None
        The rig of the solved handles (``rig.subset(columns)``); None when it is ``rig``.
    problem : WeightProblem or None
        The k-harmonic problem the method solved (its energy matrix and the
        handles' constraints on the domain, in the columns of ``solved``),
        for methods that assemble one; a later solve on the same domain
        (:func:`~bbweights.methods.influences.limit_influences`) takes it
        instead of assembling and ordering it again. None for the others.
    """

    domain: Domain
    rig: Rig
    conditions: BoundaryConditions
    result: WeightsResult
    timings: dict = field(default_factory=dict)
    columns: np.ndarray | None = None
    solved: Rig | None = None
    problem: WeightProblem | None = None

    @property
    def solved_rig(self) -> Rig:
        """The rig of ``result``'s columns."""
        return self.rig if self.solved is None else self.solved

    def _all_columns(self, W: np.ndarray) -> np.ndarray:
        if self.columns is None:
            return W
        out = np.zeros((W.shape[0], self.rig.n_handles))
        out[:, self.columns] = W
        return out

    @property
    def weights(self) -> np.ndarray:
        """(n_input, m) weights of the input mesh's vertices, rows summing to one."""
        return self._all_columns(self.domain.on_input(self.result.weights))

    @property
    def raw(self) -> np.ndarray:
        """(n_input, m) per-handle solutions before normalization, on the input mesh's vertices."""
        return self._all_columns(self.domain.on_input(self.result.raw))

    @property
    def domain_weights(self) -> np.ndarray:
        """(N, m) weights on the domain's vertices."""
        return self._all_columns(self.result.weights)

    @property
    def domain_raw(self) -> np.ndarray:
        """(N, m) per-handle solutions on the domain's vertices."""
        return self._all_columns(self.result.raw)


def compute_weights(mesh, rig: Rig | str | Path | None = None, method: str = "bbw", *,
                    meshing: MeshingOptions | dict | None = None, order: int | None = None,
                    partition_of_unity: bool = False, solver: str = "pdas", options: dict | None = None,
                    constraints=None, progress: Progress | None = None, stage: Callable[[str], None] | None = None,
                    remesh: bool | None = None, max_area: float | None = None, switches: str | None = None,
                    samples_per_bone: int | None = None, domain: str | None = None, resolution=None,
                    k: int | None = None) -> RigWeights:
    """Compute weights of ``rig`` on ``mesh`` with one of the methods.

    Two kinds of options: how the mesh becomes the domain (``meshing``, a
    :class:`~bbweights.domain.MeshingOptions`) and how the method solves on
    it (``order``, ``partition_of_unity``, ``solver``, ``options``,
    ``constraints``). The meshing options but ``max_volume`` may also be
    given as keywords of the same names (``domain="volume"``), but not both
    ways in one call.

    Parameters
    ----------
    mesh : str, Path, MeshData or Domain
        A mesh file (any format :func:`bbweights.io.read_mesh` reads) or data.
        A 2-D triangle mesh or a tet mesh is used as is; a 3-D triangle
        surface becomes a volume with the handles embedded (TetGen's where it
        is clean, else one carved by winding numbers), or the surface itself
        (``domain``). A :class:`~bbweights.domain.Domain` (from
        :func:`prepare_domain`, or an earlier result's ``.domain``) is used as
        it is, so several methods can share one meshing; meshing options
        other than the defaults then do not apply (InputError).
    rig : Rig, str, Path or None
        The handles, or a ``.tgf`` file. None only with a Domain that carries
        its rig (a Domain with a rig takes no second one).
    method : str
        A registered method (:func:`bbweights.methods.method_names`), e.g.
        "bbw", "harmonic", "biharmonic".
    meshing : MeshingOptions, dict or None
        How a mesh becomes the domain (a dict: some fields of
        :class:`~bbweights.domain.MeshingOptions`, e.g. ``{"domain":
        "volume", "resolution": 0.02}``); None: the meshing keywords below,
        or the defaults.
    order : int or None
        Energy order for methods that take one ("bbw", "monotonic": 2
        biharmonic or 3 triharmonic); None: the method's default.
    partition_of_unity : bool
        For methods that take it ("bbw"): solve the coupled problem with
        ``sum_j w_j = 1`` as a constraint.
    solver : str
        QP backend for methods that solve a QP ("pdas", "clarabel", "osqp").
    options : dict or None
        Method-specific options (see the method's ``options``).
    constraints : WeightConstraints, str, Path or None
        User constraints (or a JSON file of them; see
        :mod:`bbweights.methods.constraints`), for the methods that take them;
        vertex indices are the mesh's own, so the domain must keep the mesh's
        vertices (not a carved volume or a surface with pieces left out).
    progress : callable(done, total, message) or None
        Reports the solve's progress (the contract: :mod:`bbweights.progress`).
    stage : callable(str) or None
        Called with a short description as each stage starts.
    remesh, max_area, switches, samples_per_bone, domain, resolution
        The same fields of :class:`~bbweights.domain.MeshingOptions` as
        keywords (None: not given), instead of ``meshing``: ``remesh``
        re-triangulates a 2-D mesh around the handles (triangles of at most
        ``max_area``); ``domain`` is what a 3-D triangle surface becomes and
        ``resolution`` the size of its volume; ``switches`` and
        ``samples_per_bone`` are TetGen's.
    k : int or None
        Deprecated: the old name of ``order`` (a DeprecationWarning; it goes
        in the next release).

    Returns
    -------
    RigWeights

    Raises
    ------
    InputError, MeshError, RigError, FormatError, ConvergenceError, InfeasibleError
        See the stages' functions (InfeasibleError names the constraint family
        that cannot hold); InputError also for a missing rig, a rig given
        twice (a Domain with a rig and ``rig``), meshing options with a
        Domain, meshing options given both in ``meshing`` and as keywords, a
        solver option in ``meshing`` or a meshing option in ``options``, and
        constraints on a domain that does not keep the mesh's vertices.
    ResourceError
        Before meshing or solving, where the stage's estimated memory exceeds
        what is available (:mod:`bbweights.resources`).
    """
    from .errors import InputError

    spec = get_method(method)
    if constraints is not None and not isinstance(constraints, WeightConstraints):
        constraints = WeightConstraints.from_file(constraints)
    say = stage or (lambda s: None)
    timings = {}
    t = time.perf_counter()
    order = renamed_order(order, k, "compute_weights")
    meshing = meshing_of(meshing, remesh=remesh, max_area=max_area, switches=switches,
                          samples_per_bone=samples_per_bone, domain=domain, resolution=resolution)
    _check_method_options(spec, options)
    rig, for_rig = given_rig(mesh, rig, meshing)
    # Refuse what the method cannot do before reading or meshing anything.
    spec.check(for_rig, order, partition_of_unity, solver, options, constraints)
    dom = domain_of(mesh, rig, meshing, stage)
    if constraints is not None and dom.transfer is not None:
        raise InputError(f"constraints: they name the mesh's vertices, but this domain ({dom.source}) does not keep "
                         "them; use a domain that does (a clean closed surface with domain='tetgen', or a "
                         "tetrahedral mesh)")
    timings["domain"] = time.perf_counter() - t
    t = time.perf_counter()
    if constraints is not None and dom.lost is not None and dom.lost.any():
        raise InputError("constraints: some handles have nothing in the domain (their columns are zero), "
                         "so constraints on the handles' columns cannot be placed")
    columns, solved, conditions = domain_conditions(dom)
    if constraints is not None:
        constraints.check(dom.n_input, dom.rig.n_handles)
        conditions = constraints.merge_fixed(conditions, len(dom.vertices))
    timings["conditions"] = time.perf_counter() - t
    t = time.perf_counter()
    solve_rig = dom.rig if solved is None else solved
    inp = MethodInput(dom.vertices, dom.elements, solve_rig, conditions, order=order,
                      partition_of_unity=partition_of_unity, solver=solver, options=dict(options or {}),
                      progress=progress, constraints=constraints)
    _check_solve_memory(method, dom, solve_rig.n_handles)
    say(f"solving {method} for {solve_rig.n_handles} handles on {len(dom.vertices):,} vertices")
    result: WeightsResult = spec.run(inp)
    timings["solve"] = time.perf_counter() - t
    return RigWeights(domain=dom, rig=dom.rig, conditions=conditions, result=result, timings=timings,
                      columns=columns, solved=solved, problem=inp.assembled)


#: The arguments of :func:`compute_weights` that are about solving, not meshing (``k``: ``order``'s old name).
SOLVER_ARGUMENTS = ("order", "k", "partition_of_unity", "solver", "options", "constraints")


def meshing_of(meshing, **given) -> MeshingOptions:
    """The meshing options of a call (:func:`~bbweights.domain.meshing_options`), refusing solver arguments in them.

    Shared by :func:`compute_weights` and :func:`bbweights.analysis.compare_methods`.

    Raises
    ------
    InputError
        A solver argument (:data:`SOLVER_ARGUMENTS`) among a dict's keys, naming it; as
        :func:`~bbweights.domain.meshing_options`.
    """
    from .errors import InputError

    if isinstance(meshing, dict):
        wrong = [name for name in meshing if name in SOLVER_ARGUMENTS]
        if wrong:
            what = "is a solver argument, not a meshing option" if len(wrong) == 1 else \
                "are solver arguments, not meshing options"
            raise InputError(f"meshing: {', '.join(map(repr, wrong))} {what} (meshing takes: "
                             f"{', '.join(MeshingOptions.names())})")
    return meshing_options(meshing, **given)


def _check_method_options(spec, options: dict | None) -> None:
    """Refuse (InputError, naming it) a meshing option or a solver argument among a method's ``options``."""
    from .errors import InputError

    for name in options or {}:
        if name in spec.options:
            continue
        if name in MeshingOptions.names():
            raise InputError(f"options: {name!r} is a meshing option, not an option of method {spec.name!r}: "
                             f"give it in meshing=MeshingOptions({name}=...)")
        if name in SOLVER_ARGUMENTS:
            raise InputError(f"options: {name!r} is an argument of compute_weights itself, not an option of "
                             f"method {spec.name!r}: give it as {name}=...")


def given_rig(mesh, rig, meshing: MeshingOptions) -> tuple[Rig | None, Rig]:
    """Refuse a missing rig, a rig given twice and meshing options with a Domain; read a rig file.

    Shared by :func:`compute_weights` and :func:`bbweights.analysis.compare_methods`, so that both
    refuse the same things in the same words.

    Returns
    -------
    rig : Rig or None
        ``rig``, read if it was a file; None when the Domain carries the rig.
    for_rig : Rig
        The rig the weights are for: ``rig``, or the Domain's.

    Raises
    ------
    InputError
        No rig at all, a Domain with a rig and ``rig`` too, a meshing option other than its
        default with a Domain.
    RigError, FormatError
        As :meth:`Rig.from_file`.
    """
    from .errors import InputError

    if isinstance(mesh, Domain):
        if mesh.rig is not None and rig is not None:
            raise InputError("rig: the Domain already carries its rig (the one it was meshed with); "
                             "pass rig=None")
        if rig is None and mesh.rig is None:
            raise InputError("rig: the Domain has no rig, so one must be given")
        given = meshing.changed()
        if given:
            raise InputError(f"{', '.join(given)}: meshing options do not apply to a Domain, which is used as it is")
    elif rig is None:
        raise InputError("rig: a rig (Rig or .tgf file) is needed unless mesh is a Domain that carries one")
    if rig is not None and not isinstance(rig, Rig):
        rig = Rig.from_file(rig)
    return rig, (rig if rig is not None else mesh.rig)


def domain_of(mesh, rig: Rig | None, meshing: MeshingOptions, stage: Callable[[str], None] | None) -> Domain:
    """The domain of ``mesh`` (checked by :func:`given_rig`): a Domain as it is (with ``rig`` if given), else meshed."""
    if isinstance(mesh, Domain):
        return mesh if rig is None else mesh.with_rig(rig)
    return load_domain(mesh, rig, meshing=meshing, stage=stage)


def _check_solve_memory(method: str, domain: Domain, handles: int) -> None:
    """Refuse (ResourceError) a solve whose matrices and weights alone would not fit in memory.

    A floor (:func:`bbweights.resources.assembly_memory`); the solvers check their factorizations
    themselves, from a symbolic analysis, before making them.
    """
    from .resources import assembly_memory, require_memory

    n, elements = len(domain.vertices), domain.elements
    require_memory(assembly_memory(n, len(elements), elements.shape[1], handles),
                   f"the {method} solve for {handles} handles on {n:,} vertices ({len(elements):,} elements)",
                   "use a coarser mesh (a larger --max-area in 2-D; a smaller --resolution or a TetGen volume "
                   "bound, --tetgen's 'a', in 3-D)")


def domain_conditions(domain: Domain) -> tuple[np.ndarray | None, Rig | None, BoundaryConditions]:
    """The handles a domain holds and their boundary conditions on it (the pipeline's second stage).

    Returns
    -------
    columns : (s,) int or None
        The rig's columns of the handles the domain holds; None when it holds them all.
    solved : Rig or None
        ``domain.rig.subset(columns)``; None when it holds them all.
    conditions : BoundaryConditions
        The domain's own (surface domains) or those of the vertices on the
        handles (:func:`~bbweights.rig.boundary_conditions`), in the columns
        of ``solved``.

    Raises
    ------
    RigError
        As :func:`~bbweights.rig.boundary_conditions`.
    """
    columns, solved = None, None
    if domain.lost is not None and domain.lost.any():
        columns = np.flatnonzero(~domain.lost)
        solved = domain.rig.subset(columns)
    if domain.conditions is not None:
        return columns, solved, domain.conditions
    rig = domain.rig if solved is None else solved
    return columns, solved, boundary_conditions(domain.vertices, rig, warn_partial=domain.source == "given")


def load_domain(mesh, rig: Rig, *, meshing: MeshingOptions | dict | None = None, remesh: bool | None = None,
                max_area: float | None = None, switches: str | None = None, samples_per_bone: int | None = None,
                domain: str | None = None, resolution=None, stage: Callable[[str], None] | None = None) -> Domain:
    """Read ``mesh`` if it is a file and make it the domain weights are computed on (the pipeline's first stage).

    Parameters
    ----------
    mesh : str, Path or MeshData
        As for :func:`compute_weights`.
    rig : Rig
        The handles to embed.
    meshing, remesh, max_area, switches, samples_per_bone, domain, resolution
        As for :func:`compute_weights`.
    stage : callable(str) or None
        Called with a short description as each step starts.

    Returns
    -------
    Domain

    Raises
    ------
    FormatError, MeshError, RigError, InputError
        See :func:`bbweights.io.read_mesh` and :func:`bbweights.domain.prepare_domain`.
    """
    from .io import MeshData, read_mesh

    say = stage or (lambda s: None)
    meshing = meshing_options(meshing, remesh=remesh, max_area=max_area, switches=switches,
                              samples_per_bone=samples_per_bone, domain=domain, resolution=resolution)
    if not isinstance(mesh, MeshData):
        say(f"reading {mesh}")
        mesh = read_mesh(mesh)
    if meshing.remesh:
        say("re-meshing with the handles embedded")
    return prepare_domain(mesh, rig, meshing=meshing, stage=stage)
