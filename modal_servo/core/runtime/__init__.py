"""
The runtime: one servo tick, the session around it, its status.

ShapeServo turns a cloud and the grasp poses into twists (servo), inside the safety limits
(safety) and the convergence latch (convergence); the session a node wraps around it (session);
the typed configuration (config); the status it reports (status); staged tasks (task); stored
goals (goal_store); the baseline laws (baselines).
"""

from .config import ServoConfig
from .servo import ServoOutput, ShapeServo
from .session import ServoSession
from .status import HoldReason, Holding, Mode, Status

__all__ = [
    "HoldReason",
    "Holding",
    "Mode",
    "ServoConfig",
    "ServoOutput",
    "ServoSession",
    "ShapeServo",
    "Status",
]
