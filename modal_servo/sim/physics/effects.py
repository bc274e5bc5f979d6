"""
What a real cell adds between the simulated camera, the servo and the arm.

- the point stream: the ray-cast points as they are, a random 50-100 % subset redrawn every frame
  (a flickering segmentation mask, a random sampling filter), or a voxel grid (one centroid per
  occupied voxel, as a PCL/Open3D voxel filter gives);
- cloud latency: each cloud reaches the servo a whole number of control periods late;
- the robot: tracks the commanded linear velocity with a first-order lag and a per-axis gain error.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

STREAMS = ("raycast", "subset", "voxel")


@dataclass(frozen=True)
class CellEffects:
    stream: str = "raycast"  # one of STREAMS
    subset_min: float = 0.5  # subset: each frame keeps a fraction drawn from [subset_min, 1]
    voxel_size: float = 0.005  # voxel: grid spacing (m, camera frame)
    latency_ticks: int = 0  # clouds arrive this many control periods late
    robot_lag: float = 0.0  # s, time constant of the robot's velocity tracking
    robot_gain: tuple = (1.0, 1.0, 1.0)  # realised / commanded linear velocity, per base axis

    def __post_init__(self):
        if self.stream not in STREAMS:
            raise ValueError(f"effects.stream must be one of {STREAMS}, got {self.stream!r}")
        if not (
            0.0 < self.subset_min <= 1.0
            and self.voxel_size > 0
            and self.latency_ticks >= 0
            and self.robot_lag >= 0
        ):
            raise ValueError(f"effects out of range: {self}")


class EffectsRuntime:
    """The state of CellEffects during one run (delayed clouds, the robot's realised velocity)."""

    def __init__(self, effects: CellEffects, k: int, seed: int = 0):
        self.e = effects
        self.rng = np.random.default_rng(seed + 11)
        self.queue = deque(maxlen=effects.latency_ticks + 1)
        self.velocity = np.zeros((k, 6))  # realised twist per gripper

    def stream(self, points_cam: np.ndarray, pixels: np.ndarray):
        """(l, 3) camera-frame points and their pixels as the stream delivers them."""
        e = self.e
        if e.stream == "subset" and len(points_cam):
            keep = self.rng.random(len(points_cam)) < self.rng.uniform(e.subset_min, 1.0)
            return points_cam[keep], pixels[keep]
        if e.stream == "voxel" and len(points_cam):
            keys = np.floor(points_cam / e.voxel_size).astype(np.int64)
            _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
            inverse = inverse.ravel()
            count = np.bincount(inverse)
            centroid = (
                np.stack([np.bincount(inverse, weights=points_cam[:, i]) for i in range(3)], 1)
                / count[:, None]
            )
            return centroid, pixels[first]  # a voxel keeps the pixel of one of its points
        return points_cam, pixels

    def delayed(self, observation):
        """Return the observation that reaches the servo now (oldest of the last latency+1)."""
        self.queue.append(observation)
        return self.queue[0]

    def actuate(self, twists: np.ndarray, dt: float) -> np.ndarray:
        """(k, 6) commanded -> realised twists after one period of lag, with the per-axis gain."""
        a = 1.0 if self.e.robot_lag <= 0 else 1.0 - np.exp(-dt / self.e.robot_lag)
        target = np.array(twists, dtype=float)
        target[:, :3] *= np.asarray(self.e.robot_gain, float)
        self.velocity = self.velocity + a * (target - self.velocity)
        return self.velocity.copy()
