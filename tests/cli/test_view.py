"""``bbw view``: inputs refused in one line before serving, and a real serve / fetch / Ctrl-C run."""
from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import threading
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from bbweights.cli import main
from bbweights.domain import triangulate_outline
from bbweights.io import write_matrix, write_mesh, write_tgf
from bbweights.rig import Rig

pytest.importorskip("viser", reason="viser (pip install 'bbweights[view]') serves the page")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A square with two point handles and a bone: mesh, rig and valid harmonic-like weights."""
    folder = tmp_path_factory.mktemp("view")
    joints = np.array([[-0.5, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, -0.6, 0.0], [0.0, 0.6, 0.0]])
    outline = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    V, F = triangulate_outline(outline, rig=Rig(joints=joints[:, :2], bones=[[2, 3]]), max_area=0.01)
    mesh, rig, weights = folder / "square.obj", folder / "rig.tgf", folder / "w.dmat"
    write_mesh(mesh, np.column_stack([V, np.zeros(len(V))]), F=F)
    write_tgf(rig, joints, bones=[[2, 3]])
    d = np.stack([np.linalg.norm(V - joints[j, :2], axis=1) for j in (0, 1)], axis=1)
    W = 1.0 / np.maximum(d, 1e-9) ** 2
    W = np.column_stack([W, np.full(len(V), W.mean())])
    write_matrix(weights, W / W.sum(axis=1, keepdims=True))
    return {"mesh": mesh, "rig": rig, "weights": weights, "n": len(V), "folder": folder}


def _run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.mark.parametrize("case, message", [
    ("missing mesh", "MESH {folder}/nope.obj: no such file"),
    ("missing weights", "--weights {folder}/nope.dmat: no such file"),
    ("short weights", "the weights are 3 x 3 but"),
    ("bad host", "cannot serve on host '256.0.0.1'"),
    ("bad method", "Invalid value for '--method'"),
    ("method for another rig", "method 'mvc' supports cages handles only, but the rig has points, bones"),
])
def test_bad_input_is_one_line_before_serving(files, case, message, tmp_path):
    m, r, w = files["mesh"], files["rig"], files["weights"]
    args = {"missing mesh": [files["folder"] / "nope.obj", "--handles", r],
            "missing weights": [m, "--handles", r, "--weights", files["folder"] / "nope.dmat"],
            "short weights": [m, "--handles", r, "--weights", tmp_path / "short.dmat"],
            "bad host": [m, "--handles", r, "--weights", w, "--host", "256.0.0.1"],
            "bad method": [m, "--handles", r, "--method", "nosuch"],
            "method for another rig": [m, "--handles", r, "--method", "mvc"]}[case]
    write_matrix(tmp_path / "short.dmat", np.full((3, 3), 1 / 3))
    result = _run("view", *args)
    assert result.exit_code == 2, result.output
    assert message.format(folder=files["folder"]) in result.output
    if case != "bad method":  # click's own usage error, with its usage lines
        assert result.output.count("\n") == 1 and result.output.startswith("bbw: error: "), result.output


def test_serves_the_page_and_stops_on_ctrl_c(files):
    """Computes bbw weights (none given), prints the URL, serves the page, stops cleanly on SIGINT."""
    src = Path(__file__).resolve().parents[2] / "src"
    env = dict(os.environ, PYTHONPATH=f"{src}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    # Python's own Ctrl-C handler, as in a terminal: a test run started as a background job of a
    # non-interactive shell inherits SIGINT ignored, and the signal below would then do nothing.
    script = ("import signal; signal.signal(signal.SIGINT, signal.default_int_handler); "
              "from bbweights.cli import main; main()")
    proc = subprocess.Popen(
        [sys.executable, "-c", script, "view", str(files["mesh"]),
         "--handles", str(files["rig"]), "--port", "0", "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True).start()
    try:
        line = lines.get(timeout=60)
        assert line.startswith(f"bbw view: serving {files['mesh']} on http://127.0.0.1:"), line
        url = line.split(" on ")[1].split()[0]
        with urllib.request.urlopen(url, timeout=10) as page:
            assert page.status == 200 and b"<html" in page.read(2000).lower()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert err.strip().splitlines()[-1] == "bbw view: stopped", err
    assert "Traceback" not in err
