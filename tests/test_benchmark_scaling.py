"""benchmarks/scaling.py's mesh calibration: the nearest vertex count, or at least the target."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np


def load_scaling():
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "scaling.py"
    spec = importlib.util.spec_from_file_location("scaling_benchmark", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def fake_mesher(made):
    def make(bound):  # a mesher whose vertex count is 1e7 / bound
        made.append(bound)
        return np.zeros((int(round(1e7 / bound)), 3)), None
    return make


def test_calibration_takes_the_nearest_count_or_at_least_the_target():
    scaling = load_scaling()
    made = []
    nearest = scaling.calibrate(fake_mesher(made), 100_000, guess=1e7 / 95_000)
    assert len(nearest[0]) == 95_000 and len(made) == 1  # within tolerance of the target: accepted
    made = []
    enough = scaling.calibrate(fake_mesher(made), 100_000, guess=1e7 / 95_000, at_least=True)
    assert 100_000 <= len(enough[0]) <= (1 + scaling.SIZE_TOLERANCE) * 100_000
    assert len(made) == 2
    # A mesher that never reaches the target: the largest mesh made stands in.
    capped = scaling.calibrate(lambda bound: (np.zeros((min(int(1e7 / bound), 90_000), 3)), None), 100_000,
                               guess=1e7 / 50_000, at_least=True)
    assert len(capped[0]) == 90_000
