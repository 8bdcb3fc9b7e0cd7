"""``bbw weights --constraints``: what is written keeps the user's constraints (issue 23).

Woody's 8 bones with the README's constraints file widened to 8 handles: normalized by default (the
coupled problem), per handle with ``--raw``, and a coupled problem too large for the generic solver
refused in one line before anything is written.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from bbweights.cli import main
from bbweights.io import read_matrix
from tests.conftest import shared_file
from tests.methods.test_constraints import MINE8, assert_mine8_holds, largest_miss


@pytest.fixture()
def woody(tmp_path):
    cfile = tmp_path / "mine8.json"
    cfile.write_text(json.dumps(MINE8))
    return shared_file("woody.obj"), shared_file("woody.tgf"), cfile


def run(*args):
    return CliRunner().invoke(main, ["weights", *map(str, args)])


@pytest.mark.slow
def test_written_weights_keep_the_constraints(woody, tmp_path):
    from bbweights.methods.constraints import WeightConstraints

    mesh, tgf, cfile = woody
    out, report = tmp_path / "c.dmat", tmp_path / "c.json"
    r = run(mesh, "--handles", tgf, "--constraints", cfile, "-o", out, "--json", report)
    assert r.exit_code == 0, r.output
    W = read_matrix(out)
    assert W.shape == (2863, 8)
    assert_mine8_holds(W)
    assert "all handles coupled by rows summing to one" in r.output    # progress before the long solve
    assert json.loads(report.read_text())["partition_of_unity"] is True

    # --raw: the per-handle solutions, in which the constraints hold (and the rows do not sum to one)
    raw = tmp_path / "raw.dmat"
    r = run(mesh, "--handles", tgf, "--constraints", cfile, "--raw", "-o", raw, "-q")
    assert r.exit_code == 0, r.output
    R = read_matrix(raw)
    c = WeightConstraints.from_dict(MINE8)
    assert largest_miss(R, c) <= 1e-6
    assert np.abs(R.sum(axis=1) - 1).max() > 1e-3
    assert R.min() >= 0 and R.max() <= 1


def test_too_large_coupled_problem_is_refused_before_writing(woody, tmp_path, monkeypatch):
    import bbweights.methods.constraints as constraints

    mesh, tgf, cfile = woody
    monkeypatch.setitem(constraints.COUPLED_MAX_UNKNOWNS, 2, 10_000)     # woody's problem has 21,856 unknowns
    out = tmp_path / "c.dmat"
    r = run(mesh, "--handles", tgf, "--constraints", cfile, "-o", out, "-q")
    assert r.exit_code == 2
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("bbw: error: constraints:")
    assert "21,856 unknowns" in lines[0] and "--raw" in lines[0] and "coarser mesh" in lines[0]
    assert not out.exists()
    r = run(mesh, "--handles", tgf, "--constraints", cfile, "--raw", "-o", out, "-q")   # the remedy named
    assert r.exit_code == 0, r.output
    assert largest_miss(read_matrix(out), constraints.WeightConstraints.from_dict(MINE8)) <= 1e-6
