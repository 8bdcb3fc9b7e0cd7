"""Domains for weights: validation, inside tests, and meshing with the handles embedded.

2-D shapes are triangulated with Triangle (:func:`triangulate_outline`,
:func:`remesh_2d`), clean closed 3-D surfaces tetrahedralized with TetGen
(:func:`tetrahedralize_surface`), any other triangle soup given a volume
carved by winding numbers (:func:`carve_volume`, on :func:`clean_soup` and
the queries of :class:`TriangleTree`) or weighted on its own triangles
(:func:`surface_mesh`); :func:`prepare_domain` picks the right one for a
loaded mesh, as its :class:`MeshingOptions` say. Pictures become outlines
with :func:`foreground_mask` and :func:`trace_silhouette`.
"""
from .carve import CarvedVolume, carve_volume
from .embed import HandleSamples, clip_to_inside, handle_samples
from .inside import even_odd_inside_2d, winding_number, winding_number_2d
from .options import DOMAINS, MeshingOptions, meshing_options
from .prepare import Domain, prepare_domain
from .soup import Soup, clean_soup
from .surface import SurfaceMesh, surface_mesh
from .transfer import closest_point_rows, locate_in_tetrahedra
from .triangle_tree import TriangleTree, fast_winding_number, self_intersecting_pairs, triangles_intersect
from .silhouette import Silhouette, foreground_mask, parse_colour, trace_silhouette
from .tetrahedralize import TetMesh, check_tetgen_switches, tetrahedralize_surface
from .triangulate import remesh_2d, triangulate_outline
from .validate import (boundary_edges, boundary_loops, check_closed_surface, orient_triangles_2d,
                       validate_mesh)

__all__ = [
    "DOMAINS", "CarvedVolume", "HandleSamples", "Soup", "SurfaceMesh", "TriangleTree", "carve_volume",
    "clean_soup", "clip_to_inside", "closest_point_rows", "fast_winding_number", "handle_samples",
    "locate_in_tetrahedra", "self_intersecting_pairs", "surface_mesh", "triangles_intersect",
    "Domain", "MeshingOptions", "meshing_options", "Silhouette", "TetMesh", "boundary_edges", "check_tetgen_switches", "boundary_loops",
    "check_closed_surface", "foreground_mask", "parse_colour", "trace_silhouette",
    "even_odd_inside_2d", "orient_triangles_2d", "prepare_domain", "remesh_2d",
    "tetrahedralize_surface", "triangulate_outline", "validate_mesh", "winding_number",
    "winding_number_2d",
]
