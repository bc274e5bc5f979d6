"""
The control laws and what they read.

The paper's adaptive robust law and the noise-floor law (controller, adaptation), the
local-Jacobian refinement (local_jacobian), the feature-noise estimate (feature_noise), the
measurement gate (gate), and the position features that drive the noise-floor law's grasps
(position_features: regions, surface_residuals).
"""

from .controller import AdaptiveRobustController, ControllerGains, LoopCalibration, Phase
from .gate import GateParams, MeasurementGate
from .local_jacobian import LocalJacobianController, LocalJacobianParams
from .position_features import PositionFeatureParams, PositionFeatures

__all__ = [
    "AdaptiveRobustController",
    "ControllerGains",
    "GateParams",
    "LocalJacobianController",
    "LocalJacobianParams",
    "LoopCalibration",
    "MeasurementGate",
    "Phase",
    "PositionFeatureParams",
    "PositionFeatures",
]
