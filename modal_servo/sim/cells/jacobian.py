"""
Conditioning: can the features see a scenario's deformation, and does the paper's law converge.

Simulation only (it moves the simulated grasps to measure): the feature Jacobian J (m, 3k) at the
goal by central differences of noise-free clouds, the features' noise covariance from noisy frames
at the goal, and from them
- the noise-whitened singular values of J: feature change per cm of grasp motion in units of one
  frame's noise, weakest last (below ~1 the features cannot tell that motion from noise);
- the eigenvalues of the paper's closed loop H W^T J (3k, 3k): the rate of each motion direction
  per unit k_s; a real part near zero (relative to the largest) converges that slowly, a negative
  one drifts away.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...core.runtime.config import ServoConfig
from ...core.model.frames import transform_points
from ...core.runtime.servo import ShapeServo
from .loop import make_goal
from .scenario import Scenario


@dataclass
class Conditioning:
    jacobian: np.ndarray  # (m, 3k) feature change per metre of grasp motion, base frame
    snr_per_cm: np.ndarray  # (3k,) whitened singular values x 0.01 m, descending
    weakest_motion: np.ndarray  # (k, 3) unit grasp motion (base frame) the features see least
    loop_eigenvalues: np.ndarray  # (3k,) complex, eig(H W^T J) in graph frame, ascending real part

    def summary(self) -> dict:
        ev = self.loop_eigenvalues
        return {
            "snr_per_cm": self.snr_per_cm.tolist(),
            "weakest_motion": self.weakest_motion.tolist(),
            "loop_eigenvalues_real": ev.real.tolist(),
            "loop_eigenvalues_imag": ev.imag.tolist(),
            "loop_real_min_over_max": float(ev.real.min() / np.abs(ev).max()),
        }


def _translation_servo(scenario: Scenario, servo_values, noise_frames: int) -> ShapeServo:
    """Return the scenario's servo (translations only), checked to have noise frames enough."""
    values = dict(scenario.servo)
    values.update(servo_values or {})
    if values.get("controller.rotation"):
        raise ValueError(
            "measure_conditioning: translations only, set controller.rotation to false"
        )
    servo = ShapeServo(ServoConfig.from_values(values))
    m = servo.graph.num_modes
    if noise_frames < 2 * m:
        raise ValueError(
            f"measure_conditioning: noise_frames ({noise_frames}) must be at least twice the "
            f"number of features ({m}) for a full-rank noise covariance"
        )
    return servo


def measure_conditioning(
    scenario: Scenario,
    servo_values: dict | None = None,
    step: float = 0.002,
    noise_frames: int = 60,
    progress=None,
) -> Conditioning:
    """
    J at the scenario's goal grasp positions (central differences of +-step m per coordinate).

    The noise covariance from noise_frames noisy clouds there (at least twice the feature count).
    """
    servo = _translation_servo(scenario, servo_values, noise_frames)
    cell = scenario.make_cell()
    goal = make_goal(cell, scenario)
    rotations = scenario.goal_poses(cell)[1]  # None, or the goal's gripper rotations (k, 3, 3)
    T = cell.camera_to_base
    k = len(cell.grippers)
    servo.set_goal(goal.cloud_base)
    servo.start(
        transform_points(T, cell.observe()[0]),
        np.stack([cell.gripper_pose(i) for i in range(k)]),
        cell.camera.spec.position,
    )

    def place(positions):
        cell.reset()
        cell.move_grippers_to(positions, rotations, steps=8)

    def features(noise: bool):
        return servo.features(transform_points(T, cell.observe(noise=noise)[0]))

    columns = []
    for j in range(3 * k):
        delta = np.zeros(3 * k)
        delta[j] = step
        delta = delta.reshape(k, 3)
        place(goal.grasp_positions + delta)
        plus = features(noise=False)
        place(goal.grasp_positions - delta)
        columns.append((plus - features(noise=False)) / (2 * step))
        if progress is not None:
            progress((j + 1) / (3 * k + 1), f"grasp coordinate {j + 1} of {3 * k}")
    J = np.stack(columns, axis=1)
    place(goal.grasp_positions)
    frames = np.stack([features(noise=True) for _ in range(noise_frames)])
    frames -= frames.mean(axis=0)
    covariance = frames.T @ frames / noise_frames
    whitened = np.linalg.solve(np.linalg.cholesky(covariance), J)
    _, sv, vt = np.linalg.svd(whitened, full_matrices=False)
    ctl = servo.controller
    J_graph = J @ np.kron(np.eye(k), servo.graph_to_base[:3, :3])  # per graph-frame motion
    ev = np.linalg.eigvals(ctl.H @ ((ctl.theta / ctl.A)[:, None] * J_graph))
    if progress is not None:
        progress(1.0, "done")
    return Conditioning(J, 0.01 * sv, vt[-1].reshape(k, 3), ev[np.argsort(ev.real)])
