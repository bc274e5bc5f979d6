"""
The model: the modal graph of a superquadric (graph, tetmesh, superquadric, fit), its features of
a point cloud (features), rigid frames (frames) and shape metrics (metrics).
"""

from .features import FeatureError, FeatureExtractor, FeatureResult, PropagationParams
from .graph import GraphSpec, ModalGraph, build_graph
from .metrics import chamfer_distance

__all__ = [
    "FeatureError",
    "FeatureExtractor",
    "FeatureResult",
    "GraphSpec",
    "ModalGraph",
    "PropagationParams",
    "build_graph",
    "chamfer_distance",
]
