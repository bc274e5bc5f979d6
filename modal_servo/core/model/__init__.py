"""
The model: the modal graph, its features of a cloud, frames and shape metrics.

graph, tetmesh, superquadric and fit build the graph of a superquadric; features computes the
modal features of a point cloud; frames holds rigid frames; metrics the shape errors.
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
