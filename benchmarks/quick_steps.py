"""Wall time of the steps a user expects to be instant, against the budget each one has.

The tests check these steps' results; their times are measured here, where a slow or busy machine
makes a number to read rather than a failure:

  examples   ``character_2d()`` and ``limb_3d()`` built again, imports warm      budget 0.5 s
  read       ``read_mesh`` of ../shared/data/hand.mesh and bunny.mesh (MEDIT)     budget 1 s each
  figure     ``plot_weights_3d`` of a 10,000-face limb (``limb_3d(60, 80)``), 3 panels, saved as
             PNG, matplotlib warm                                                budget 5 s

Each time is the best of ``--repeat`` runs (default 3), wall clock, with the process time of that
same run beside it (on a shared machine wall time can exceed it).

    python benchmarks/quick_steps.py [--repeat 3] [--steps examples read figure]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bbweights.examples import character_2d, limb_3d  # noqa: E402
from bbweights.io import read_mesh  # noqa: E402
from tests.conftest import DATA  # noqa: E402


def best(fn, repeat: int) -> tuple[float, float]:
    """(wall, cpu) seconds of the fastest of ``repeat`` calls of ``fn``."""
    runs = []
    for _ in range(repeat):
        w, c = time.perf_counter(), time.process_time()
        fn()
        runs.append((time.perf_counter() - w, time.process_time() - c))
    return min(runs)


def _limb_weights(V: np.ndarray, rig) -> np.ndarray:
    """Smooth weights in [0, 1] summing to one: normalised inverse fourth powers of the distances to the bones."""
    C = rig.joints
    cols = []
    for a, b in rig.bones:
        ab = C[b] - C[a]
        t = np.clip((V - C[a]) @ ab / (ab @ ab), 0, 1)
        cols.append(np.linalg.norm(V - (C[a] + t[:, None] * ab), axis=1))
    inv = 1.0 / np.maximum(np.column_stack(cols), 1e-9) ** 4
    return inv / inv.sum(axis=1, keepdims=True)


def steps(names: list[str], folder: Path):
    """(step, what, budget seconds, callable) for each step asked for, skipping absent shared data.

    The figure is written into ``folder``.
    """
    out = []
    if "examples" in names:
        character_2d(), limb_3d()
        out.append(("examples", "character_2d() + limb_3d()", 0.5, lambda: (character_2d(), limb_3d())))
    if "read" in names:
        for name in ("hand.mesh", "bunny.mesh"):
            path = DATA / name
            if not path.exists():
                print(f"skipped read {name}: {path} is absent")
                continue
            out.append(("read", f"read_mesh({name})", 1.0, lambda path=path: read_mesh(path)))
    if "figure" in names:
        from bbweights.viz import plot_weights_3d

        ex = limb_3d(n_around=60, n_along=80)
        W = _limb_weights(ex.vertices, ex.rig)
        plot_weights_3d(ex.vertices[:4], [[0, 1, 2]], W[:4, :1])      # matplotlib's imports warm
        out.append(("figure", f"plot_weights_3d, {len(ex.faces):,} faces, {W.shape[1]} panels, PNG", 5.0,
                    lambda: plot_weights_3d(ex.vertices, ex.faces, W, rig=ex.rig, path=folder / "big.png")))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--steps", nargs="+", default=["examples", "read", "figure"],
                    choices=["examples", "read", "figure"])
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        rows = [(step, what, budget, *best(fn, args.repeat))
                for step, what, budget, fn in steps(args.steps, Path(folder))]
    width = max([len(r[1]) for r in rows] + [4])
    print(f"{'step':<9} {'what':<{width}} {'wall s':>7} {'cpu s':>7} {'budget s':>8}  within")
    for step, what, budget, wall, cpu in rows:
        print(f"{step:<9} {what:<{width}} {wall:>7.3f} {cpu:>7.3f} {budget:>8.1f}  {'yes' if wall <= budget else 'NO'}")


if __name__ == "__main__":
    main()
