"""Weight methods, all with the same call: ``method(V, T, b, bc, ...) -> WeightsResult``."""
from .bbw import bounded_biharmonic_weights
from .harmonic import biharmonic_weights, harmonic_weights, k_harmonic_weights
from .problem import WeightProblem
from .result import WeightsResult

METHODS = ("bbw", "harmonic", "biharmonic")

__all__ = ["METHODS", "WeightProblem", "WeightsResult", "biharmonic_weights", "bounded_biharmonic_weights",
           "harmonic_weights", "k_harmonic_weights"]
