"""
Adaptive robust (ISS) shape-servo controller (paper Section 5, docs/method.md 6).

Discrete at rate f with one tick dt = 1/f seconds: z      <- (1 - q) z + q e_s
(backward Euler of z = -k zdot + e_s, q = 1/(1+k)) v      =  -k_s H W^T z - k_d H W^T e_s
(W = diag(theta) A^-1) theta  <- Proj[theta - dt Gamma^-1 Y^T e_s],    Y = diag(A^-1 H^T
(-v_applied)) The regressor uses the velocity actually applied after saturation, so a saturated
command adapts only by what the robot really did (no wind-up), and theta is projected onto
[theta_min, theta_max] so that no mode's command can flip sign.

controller.law = noise_floor (the default; `LoopCalibration`, not in the paper) keeps this law and
changes what a user's cell needs:
- the gains are a closed-loop time constant: k_s and k_d are scaled together so that the model's
  fastest feature rate, (k_s + k_d) sigma_max(H W^T)^2, is 1 / time_constant, whatever the
  graph's size, mass and stiffness scale or the object's size;
- theta adapts by estimate (adaptation.py, the default): it is fitted to how fast the features
  really moved under the commands applied, and the gains above follow it, so that a cell that
  responds 0.3x as fast as the model gets about 1 / 0.3 the command (adaptation = paper: the
  paper's update, inert at these features' scale);
- the command vanishes at the noise floor: with sigma the features' one-frame noise, estimated
  online (feature_noise.py) and sigma_z that of the filter z, the command is scaled by the
  positive-part James-Stein factor (1 - noise_threshold / rho)+, rho = mean((z / sigma_z)^2), so
  an error that is all noise (rho about 1) moves nothing, and convergence is rho, averaged over
  average_time, staying <= converge_noise for converge_ticks ticks;
- with region_weights (k, K), K position features (3 coordinates each: the goal-region means,
  regions.py, and the surface residuals, surface_residuals.py; position_features.py) are servoed
  too: they follow the m modal features in s (and count in rho), and every manipulation point
  moves against its row's weighted sum of their errors at 1 / region_time_constant, scaled by
  the same noise factor. The modal term then runs always, never, or only while the regions' own
  rho, averaged, is at most converge_noise (off again above twice that): modal_term. With
  residual_guard, the region part of a point's pull may slow its own residual's pull but not
  reverse it (the component against it is cut);
- with rotation (6 rows per point) and position features, every point also turns against its
  error's rotation at 1 / rotation_time_constant: turn_share x its surface turn (a point-to-plane
  fit near it, surface_residuals.py) plus the rest x the region means' best-fit rotation
  (_rotation_pull), through the learnt turn gain (_turn_gain) and the turn weights of what the
  goal surface near it can show (controller.turn_visibility); a point whose goal patch is a strip
  (turn_strips, controller.strip_ratio) also turns against the region means' rotation by
  (I - G_sym), where its surface turn has not followed the gripper; the paper's law turns along its
  modal rotation rows (7.3.7);
- with stall_travel > 0, a law moving without progress stops: once a manipulation point is
  stall_travel from where it was when rho, averaged, last fell by 10 % (and 2 average_times have
  passed since), the state says `stalled`, ShapeServo holds still as when converged, and servoes
  again when rho grows beyond resume_factor^2 x that plateau.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from .adaptation import ThetaEstimate
from .feature_noise import FeatureNoise
from ..model.frames import turn_angles
from .surface_residuals import solve_seen
from ..params import DEFAULTS
from ..params.schema import ADAPTATIONS


class Phase(str, Enum):
    """The control law's phase (controller.law = local_jacobian moves through them)."""

    PAPER = "paper"
    PROBE = "probe"
    STEP = "step"
    POLISH = "polish"
    DONE = "done"


TURN_STEP = np.radians(1.0)  # rad of end-effector turn behind one step of the turn gain
TURN_LEARNING = 0.5  # share of a turn-gain step taken
ROTATION_OBSERVABLE = 0.05  # region rotations about axes with less inertia than this share: unseen
MAX_SPEEDUP = 2.0  # adaptation = estimate: at most this x the command theta = 1 gives
RESUME_TIME = 0.5  # s the error must stay beyond the resume level to servo again
GRASP_CONVERGE = 2.0  # converged only while every point's share of rho is within this x the bound


@dataclass(frozen=True)
class ControllerGains:
    k_s: float = DEFAULTS["controller.k_s"]
    k: float = DEFAULTS["controller.k"]
    k_d: float = DEFAULTS["controller.k_d"]
    gamma: float = DEFAULTS["controller.gamma"]
    theta_min: float = DEFAULTS["controller.theta_min"]
    theta_max: float = DEFAULTS["controller.theta_max"]
    adaptive: bool = True  # False: theta fixed at 1
    robust: bool = True  # False: no robust term and no dynamic extension (paper 6.2.3)

    def __post_init__(self):
        for name in ("k_s", "gamma"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(
                    f"controller.{name} must be positive and finite, got {getattr(self, name)}"
                )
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


@dataclass(frozen=True)
class LoopCalibration:
    """
    controller.law = noise_floor.

    Gains from a time constant, command and convergence at the noise floor.
    """

    time_constant: float = DEFAULTS["controller.time_constant"]
    noise_threshold: float = DEFAULTS["controller.noise_threshold"]
    converge_noise: float = DEFAULTS["controller.converge_noise"]
    average_time: float = 1.0  # s
    noise_window: int = 60  # ticks of second differences behind the noise estimate
    region_time_constant: float = DEFAULTS["controller.region_time_constant"]
    modal_term: str = DEFAULTS["controller.modal_term"]
    stall_travel: float = DEFAULTS["controller.stall_travel"]
    residual_guard: bool = DEFAULTS["controller.residual_guard"]
    rotation_time_constant: float = DEFAULTS["controller.rotation_time_constant"]
    turn_share: float = DEFAULTS["controller.turn_share"]
    adaptation: str = DEFAULTS["controller.adaptation"]

    def __post_init__(self):
        if self.adaptation not in ADAPTATIONS:
            raise ValueError(
                f"controller.adaptation must be 'estimate' or 'paper', got {self.adaptation!r}"
            )
        for name in ("time_constant", "region_time_constant", "rotation_time_constant"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"controller.{name} must be positive, got {value}")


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
    stalled: bool = False  # noise-floor law: moved stall_travel since rho last fell 10 %
    # noise-floor law: mean((z / sigma_z)^2), 1 at the noise floor
    noise_ratio: float = float("nan")
    phase: Phase = Phase.PAPER  # controller.law = local_jacobian moves through the phases
    fault: str | None = None  # why the law reset itself this tick (a non-finite state)


@dataclass
class ConvergenceRule:
    """
    Convergence of the paper's law.

    Converged when the filtered error ||z|| < rel_tol ||e_s(t0)|| (or < abs_tol) and the raw
    command speed is below speed_tol, for `hold_ticks` consecutive ticks.
    """

    rel_tol: float = DEFAULTS["controller.converge_rel_tol"]
    abs_tol: float = 0.0
    speed_tol: float = DEFAULTS["controller.converge_speed"]  # m/s
    hold_ticks: int = DEFAULTS["controller.converge_ticks"]
    _count: int = field(default=0, repr=False)

    def update(self, e_norm: float, e0_norm: float, speed: float) -> bool:
        small = e_norm <= max(self.rel_tol * e0_norm, self.abs_tol)
        return self.count(small and speed <= self.speed_tol)

    def count(self, small: bool) -> bool:
        """
        One tick whose error is small (or not).

        Converged after hold_ticks small ones in a row.
        """
        self._count = self._count + 1 if small else 0
        return self._count >= self.hold_ticks

    def reset(self):
        self._count = 0


def _checked_inversion(H, A, rate_hz: float, rows_per_point: int) -> np.ndarray:
    """Return H (3k or 6k, m) as floats; ValueError naming what does not fit A (m,) or the rate."""
    H = np.asarray(H, dtype=float)
    if H.ndim != 2 or H.shape[1] != len(A) or H.shape[0] % 3:
        raise ValueError(f"H must be (3k or 6k, m) with m = {len(A)}, got {H.shape}")
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"controller.rate_hz must be positive, got {rate_hz}")
    if H.shape[0] % rows_per_point:
        raise ValueError(f"H has {H.shape[0]} rows, not a multiple of {rows_per_point}")
    return H


class AdaptiveRobustController:
    """
    Velocity of the k manipulation points from feature errors.

    H: (3k, m), or (6k, m) with rotation=True, feature inversion; A: (m,) diagonal of K~ + I6;
    rate_hz: control rate. speed limits apply per manipulation point (linear m/s, angular rad/s);
    the whole command is scaled by one factor so its direction is kept.
    """

    def __init__(
        self,
        H: np.ndarray,
        A: np.ndarray,
        s_star: np.ndarray,
        gains: ControllerGains,
        rate_hz: float,
        max_linear_speed: float = DEFAULTS["safety.max_linear_speed"],
        max_angular_speed: float = DEFAULTS["safety.max_angular_speed"],
        convergence: ConvergenceRule | None = None,
        rotation: bool = DEFAULTS["controller.rotation"],
        calibration: LoopCalibration | None = None,
        region_weights: np.ndarray | None = None,
        residual_points: int = 0,
        grasp_offsets: np.ndarray | None = None,
        turn_points: int = 0,
        turn_strips: np.ndarray | None = None,
    ):
        self.rows_per_point = 6 if rotation else 3
        H = _checked_inversion(H, A, rate_hz, self.rows_per_point)
        if region_weights is not None and calibration is None:
            raise ValueError(
                "region features need the noise-floor law (controller.law = noise_floor)"
            )
        self.H, self.A = H, np.asarray(A, dtype=float)
        self.gains = gains
        self.dt = 1.0 / rate_hz
        self.max_linear_speed = float(max_linear_speed)
        self.max_angular_speed = float(max_angular_speed)
        self.speed_scale = 1.0  # this tick's share of both caps, in [0, 1] (the cloud's age)
        self.convergence = convergence or ConvergenceRule()
        self.calibration = calibration
        # (k, K) each manipulation point's weights of the K position features
        self.region_weights = None if region_weights is None else np.asarray(region_weights, float)
        # the last residual_points of the K position features are the points' own surface
        # residuals (the rest region means); after the K come turn_points surface turns (rad)
        self.residual_points, self.turn_points = int(residual_points), int(turn_points)
        # (k,) points whose goal patch is a strip: the region means' turn backs their surface turn
        self.turn_strips = np.asarray([] if turn_strips is None else turn_strips, bool)
        self.modal_term = "always" if calibration is None else calibration.modal_term
        # u_gamma(r, t0) (k, 3), m: each manipulation point minus its projection on the graph;
        # with rotation, the graph point's velocity is converted to the manipulation point's
        points = H.shape[0] // self.rows_per_point
        self.grasp_offsets = np.zeros((points, 3)) if grasp_offsets is None else np.asarray(
            grasp_offsets, float).reshape(-1, 3)
        self.s_star = np.asarray(s_star, dtype=float).copy()
        if len(self.s_star) != (count := self.feature_count):
            raise ValueError(f"s_star has {len(self.s_star)} entries, expected {count}")
        # H A^-1 over the translation rows: the model's fastest rate is sigma_max(H W^T)^2, 1/s
        # per unit gain (W = diag(theta) A^-1, theta adapted)
        linear = H.reshape(-1, self.rows_per_point, H.shape[1])[:, :3].reshape(-1, H.shape[1])
        self._linear = linear / self.A
        self.unadapted_rate = np.linalg.norm(self._linear, 2) ** 2
        self.noise = self.estimate = None  # noise-floor law: the feature noise, theta's estimate
        if calibration is not None:
            self.noise = FeatureNoise(calibration.noise_window, blocks=self._blocks())
            if calibration.adaptation == "estimate":
                self.estimate = ThetaEstimate(len(self.A), self.dt)
        self.turn_radius = self._region_radius()  # m, the arc a turn sweeps for stall_travel
        self.reset()

    @property
    def feature_count(self) -> int:
        """Length of s: the m modal features, then 3K position features if any."""
        return len(self.A) + (
            0
            if self.region_weights is None
            else 3 * (self.region_weights.shape[1] + self.turn_points)
        )

    def _blocks(self) -> list:
        """Slices of s whose features share a unit: modal, positions (m), turns (rad)."""
        m = len(self.A)
        if self.region_weights is None:
            return [slice(0, m)]
        positions = m + 3 * self.region_weights.shape[1]
        return [slice(0, m), slice(m, positions), slice(positions, self.feature_count)]

    def reset(self):
        m = len(self.A)
        self.theta = np.ones(m)
        self.fastest_rate = self.unadapted_rate
        if self.estimate is not None:
            self.estimate.reset()
        self.z = None
        self.e0_norm = None
        self.convergence.reset()
        self.state = None
        self.noise_ratio = float("nan")  # noise-floor law: rho = mean((z / sigma_z)^2)
        self.error_ratio = float("nan")  # noise-floor law: mean((e_s / sigma)^2) of the last cloud
        self.average_ratio = float("nan")  # noise-floor law: rho averaged over average_time
        self.region_ratio = float(
            "nan"
        )  # noise-floor law with regions: rho of the region means, averaged
        # noise-floor law with regions: each point's share of rho (its weighted position features),
        # averaged; (k,), NaN before it is known
        self.grasp_ratio = np.full(0 if self.region_weights is None else len(self.region_weights),
                                   np.nan)
        self.modal_on = (
            False  # modal_term = after_regions: the modal term is on (the regions have settled)
        )
        self.plateau = float("nan")  # noise-floor law: rho averaged, when it last fell 10 %
        self.plateau_grasp = None  # (3k,) the manipulation points then, graph frame (m)
        self.plateau_turn = None  # (k, 3, 3) their end effectors' rotations then
        self.turn_gains = None  # (k, 3, 3) learnt turn gain per point (_turn_gain)
        self._turn_mark = None  # (orientations (k, 3, 3), turn errors (k, 3)) at its last step
        self.plateau_ticks = 0  # ticks since then
        self._beyond_ticks = 0  # ticks in a row that `disturbed` found the error beyond

    def set_goal(self, s_star: np.ndarray):
        self.s_star = np.asarray(s_star, dtype=float).copy()
        self.turn_radius = self._region_radius()
        self.reset()

    def resume_threshold(self) -> float:
        """||z|| at which a converged servo is disturbed enough to move again (x resume_factor)."""
        return self.convergence.rel_tol * self.e0_norm

    @property
    def gain_scale(self) -> float:
        """
        Factor on k_s and k_d.

        1 (paper), or what makes the fastest model rate 1 / time_constant.
        """
        if self.calibration is None:
            return 1.0
        g = self.gains
        return 1.0 / (
            self.calibration.time_constant
            * (g.k_s + (g.k_d if g.robust else 0.0))
            * max(self.fastest_rate, 1e-300)
        )

    def disturbed(self, resume_factor: float, stalled: bool = False) -> bool:
        """
        Tell whether, after convergence (or a stall), the error has grown enough to servo again.

        Paper: ||z|| beyond resume_factor x the convergence threshold; noise-floor law: rho
        averaged over average_time, and this tick's mean((e_s / sigma)^2), beyond
        resume_factor^2 x converge_noise (x the plateau's rho); either for RESUME_TIME in a row.
        Call once per tick.
        """
        if self.calibration is not None and np.isfinite(self.average_ratio):
            level = self.plateau if stalled else self.calibration.converge_noise
            level = resume_factor**2 * level
            # the average over average_time, and this cloud's own error: a lasting change
            beyond = self.average_ratio > level and self.error_ratio > level
        else:
            beyond = float(np.linalg.norm(self.z)) > resume_factor * self.resume_threshold()
        # only a change that lasts RESUME_TIME: one odd cloud does not start the arm again
        self._beyond_ticks = self._beyond_ticks + 1 if beyond else 0
        return self._beyond_ticks * self.dt >= RESUME_TIME

    def resume(self):
        """Servo again after convergence or a stall (a disturbance)."""
        self.convergence.reset()
        self.plateau, self.plateau_grasp, self.plateau_ticks = float("nan"), None, 0
        self.plateau_turn = None
        self._beyond_ticks = 0

    def _stalled(self, grasp: np.ndarray | None, orientations: np.ndarray | None) -> bool:
        """
        Noise-floor law: whether a manipulation point has moved stall_travel since rho fell 10 %.

        Not before twice average_time since then, for the average to show what the motion did.
        grasp: (3k,) manipulation points, graph frame (m); None: no stall can be told. A turn of
        the end effector (orientations (k, 3, 3)) counts as the arc it sweeps at the goal
        regions' RMS radius about their mean.
        """
        if not (
            self.calibration.stall_travel > 0
            and grasp is not None
            and np.isfinite(self.average_ratio)
        ):
            return False
        self.plateau_ticks += 1
        turned = orientations is not None and self.rows_per_point == 6
        if not self.average_ratio >= 0.9 * self.plateau:  # also the first finite value
            self.plateau, self.plateau_grasp = self.average_ratio, np.array(grasp, float)
            self.plateau_turn = np.array(orientations, float) if turned else None
            self.plateau_ticks = 0
        travel = np.linalg.norm((grasp - self.plateau_grasp).reshape(-1, 3), axis=1)
        if turned and self.plateau_turn is not None:
            travel = np.maximum(
                travel, turn_angles(self.plateau_turn, orientations) * self.turn_radius
            )
        travel = travel.max()
        waited = self.plateau_ticks * self.dt >= 2 * self.calibration.average_time
        return bool(waited and travel > self.calibration.stall_travel)

    def _adapted_rate(self) -> float:
        """
        sigma_max(H W^T)^2 with the adapted theta, for the gains to follow it.

        Floored so that the command is at most MAX_SPEEDUP x what theta = 1 gives, and times
        (1 + the cell's measured delay in ticks), so that the realised loop slows with its
        latency instead of oscillating.
        """
        model = self.unadapted_rate
        adapted = np.linalg.norm(self._linear * self.theta, 2) ** 2
        slowest = max(adapted, np.sqrt(model * adapted) / MAX_SPEEDUP)
        return slowest * (1 + self.estimate.delay_ticks)

    def predicted_rate(self, v: np.ndarray) -> np.ndarray:
        """(m,) feature rate the law's model predicts for the command v: W H^T v."""
        return self.theta / self.A * (self.H.T @ v)

    def _update_z(self, e: np.ndarray):
        """
        Update the dynamic extension z <- (1 - q) z + q e.

        z = e at the first tick and without the robust terms.
        """
        if self.z is None or not self.gains.robust:
            self.z = e.copy()
        else:
            self.z = (1.0 - self.gains.q) * self.z + self.gains.q * e

    def _saturate(self, v: np.ndarray) -> tuple[np.ndarray, float]:
        """Scale v (3k or 6k,) under the speed caps times speed_scale -> (v, factor <= 1)."""
        per = v.reshape(-1, self.rows_per_point)
        lin = np.linalg.norm(per[:, :3], axis=1).max()
        max_linear = self.max_linear_speed * self.speed_scale
        max_angular = self.max_angular_speed * self.speed_scale
        factor = 1.0
        if lin > max_linear:
            factor = max_linear / lin
        if self.rows_per_point == 6:
            ang = np.linalg.norm(per[:, 3:], axis=1).max()
            if ang * factor > max_angular:
                factor = max_angular / ang
        return v * factor, factor

    def step(
        self,
        s: np.ndarray,
        adapt: bool = True,
        grasp: np.ndarray | None = None,
        orientations: np.ndarray | None = None,
        turn_weights: np.ndarray | None = None,
    ) -> ControllerState:
        """
        One control tick with features s (m,); returns the state with the applied command v.

        A NaN feature has no data in this cloud (an empty region, a residual with no pairs): it
        reads as no error and counts neither in the noise nor in rho. grasp: (3k,) manipulation
        points in the graph frame, m, and orientations (k, 3, 3) their end effectors' rotations
        (controller.stall_travel); unused by the paper's law. turn_weights: (k, 3, 3) what of
        each point's turn command to apply (PositionFeatures.turn_weights; None: all of it).
        """
        measured = np.asarray(s, dtype=float)
        s = np.where(np.isfinite(measured), measured, self.s_star)
        e = s - self.s_star
        self._update_z(e)
        if self.e0_norm is None:
            self.e0_norm = max(float(np.linalg.norm(e)), 1e-12)
        factor_noise = self._at_noise_floor(measured)
        if adapt and self.gains.adaptive and self.estimate is not None:
            self._adapt_estimate(s)
        v_raw = self._raw_command(e, factor_noise, orientations, turn_weights)
        fault = None
        if not (np.isfinite(v_raw).all() and np.isfinite(self.z).all()):
            fault = "the law's state or command was not finite: the law was reset"
            self.reset()
            v_raw = np.zeros_like(v_raw)
        v, factor = self._saturate(v_raw)
        if self.estimate is not None:  # what the model expects of the command applied
            self.estimate.commanded(self.dt * (self.H.T @ v) / self.A)
        elif adapt and self.gains.adaptive:  # the paper's update
            g, Y = self.gains, (self.H.T @ (-v)) / self.A  # diagonal of the regressor
            self.theta = np.clip(
                self.theta - self.dt / g.gamma * Y * e[: len(self.A)], g.theta_min, g.theta_max
            )
        converged, stalled = (False, False) if fault else self._done(v_raw, grasp, orientations)
        self.state = ControllerState(
            s,
            self.s_star,
            e,
            np.zeros_like(e) if self.z is None else self.z.copy(),
            self.theta.copy(),
            v,
            factor,
            converged,
            stalled,
            self.noise_ratio,
            fault=fault,
        )
        return self.state

    def _adapt_estimate(self, s: np.ndarray):
        """controller.adaptation = estimate: theta from how fast the modal features s[:m] moved."""
        g, m = self.gains, len(self.A)
        sigma = None if self.noise.sigma is None else self.noise.sigma[:m]
        theta = self.estimate.update(s[:m], sigma)
        if theta is not None:
            theta = np.where(np.isfinite(theta), theta, self.theta)
            self.theta = np.clip(theta, g.theta_min, g.theta_max)
            self.fastest_rate = self._adapted_rate()

    def _raw_command(self, e: np.ndarray, factor_noise: float, orientations,
                     turn_weights=None) -> np.ndarray:
        """
        Return the command before saturation, (3k,) or (6k,) graph frame.

        The modal term -H W^T (k_s z + k_d e) where it is servoed, then (position features) each
        point's pull against the regions and residuals near it and, with rotation, its turn.
        """
        g, m = self.gains, len(self.A)
        wt = self.theta / self.A  # diagonal of W^T
        modal = (
            self.region_weights is None
            or self.modal_term == "always"
            or self.modal_term == "after_regions"
            and self.modal_on
        )
        feedback = (
            modal
            * factor_noise
            * self.gain_scale
            * (g.k_s * wt * self.z[:m] + (g.k_d * wt * e[:m] if g.robust else 0.0))
        )
        v_raw = -self.H @ feedback
        per = v_raw.reshape(-1, self.rows_per_point)
        if self.rows_per_point == 6:  # 7.3.7: the graph point's velocity to the grasp's,
            # x_dot = u_gamma_dot + w x u_gamma(r, t0) (rigid-body sign, DECISIONS: Rotation)
            per[:, :3] += np.cross(per[:, 3:], self.grasp_offsets)
        if self.region_weights is not None:  # each point moves against the regions near it
            positions = m + 3 * self.region_weights.shape[1]
            z_positions = self.z[m:positions].reshape(-1, 3)
            per[:, :3] -= (
                factor_noise
                / self.calibration.region_time_constant
                * self._position_pull(z_positions)
            )
            if self.rows_per_point == 6:  # and turns against their best-fit rotation
                share = self.calibration.turn_share if self.turn_points else 0.0
                region = self._rotation_pull(z_positions)
                turn = (1.0 - share) * region
                if share:
                    turn = turn + share * self.z[positions:].reshape(-1, 3)
                gain = self._turn_gain(orientations, turn)
                turn = np.einsum("kji,kj->ki", gain, turn)
                strip = self.turn_strips
                if strip.any():  # the regions' turn where the surface's does not follow (I - G)
                    sym = _symmetric_part(gain[strip])
                    turn[strip] += region[strip] - np.einsum("kij,kj->ki", sym, region[strip])
                if turn_weights is not None:  # no turn about an axis the surface cannot show
                    turn = np.einsum("kij,kj->ki", turn_weights, turn)
                per[:, 3:] -= factor_noise / self.calibration.rotation_time_constant * turn
        return v_raw

    def _done(self, v_raw: np.ndarray, grasp, orientations) -> tuple[bool, bool]:
        """Return (converged, stalled) after this tick's command v_raw (unsaturated)."""
        speed = float(np.linalg.norm(v_raw.reshape(-1, self.rows_per_point)[:, :3], axis=1).max())
        if self.calibration is None:
            converged = self.convergence.update(float(np.linalg.norm(self.z)), self.e0_norm, speed)
            return converged, False
        limit = self.calibration.converge_noise
        converged = self.convergence.count(
            self.average_ratio <= limit and not (self.grasp_ratio > GRASP_CONVERGE * limit).any()
        )
        return converged, self._stalled(grasp, orientations)

    def _position_pull(self, z_positions: np.ndarray) -> np.ndarray:
        """
        (k, 3) each point's weighted position error from z_positions (K, 3), m.

        With residual_guard and residuals, the region part's component against the point's own
        residual pull r (along u = r / |r|) is cut so that the sum along u stays >= 0: region
        means, which move with what the camera sees of a face, may slow the surface's pull but
        not reverse it (a block seen from above through a voxel grid ran away that way).
        """
        weights, n = self.region_weights, self.residual_points
        if not (n and self.calibration.residual_guard):
            return weights @ z_positions
        regions = weights[:, :-n] @ z_positions[:-n]
        residual = weights[:, -n:] @ z_positions[-n:]
        size = np.linalg.norm(residual, axis=1)
        u = residual / np.maximum(size, 1e-300)[:, None]
        along = np.einsum("ij,ij->i", regions, u) + size
        return regions + residual - np.minimum(0.0, along)[:, None] * u

    def _goal_region_means(self) -> np.ndarray:
        """(K, 3) m, the region means of the goal (the start of s*'s position features)."""
        count = self.region_weights.shape[1] - self.residual_points
        return self.s_star[len(self.A):][: 3 * count].reshape(count, 3)

    def _turn_gain(self, orientations: np.ndarray | None, turn: np.ndarray) -> np.ndarray:
        """
        (k, 3, 3): how much each point's turn error changes per radian its end effector turns.

        Starts at I (the surface near a grasp turns with it) and learns by Broyden steps, each
        over TURN_STEP of the end effector's own turn (orientations (k, 3, 3), graph frame; turn
        (k, 3) the error now): G += TURN_LEARNING ((d turn - G d angle) d angle^T) / |d angle|^2,
        then G's symmetric part has its eigenvalues kept in [0, 1]. The command is then G^T x
        the error: a turn that moves nothing the camera sees is no longer pushed (a small grasp
        on a soft block turned 25 degrees that way, chasing the tilt that its own translation
        made), and no turn is ever pushed along the error.
        """
        k = len(turn)
        if self.turn_gains is None or len(self.turn_gains) != k:
            self.turn_gains = np.repeat(np.eye(3)[None], k, axis=0)
        if orientations is None:
            return self.turn_gains
        if self._turn_mark is None:
            self._turn_mark = (np.array(orientations, float), turn.copy())
            return self.turn_gains
        from scipy.spatial.transform import Rotation

        marked, marked_turn = self._turn_mark
        angle = Rotation.from_matrix(
            np.einsum("kij,klj->kil", orientations, marked)
        ).as_rotvec()  # (k, 3) rad, graph frame
        size = np.linalg.norm(angle, axis=1)
        moved = size >= TURN_STEP
        if moved.any():
            a, change = angle[moved], turn[moved] - marked_turn[moved]
            miss = change - np.einsum("kij,kj->ki", self.turn_gains[moved], a)
            gain = self.turn_gains[moved] + TURN_LEARNING * np.einsum(
                "ki,kj->kij", miss, a / (size[moved, None] ** 2)
            )
            # the symmetric part's eigenvalues kept in [0, 1]: e . G^T e = e . sym e >= 0, so
            # the gripper turns against its turn error or across it, never along it; the skew
            # part (a turn error that swings as the gripper turns) is kept, scaled down where G
            # would otherwise amplify (largest singular value over 1)
            sym = _symmetric_part(gain)
            skew = 0.5 * (gain - np.swapaxes(gain, 1, 2))
            values, vectors = np.linalg.eigh(sym)
            sym = np.einsum("kij,kj,klj->kil", vectors, np.clip(values, 0.0, 1.0), vectors)
            amplify = np.maximum(np.linalg.norm(sym + skew, ord=2, axis=(1, 2)), 1.0)
            self.turn_gains[moved] = sym + skew / amplify[:, None, None]
            marked = np.where(moved[:, None, None], orientations, marked)
            marked_turn = np.where(moved[:, None], turn, marked_turn)
            self._turn_mark = (marked, marked_turn)
        return self.turn_gains

    def _region_radius(self) -> float:
        """RMS radius (m) of the goal region means about their mean; 0 without regions."""
        if self.region_weights is None:
            return 0.0
        goal = self._goal_region_means()
        return float(np.sqrt(((goal - goal.mean(axis=0)) ** 2).sum(axis=1).mean()))

    def _rotation_pull(self, z_positions: np.ndarray) -> np.ndarray:
        """
        (k, 3) rad: each point's weighted best-fit rotation of the goal regions onto the cloud's.

        The rotation part of the weighted least-squares rigid fit (a linearised Kabsch step) of
        the region errors e_j (z_positions, the region means' rows) against the goal means c_j,
        both centred on the row's weighted mean: delta = J^-1 sum_j w_j (c_j - c) x (e_j - e),
        J = sum_j w_j (|c_j - c|^2 I - (c_j - c)(c_j - c)^T). A rotation about an axis along
        which the regions lie (a rod's own axis) is not seen: J's eigen-directions under
        ROTATION_OBSERVABLE x its largest eigenvalue are left out, never divided by.
        """
        goal = self._goal_region_means()
        count = len(goal)
        errors = z_positions[:count]
        w = self.region_weights[:, :count]
        w = w / np.maximum(w.sum(axis=1, keepdims=True), 1e-300)  # (k, K)
        lever = goal[None] - np.einsum("kj,jd->kd", w, goal)[:, None]  # (k, K, 3)
        error = errors[None] - (w @ errors)[:, None]  # (k, K, 3)
        torque = np.einsum("kj,kjd->kd", w, np.cross(lever, error))  # (k, 3)
        spread = np.einsum("kj,kjd,kje->kde", w, lever, lever)  # (k, 3, 3)
        inertia = np.trace(spread, axis1=1, axis2=2)[:, None, None] * np.eye(3) - spread
        return solve_seen(inertia, torque, ROTATION_OBSERVABLE)

    def _average_grasp_ratio(self, ratio: np.ndarray, a: float):
        """Average each point's share of rho: its weighted position features' ratios."""
        m = len(self.A)
        positions = m + 3 * self.region_weights.shape[1]
        shares = _grasp_shares(self.region_weights, ratio[m:positions].reshape(-1, 3))
        fresh = np.isfinite(shares)
        first = fresh & ~np.isfinite(self.grasp_ratio)
        self.grasp_ratio[first] = shares[first]
        later = fresh & ~first
        self.grasp_ratio[later] = (1 - a) * self.grasp_ratio[later] + a * shares[later]

    def _at_noise_floor(self, s: np.ndarray) -> float:
        """
        Factor on the command.

        1 (paper), or the positive-part James-Stein factor (1 - c / rho)+ of the filtered error,
        rho = mean((z / sigma_z)^2) over every feature servoed or not with data in this cloud
        (noise-floor law: no motion where z is noise; 1 before the noise is known). Also updates
        rho's average over average_time (convergence) and, with regions, that of the region
        means alone (modal_term = after_regions switches on it).
        """
        if self.noise is None:
            return 1.0
        sigma = self.noise.update(s)
        if sigma is None:  # the noise is not known yet (the first 10 clouds; DECISIONS: the holds)
            return 1.0
        q = self.gains.q if self.gains.robust else 1.0
        known = np.isfinite(s) & np.isfinite(sigma)  # fresh data of a known noise
        if not known.any():
            return 0.0
        ratio = np.where(
            known, self.z / np.where(known, sigma, 1.0) / np.sqrt(q / (2.0 - q)), np.nan
        ) ** 2  # sigma_z: stationary noise of the filter z
        self.noise_ratio = _nanmean(ratio)
        error = np.where(known, (s - self.s_star) / np.where(known, sigma, 1.0), np.nan)
        self.error_ratio = _nanmean(error**2)  # the same of this cloud's error alone
        a = min(1.0, self.dt / self.calibration.average_time)
        self.average_ratio = _average(self.average_ratio, self.noise_ratio, a)
        m = len(self.A)
        if known[m:].any():
            self.region_ratio = _average(self.region_ratio, _nanmean(ratio[m:]), a)
            self._average_grasp_ratio(ratio, a)
            limit = self.calibration.converge_noise
            if self.region_ratio <= limit:
                self.modal_on = True
            elif self.region_ratio > 2 * limit:
                self.modal_on = False
        return max(0.0, 1.0 - self.calibration.noise_threshold / max(self.noise_ratio, 1e-12))


def _grasp_shares(weights: np.ndarray, triplets: np.ndarray) -> np.ndarray:
    """
    (k,) each point's weighted mean of its position features' ratios (triplets (K, 3)).

    Features with no data are left out, and the rest re-weighed; NaN where a point has none.
    """
    counted = np.isfinite(triplets).sum(axis=1)
    seen = counted > 0
    per = np.nansum(triplets, axis=1) / np.maximum(counted, 1)  # (K,)
    w = weights * seen
    total = w.sum(axis=1)
    shares = (w @ np.where(seen, per, 0.0)) / np.maximum(total, 1e-300)
    return np.where(total > 0, shares, np.nan)


def _symmetric_part(matrices: np.ndarray) -> np.ndarray:
    """(k, n, n) the symmetric parts (M + M^T) / 2 of matrices (k, n, n)."""
    return 0.5 * (matrices + np.swapaxes(matrices, 1, 2))


def _nanmean(x: np.ndarray) -> float:
    """Return np.nanmean(x) of a float vector, the same sum without its wrapper's copies."""
    missing = np.isnan(x)
    return float(np.where(missing, 0.0, x).sum() / (x.size - missing.sum()))


def _average(average: float, value: float, a: float) -> float:
    """Exponential average with weight a on the new value; the first finite value starts it."""
    return value if not np.isfinite(average) else (1 - a) * average + a * value
