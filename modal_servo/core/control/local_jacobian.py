"""
Local-Jacobian refinement: controller.law = local_jacobian (not in the paper).

The paper's law converges at the rates eig(H W^T J), J the true feature Jacobian. With several
grasp points some of those rates are 1e-4 of the fastest (DECISIONS, Known limits), and the loop
stalls millimetres from the goal. This law runs the paper's law until its filtered error z stops
falling, then refines with a Jacobian measured where the manipulation points are:

1. probe: average step_frames feature vectors where the points are (x_0: s_0), then move them
   through the poses of a two-level orthogonal design (every axis +-probe_step at once,
   `probe_design`), average probe_frames at each, and fit J by least squares on the measured
   positions. The scatter of the frames gives the features' noise covariance L L^T (pooled).
2. step (trust-region Gauss-Newton): in whitened features (J_w = L^-1 J, e_w = L^-1 (s_0 - s*))
       d = -(J_w^T J_w + (damping sigma_max(J_w))^2 I)^-1 J_w^T e_w,
   cut to the trust radius (at most max_step per point); go to x_0 + d and average step_frames.
   An error ||e_w||^2 (less its expected noise) lower by more than the noise of that comparison
   (one standard deviation) is accepted: the new x_0, J corrected along d by Broyden's update, the
   radius doubled, the next step. Otherwise the radius halves.
3. polish: once a step would be under min_step, continuous Gauss-Newton on the last J, which
   averages the noise over time as single steps cannot, within max_step of x_0, until the points
   move less than stall_motion over stall_window, or for polish_time. Then, if that moved the
   points more than probe_step and rounds are left, probe there (1.); else done.

Every move is position control towards a target, at most safety.max_linear_speed. No step ends
further than max_travel from where refinement began (probe poses add up to sqrt(3) probe_step).
A disturbance that resumes the servo after it is done starts over with the paper's law.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.linalg import hadamard

from .controller import AdaptiveRobustController, ControllerState, Phase
from ..params import DEFAULTS


@dataclass(frozen=True)
class LocalJacobianParams:
    probe_step: float = DEFAULTS["local_jacobian.probe_step"]
    probe_frames: int = DEFAULTS["local_jacobian.probe_frames"]
    step_frames: int = DEFAULTS["local_jacobian.step_frames"]
    settle_ticks: int = DEFAULTS["local_jacobian.settle_ticks"]
    position_tol: float = DEFAULTS["local_jacobian.position_tol"]
    position_gain: float = DEFAULTS["local_jacobian.position_gain"]
    pose_timeout: float = DEFAULTS["local_jacobian.pose_timeout"]
    damping: float = DEFAULTS["local_jacobian.damping"]
    max_step: float = DEFAULTS["local_jacobian.max_step"]
    min_step: float = DEFAULTS["local_jacobian.min_step"]
    polish_gain: float = DEFAULTS["local_jacobian.polish_gain"]
    stall_window: float = DEFAULTS["local_jacobian.stall_window"]
    stall_fraction: float = DEFAULTS["local_jacobian.stall_fraction"]
    stall_motion: float = DEFAULTS["local_jacobian.stall_motion"]
    polish_time: float = DEFAULTS["local_jacobian.polish_time"]
    max_probes: int = DEFAULTS["local_jacobian.max_probes"]
    max_travel: float = DEFAULTS["local_jacobian.max_travel"]
    whiten: bool = DEFAULTS["local_jacobian.whiten"]


def probe_design(n: int) -> np.ndarray:
    """
    (N, n) probe offsets in units of probe_step.

    N columns of a Sylvester Hadamard matrix of order N, the next power of two above n (the
    all-ones column left out). Every pose moves every axis by +-1, the columns are orthogonal, and
    each column of J is estimated from all N poses (N / 2 times the averaging of +-1 per axis in
    turn). Rows are ordered greedily by travel, nearest first.
    """
    N = 1 << n.bit_length()
    rows = hadamard(N)[:, 1:][:, :n].astype(float)
    order = [0]
    left = set(range(1, N))
    while left:
        last = rows[order[-1]]
        nearest = min(left, key=lambda i: (np.abs(rows[i] - last).sum(), i))
        order.append(nearest)
        left.remove(nearest)
    return rows[order]


def damped_least_squares(J: np.ndarray, e: np.ndarray, damping: float) -> np.ndarray:
    """
    Return the damped least-squares step d (n,) = -(J^T J + lam^2 I)^-1 J^T e.

    lam = damping sigma_max(J), for J (m, n) and e (m,); solved as a stacked least-squares
    problem, so that a J without rank (an arm that did not move while probing) gives the
    least-norm step instead of an error.
    """
    n = J.shape[1]
    lam = damping * np.linalg.norm(J, 2)
    A = np.vstack([J, lam * np.eye(n)])
    return -np.linalg.lstsq(A, np.concatenate([e, np.zeros(n)]), rcond=None)[0]


def per_point(d: np.ndarray) -> float:
    """Largest per-point length (m) of a (3k,) displacement."""
    return float(np.linalg.norm(d.reshape(-1, 3), axis=1).max())


class LocalJacobianController(AdaptiveRobustController):
    """
    The paper's controller, then trust-region Gauss-Newton on a probed Jacobian.

    Needs the manipulation-point positions (3k,) in the graph frame at every step; translation
    only.
    """

    def __init__(self, *args, params: LocalJacobianParams = LocalJacobianParams(), **kwargs):
        self.params = params
        super().__init__(*args, **kwargs)
        if self.rows_per_point != 3:
            raise ValueError(
                "controller.law = local_jacobian probes translations only: set "
                "controller.rotation false"
            )

    def reset(self):
        super().reset()
        m = len(self.A)
        self.phase = Phase.PAPER
        self.J = None  # (m, 3k) features per metre at base, graph frame
        self.whitening = None  # (m, m) L^-1, L L^T the features' noise covariance
        self._noise_sum, self._noise_dof = np.zeros((m, m)), 0
        self.probe_rounds = 0
        self.origin = None  # (3k,) where refinement began
        self.base = None  # (3k,) best pose so far, where J was measured
        self.base_cost = np.inf  # noise-corrected whitened error there
        self.radius = self.params.max_step
        self._z_norms = deque(maxlen=max(2, int(round(self.params.stall_window / self.dt))))
        self.z_done = (
            0.0  # largest ||z|| over the stall_window before done: the noise it holds against
        )

    def resume_threshold(self) -> float:
        return max(super().resume_threshold(), self.z_done)

    def resume(self):
        """
        Handle a disturbance after convergence.

        Start over with the paper's law (theta, z and the features' noise kept).
        """
        super().resume()
        keep = self._noise_sum, self._noise_dof
        theta, z, e0 = self.theta, self.z, self.e0_norm
        self.reset()
        self._noise_sum, self._noise_dof = keep
        self.theta, self.z, self.e0_norm = theta, z, e0

    def predicted_rate(self, v: np.ndarray) -> np.ndarray:
        if self.J is None:
            return super().predicted_rate(v)
        return self.J @ v

    # ---- moving to a pose and measuring there
    # ------------------------------------------------------
    def _go(self, target: np.ndarray, frames: int, kind: str):
        self._target, self._frames_wanted, self._pose_kind = target, frames, kind
        self._pose_ticks, self._still_ticks, self._frames = 0, 0, []

    def _pose_command(self, s: np.ndarray, grasp: np.ndarray):
        """
        Command towards the current target.

        (v (3k,), measured (x (3k,), frames (f, m)) or None).
        """
        p = self.params
        error = self._target - grasp
        self._pose_ticks += 1
        if (
            per_point(error) > p.position_tol
            and self._pose_ticks * self.dt < p.pose_timeout
            and not self._frames
        ):
            return p.position_gain * error, None
        self._still_ticks += 1
        if self._still_ticks > p.settle_ticks:
            self._frames.append((grasp, s))
        if len(self._frames) < self._frames_wanted:
            return np.zeros_like(grasp), None
        xs, ss = zip(*self._frames)
        return np.zeros_like(grasp), (np.mean(xs, axis=0), np.asarray(ss))

    # ---- the refinement
    # ----------------------------------------------------------------------------
    def _start_probe(self, grasp: np.ndarray):
        """Probe around grasp: first its own error (step_frames), then the design's poses."""
        self.phase = Phase.PROBE
        self.probe_rounds += 1
        self.base = grasp.copy()
        if self.origin is None:
            self.origin = grasp.copy()
        self._samples = []
        self._centre_frames = None
        self._design = grasp + self.params.probe_step * probe_design(len(grasp))
        self._go(grasp, self.params.step_frames, "centre")

    def _pool_noise(self, frames: np.ndarray):
        scatter = frames - frames.mean(axis=0)
        self._noise_sum += scatter.T @ scatter
        self._noise_dof += len(frames) - 1

    def _whitening(self) -> np.ndarray:
        """
        Return the (m, m) whitening L^-1, with L L^T the features' noise covariance.

        The covariance is pooled from the scatter of the frames at every pose so far and shrunk
        towards its mean variance (weight m / (m + dof), so that fewer frames than features still
        give a definite matrix). Identity without it.
        """
        m = len(self.A)
        if not self.params.whiten or self._noise_dof == 0:
            return np.eye(m)
        cov = self._noise_sum / self._noise_dof
        shrink = m / (m + self._noise_dof)
        cov = (1.0 - shrink) * cov + shrink * np.trace(cov) / m * np.eye(m)
        if not np.trace(cov) > 0:  # noise-free features (a simulation without noise)
            return np.eye(m)
        return np.linalg.inv(np.linalg.cholesky(cov))

    def _cost(self, s_mean: np.ndarray, frames: int) -> float:
        """
        Return the whitened squared error of a mean of `frames` feature vectors.

        Less its expected noise (tr(L^-1 C L^-T) / frames, C the pooled sample covariance).
        """
        noise = 0.0
        if self._noise_dof:
            W = self.whitening
            noise = float(np.sum(W * (W @ (self._noise_sum / self._noise_dof)))) / frames
        return float(np.sum((self.whitening @ (s_mean - self.s_star)) ** 2)) - noise

    def _margin(self, frames: int) -> float:
        """
        Return one standard deviation of the difference of two such costs.

        Each a mean of `frames` whitened vectors (var ||mu + n||^2 = 2 m / N^2 + 4 ||mu||^2 / N): a
        step must gain more.
        """
        m = len(self.A)
        return np.sqrt(2.0 * (2.0 * m / frames**2 + 4.0 * max(self.base_cost, 0.0) / frames))

    def _finish_probe(self):
        """
        Estimate J from the design's poses.

        Centred on their mean (a two-level design's curvature bias is the same at every pose and
        drops out); the error at the base from its own frames.
        """
        X = np.asarray([x for x, _ in self._samples])
        S = np.asarray([f.mean(axis=0) for _, f in self._samples])
        self.J = np.linalg.lstsq(X - X.mean(axis=0), S - S.mean(axis=0), rcond=None)[0].T
        self.whitening = self._whitening()
        self.s_base = self._centre_frames.mean(axis=0)
        self.base_cost = self._cost(self.s_base, len(self._centre_frames))
        self._gauss_newton_step()

    def _gauss_newton_step(self):
        p = self.params
        J = self.whitening @ self.J
        e = self.whitening @ (self.s_base - self.s_star)
        self._full_step = damped_least_squares(J, e, p.damping)
        self._try_step()

    def _try_step(self):
        p = self.params
        d = self._full_step
        length = per_point(d)
        if length > self.radius:
            d = d * (self.radius / length)
        target = self.base + d
        travel = target - self.origin
        if per_point(travel) > p.max_travel:  # stay within max_travel of where refinement began
            target = self.origin + travel * (p.max_travel / per_point(travel))
            d = target - self.base
        self._step = d
        if per_point(d) < p.min_step:
            self._start_polish()
        else:
            self.phase = Phase.STEP
            self._go(target, p.step_frames, "step")

    def _start_polish(self):
        self.phase = Phase.POLISH
        self._recent_grasp = deque(maxlen=self._z_norms.maxlen)
        self._polish_ticks = 0

    def _polish_command(self, grasp: np.ndarray) -> np.ndarray:
        """
        Command a continuous damped Gauss-Newton on the last J.

        It averages the noise over time, which the accept test of single steps cannot; kept within
        max_step of the base and max_travel of where refinement began.
        """
        p = self.params
        J, z = self.whitening @ self.J, self.whitening @ self.z
        v = p.polish_gain * damped_least_squares(J, z, p.damping)
        desired = grasp + v * self.dt
        for centre, radius in ((self.base, p.max_step), (self.origin, p.max_travel)):
            offset = desired - centre
            if per_point(offset) > radius:
                desired = centre + offset * (radius / per_point(offset))
        return (desired - grasp) / self.dt

    def _finish(self, grasp: np.ndarray):
        self.phase = Phase.DONE
        self.z_done = max(self._z_norms)
        self._go(grasp.copy(), 1, "hold")

    def _measured(self, x: np.ndarray, frames: np.ndarray):
        p = self.params
        self._pool_noise(frames)
        if self._pose_kind == "centre":
            self._centre_frames = frames
            self._go(self._design[0], p.probe_frames, "probe")
            return
        if self._pose_kind == "probe":
            self._samples.append((x, frames))
            if len(self._samples) < len(self._design):
                self._go(self._design[len(self._samples)], p.probe_frames, "probe")
            else:
                self._finish_probe()
            return
        s_new = frames.mean(axis=0)
        cost = self._cost(s_new, len(frames))
        d = x - self.base  # where the points really went (none: they could not move)
        if per_point(d) > 0.0 and cost < self.base_cost - self._margin(len(frames)):
            # accepted: the new base, and Broyden's update of J along the step
            self.J = self.J + np.outer(s_new - self.s_base - self.J @ d, d) / (d @ d)
            if per_point(self._step) >= 0.99 * self.radius:
                self.radius = min(2.0 * self.radius, p.max_step)
            self.base, self.s_base, self.base_cost = x.copy(), s_new, cost
            self._gauss_newton_step()
        else:
            self.radius = 0.5 * per_point(self._step)
            self._try_step()

    def step(
        self,
        s: np.ndarray,
        adapt: bool = True,
        grasp: np.ndarray | None = None,
        orientations: np.ndarray | None = None,
        turn_weights: np.ndarray | None = None,
    ) -> ControllerState:
        """One tick, as AdaptiveRobustController.step; this law has no surface turns to weigh."""
        if grasp is None:
            raise ValueError(
                "controller.law = local_jacobian needs the manipulation-point positions"
            )
        grasp = np.asarray(grasp, dtype=float).ravel()
        if self.phase is Phase.PAPER:
            return self._paper_step(s, adapt, grasp)
        s = np.asarray(s, dtype=float)
        e = s - self.s_star
        self._update_z(e)
        self._z_norms.append(float(np.linalg.norm(self.z)))
        if self.phase is Phase.POLISH:
            self._polish_progress(grasp)
        if self.phase is Phase.POLISH:
            v_raw, measured = self._polish_command(grasp), None
        else:
            v_raw, measured = self._pose_command(s, grasp)
        if measured is not None:
            if self.phase is Phase.DONE:
                self._frames.clear()  # holding: back to the pose if pushed off it
            else:
                self._measured(*measured)
        if not np.all(np.isfinite(v_raw)):
            v_raw = np.zeros_like(v_raw)
        v, factor = self._saturate(v_raw)
        self.state = ControllerState(
            s,
            self.s_star,
            e,
            self.z.copy(),
            self.theta.copy(),
            v,
            factor,
            self.phase is Phase.DONE,
            phase=self.phase,
        )
        return self.state

    def _paper_step(self, s, adapt: bool, grasp: np.ndarray) -> ControllerState:
        """Step the paper's law; probe once it stalls (||z|| falls too little) or converges."""
        state = super().step(s, adapt)
        self._z_norms.append(float(np.linalg.norm(self.z)))
        stalled = (
            len(self._z_norms) == self._z_norms.maxlen
            and self._z_norms[-1] > (1.0 - self.params.stall_fraction) * self._z_norms[0]
        )
        if stalled or state.converged:
            self._start_probe(grasp)
            state.converged = False  # the paper's law is done; this law is not
            state.phase = self.phase
        return state

    def _polish_progress(self, grasp: np.ndarray):
        """End polishing once the points stop moving or its time is up: probe again or finish."""
        self._recent_grasp.append(grasp)
        self._polish_ticks += 1
        if (
            len(self._recent_grasp) == self._recent_grasp.maxlen
            and per_point(grasp - self._recent_grasp[0]) < self.params.stall_motion
            or self._polish_ticks * self.dt >= self.params.polish_time
        ):
            if (
                per_point(grasp - self.base) > self.params.probe_step
                and self.probe_rounds < self.params.max_probes
            ):
                self._start_probe(grasp)  # polishing went somewhere else: measure J there
            else:
                self._finish(grasp)
