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
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from ..errors import FormatError, InfeasibleError, InputError
from ..rig import BoundaryConditions

FAMILIES = ("fixed", "bounds", "equalities", "inequalities")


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
        """Build from the JSON structure in the module docstring; ``source`` names it in errors."""
        if not isinstance(d, dict):
            raise InputError(f"{source}: expected a JSON object with sections {FAMILIES}")
        unknown = sorted(set(d) - set(FAMILIES))
        if unknown:
            raise InputError(f"{source}: unknown section(s) {unknown}; the sections are {list(FAMILIES)}")

        def ints(x, what):
            a = np.asarray(x)
            if a.ndim != 1 or len(a) == 0 or not np.issubdtype(a.dtype, np.integer) or a.min() < 0:
                raise InputError(f"{source}: {what} must be a non-empty list of vertex indices (integers >= 0)")
            return a.astype(np.int64)

        def number(x, what, default=None):
            if x is None:
                return default
            try:
                v = float(x)
            except (TypeError, ValueError):
                raise InputError(f"{source}: {what} must be a number, got {x!r}") from None
            if np.isnan(v):
                raise InputError(f"{source}: {what} is NaN")
            return v

        def entries(name):
            items = d.get(name, [])
            if not isinstance(items, list) or not all(isinstance(e, dict) for e in items):
                raise InputError(f"{source}: {name!r} must be a list of objects")
            return items

        fv, fw = [], []
        for i, e in enumerate(entries("fixed")):
            v = ints(e.get("vertices"), f"fixed[{i}].vertices")
            w = np.asarray(e.get("weights"), dtype=float)
            if w.ndim != 2 or w.shape[0] != len(v) or not np.all(np.isfinite(w)):
                raise InputError(f"{source}: fixed[{i}].weights must be finite rows, one per vertex ({len(v)})")
            fv.append(v)
            fw.append(w)
        if fw and len({w.shape[1] for w in fw}) > 1:
            raise InputError(f"{source}: fixed weight rows have different lengths")
        bounds = []
        for i, e in enumerate(entries("bounds")):
            v = ints(e.get("vertices"), f"bounds[{i}].vertices")
            lo = number(e.get("lower"), f"bounds[{i}].lower", 0.0)
            hi = number(e.get("upper"), f"bounds[{i}].upper", 1.0)
            h = e.get("handle")
            handles = None if h is None else np.atleast_1d(np.asarray(h, dtype=np.int64))
            bounds.append(Bound(v, lo, hi, handles))
        rows = {}
        for name in ("equalities", "inequalities"):
            rows[name] = []
            for i, e in enumerate(entries(name)):
                v = ints(e.get("vertices"), f"{name}[{i}].vertices")
                c = np.asarray(e.get("coefficients"), dtype=float)
                if c.shape != v.shape or not np.all(np.isfinite(c)):
                    raise InputError(f"{source}: {name}[{i}].coefficients must be {len(v)} finite numbers")
                h = e.get("handle")
                if not isinstance(h, int) or h < 0:
                    raise InputError(f"{source}: {name}[{i}].handle must be a handle index (integer >= 0)")
                rows[name].append(LinearRow(h, v, c, number(e.get("rhs"), f"{name}[{i}].rhs", 0.0)))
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
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise FormatError(f"cannot read the file: {exc.strerror or exc}", path=str(path)) from None
        try:
            d = json.loads(text)
        except json.JSONDecodeError as exc:
            raise FormatError(f"invalid JSON: {exc.msg}", path=str(path), line=exc.lineno) from None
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
        keep = np.r_[True, v[1:] != v[:-1]]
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


def solve_columns(P, cons: list, user: "WeightConstraints | None", options=None, x0=None, progress=None):
    """Solve every column with our constrained active-set solver; name the culprit if infeasible.

    ``x0 (len(P.free), m)`` warm-starts the active sets (e.g. the solution
    without the rows).

    Raises
    ------
    InfeasibleError
        The message starts with the constraint family ("bounds", "equalities",
        "inequalities", "monotonicity") whose addition makes a column infeasible.
    """
    from ..solvers.constrained_qp import ConstrainedQP, ConstrainedQPOptions
    from ..solvers.result import QPStatus

    if options is None and P.k >= 3:
        options = ConstrainedQPOptions(tol=1e-13)  # see ConstrainedQPOptions.tol
    res = ConstrainedQP(P.H, options).solve(P.F, cons, x0=x0, progress=progress)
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
