"""Figures of weight fields (matplotlib, imported lazily); never imported by the core.

See :mod:`bbweights.viz.figures`.
"""
from .figures import boundary_faces, plot_weights_2d, plot_weights_3d

__all__ = ["plot_weights_2d", "plot_weights_3d", "boundary_faces"]
