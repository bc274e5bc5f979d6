"""Adaptive robust (ISS) shape-servo controller (paper Section 5, METHOD.md 6).

Discrete at rate f with one tick dt = 1/f seconds:
    z      <- (1 - q) z + q e_s                     (backward Euler of z = -k zdot + e_s, q = 1/(1+k))
    v      =  -k_s H W^T z - k_d H W^T e_s          (W = diag(theta) A^-1)
    theta  <- Proj[theta - dt Gamma^-1 Y^T e_s],    Y = diag(A^-1 H^T (-v_applied))
The regressor uses the velocity actually applied after saturation, so a saturated command adapts
only by what the robot really did (no wind-up), and theta is projected onto [theta_min, theta_max]
so that no mode's command can flip sign.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class ControllerGains:
    k_s: float = 4.0  # nominal dynamic-state feedback gain
    k: float = 0.65  # smoothing constant k = (1 - q) / q
    k_d: float = 0.1  # robust (dissipating) gain
    gamma: float = 800.0  # adaptation gain Gamma (scalar, positive)
    theta_min: float = 0.05  # projection interval of theta_hat
    theta_max: float = 20.0
    adaptive: bool = True  # False: theta fixed at 1
    robust: bool = True  # False: no robust term and no dynamic extension (paper 6.2.3)

    def __post_init__(self):
        for name in ("k_s", "gamma"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"controller.{name} must be positive and finite, got {getattr(self, name)}")
        if not (np.isfinite(self.k) and self.k >= 0):
            raise ValueError(f"controller.k must be >= 0 (q = 1/(1+k) in (0, 1]), got {self.k}")
        if not (np.isfinite(self.k_d) and self.k_d >= 0):
            raise ValueError(f"controller.k_d must be >= 0, got {self.k_d}")
        if not (0 < self.theta_min <= 1.0 <= self.theta_max):
            raise ValueError(
                f"controller.theta_min/theta_max must satisfy 0 < theta_min <= 1 <= theta_max, "
                f"got {self.theta_min}, {self.theta_max}"
            )

    @property
    def q(self) -> float:
        return 1.0 / (1.0 + self.k)


@dataclass
class ControllerState:
    s: np.ndarray  # (m,) current features
    s_star: np.ndarray  # (m,) desired features
    e_s: np.ndarray  # (m,)
    z: np.ndarray  # (m,) dynamic extension
    theta: np.ndarray  # (m,) adapted modal parameters
    v: np.ndarray  # (3k,) or (6k,) applied command (graph frame)
    saturation: float = 1.0  # factor applied to the raw command (1: not saturated)
    converged: bool = False
    phase: str = "paper"  # controller.law = local_jacobian: 'paper' | 'probe' | 'step' | 'polish' | 'done'


@dataclass
class ConvergenceRule:
    """Converged when the filtered error ||z|| < rel_tol ||e_s(t0)|| (or < abs_tol) and the raw
    command speed is below speed_tol, for `hold_ticks` consecutive ticks."""

    rel_tol: float = 0.1
    abs_tol: float = 0.0
    speed_tol: float = 0.05  # m/s
    hold_ticks: int = 15
    _count: int = field(default=0, repr=False)

    def update(self, e_norm: float, e0_norm: float, speed: float) -> bool:
        small = e_norm <= max(self.rel_tol * e0_norm, self.abs_tol)
        self._count = self._count + 1 if (small and speed <= self.speed_tol) else 0
        return self._count >= self.hold_ticks

    def reset(self):
        self._count = 0


class AdaptiveRobustController:
    """Velocity of the k manipulation points from feature errors.

    H: (3k, m), or (6k, m) with rotation=True, feature inversion; A: (m,) diagonal of K~ + I6; rate_hz: control rate.
    speed limits apply per manipulation point (linear m/s, angular rad/s); the whole command is
    scaled by one factor so its direction is kept.
    """

    def __init__(self, H: np.ndarray, A: np.ndarray, s_star: np.ndarray, gains: ControllerGains,
                 rate_hz: float, max_linear_speed: float = 0.02, max_angular_speed: float = 0.2,
                 convergence: ConvergenceRule | None = None, rotation: bool = False):
        H = np.asarray(H, dtype=float)
        if H.ndim != 2 or H.shape[1] != len(A) or H.shape[0] % 3:
            raise ValueError(f"H must be (3k or 6k, m) with m = {len(A)}, got {H.shape}")
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"controller.rate_hz must be positive, got {rate_hz}")
        self.H = H
        self.A = np.asarray(A, dtype=float)
        self.gains = gains
        self.dt = 1.0 / rate_hz
        self.max_linear_speed = float(max_linear_speed)
        self.max_angular_speed = float(max_angular_speed)
        self.convergence = convergence or ConvergenceRule()
        self.rows_per_point = 6 if rotation else 3
        if H.shape[0] % self.rows_per_point:
            raise ValueError(f"H has {H.shape[0]} rows, not a multiple of {self.rows_per_point}")
        self.s_star = np.asarray(s_star, dtype=float).copy()
        self.reset()

    def reset(self):
        m = len(self.A)
        self.theta = np.ones(m)
        self.z = None
        self.e0_norm = None
        self.convergence.reset()
        self.state = None

    def set_goal(self, s_star: np.ndarray):
        self.s_star = np.asarray(s_star, dtype=float).copy()
        self.reset()

    def resume_threshold(self) -> float:
        """||z|| at which a converged servo is disturbed enough to move again (x resume_factor)."""
        return self.convergence.rel_tol * self.e0_norm

    def resume(self):
        """Servo again after convergence (a disturbance)."""
        self.convergence.reset()

    def predicted_rate(self, v: np.ndarray) -> np.ndarray:
        """(m,) feature rate the law's model predicts for the command v: W H^T v."""
        return self.theta / self.A * (self.H.T @ v)

    def _update_z(self, e: np.ndarray):
        """The dynamic extension z <- (1 - q) z + q e; z = e at the first tick and without the robust terms."""
        if self.z is None or not self.gains.robust:
            self.z = e.copy()
        else:
            self.z = (1.0 - self.gains.q) * self.z + self.gains.q * e

    def _saturate(self, v: np.ndarray) -> tuple[np.ndarray, float]:
        per = v.reshape(-1, self.rows_per_point)
        lin = np.linalg.norm(per[:, :3], axis=1).max()
        factor = 1.0
        if lin > self.max_linear_speed:
            factor = self.max_linear_speed / lin
        if self.rows_per_point == 6:
            ang = np.linalg.norm(per[:, 3:], axis=1).max()
            if ang * factor > self.max_angular_speed:
                factor = self.max_angular_speed / ang
        return v * factor, factor

    def step(self, s: np.ndarray, adapt: bool = True, grasp: np.ndarray | None = None) -> ControllerState:
        """One control tick with features s (m,); returns the state with the applied command v.
        grasp: (3k,) manipulation points in the graph frame, unused by the paper's law."""
        s = np.asarray(s, dtype=float)
        e = s - self.s_star
        g = self.gains
        self._update_z(e)
        if self.e0_norm is None:
            self.e0_norm = max(float(np.linalg.norm(e)), 1e-12)
        wt = self.theta / self.A  # diagonal of W^T
        feedback = g.k_s * wt * self.z + (g.k_d * wt * e if g.robust else 0.0)
        v_raw = -self.H @ feedback
        if not np.all(np.isfinite(v_raw)):
            v_raw = np.zeros_like(v_raw)
        v, factor = self._saturate(v_raw)
        if adapt and g.adaptive:
            Y = (self.H.T @ (-v)) / self.A  # diagonal of the regressor
            self.theta = np.clip(self.theta - self.dt / g.gamma * Y * e, g.theta_min, g.theta_max)
        speed = float(np.linalg.norm(v_raw.reshape(-1, self.rows_per_point)[:, :3], axis=1).max())
        converged = self.convergence.update(float(np.linalg.norm(self.z)), self.e0_norm, speed)
        self.state = ControllerState(s, self.s_star, e, self.z.copy(), self.theta.copy(), v, factor, converged)
        return self.state
