"""User constraints: each family holds in the result, the energy matches a generic solver, and an
impossible set is reported with the family that causes it. Per handle (``normalize=False``) and in the
normalized weights, solved together with the row sums (the default)."""
from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.sparse as sp
import triangle
from click.testing import CliRunner

from bbweights.cli import main
from bbweights.errors import FormatError, InfeasibleError, InputError
from bbweights.io import read_matrix, write_mesh, write_tgf
from bbweights.methods import WeightProblem, bounded_biharmonic_weights, monotonic_weights
from bbweights.methods.constraints import WeightConstraints
from bbweights.pipeline import compute_weights
from bbweights.rig import Rig, boundary_conditions
from bbweights.solvers.reference import solve_qp


@pytest.fixture(scope="module")
def square():
    t = triangle.triangulate({"vertices": np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]])}, "qa0.003")
    V, T = t["vertices"], t["triangles"]
    C = np.array([[0.2, 0.2], [0.8, 0.25], [0.5, 0.8]])
    b = np.array([np.argmin(np.linalg.norm(V - c, axis=1)) for c in C])
    V[b] = C
    rig = Rig(joints=C)
    cond = boundary_conditions(V, rig)
    base = bounded_biharmonic_weights(V, T, cond.b, cond.bc)
    return V, T, rig, cond, base


def interior_vertices_with_weight(base, cond, j, lo, hi, count):
    """Some non-handle vertices where handle j's unconstrained bbw weight is in (lo, hi)."""
    W = base.raw[:, j].copy()
    W[cond.b] = -1
    return np.flatnonzero((W > lo) & (W < hi))[:count]


def reference_energy(V, T, cond, j, lo, hi, A_eq=None, b_eq=None, A_in=None, b_in=None):
    """Clarabel on column j with the same constraints, written independently here."""
    P = WeightProblem.build(V, T, cond.b, cond.bc)
    ref = solve_qp(P.H, P.F[:, j], lo=lo[P.free], hi=hi[P.free],
                   A_eq=None if A_eq is None else A_eq[:, P.free], b_eq=b_eq,
                   A_ineq=None if A_in is None else A_in[:, P.free], b_ineq=b_in)
    x = np.zeros(P.n)
    x[P.b] = P.bc[:, j]
    x[P.free] = ref.x[:, 0]
    return 0.5 * x @ (P.Q @ x)


def test_bounds_are_met_and_the_energy_is_optimal(square):
    V, T, rig, cond, base = square
    v = interior_vertices_with_weight(base, cond, 0, 0.3, 0.9, 8)
    c = WeightConstraints.from_dict({"bounds": [{"vertices": v.tolist(), "handle": 0, "upper": 0.25}]})
    r = bounded_biharmonic_weights(V, T, cond.b, cond.bc, constraints=c, normalize=False)
    assert r.raw[v, 0].max() <= 0.25 + 1e-12
    assert base.raw[v, 0].min() > 0.25             # the bound was binding
    hi = np.ones(len(V))
    hi[v] = 0.25
    assert r.energy[0] == pytest.approx(reference_energy(V, T, cond, 0, np.zeros(len(V)), hi), rel=1e-6)
    np.testing.assert_allclose(r.raw[:, 1:], base.raw[:, 1:], atol=1e-7)   # other handles untouched


def test_rows_are_met_and_the_energy_is_optimal(square):
    V, T, rig, cond, base = square
    a, bvert = interior_vertices_with_weight(base, cond, 1, 0.2, 0.6, 2)
    (c_vert,) = interior_vertices_with_weight(base, cond, 2, 0.3, 0.7, 1)
    d = {"equalities": [{"handle": 1, "vertices": [int(a), int(bvert)], "coefficients": [1, 1], "rhs": 0.3}],
         "inequalities": [{"handle": 2, "vertices": [int(c_vert)], "coefficients": [1], "rhs": 0.1}]}
    c = WeightConstraints.from_dict(d)
    for method in (bounded_biharmonic_weights, monotonic_weights):
        r = method(V, T, cond.b, cond.bc, constraints=c, normalize=False)
        assert r.raw[a, 1] + r.raw[bvert, 1] == pytest.approx(0.3, abs=1e-10)
        assert r.raw[c_vert, 2] <= 0.1 + 1e-10
        assert r.raw.min() >= 0 and r.raw.max() <= 1
    n = len(V)
    r = bounded_biharmonic_weights(V, T, cond.b, cond.bc, constraints=c, normalize=False)
    A = sp.csr_matrix(([1.0, 1.0], ([0, 0], [a, bvert])), shape=(1, n))
    e = reference_energy(V, T, cond, 1, np.zeros(n), np.ones(n), A_eq=A, b_eq=np.array([0.3]))
    assert r.energy[1] == pytest.approx(e, rel=1e-6)
    G = sp.csr_matrix(([1.0], ([0], [c_vert])), shape=(1, n))
    e = reference_energy(V, T, cond, 2, np.zeros(n), np.ones(n), A_in=G, b_in=np.array([0.1]))
    assert r.energy[2] == pytest.approx(e, rel=1e-6)


def test_fixed_rows_become_boundary_conditions(square):
    V, T, rig, cond, base = square
    (v,) = interior_vertices_with_weight(base, cond, 0, 0.2, 0.5, 1)
    c = WeightConstraints.from_dict({"fixed": [{"vertices": [int(v)], "weights": [[0.1, 0.6, 0.3]]}]})
    merged = c.merge_fixed(cond, len(V))
    assert v in merged.b and len(merged.b) == len(cond.b) + 1
    for method in ("bbw", "monotonic", "harmonic", "biharmonic"):
        mesh = {"vertices": V, "triangles": T}
        from bbweights.io import MeshData
        rw = compute_weights(MeshData(vertices=V, triangles=T), rig, method=method, constraints=c)
        np.testing.assert_allclose(rw.raw[v], [0.1, 0.6, 0.3], atol=1e-14)
        del mesh


@pytest.mark.parametrize("normalize", [False, True])
@pytest.mark.parametrize("d, family", [
    ({"bounds": [{"vertices": [0], "handle": 0, "lower": 0.7, "upper": 0.2}]}, "bounds"),
    ({"equalities": [{"handle": 0, "vertices": [5, 6], "coefficients": [1, 1], "rhs": 3}]}, "equalities"),
    ({"inequalities": [{"handle": 1, "vertices": [7], "coefficients": [1], "rhs": -0.5}]}, "inequalities"),
])
def test_infeasible_sets_name_their_family(square, d, family, normalize):
    V, T, rig, cond, base = square
    free = np.setdiff1d(np.arange(len(V)), cond.b)
    # move the vertex indices off the handles
    for sec in d.values():
        for e in sec:
            e["vertices"] = [int(free[i]) for i in e["vertices"]]
    c = WeightConstraints.from_dict(d)
    with pytest.raises(InfeasibleError, match=rf"^{family}:"):
        bounded_biharmonic_weights(V, T, cond.b, cond.bc, constraints=c, normalize=normalize)


@pytest.mark.parametrize("normalize", [False, True])
def test_monotonicity_against_bounds_is_named(square, normalize):
    """Bounds that put a vertex below its own way down in u hold for bbw, never for monotonic weights."""
    from bbweights.methods.monotonic import harmonic_representative, monotonicity_pairs

    V, T, rig, cond, base = square
    U = harmonic_representative(V, T, cond.b, cond.bc)
    pairs = monotonicity_pairs(V, T, U[:, 0], cond.b)
    on = np.isin(pairs, cond.b).any(axis=1)
    a, c = (int(i) for i in pairs[~on][0])             # monotonicity wants w_a >= w_c
    d = {"bounds": [{"vertices": [a], "handle": 0, "upper": 0.1}, {"vertices": [c], "handle": 0, "lower": 0.4}]}
    cons = WeightConstraints.from_dict(d)
    # feasible without monotonicity
    r = bounded_biharmonic_weights(V, T, cond.b, cond.bc, constraints=cons, normalize=normalize)
    assert r.weights[a, 0] <= 0.1 + 1e-9 and r.weights[c, 0] >= 0.4 - 1e-9
    with pytest.raises(InfeasibleError, match=r"^monotonicity"):
        monotonic_weights(V, T, cond.b, cond.bc, constraints=cons, normalize=normalize)


@pytest.mark.parametrize("d, message", [
    ([1, 2], "JSON object"),
    ({"bound": []}, "unknown section"),
    ({"bounds": [{"vertices": [-1]}]}, "vertex indices"),
    ({"fixed": [{"vertices": [1], "weights": [[0.5], [0.5]]}]}, "one per vertex"),
    ({"equalities": [{"handle": 0, "vertices": [1, 2], "coefficients": [1]}]}, "coefficients"),
    ({"inequalities": [{"vertices": [1], "coefficients": [1]}]}, "handle"),
])
def test_malformed_constraints_are_refused(d, message):
    with pytest.raises(InputError, match=message):
        WeightConstraints.from_dict(d)


def test_out_of_range_indices_are_refused(square):
    V, T, rig, cond, base = square
    c = WeightConstraints.from_dict({"bounds": [{"vertices": [len(V) + 3]}]})
    with pytest.raises(InputError, match="refers to vertex"):
        c.check(len(V), 3)
    c = WeightConstraints.from_dict({"equalities": [{"handle": 7, "vertices": [1], "coefficients": [1]}]})
    with pytest.raises(InputError, match="handle 7"):
        c.check(len(V), 3)


def test_cli_constraints_file(square, tmp_path):
    V, T, rig, cond, base = square
    mesh, tgf = tmp_path / "sq.obj", tmp_path / "sq.tgf"
    write_mesh(mesh, np.column_stack([V, np.zeros(len(V))]), F=T)
    write_tgf(tgf, rig.joints)
    v = interior_vertices_with_weight(base, cond, 0, 0.3, 0.9, 4)
    cfile = tmp_path / "c.json"
    cfile.write_text(json.dumps({"bounds": [{"vertices": v.tolist(), "handle": 0, "upper": 0.2}]}))
    out = tmp_path / "w.npy"
    r = CliRunner().invoke(main, ["weights", str(mesh), "--handles", str(tgf), "--constraints", str(cfile),
                                  "--raw", "-o", str(out), "-q"])
    assert r.exit_code == 0, r.output
    W = read_matrix(out)
    assert W[v, 0].max() <= 0.2 + 1e-12
    # a method that takes no constraints refuses them in one line, before any work
    r = CliRunner().invoke(main, ["weights", str(mesh), "--handles", str(tgf), "--constraints", str(cfile),
                                  "--method", "shepard", "-o", str(tmp_path / "s.npy"), "-q"])
    assert r.exit_code == 2 and "does not take bounds" in r.output and not (tmp_path / "s.npy").exists()
    bad = tmp_path / "bad.json"
    bad.write_text('{"bounds": [\n')
    r = CliRunner().invoke(main, ["weights", str(mesh), "--handles", str(tgf), "--constraints", str(bad),
                                  "-o", str(tmp_path / "b.npy"), "-q"])
    assert r.exit_code == 2 and f"{bad}:2:" in r.output and "invalid JSON" in r.output


def test_format_error_for_missing_file(tmp_path):
    with pytest.raises(FormatError, match="cannot read"):
        WeightConstraints.from_file(tmp_path / "nope.json")


# ---------------------------------------------------------------- normalized weights keep the constraints

# README's mine.json, its fixed rows widened to woody's 8 handles (issue 23).
MINE8 = {"fixed": [{"vertices": [4, 5], "weights": [[0.5, 0.5, 0, 0, 0, 0, 0, 0], [1, 0, 0, 0, 0, 0, 0, 0]]}],
         "bounds": [{"vertices": [7, 8], "handle": 0, "lower": 0.2, "upper": 0.6}],
         "equalities": [{"handle": 1, "vertices": [3, 9], "coefficients": [1, -1], "rhs": 0}],
         "inequalities": [{"handle": 0, "vertices": [12], "coefficients": [1], "rhs": 0.3}]}


def largest_miss(W, c: WeightConstraints) -> float:
    """How far the weights W (n, m) miss the worst of the constraints c (0 when all hold), computed here."""
    m = W.shape[1]
    miss = [0.0]
    if len(c.fixed_vertices):
        miss.append(np.abs(W[c.fixed_vertices] - c.fixed_weights).max())
    for bd in c.bounds:
        X = W[np.ix_(bd.vertices, np.arange(m) if bd.handles is None else bd.handles)]
        miss += [np.max(bd.lower - X), np.max(X - bd.upper)]
    miss += [abs(r.coefficients @ W[r.vertices, r.handle] - r.rhs) for r in c.equalities]
    miss += [r.coefficients @ W[r.vertices, r.handle] - r.rhs for r in c.inequalities]
    return float(max(miss))


def assert_mine8_holds(W, tol=1e-6):
    """The constraints of MINE8 in weights (n, 8), rows summing to one, within [0, 1]."""
    assert W[7, 0] <= 0.6 + tol and W[8, 0] <= 0.6 + tol
    assert W[7, 0] >= 0.2 - tol and W[8, 0] >= 0.2 - tol
    assert abs(W[3, 1] - W[9, 1]) <= tol
    assert W[12, 0] <= 0.3 + tol
    np.testing.assert_allclose(W[[4, 5]], np.array(MINE8["fixed"][0]["weights"]), atol=tol)
    assert np.abs(W.sum(axis=1) - 1).max() <= tol
    assert W.min() >= -tol and W.max() <= 1 + tol


@pytest.mark.slow
def test_issue_case_normalized_weights_keep_the_constraints():
    """Woody's 8 bones: normalizing per-handle solutions put 0.674 on vertex 7 (bound 0.6) and 0.682 against
    0.747 in the equality; the coupled solve keeps every constraint, per handle they hold in the raw solutions."""
    from tests.conftest import shared_file

    c = WeightConstraints.from_dict(MINE8)
    mesh, tgf = shared_file("woody.obj"), shared_file("woody.tgf")
    rw = compute_weights(mesh, tgf, constraints=c)
    assert rw.weights.shape[1] == 8
    assert_mine8_holds(rw.weights)
    assert largest_miss(rw.domain_weights, c) <= 1e-6
    assert rw.result.info["partition_of_unity"] and np.array_equal(rw.raw, rw.weights)
    per_handle = compute_weights(mesh, tgf, constraints=c, options={"normalize": False})
    assert largest_miss(per_handle.raw, c) <= 1e-6
    assert largest_miss(per_handle.raw / per_handle.raw.sum(axis=1, keepdims=True), c) > 1e-3  # the old answer
    # the coupled weights are the better normalized ones: no more energy than the constraints force
    assert rw.result.energy.sum() >= compute_weights(mesh, tgf, partition_of_unity=True).result.energy.sum() - 1e-9


def coupled_oracle(V, T, cond, c: WeightConstraints):
    """min sum_j 1/2 w_j' Q w_j over all n*m entries, handle rows, 0 <= W <= 1, rows summing to one and the
    constraints of ``c``: built here from the matrices and handed to Clarabel directly."""
    import clarabel

    from bbweights.fem import cotangent_laplacian, k_harmonic_energy, mass_matrix

    n, m = len(V), cond.bc.shape[1]
    Q = sp.csc_matrix(k_harmonic_energy(None, None, order=2, L=cotangent_laplacian(V, T), M=mass_matrix(V, T)))
    idx = np.arange(n * m).reshape(m, n).T  # entry (i, j) of W is unknown idx[i, j]

    def rows(entries):  # [(coefficients, unknowns)] -> sparse rows over the n*m unknowns
        r = np.concatenate([np.full(len(u), k) for k, (_, u) in enumerate(entries)])
        return sp.csc_matrix((np.concatenate([a for a, _ in entries]), (r, np.concatenate([u for _, u in entries]))),
                             shape=(len(entries), n * m))

    eq = [(np.ones(m), idx[i]) for i in range(n)]                                # rows sum to one
    beq = [1.0] * n
    eq += [(np.ones(1), idx[[v], [j]]) for v, row in zip(cond.b, cond.bc) for j in range(m)]
    beq += list(cond.bc.ravel())
    eq += [(r.coefficients, idx[r.vertices, r.handle]) for r in c.equalities]
    beq += [r.rhs for r in c.equalities]
    ineq = [(r.coefficients, idx[r.vertices, r.handle]) for r in c.inequalities]
    bin_ = [r.rhs for r in c.inequalities]
    lo, hi = np.zeros((n, m)), np.ones((n, m))
    for bd in c.bounds:
        cols = np.arange(m) if bd.handles is None else bd.handles
        lo[np.ix_(bd.vertices, cols)] = bd.lower
        hi[np.ix_(bd.vertices, cols)] = bd.upper
    A = sp.vstack([rows(eq)] + ([rows(ineq)] if ineq else []) + [sp.identity(n * m), -sp.identity(n * m)],
                  format="csc")
    bvec = np.concatenate([beq, bin_, hi.T.ravel(), -lo.T.ravel()])
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.max_threads = 1
    sol = clarabel.DefaultSolver(sp.triu(sp.block_diag([Q] * m), format="csc"), np.zeros(n * m), A, bvec,
                                 [clarabel.ZeroConeT(len(eq)), clarabel.NonnegativeConeT(len(ineq) + 2 * n * m)],
                                 s).solve()
    assert "Solved" in str(sol.status)
    W = np.asarray(sol.x)[idx]
    return W, 0.5 * np.einsum("ij,ij->j", W, Q @ W)


@pytest.fixture(scope="module")
def binding(square):
    """Bounds and rows on the square that normalized per-handle solutions break."""
    V, T, rig, cond, base = square
    v = interior_vertices_with_weight(base, cond, 0, 0.3, 0.9, 6)
    a, bvert = interior_vertices_with_weight(base, cond, 1, 0.2, 0.6, 2)
    (cv,) = interior_vertices_with_weight(base, cond, 2, 0.3, 0.7, 1)
    c = WeightConstraints.from_dict({
        "bounds": [{"vertices": v.tolist(), "handle": 0, "upper": 0.25}],
        "equalities": [{"handle": 1, "vertices": [int(a), int(bvert)], "coefficients": [1, -1], "rhs": 0.1}],
        "inequalities": [{"handle": 2, "vertices": [int(cv)], "coefficients": [1], "rhs": 0.15}]})
    per_handle = bounded_biharmonic_weights(V, T, cond.b, cond.bc, constraints=c, normalize=False)
    assert largest_miss(per_handle.raw, c) <= 1e-6
    assert largest_miss(per_handle.raw / per_handle.raw.sum(axis=1, keepdims=True), c) > 1e-3
    return c


def test_normalized_weights_keep_the_constraints_and_are_optimal(square, binding):
    V, T, rig, cond, base = square
    c = binding
    r = bounded_biharmonic_weights(V, T, cond.b, cond.bc, constraints=c)
    assert largest_miss(r.weights, c) <= 1e-7
    assert np.abs(r.weights.sum(axis=1) - 1).max() <= 1e-9
    assert r.weights.min() >= 0 and r.weights.max() <= 1
    np.testing.assert_array_equal(r.weights[cond.b], cond.bc)
    W, energy = coupled_oracle(V, T, cond, c)
    assert r.energy.sum() == pytest.approx(energy.sum(), rel=1e-6)
    np.testing.assert_allclose(r.weights, W, atol=1e-5)
    # partition of unity as a constraint asks for the same problem (it used to be refused with constraints)
    pou = bounded_biharmonic_weights(V, T, cond.b, cond.bc, constraints=c, partition_of_unity=True)
    np.testing.assert_allclose(pou.weights, r.weights, atol=1e-12)


def test_monotonic_normalized_weights_keep_the_constraints(square, binding):
    from bbweights.methods.monotonic import harmonic_representative, monotonicity_pairs

    V, T, rig, cond, base = square
    r = monotonic_weights(V, T, cond.b, cond.bc, constraints=binding)
    assert largest_miss(r.weights, binding) <= 1e-7
    assert np.abs(r.weights.sum(axis=1) - 1).max() <= 1e-9
    assert r.info["repair"]["left"] == 0
    U = harmonic_representative(V, T, cond.b, cond.bc)
    for j in range(3):   # the monotonicity constraints hold in the normalized weights themselves
        p = monotonicity_pairs(V, T, U[:, j], cond.b)
        assert np.min(r.weights[p[:, 0], j] - r.weights[p[:, 1], j]) >= -1e-8


def test_too_large_coupled_problem_is_refused(square, binding, monkeypatch):
    import bbweights.methods.constraints as constraints

    V, T, rig, cond, base = square
    monkeypatch.setitem(constraints.COUPLED_MAX_UNKNOWNS, 2, 100)
    for method in (bounded_biharmonic_weights, monotonic_weights):
        with pytest.raises(InputError, match=r"coupled problem .* unknowns .*--raw, normalize=False.*coarser mesh"):
            method(V, T, cond.b, cond.bc, constraints=binding)
        r = method(V, T, cond.b, cond.bc, constraints=binding, normalize=False)
        assert largest_miss(r.weights, binding) <= 1e-6


def test_weights_that_miss_a_constraint_are_never_returned(square, binding, monkeypatch):
    import bbweights.methods.bbw as bbw_module
    from bbweights.errors import SolverError
    from bbweights.methods.constraints import column_constraints, solve_coupled

    V, T, rig, cond, base = square
    # a solve that forgets the user's constraints while saying it solved the problem
    monkeypatch.setattr(bbw_module, "solve_coupled",
                        lambda P, cons, user, **kw: solve_coupled(P, column_constraints(P, None), None, **kw))
    with pytest.raises(SolverError, match=r"break the constraints \((bounds|equalities|inequalities)\["):
        bounded_biharmonic_weights(V, T, cond.b, cond.bc, constraints=binding)


def test_fixed_rows_must_sum_to_one_where_rows_are_normalized(square):
    from bbweights.io import MeshData

    V, T, rig, cond, base = square
    (v,) = interior_vertices_with_weight(base, cond, 0, 0.2, 0.5, 1)
    c = WeightConstraints.from_dict({"fixed": [{"vertices": [int(v)], "weights": [[0.2, 0.3, 0.1]]}]})
    mesh = MeshData(vertices=V, triangles=T)
    for method in ("bbw", "monotonic"):
        with pytest.raises(InfeasibleError, match=r"^fixed: .*sum to 0\.6"):
            compute_weights(mesh, rig, method=method, constraints=c)
        rw = compute_weights(mesh, rig, method=method, constraints=c, options={"normalize": False})
        np.testing.assert_allclose(rw.weights[v], [0.2, 0.3, 0.1], atol=1e-14)
    with pytest.raises(InfeasibleError, match=r"^fixed:"):
        compute_weights(mesh, rig, method="bbw", constraints=c, partition_of_unity=True)
    with pytest.raises(InputError, match="normalize must be True or False"):
        compute_weights(mesh, rig, constraints=c, options={"normalize": "no"})


@pytest.mark.parametrize("d, family", [
    ({"bounds": [{"vertices": [0], "handle": 0, "lower": 0.6}, {"vertices": [0], "handle": 1, "lower": 0.6}]},
     "bounds"),
    ({"equalities": [{"handle": 0, "vertices": [0], "coefficients": [1], "rhs": 0.7},
                     {"handle": 1, "vertices": [0], "coefficients": [1], "rhs": 0.7}]}, "equalities"),
    ({"inequalities": [{"handle": h, "vertices": [0], "coefficients": [1], "rhs": 0.2} for h in range(3)]},
     "inequalities"),
])
def test_sets_infeasible_only_with_rows_summing_to_one_name_their_family(square, d, family):
    V, T, rig, cond, base = square
    free = int(np.setdiff1d(np.arange(len(V)), cond.b)[0])
    for sec in d.values():
        for e in sec:
            e["vertices"] = [free]
    c = WeightConstraints.from_dict(d)
    r = bounded_biharmonic_weights(V, T, cond.b, cond.bc, constraints=c, normalize=False)   # per handle: fine
    assert largest_miss(r.raw, c) <= 1e-6
    with pytest.raises(InfeasibleError, match=rf"^{family}: .*sum to one"):
        bounded_biharmonic_weights(V, T, cond.b, cond.bc, constraints=c)


def test_violated_names_the_first_broken_constraint():
    c = WeightConstraints.from_dict(MINE8)
    W = np.zeros((13, 8))
    W[:, 0] = 1.0
    W[[4, 5]] = MINE8["fixed"][0]["weights"]
    W[[7, 8], 0], W[[7, 8], 2] = 0.5, 0.5
    W[12, 0], W[12, 3] = 0.3, 0.7
    assert c.violated(W) is None and largest_miss(W, c) <= 0
    W[7, 0], W[7, 2] = 0.674, 0.326
    assert c.violated(W) == "bounds[0]: w_0[7] = 0.674 is above its upper bound 0.6"
    assert c.violated(W, tol=0.1) is None
    W[7, 0], W[7, 2] = 0.5, 0.5
    W[3, 1], W[9, 1] = 0.682, 0.747
    assert c.violated(W).startswith("equalities[0]: sum_i c_i w_1[v_i] = -0.065")
    W[4, 0] = 0.4
    assert c.violated(W).startswith("fixed: w_0[4] = 0.4, but vertex 4 is fixed to 0.5")
