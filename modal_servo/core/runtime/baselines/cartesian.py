"""
Baseline of the paper's 6.2.2.

Cartesian point features with a diminishing-rigidity Jacobian (Berenson 2013). It needs point
correspondences, which the simulated camera's fixed pixel lattice provides (points at the same
pixel in the goal and the current frame); the modal controller needs none.
"""

from __future__ import annotations

import numpy as np

from ..safety import clamp_twists


class CartesianDiminishingRigidity:
    """
    v = -k_b J^+ (x(p) - x*(p)).

    J_j = exp(-k_r |x_j - r|) I_3 for every corresponding point j.
    """

    def __init__(
        self,
        goal_points: np.ndarray,
        goal_pixels: np.ndarray,
        values: dict,
        gain: float = 1.0,
        rigidity: float = 20.0,
    ):
        order = np.argsort(goal_pixels)
        self.goal_pixels = np.asarray(goal_pixels)[order]  # (l*,) sorted pixel ids
        self.goal_points = np.asarray(goal_points, float)[order]  # (l*, 3)
        self.gain = gain  # k_b, 1/s
        self.rigidity = rigidity  # k_r, 1/m
        self.max_linear = values["safety.max_linear_speed"]
        self.max_angular = values["safety.max_angular_speed"]

    def step(self, points: np.ndarray, pixels: np.ndarray, ee_poses: np.ndarray):
        """-> (twists (k, 6), ||x - x*||, same (no filter), holding reason)."""
        k = len(ee_poses)
        idx = np.clip(np.searchsorted(self.goal_pixels, pixels), 0, len(self.goal_pixels) - 1)
        paired = self.goal_pixels[idx] == pixels  # points whose pixel the goal also saw
        if paired.sum() < 3:
            return np.zeros((k, 6)), float("nan"), float("nan"), "too few corresponding points"
        x, x_star = points[paired], self.goal_points[idx[paired]]
        r = ee_poses[:, :3, 3]
        w = np.exp(-self.rigidity * np.linalg.norm(x[:, None, :] - r[None], axis=2))  # (n, k)
        J = np.einsum("nk,ij->nikj", w, np.eye(3)).reshape(3 * len(x), 3 * k)
        err = (x - x_star).ravel()
        v = -self.gain * np.linalg.pinv(J) @ err
        twists = np.concatenate([v.reshape(k, 3), np.zeros((k, 3))], axis=1)
        norm = float(np.linalg.norm(err) / np.sqrt(len(x)))
        return clamp_twists(twists, self.max_linear, self.max_angular), norm, norm, ""
