"""meshformer: differentiable 2D triangle meshes from Rust.

Modules: :mod:`meshformer.raster` (soft silhouette, soft IoU, coverage mask),
:mod:`meshformer.delaunay` (triangulation and face scores), :mod:`meshformer.metrics`
(Knupp's shape), :mod:`meshformer.mesh` (the three meshers), :mod:`meshformer.model` (the
shipped mesh transformer) and :mod:`meshformer.torch` (the same as PyTorch operators; needs
the ``torch`` extra and imports torch only there).
"""

from . import delaunay, metrics, model, raster
from .mesh import mesh_image

__all__ = ["delaunay", "metrics", "model", "raster", "mesh_image"]
