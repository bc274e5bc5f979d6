"""
The runtime: ShapeServo, one control tick from a cloud and the grasp poses to twists (servo); the
session a node wraps around it (session); the typed configuration (config); the status it
reports (status); staged tasks (task); stored goals (goal_store); the baseline laws (baselines).
"""

from .config import ServoConfig
from .servo import ServoOutput, ShapeServo
from .session import ServoSession
from .status import Hold, Holding, Mode, Status

__all__ = [
    "Hold",
    "Holding",
    "Mode",
    "ServoConfig",
    "ServoOutput",
    "ServoSession",
    "ShapeServo",
    "Status",
]
