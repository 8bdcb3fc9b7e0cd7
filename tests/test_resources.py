"""Memory: what the machine has, what a job will take, and the refusal of what cannot fit.

Oracles: /proc and cgroup files written here; CHOLMOD's own factor against the symbolic analysis's
prediction; refusals raised (from the API and the command line: one ``bbw: error:`` line, exit 2,
nothing written) once ``available_memory`` is made small, and fewer processes instead of a refusal where
one process fits.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from click.testing import CliRunner

import bbweights.resources as resources
from bbweights.errors import BBWError, ResourceError
from bbweights.resources import available_memory, factor_memory, format_bytes, require_memory

from .cli.test_bad_input import check_error

GIB = 1024 ** 3


def grid_biharmonic(k: int) -> sp.csr_matrix:
    L1 = sp.diags([-1.0, 2.0, -1.0], [-1, 0, 1], shape=(k, k))
    L = sp.kron(L1, sp.eye(k)) + sp.kron(sp.eye(k), L1)
    return sp.csr_matrix(L @ L + 1e-2 * sp.eye(k * k))


def fake_proc(tmp_path, monkeypatch, meminfo_kb: int, cgroup: str, files: dict[str, str]):
    (tmp_path / "meminfo").write_text(f"MemTotal: 99999999 kB\nMemAvailable: {meminfo_kb} kB\n")
    (tmp_path / "cgroup").write_text(cgroup)
    for name, text in files.items():
        path = tmp_path / "sys" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    monkeypatch.setattr(resources, "_MEMINFO", tmp_path / "meminfo")
    monkeypatch.setattr(resources, "_PROC_CGROUP", tmp_path / "cgroup")
    monkeypatch.setattr(resources, "_CGROUP_ROOT", tmp_path / "sys")


# ---------------------------------------------------------------------- what the machine has
def test_available_memory_is_meminfo_without_a_cgroup_limit(tmp_path, monkeypatch):
    fake_proc(tmp_path, monkeypatch, 8 * 1024 ** 2, "0::/job\n",
              {"job/memory.max": "max\n", "job/memory.current": "123\n"})
    assert available_memory() == 8 * GIB


def test_a_cgroup_v2_limit_caps_it_with_its_reclaimable_cache_added_back(tmp_path, monkeypatch):
    fake_proc(tmp_path, monkeypatch, 8 * 1024 ** 2, "0::/job\n",
              {"job/memory.max": f"{4 * GIB}\n", "job/memory.current": f"{3 * GIB}\n",
               "job/memory.stat": f"anon 5\ninactive_file {GIB // 2}\n"})
    assert available_memory() == GIB + GIB // 2


def test_a_cgroup_v1_limit_caps_it_too(tmp_path, monkeypatch):
    fake_proc(tmp_path, monkeypatch, 8 * 1024 ** 2, "4:memory:/box\n1:cpu:/\n",
              {"memory/box/memory.limit_in_bytes": f"{2 * GIB}\n", "memory/box/memory.usage_in_bytes": f"{GIB}\n",
               "memory/box/memory.stat": "total_inactive_file 0\n"})
    assert available_memory() == GIB
    # "No limit" in v1 is a huge number: meminfo decides.
    fake_proc(tmp_path, monkeypatch, 8 * 1024 ** 2, "4:memory:/box\n",
              {"memory/box/memory.limit_in_bytes": "9223372036854771712\n",
               "memory/box/memory.usage_in_bytes": f"{GIB}\n"})
    assert available_memory() == 8 * GIB


def test_without_proc_the_physical_memory_stands_in(tmp_path, monkeypatch):
    monkeypatch.setattr(resources, "_MEMINFO", tmp_path / "absent")
    monkeypatch.setattr(resources, "_PROC_CGROUP", tmp_path / "absent")
    monkeypatch.setattr(resources, "_physical_memory", lambda: 5 * GIB)
    assert available_memory() == 5 * GIB
    monkeypatch.setattr(resources, "_physical_memory", lambda: None)
    assert available_memory() is None
    require_memory(1e30, "anything", "nothing")  # unknown: nothing is refused


def test_the_real_machine_reports_a_plausible_amount():
    n = available_memory()
    assert n is None or 1e6 < n < 1e15


# ---------------------------------------------------------------------- refusing
def test_require_memory_names_the_need_what_there_is_and_the_remedy(monkeypatch):
    monkeypatch.setattr(resources, "available_memory", lambda: 2 * 10 ** 9)
    require_memory(1.6e9, "a job", "a remedy")  # within the headroom: accepted
    with pytest.raises(ResourceError) as info:
        require_memory(3.2e9, "meshing 7 triangles", "use a larger max_area (--max-area)")
    exc = info.value
    assert isinstance(exc, MemoryError) and isinstance(exc, BBWError)
    assert (exc.needed, exc.available) == (3_200_000_000, 2_000_000_000)
    assert str(exc) == ("meshing 7 triangles needs about 3.2 GB of memory, but 2.0 GB is available here; "
                        "use a larger max_area (--max-area)")
    assert format_bytes(999) == "999 B" and format_bytes(12.3e9) == "12 GB"


# ---------------------------------------------------------------------- what a job will take
def test_the_predicted_factor_is_the_factor_cholmod_makes():
    from bbweights.solvers import cholmod
    from bbweights.solvers.factorization import factorize, predicted_factor

    if not cholmod.available():
        pytest.skip("the prediction needs CHOLMOD called directly")
    H = grid_biharmonic(40)
    for mode in ("simplicial", "supernodal"):
        predicted = predicted_factor(H, mode=mode)
        entries = predicted.entries
        f = factorize(H, mode=mode)
        assert predicted.mode == mode == f.mode
        actual = f._cholmod.nnz  # supernodal factors also store their relaxed supernodes' zeros
        assert entries <= actual <= 2 * entries
        assert 8 * actual <= factor_memory(entries, mode) <= 4 * 8 * actual
    assert predicted_factor(H, backend="superlu") is None


def test_a_large_sparse_matrix_is_factored_supernodally():
    from bbweights.solvers import factorization as linalg

    H = grid_biharmonic(12)
    assert linalg.factorize(H).mode == "simplicial"
    old = linalg.SIMPLICIAL_MAX_ROWS
    try:
        linalg.SIMPLICIAL_MAX_ROWS = 100
        assert linalg.factorize(H).mode == "supernodal"
    finally:
        linalg.SIMPLICIAL_MAX_ROWS = old


def predictable_problem(seed: int):
    """``(H, F)``: a 900-unknown biharmonic grid and 3 columns, for solvers whose memory CHOLMOD predicts.

    Skips where CHOLMOD is not called directly (there is no prediction then).
    """
    from bbweights.solvers import cholmod

    if not cholmod.available():
        pytest.skip("the prediction needs CHOLMOD called directly")
    return grid_biharmonic(30), np.random.default_rng(seed).normal(size=(900, 3))


def test_the_box_solver_refuses_before_factoring_what_cannot_fit(monkeypatch):
    from bbweights.solvers import factorization as linalg
    from bbweights.solvers.box_qp import BoxQP, BoxQPOptions

    H, F = predictable_problem(0)
    q = BoxQP(H, BoxQPOptions(workers=1))
    need = q.memory_needed(3, 1)
    monkeypatch.setattr(resources, "available_memory", lambda: need // 2)
    factored = []
    monkeypatch.setattr(linalg.Factorization, "__init__", lambda self, *a, **k: factored.append(1))
    with pytest.raises(ResourceError, match=r"box-constrained solve of 3 columns on 900 unknowns needs about .* "
                                            r"coarser mesh"):
        q.solve(F)
    assert not factored  # refused before any factorization


def test_fewer_workers_where_memory_is_short_and_the_progress_says_so(monkeypatch):
    from bbweights.solvers.box_qp import BoxQP, BoxQPOptions

    H, F = predictable_problem(1)
    q = BoxQP(H, BoxQPOptions(workers=2))
    one, two = q.memory_needed(3, 1), q.memory_needed(3, 2)
    assert one < two
    monkeypatch.setattr(resources, "available_memory", lambda: int((one + two) / 2 / resources.MEMORY_HEADROOM))
    messages = []
    r = q.solve(F, progress=lambda done, total, message: messages.append(message))
    assert r.success
    assert messages[0].startswith("columns solved: none yet, factoring the 900-row matrix (1 process instead of 2: 2 "
                                  "would need about "), messages
    assert "columns solved: starting, in 1 process" in messages
    np.testing.assert_allclose(r.x, BoxQP(H, BoxQPOptions(workers=1)).solve(F).x, atol=1e-12)


def test_the_coupled_solver_refuses_too(monkeypatch):
    from bbweights.solvers.simplex_qp import solve_simplex_qp

    H, F = predictable_problem(2)
    monkeypatch.setattr(resources, "available_memory", lambda: 100_000)
    with pytest.raises(ResourceError, match=r"coupled partition-of-unity solve .* \(without partition of unity\)"):
        solve_simplex_qp(H, F)


def test_meshing_is_refused_from_the_area_asked_for_before_triangle_runs(monkeypatch):
    from bbweights.domain import triangulate as tri

    square = np.array([[0.0, 0], [2, 0], [2, 2], [0, 2]])
    with pytest.raises(ResourceError, match=r"meshing about 6,400,000,000,000 triangles \(an area of 4 at max_area "
                                            r"1e-12\).*--max-area"):
        tri.triangulate_outline(square, max_area=1e-12)
    # The estimate follows Triangle's count.
    monkeypatch.setattr(resources, "available_memory", lambda: 10 ** 12)
    V, F = tri.triangulate_outline(square, max_area=1e-3)
    assert 0.8 < len(F) / (tri.TRIANGLES_PER_AREA_BOUND * 4 / 1e-3) < 1.1


def test_the_pipeline_refuses_a_solve_whose_matrices_cannot_fit(monkeypatch):
    from bbweights.domain import triangulate_outline
    from bbweights.pipeline import compute_weights
    from bbweights.rig import Rig
    from bbweights.io import MeshData

    rig = Rig(joints=[[0.25, 0.5], [0.75, 0.5]])
    V, F = triangulate_outline(np.array([[0.0, 0], [1, 0], [1, 1], [0, 1]]), rig=rig, max_area=0.01)
    monkeypatch.setattr(resources, "available_memory", lambda: 1000)
    with pytest.raises(ResourceError, match=r"the bbw solve for 2 handles on .* vertices .* coarser mesh"):
        compute_weights(MeshData(vertices=V, triangles=F), rig)


# ---------------------------------------------------------------------- the command line
def test_bbw_image_refuses_a_tiny_max_area_in_one_line_and_writes_nothing(tmp_path):
    from bbweights.cli import main
    from bbweights.deform.image import write_png
    from bbweights.examples import gingerbread_image
    from bbweights.io import write_matrix

    ex = gingerbread_image(96)
    write_png(tmp_path / "in.png", ex.image)
    ex.rig.to_file(tmp_path / "rig.tgf")
    write_matrix(tmp_path / "pose.dmat", ex.pose)
    out = tmp_path / "out.png"
    result = CliRunner().invoke(main, ["image", str(tmp_path / "in.png"), "--handles", str(tmp_path / "rig.tgf"),
                                       "--pose", str(tmp_path / "pose.dmat"), "-o", str(out), "--max-area", "1e-9"])
    check_error(result, out, r"meshing about [\d,]+ triangles", r"needs about .* of memory", "--max-area",
                quiet=False)


def test_bbw_weights_refuses_a_solve_that_cannot_fit_in_one_line_and_writes_nothing(tmp_path, monkeypatch):
    from bbweights.cli import main
    from bbweights.domain import triangulate_outline
    from bbweights.io import write_mesh, write_tgf

    joints = np.array([[0.25, 0.5], [0.75, 0.5]])
    V, F = triangulate_outline(np.array([[0.0, 0], [1, 0], [1, 1], [0, 1]]), max_area=0.01)
    write_mesh(tmp_path / "sq.obj", V, F=F)
    write_tgf(tmp_path / "sq.tgf", joints)
    monkeypatch.setattr(resources, "available_memory", lambda: 1000)
    out = tmp_path / "w.dmat"
    result = CliRunner().invoke(main, ["weights", str(tmp_path / "sq.obj"), "--handles", str(tmp_path / "sq.tgf"),
                                       "--remesh", "-o", str(out)])
    check_error(result, out, "needs about", "available here", "coarser mesh", quiet=False)


def test_each_process_is_counted_with_the_copy_cholmod_takes_blocks_from():
    # Each process that factors free blocks holds CHOLMOD's int64 copy of the upper triangle's indices and row
    # pointers (BlockSource): the estimate per process covers it.
    import scipy.sparse as sp

    from bbweights.resources import factor_memory, sparse_bytes
    from bbweights.solvers import cholmod
    from bbweights.solvers.box_qp import BoxQP, BoxQPOptions

    H, F = predictable_problem(2)
    q = BoxQP(H, BoxQPOptions(workers=1))
    per_process = q.memory_needed(3, 2) - q.memory_needed(3, 1)
    predicted = q._predicted_factor()
    source = cholmod.BlockSource(sp.triu(sp.csr_matrix(H), format="csr"))
    copied = sum(a.nbytes for a in source._arrays[:2])  # the values are H's own, not copied
    assert per_process >= factor_memory(predicted.entries, "supernodal") + sparse_bytes(q.H) + copied
