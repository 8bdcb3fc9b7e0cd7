"""User constraints on weights: fixed regions, per-vertex bounds, linear equalities and inequalities.

The weight methods are variational: on top of the handles' values, users may
add linear constraints. Vertex indices refer to the domain's vertices; the
input mesh's vertices come first there, so the indices of the mesh file work.

JSON file format (``WeightConstraints.from_file``), every section optional::

    {"fixed":        [{"vertices": [4, 5], "weights": [[0.5, 0.5, 0], [1, 0, 0]]}],
     "bounds":       [{"vertices": [7, 8], "handle": 0, "lower": 0.2, "upper": 0.6}],
     "equalities":   [{"handle": 1, "vertices": [3, 9], "coefficients": [1, -1], "rhs": 0}],
     "inequalities": [{"handle": 0, "vertices": [12], "coefficients": [1], "rhs": 0.3}]}

``fixed`` gives whole weight rows (one value per handle); ``bounds`` apply
to one handle's column (``"handle"``) or to all (omit it); an equality reads
``sum_i coefficients_i * w_handle[vertices_i] = rhs``, an inequality ``<= rhs``.

The constraints hold in the weights a method returns: where those are
normalized (rows summing to one), the user's bounds and rows are solved
together with the row sums (:func:`solve_coupled`) instead of per handle, and
every result is checked against them (:meth:`WeightConstraints.violated`).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from .._arrays import run_starts
from ..errors import FormatError, InfeasibleError, InputError, SolverError
from ..rig import BoundaryConditions

FAMILIES = ("fixed", "bounds", "equalities", "inequalities")

#: How far the weights a method returns may miss a user constraint (see
#: :meth:`WeightConstraints.violated`); a miss beyond it is an error, never a result.
CHECK_TOL = 1e-6

#: Largest coupled problem (unknowns: free vertices x handles) that :func:`solve_coupled`
#: hands the generic backend, by element dimension (2: triangles, 3: tetrahedra). The
#: interior-point factorization fills in much faster than the unknowns grow (time about
#: cubic in them), more so on tetrahedra; these sizes take Clarabel about a minute.
COUPLED_MAX_UNKNOWNS = {2: 35_000, 3: 20_000}


@dataclass(frozen=True)
class LinearRow:
    """``sum_i coefficients[i] * w_handle[vertices[i]]  (= or <=)  rhs``."""

    handle: int
    vertices: np.ndarray
    coefficients: np.ndarray
    rhs: float


@dataclass(frozen=True)
class Bound:
    """``lower <= w_j[vertices] <= upper`` for the handles ``handles`` (None: every handle)."""

    vertices: np.ndarray
    lower: float
    upper: float
    handles: np.ndarray | None = None


@dataclass(frozen=True)
class WeightConstraints:
    """Extra constraints on the weights ``W (n, m)`` of a rig.

    Attributes
    ----------
    fixed_vertices : (r,) int
        Vertices whose whole weight row is prescribed.
    fixed_weights : (r, m) float
        Their rows.
    bounds : list of Bound
    equalities : list of LinearRow
    inequalities : list of LinearRow
        ``<=`` rows.

    Examples
    --------
    >>> c = WeightConstraints.from_dict({"bounds": [{"vertices": [1], "handle": 0, "upper": 0.4}]})
    >>> c.families()
    ('bounds',)
    """

    fixed_vertices: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    fixed_weights: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    bounds: list = field(default_factory=list)
    equalities: list = field(default_factory=list)
    inequalities: list = field(default_factory=list)

    # ------------------------------------------------------------ reading
    @classmethod
    def from_dict(cls, d: dict, source: str = "constraints") -> "WeightConstraints":
        """Build from the JSON structure in the module docstring; ``source`` names it in errors.

        Indices are integers (not booleans, not floats) from 0 to 2**63 - 1; numbers are JSON
        numbers (not strings or booleans); an entry's unknown keys are refused like unknown sections.

        Raises
        ------
        InputError
            Anything that is not that structure, naming the entry and what was found.
        """
        if not isinstance(d, dict):
            raise InputError(f"{source}: expected a JSON object with sections {FAMILIES}, got {type(d).__name__}")
        unknown = [k for k in d if k not in FAMILIES]
        if unknown:
            raise InputError(f"{source}: unknown section(s) {', '.join(map(repr, unknown))}; the sections are "
                             f"{list(FAMILIES)}")

        def shown(x) -> str:
            text = repr(x.tolist() if isinstance(x, np.ndarray) else x)
            return text if len(text) <= 60 else text[:57] + "..."

        def array(x, what, dtype=None) -> np.ndarray:
            try:
                return np.asarray(x, dtype=dtype)
            except (TypeError, ValueError, OverflowError):  # ragged lists, strings, objects, huge integers
                raise InputError(f"{source}: {what} must be numbers, got {shown(x)}") from None

        def indices(x, what, single: bool = False, items: str = "vertex") -> np.ndarray:
            """Integers >= 0, from a non-empty list (or, with ``single``, one integer too)."""
            a = array(x, what)
            if single and a.ndim == 0:
                a = a.reshape(1)
            if (a.ndim != 1 or len(a) == 0 or a.dtype == bool or not np.issubdtype(a.dtype, np.integer)
                    or a.min() < 0 or a.max() > np.iinfo(np.int64).max):
                kind = "an index or a non-empty list of" if single else "a non-empty list of"
                raise InputError(f"{source}: {what} must be {kind} {items} indices (integers from 0 to 2**63 - 1), "
                                 f"got {shown(x)}")
            return a.astype(np.int64)

        def number(x, what, default=None):
            if x is None:
                return default
            if isinstance(x, (str, bytes, bool, np.bool_)):
                raise InputError(f"{source}: {what} must be a number, got {shown(x)}")
            try:
                v = float(x)
            except (TypeError, ValueError, OverflowError):
                raise InputError(f"{source}: {what} must be a number, got {shown(x)}") from None
            if np.isnan(v):
                raise InputError(f"{source}: {what} is NaN")
            return v

        def entries(name, keys):
            items = d.get(name, [])
            if not isinstance(items, list) or not all(isinstance(e, dict) for e in items):
                raise InputError(f"{source}: {name!r} must be a list of objects, got {shown(items)}")
            for i, e in enumerate(items):
                extra = [k for k in e if k not in keys]
                if extra:
                    raise InputError(f"{source}: {name}[{i}] has unknown key(s) {', '.join(map(repr, extra))}; "
                                     f"its keys are {', '.join(keys)}")
            return items

        fv, fw = [], []
        for i, e in enumerate(entries("fixed", ("vertices", "weights"))):
            v = indices(e.get("vertices"), f"fixed[{i}].vertices")
            w = array(e.get("weights"), f"fixed[{i}].weights", float)
            if w.ndim != 2 or w.shape[0] != len(v) or not np.all(np.isfinite(w)):
                raise InputError(f"{source}: fixed[{i}].weights must be finite rows, one per vertex ({len(v)}), "
                                 f"got {shown(e.get('weights'))}")
            fv.append(v)
            fw.append(w)
        if fw and len({w.shape[1] for w in fw}) > 1:
            raise InputError(f"{source}: fixed weight rows have different lengths")
        bounds = []
        for i, e in enumerate(entries("bounds", ("vertices", "handle", "lower", "upper"))):
            v = indices(e.get("vertices"), f"bounds[{i}].vertices")
            lo = number(e.get("lower"), f"bounds[{i}].lower", 0.0)
            hi = number(e.get("upper"), f"bounds[{i}].upper", 1.0)
            h = e.get("handle")
            handles = None if h is None else indices(h, f"bounds[{i}].handle", single=True, items="handle")
            bounds.append(Bound(v, lo, hi, handles))
        rows = {}
        for name in ("equalities", "inequalities"):
            rows[name] = []
            for i, e in enumerate(entries(name, ("handle", "vertices", "coefficients", "rhs"))):
                v = indices(e.get("vertices"), f"{name}[{i}].vertices")
                c = array(e.get("coefficients"), f"{name}[{i}].coefficients", float)
                if c.shape != v.shape or not np.all(np.isfinite(c)):
                    raise InputError(f"{source}: {name}[{i}].coefficients must be {len(v)} finite numbers, "
                                     f"got {shown(e.get('coefficients'))}")
                h = e.get("handle")
                if (isinstance(h, (bool, np.bool_)) or not isinstance(h, (int, np.integer))
                        or not 0 <= h <= np.iinfo(np.int64).max):
                    raise InputError(f"{source}: {name}[{i}].handle must be a handle index (integer >= 0), "
                                     f"got {shown(h)}")
                rows[name].append(LinearRow(int(h), v, c, number(e.get("rhs"), f"{name}[{i}].rhs", 0.0)))
        return cls(fixed_vertices=np.concatenate(fv) if fv else np.zeros(0, np.int64),
                   fixed_weights=np.concatenate(fw) if fw else np.zeros((0, 0)),
                   bounds=bounds, equalities=rows["equalities"], inequalities=rows["inequalities"])

    @classmethod
    def from_file(cls, path: str | Path) -> "WeightConstraints":
        """Read a JSON constraints file (format in the module docstring).

        Raises
        ------
        FormatError
            Unreadable file or invalid JSON (with the line).
        InputError
            Valid JSON that does not describe constraints.
        """
        if not isinstance(path, (str, Path)) and not hasattr(path, "__fspath__"):
            raise InputError(f"path: expected a file name, got {type(path).__name__}")
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as exc:
            raise FormatError(f"cannot read the file: {exc.strerror or exc}", path=str(path)) from None
        except UnicodeDecodeError as exc:
            raise FormatError(f"not UTF-8 text (byte {exc.start})", path=str(path)) from None
        try:
            d = json.loads(text)
        except json.JSONDecodeError as exc:
            raise FormatError(f"invalid JSON: {exc.msg}", path=str(path), line=exc.lineno) from None
        except (ValueError, RecursionError) as exc:  # numbers too long, nesting too deep
            raise FormatError(f"invalid JSON: {exc}", path=str(path)) from None
        return cls.from_dict(d, source=str(path))

    # ------------------------------------------------------------ queries
    def families(self) -> tuple:
        """The constraint families present, in the order of :data:`FAMILIES`."""
        present = {"fixed": len(self.fixed_vertices) > 0, "bounds": bool(self.bounds),
                   "equalities": bool(self.equalities), "inequalities": bool(self.inequalities)}
        return tuple(f for f in FAMILIES if present[f])

    @property
    def has_rows(self) -> bool:
        """Whether there are general linear rows (equalities or inequalities)."""
        return bool(self.equalities or self.inequalities)

    def check(self, n: int, m: int) -> None:
        """Refuse indices outside ``n`` vertices / ``m`` handles.

        Raises
        ------
        InputError
        """
        def vertices(v, what):
            if v.max(initial=-1) >= n:
                raise InputError(f"constraints: {what} refers to vertex {int(v.max())}, but the mesh has "
                                 f"vertices 0..{n - 1}")

        if len(self.fixed_vertices):
            vertices(self.fixed_vertices, "fixed")
            if self.fixed_weights.shape[1] != m:
                raise InputError(f"constraints: fixed weight rows need one value per handle ({m}), "
                                 f"got {self.fixed_weights.shape[1]}")
        for i, bd in enumerate(self.bounds):
            vertices(bd.vertices, f"bounds[{i}]")
            if bd.handles is not None and (bd.handles.min() < 0 or bd.handles.max() >= m):
                raise InputError(f"constraints: bounds[{i}] names handle {int(bd.handles.max())}, "
                                 f"but the rig has handles 0..{m - 1}")
        for name in ("equalities", "inequalities"):
            for i, r in enumerate(getattr(self, name)):
                vertices(r.vertices, f"{name}[{i}]")
                if r.handle >= m:
                    raise InputError(f"constraints: {name}[{i}] names handle {r.handle}, but the rig has "
                                     f"handles 0..{m - 1}")

    # ------------------------------------------------------------ applying
    def merge_fixed(self, conditions: BoundaryConditions, n: int) -> BoundaryConditions:
        """The handles' conditions plus the fixed rows.

        Raises
        ------
        InfeasibleError
            A fixed row contradicts a handle's value at the same vertex, or the
            same vertex is fixed twice to different rows (family "fixed").
        """
        if not len(self.fixed_vertices):
            return conditions
        m = conditions.bc.shape[1]
        self.check(n, m)
        v, w = self.fixed_vertices, self.fixed_weights
        order = np.argsort(v, kind="stable")
        v, w = v[order], w[order]
        dup = np.flatnonzero(v[1:] == v[:-1])
        bad = dup[np.any(np.abs(w[dup + 1] - w[dup]) > 1e-12, axis=1)]
        if len(bad):
            raise InfeasibleError(f"fixed: vertex {int(v[bad[0]])} is fixed twice to different weights")
        keep = run_starts(v)
        v, w = v[keep], w[keep]
        on_handle, where = np.isin(v, conditions.b), np.searchsorted(conditions.b, v)
        clash = on_handle & np.any(np.abs(conditions.bc[np.minimum(where, len(conditions.b) - 1)] - w) > 1e-12,
                                   axis=1)
        if clash.any():
            i = int(v[np.flatnonzero(clash)[0]])
            raise InfeasibleError(f"fixed: vertex {i} lies on a handle, and its fixed weights differ from the "
                                  "handle's values there")
        b = np.concatenate([conditions.b, v[~on_handle]])
        bc = np.concatenate([conditions.bc, w[~on_handle]])
        s = np.argsort(b, kind="stable")
        return BoundaryConditions(b=b[s], bc=bc[s], handle_vertices=conditions.handle_vertices)

    def column_bounds(self, n: int, free: np.ndarray, fixed: np.ndarray, fixed_values: np.ndarray,
                      m: int, lo: float = 0.0, hi: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """``(LO, HI)`` of shape (len(free), m): ``[lo, hi]`` narrowed by the bounds.

        Raises
        ------
        InfeasibleError
            A bound's lower value exceeds its upper one there, or excludes a
            value fixed by a handle or a fixed row (family "bounds").
        """
        self.check(n, m)
        LO = np.full((n, m), lo)
        HI = np.full((n, m), hi)
        for bd in self.bounds:
            cols = np.arange(m) if bd.handles is None else bd.handles
            idx = np.ix_(bd.vertices, cols)
            LO[idx] = np.maximum(LO[idx], bd.lower)
            HI[idx] = np.minimum(HI[idx], bd.upper)
        if np.any(LO > HI):
            i, j = np.argwhere(LO > HI)[0]
            raise InfeasibleError(f"bounds: at vertex {i}, handle {j} the lower bound {LO[i, j]:g} exceeds the "
                                  f"upper bound {HI[i, j]:g}")
        out = (fixed_values < LO[fixed] - 1e-12) | (fixed_values > HI[fixed] + 1e-12)
        if out.any():
            r, j = np.argwhere(out)[0]
            raise InfeasibleError(f"bounds: vertex {int(fixed[r])} is fixed (by a handle or a fixed row) to "
                                  f"{fixed_values[r, j]:g} for handle {j}, outside its bounds "
                                  f"[{LO[fixed[r], j]:g}, {HI[fixed[r], j]:g}]")
        return LO[free], HI[free]

    def column_rows(self, n: int, free: np.ndarray, fixed: np.ndarray, fixed_values: np.ndarray, j: int):
        """Column ``j``'s rows on the unknowns ``free``: ``(A_eq, b_eq, A_in, b_in)``.

        The fixed vertices' terms move to the right-hand side.
        """
        pos = np.full(n, -1, np.int64)
        pos[free] = np.arange(len(free))
        value = np.zeros(n)
        value[fixed] = fixed_values[:, j]
        out = []
        for rows in (self.equalities, self.inequalities):
            mine = [r for r in rows if r.handle == j]
            A = sp.lil_matrix((len(mine), len(free)))
            rhs = np.zeros(len(mine))
            for k, r in enumerate(mine):
                p = pos[r.vertices]
                on = p >= 0
                A[k, p[on]] = r.coefficients[on]
                rhs[k] = r.rhs - float(r.coefficients[~on] @ value[r.vertices[~on]])
            out += [sp.csr_matrix(A), rhs]
        return tuple(out)

    def violated(self, W: np.ndarray, tol: float = None) -> str | None:
        """The first of these constraints that the weights ``W (n, m)`` break, described; None if they all hold.

        A fixed entry or a bound may be missed by at most ``tol``; a linear row
        ``c' w = rhs`` (or ``<= rhs``) by at most ``tol * max(1, sum |c|)``.

        Parameters
        ----------
        W : (n, m) float
            Weights on the domain's vertices (the mesh's vertices first).
        tol : float or None
            None: :data:`CHECK_TOL`.

        Returns
        -------
        str or None
            Starts with the family and the entry, e.g.
            ``"bounds[0]: w_0[7] = 0.674 is above its upper bound 0.6"``.

        Raises
        ------
        InputError
            Indices outside ``W`` (see :meth:`check`).
        """
        tol = CHECK_TOL if tol is None else tol
        W = np.asarray(W, dtype=float)
        n, m = W.shape
        self.check(n, m)
        if len(self.fixed_vertices):
            d = np.abs(W[self.fixed_vertices] - self.fixed_weights)
            if d.max() > tol:
                r, j = np.unravel_index(int(np.argmax(d)), d.shape)
                v = int(self.fixed_vertices[r])
                return (f"fixed: w_{j}[{v}] = {W[v, j]:.6g}, but vertex {v} is fixed to "
                        f"{self.fixed_weights[r, j]:.6g} for handle {j}")
        for i, bd in enumerate(self.bounds):
            cols = np.arange(m) if bd.handles is None else bd.handles
            X = W[np.ix_(bd.vertices, cols)]
            for over, side, limit in ((bd.lower - X, "below its lower", bd.lower), (X - bd.upper, "above its upper",
                                                                                   bd.upper)):
                if over.max() > tol:
                    r, c = np.unravel_index(int(np.argmax(over)), over.shape)
                    v, j = int(bd.vertices[r]), int(cols[c])
                    return f"bounds[{i}]: w_{j}[{v}] = {W[v, j]:.6g} is {side} bound {limit:g}"
        for name, sign in (("equalities", "="), ("inequalities", "<=")):
            for i, r in enumerate(getattr(self, name)):
                value = float(r.coefficients @ W[r.vertices, r.handle])
                miss = abs(value - r.rhs) if sign == "=" else value - r.rhs
                if miss > tol * max(1.0, float(np.abs(r.coefficients).sum())):
                    return (f"{name}[{i}]: sum_i c_i w_{r.handle}[v_i] = {value:.6g}, but it must be {sign} "
                            f"{r.rhs:g}")
        return None


def first_infeasible_family(c, families: tuple) -> str:
    """Which constraint family makes column constraints ``c`` (LinearConstraints) infeasible.

    Solves feasibility problems (zero objective) with the generic backend,
    adding the families in turn to the bounds: + equalities, + inequalities,
    + monotonicity (the order constraints). Returns the first family whose
    addition is infeasible ("constraints" if none alone is).
    """
    from ..solvers.constrained_qp import LinearConstraints
    from ..solvers.reference import solve_qp
    from ..solvers.result import QPStatus

    eq = dict(A_eq=c.A_eq, b_eq=c.b_eq)
    steps = [("equalities", LinearConstraints(c.lo, c.hi, **eq)),
             ("inequalities", LinearConstraints(c.lo, c.hi, A_in=c.A_in, b_in=c.b_in, **eq)),
             ("monotonicity", c)]
    for name, sub in steps:
        if (name in ("equalities", "inequalities") and name not in families) or \
                (name == "monotonicity" and not len(c.order)):
            continue
        A_eq, b_eq, A_in, b_in = sub.reference_rows()
        res = solve_qp(sp.csr_matrix((c.n, c.n)), np.zeros(c.n), lo=c.lo, hi=c.hi, A_eq=A_eq, b_eq=b_eq,
                       A_ineq=A_in, b_ineq=b_in)
        if res.status is QPStatus.INFEASIBLE:
            return name
    return "constraints"

def column_constraints(P, user: "WeightConstraints | None", lo=None, hi=None, order=None) -> list:
    """One :class:`~bbweights.solvers.constrained_qp.LinearConstraints` per column of problem ``P``.

    Parameters
    ----------
    P : WeightProblem
    user : WeightConstraints or None
        Bounds and rows to add (fixed rows are already in ``P``).
    lo, hi : (len(P.free), m) float or None
        The method's own bounds (None: 0 and 1).
    order : list of m (p_j, 2) int arrays or None
        The method's order constraints on the unknowns, per column.
    """
    from ..solvers.constrained_qp import LinearConstraints

    m = P.m
    LO = np.zeros((len(P.free), m)) if lo is None else lo
    HI = np.ones((len(P.free), m)) if hi is None else hi
    rows = [(None, None, None, None)] * m
    if user is not None:
        ulo, uhi = user.column_bounds(P.n, P.free, P.b, P.bc, m)
        LO, HI = np.maximum(LO, ulo), np.minimum(HI, uhi)
        if np.any(LO > HI):
            i, j = np.argwhere(LO > HI)[0]
            raise InfeasibleError(f"bounds: at vertex {int(P.free[i])} the bounds for handle {j} leave no "
                                  f"admissible weight together with the method's own ({LO[i, j]:g} > {HI[i, j]:g})")
        rows = [user.column_rows(P.n, P.free, P.b, P.bc, j) for j in range(m)]
    return [LinearConstraints(lo=LO[:, j], hi=HI[:, j], order=None if order is None else order[j],
                              A_eq=rows[j][0], b_eq=rows[j][1], A_in=rows[j][2], b_in=rows[j][3])
            for j in range(m)]


def box_options(options) -> "BoxQPOptions | None":
    """The box solver's options for a solve whose constrained solver has ``options`` (None: the defaults).

    The same processes and linear solver (the box solve starts the constrained one: :func:`solve_columns`).
    """
    from ..solvers.box_qp import BoxQPOptions

    return None if options is None else BoxQPOptions(workers=options.workers, linear_solver=options.linear_solver)


def solve_columns(P, cons: list, user: "WeightConstraints | None", options=None, x0=None, progress=None,
                  box_start: bool = False):
    """Solve every column with our constrained active-set solver; name the culprit if infeasible.

    ``x0 (len(P.free), m)`` warm-starts the active sets (e.g. the solution
    without the rows). With ``box_start``, each column is first solved with
    its bounds alone (:class:`~bbweights.solvers.box_qp.BoxQP`, from ``x0``
    where given, with the same linear solver), and that solution starts its
    constrained solve in the same process (the ``box`` of
    :meth:`~bbweights.solvers.constrained_qp.ConstrainedQP.solve`): its
    active bounds are most of the final ones, the box solver's steps are
    cheaper, and a column whose box solution keeps its other constraints
    already is certified by the constrained solver before any step
    (docs/solver-design.md, monotonic weights).

    Raises
    ------
    InfeasibleError
        The message starts with the constraint family ("bounds", "equalities",
        "inequalities", "monotonicity") whose addition makes a column infeasible.
    """
    from ..solvers.constrained_qp import ConstrainedQP, ConstrainedQPOptions
    from ..solvers.result import QPStatus

    if options is None and P.order >= 3:
        options = ConstrainedQPOptions(tol=1e-13)  # see ConstrainedQPOptions.tol
    # H ordered once for both solvers (and kept by P for any later solve).
    order = P.fill_order(options)
    box = None
    if box_start:
        from ..solvers.box_qp import BoxQP

        box = BoxQP(P.H, box_options(options), laplacian=P.laplacian, order=order)
    res = ConstrainedQP(P.H, options, order=order).solve(P.F, cons, x0=x0, progress=progress, offset=P.fixed_energy,
                                                         box=box)
    if res.status is QPStatus.INFEASIBLE:
        families = user.families() if user is not None else ()
        bad = [j for j, c in enumerate(cons) if c.violation(res.x[:, j]) > 1e-6]
        j = bad[0] if bad else 0
        c = cons[j]
        family = first_infeasible_family(c, families)
        raise InfeasibleError(f"{family}: the constraints on handle {j} cannot all hold together"
                              + ("" if family == "constraints" else f" (adding the {family} made them infeasible)"),
                              result=res)
    return res


def check_options(options, expected: type, path: str):
    """``options`` where they are of the ``expected`` class (or None) for the solve ``path`` names.

    Raises
    ------
    InputError
        Options of another class, which that solve would not use: named, with
        the class that applies (e.g. "options: BoxQPOptions do not apply to
        the coupled partition-of-unity solve; use SimplexQPOptions").
    """
    if options is None or isinstance(options, expected):
        return options
    raise InputError(f"options: {type(options).__name__} do not apply to {path}; use {expected.__name__}")


def normalize_option(options: dict) -> bool:
    """The ``"normalize"`` option of bbw and monotonic (default True); False asks for per-handle solutions.

    Through it ``compute_weights(..., options={"normalize": False})`` (and
    ``bbw weights --raw`` with constraints) solves the user's constraints per
    handle instead of in the coupled problem of :func:`solve_coupled`.

    Raises
    ------
    InputError
        A value that is not a bool.
    """
    return bool_option(options, "normalize", True)


def bool_option(options: dict, name: str, default: bool) -> bool:
    """The method option ``name`` of ``options``, a bool (``default`` where it is not given).

    Raises
    ------
    InputError
        A value that is not a bool.
    """
    return checked_bool(options.get(name, default), name)


def checked_bool(value, name: str) -> bool:
    """``value`` as a bool, where it is one (numpy's included), for the option or argument ``name``.

    Raises
    ------
    InputError
        A value that is not a bool.
    """
    if not isinstance(value, (bool, np.bool_)):
        raise InputError(f"option {name} must be True or False, got {value!r}")
    return bool(value)


def check_fixed_rows_sum_to_one(user: "WeightConstraints | None", tol: float = None) -> None:
    """Refuse fixed rows that do not sum to one, for weights whose rows are to sum to one.

    Raises
    ------
    InfeasibleError
        Family "fixed": a fixed row's sum differs from one by more than ``tol``
        (None: :data:`CHECK_TOL`), so normalized weights cannot keep it.
    """
    tol = CHECK_TOL if tol is None else tol
    if user is None or not len(user.fixed_vertices):
        return
    sums = user.fixed_weights.sum(axis=1)
    bad = np.flatnonzero(np.abs(sums - 1.0) > tol)
    if len(bad):
        r = int(bad[0])
        raise InfeasibleError(f"fixed: vertex {int(user.fixed_vertices[r])}'s fixed weights sum to {sums[r]:.6g}, "
                              "but normalized weights have rows summing to one; give rows summing to one, or use "
                              "the per-handle weights (--raw, normalize=False)")


def verify_weights(W: np.ndarray, user: "WeightConstraints | None", result=None, sums_to_one: bool = False,
                   tol: float = None) -> None:
    """Check that the weights ``W (n, m)`` about to be returned keep the user's constraints.

    Parameters
    ----------
    W : (n, m) float
        The weights on the domain's vertices.
    user : WeightConstraints or None
        None: nothing to check.
    result : QPResult or None
        Carried by the error.
    sums_to_one : bool
        Also check that every row sums to one.
    tol : float or None
        None: :data:`CHECK_TOL` (see :meth:`WeightConstraints.violated`).

    Raises
    ------
    SolverError
        A constraint (or a row sum) is missed by more than the tolerance: the
        solve failed without saying so, and no weights may be returned.
    """
    if user is None:
        return
    tol = CHECK_TOL if tol is None else tol
    broken = user.violated(W, tol)
    if broken is None and sums_to_one:
        err = np.abs(W.sum(axis=1) - 1.0)
        if err.max() > tol:
            v = int(np.argmax(err))
            broken = f"the row of vertex {v} sums to {W[v].sum():.6g}, not one"
    if broken is not None:
        raise SolverError(f"the computed weights break the constraints ({broken}; tolerance {tol:g}); "
                          "no weights are returned", result=result)


def coupled_size_limit(P, dim: int) -> None:
    """Refuse a coupled problem too large for the generic backend (see :data:`COUPLED_MAX_UNKNOWNS`).

    Raises
    ------
    InputError
        Naming the size, the limit and the remedies.
    """
    n_free, m = len(P.free), P.m
    limit = COUPLED_MAX_UNKNOWNS[3 if dim >= 3 else 2]
    if n_free * m > limit:
        kind = "tetrahedral" if dim >= 3 else "triangle"
        raise InputError(
            f"constraints: normalized weights must keep them, which makes one coupled problem of all handles "
            f"together: {n_free * m:,} unknowns ({n_free:,} free vertices x {m} handles), more than the "
            f"{limit:,} the generic solver takes on {kind} meshes (beyond that it runs for minutes to hours); "
            "use the per-handle weights, in which the constraints hold (--raw, normalize=False), or a coarser mesh")


def _coupled_qp(cons: list, parts=("equalities", "inequalities", "monotonicity")):
    """The columns' constraints ``cons`` stacked (column after column) with the rows ``sum_j x_j = 1``.

    Returns ``(lo, hi, A_eq, b_eq, A_in, b_in)`` for :func:`~bbweights.solvers.reference.solve_qp`, with
    only the families in ``parts`` besides the bounds and the row sums.
    """
    from ..solvers.constrained_qp import LinearConstraints

    nf = cons[0].n
    pick = []
    for c in cons:
        sub = LinearConstraints(c.lo, c.hi, order=c.order if "monotonicity" in parts else None,
                                A_eq=c.A_eq if "equalities" in parts else None,
                                b_eq=c.b_eq if "equalities" in parts else None,
                                A_in=c.A_in if "inequalities" in parts else None,
                                b_in=c.b_in if "inequalities" in parts else None)
        pick.append(sub.reference_rows())
    A_eq = sp.vstack([sp.hstack([sp.identity(nf)] * len(cons)), sp.block_diag([r[0] for r in pick])], format="csr")
    b_eq = np.concatenate([np.ones(nf)] + [r[1] for r in pick])
    A_in = sp.block_diag([r[2] for r in pick], format="csr")
    b_in = np.concatenate([r[3] for r in pick])
    return (np.concatenate([c.lo for c in cons]), np.concatenate([c.hi for c in cons]), A_eq, b_eq,
            A_in if A_in.shape[0] else None, b_in if A_in.shape[0] else None)


def _coupled_infeasible_family(cons: list, families: tuple, backend: str) -> str:
    """Which family makes the coupled problem infeasible: + equalities, + inequalities, + monotonicity.

    Feasibility problems (zero objective) over the bounds and the row sums,
    the families added in turn; "constraints" if none alone is.
    """
    from ..solvers.reference import solve_qp
    from ..solvers.result import QPStatus

    parts = []
    for name in ("equalities", "inequalities", "monotonicity"):
        present = (name in families) if name != "monotonicity" else any(len(c.order) for c in cons)
        if not present:
            continue
        parts.append(name)
        lo, hi, A_eq, b_eq, A_in, b_in = _coupled_qp(cons, tuple(parts))
        N = len(lo)
        res = solve_qp(sp.csr_matrix((N, N)), np.zeros(N), lo=lo, hi=hi, A_eq=A_eq, b_eq=b_eq, A_ineq=A_in,
                       b_ineq=b_in, backend=backend)
        if res.status is QPStatus.INFEASIBLE:
            return name
    return "constraints"


def solve_coupled(P, cons: list, user: "WeightConstraints | None", dim: int = 2, backend: str = "clarabel",
                  progress=None, options=None):
    """Solve all the columns of problem ``P`` together, with rows summing to one: normalized weights under ``cons``.

    Solves, over the unknowns ``X (len(P.free), m)``::

        minimize    sum_j 1/2 x_j' H x_j + f_j' x_j
        subject to  cons[j] on every column x_j,   sum_j x_j = 1 on every row,

    as one block-diagonal QP with the generic backend. So the user's bounds
    and rows, which ``cons`` holds, apply to the weights as returned, with no
    normalization after the solve. The backend's answer is clipped to the
    bounds and its rows divided by their sums (changes at its tolerance).

    Parameters
    ----------
    P : WeightProblem
    cons : list of m LinearConstraints
        From :func:`column_constraints` (the method's own bounds and order
        constraints included).
    user : WeightConstraints or None
        For the families named when the problem is infeasible.
    dim : int
        2 for triangles, 3 for tetrahedra: picks the size limit.
    backend : {"clarabel", "osqp"}
    progress : callable(done, total, message) or None
        Called before and after the solve.
    options : ReferenceOptions or None
        The backend's tolerance and iteration cap (None: 1e-9 and 500).

    Returns
    -------
    QPResult
        ``x`` of shape (len(P.free), m); per column the objective
        ``1/2 x_j' H x_j + f_j' x_j``, the KKT residual and the share of the
        certified gap (:func:`~bbweights.solvers.reference.solve_qp`, the gap
        grown by what the clipping and the division by the row sums changed).

    Raises
    ------
    InputError
        More unknowns than :data:`COUPLED_MAX_UNKNOWNS` allows (see
        :func:`coupled_size_limit`).
    InfeasibleError
        The constraints leave no weights with rows summing to one; the message
        starts with the family that makes them infeasible ("bounds",
        "equalities", "inequalities", "monotonicity", or "constraints").
    """
    from ..solvers.reference import ReferenceOptions, solve_qp
    from ..solvers.result import QPStatus, moved_point, quadratic_objective

    coupled_size_limit(P, dim)
    nf, m = len(P.free), P.m
    LO = np.stack([c.lo for c in cons], 1)
    HI = np.stack([c.hi for c in cons], 1)
    low, high = LO.sum(axis=1), HI.sum(axis=1)
    bad = np.flatnonzero((low > 1 + 1e-12) | (high < 1 - 1e-12))
    if len(bad):
        i = int(bad[0])
        raise InfeasibleError(f"bounds: at vertex {int(P.free[i])} no weights within the bounds sum to one (the "
                              f"lower bounds add up to {low[i]:g}, the upper ones to {high[i]:g})")
    lo, hi, A_eq, b_eq, A_in, b_in = _coupled_qp(cons)
    if progress is not None:
        progress(0, 1, f"all handles coupled by rows summing to one: {nf * m:,} unknowns ({backend})")
    big = sp.block_diag([P.H] * m, format="csc")
    kw = (options or ReferenceOptions()).solve_kw(tol=1e-9, max_iter=500)
    r = solve_qp(big, P.F.T.ravel(), lo=lo, hi=hi, A_eq=A_eq, b_eq=b_eq, A_ineq=A_in, b_ineq=b_in, backend=backend,
                 offset=P.fixed_energy, columns=m, **kw)
    if r.status is QPStatus.INFEASIBLE:
        families = user.families() if user is not None else ()
        family = _coupled_infeasible_family(cons, families, backend)
        raise InfeasibleError(f"{family}: the constraints cannot all hold in weights whose rows sum to one"
                              + ("" if family == "constraints" else f" (adding the {family} made them infeasible)"),
                              result=r)
    X = np.clip(r.x, LO, HI)
    sums = X.sum(axis=1, keepdims=True)
    if np.all(sums > 0):
        X = X / sums
    if progress is not None:
        progress(1, 1, f"coupled problem: {r.message}, {r.total_iterations} iterations")
    return moved_point(r, X, quadratic_objective(P.H, P.F, X), P.fixed_energy,
                       message=f"{r.message} (all handles coupled, {nf * m:,} unknowns)")
