"""
GraspOracle: moves each grasp straight to where it was when the goal was recorded.

Simulation truth, not a servo: no shape is sensed. It tells whether a sweep goal is reachable by
the grasp positions alone. Goals are made by moving the grasps and back; a slender object that
buckles can take another shape at the same grasp positions when it comes there again, and no
law that commands grasp positions can then reach the goal's shape.
"""

from __future__ import annotations

import numpy as np

from ...core.runtime.safety import clamp_twists


class GraspOracle:
    """
    Twist (k, 6) = gain (goal - grasp) on the linear part, capped at max_linear_speed.

    With goal_rotations (k, 3, 3), also gain x the rotation vector from each gripper's
    orientation to its goal's on the angular part.
    """

    def __init__(
        self,
        goal_grasps: np.ndarray,
        max_linear_speed: float,
        gain: float = 3.0,
        goal_rotations: np.ndarray | None = None,
    ):
        self.goal = np.asarray(goal_grasps, float).reshape(-1, 3)  # (k, 3) m, base frame
        self.goal_rotations = goal_rotations  # (k, 3, 3) or None
        self.max_linear_speed = float(max_linear_speed)  # m/s
        self.gain = float(gain)  # 1/s

    def twists(self, grasps: np.ndarray, rotations: np.ndarray | None = None) -> np.ndarray:
        """(k, 6) base-frame twists for the grasps at (k, 3) m, turned by rotations (k, 3, 3)."""
        out = np.zeros((len(self.goal), 6))
        out[:, :3] = self.gain * (self.goal - np.asarray(grasps, float).reshape(-1, 3))
        if self.goal_rotations is not None and rotations is not None:
            from scipy.spatial.transform import Rotation

            error = np.einsum("kij,klj->kil", self.goal_rotations, np.asarray(rotations))
            out[:, 3:] = self.gain * Rotation.from_matrix(error).as_rotvec()
        return clamp_twists(out, self.max_linear_speed, np.inf)
