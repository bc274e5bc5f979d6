"""
Online estimate of the modal parameters theta, and of the cell's delay, from what the features did.

controller.adaptation = estimate (noise-floor law). The paper's update,
theta <- theta - dt Gamma^-1 Y^T e_s, is a Lyapunov gradient: it lowers theta while an error
persists, at a rate that scales with the square of the features' units, so that Gamma = 800
moves theta by about 1e-6 over a run of this package's features. This estimate fits instead,
feature by feature, the law's own model s_dot_i = theta_i (A^-1 H^T v)_i to how far the
features really moved over a window of WINDOW seconds:

    theta_i = (sum_j lambda^j Phi_ij dS_ij + r_i) / (sum_j lambda^j Phi_ij^2 + r_i)

- Phi_ij is the model's change of feature i over window j for theta = 1 (the commands applied
  in it), and dS_ij the measured change.
- r_i = PRIOR x 2 sigma_i^2 pulls the fit toward the model (theta = 1) wherever the motion is
  within the features' own noise sigma_i, so that noise alone cannot move theta.
- lambda forgets a window after MEMORY seconds of motion beyond the noise; at rest nothing is
  forgotten.
- The commands are also read delayed by 0 to MAX_DELAY seconds: the delay whose fit explains most
  of the measured change (the shortest one within DELAY_TIE of the best) is the cell's latency
  beyond one tick (`delay_ticks`), and theta is that delay's fit, so that a slow camera or driver
  does not read as a slow object.
"""

from __future__ import annotations

from collections import deque

import numpy as np

WINDOW = 1.0  # s of commands behind one measured change
MEMORY = 3.0  # s of motion after which a window's weight has fallen to 1/e
PRIOR = 10.0  # windows of noise-sized motion that the model theta = 1 weighs
MAX_DELAY = 0.5  # s, longest latency looked for
DELAY_TIE = 0.1  # share of the best fit within which the shorter delay is taken


class ThetaEstimate:
    """Least-squares theta (m,) of the features' measured rates against the model's."""

    def __init__(self, m: int, dt: float):
        """m: modal features; dt: control tick (s)."""
        self.m = int(m)
        self.window = max(1, int(round(WINDOW / dt)))  # ticks
        self.delays = int(round(MAX_DELAY / dt)) + 1  # delays tried: 0 .. delays - 1 ticks
        self.forget = float(np.exp(-dt / MEMORY))
        self.reset()

    def reset(self):
        self.tick = 0
        # the model's feature change summed over the commands so far, at each recent tick
        self.model_change = deque([np.zeros(self.m)], maxlen=4 * (self.window + self.delays))
        self.clouds = deque(maxlen=self.window + 1)  # (s (m,), tick) of recent clouds
        self.sxx = np.zeros((self.delays, self.m))
        self.sxy = np.zeros((self.delays, self.m))
        self.delay_ticks = 0  # the delay that explains the motion best

    def commanded(self, phi: np.ndarray):
        """Add one tick's applied command: phi (m,), the model's feature change for theta = 1."""
        self.model_change.append(self.model_change[-1] + phi)
        self.tick += 1

    def _model_at(self, tick: int) -> np.ndarray | None:
        """Return the summed model change at `tick`, or None once it has left the history."""
        back = self.tick - tick
        return self.model_change[-1 - back] if 0 <= back < len(self.model_change) else None

    def update(self, s: np.ndarray, sigma: np.ndarray | None) -> np.ndarray | None:
        """
        Add the modal features s (m,) of a cloud; sigma (m,): their noise, or None (not known).

        Returns the estimate of theta (m,), or None before a window of clouds has been seen.
        The same cloud again (a tick without a new cloud) adds nothing.
        """
        s = np.asarray(s, float)
        if self.clouds and np.array_equal(s, self.clouds[-1][0]):
            return None
        self.clouds.append((s, self.tick))
        s_then, tick_then = self.clouds[0]
        if sigma is None or self.tick - tick_then < self.window:
            return None
        ends = [
            (self._model_at(self.tick - d), self._model_at(tick_then - d))
            for d in range(self.delays)
        ]
        if any(now is None or then is None for now, then in ends):
            return None
        model = np.array([now - then for now, then in ends])  # (delays, m)
        change = s - s_then
        noise = 2.0 * np.asarray(sigma, float) ** 2  # variance of a measured change
        # forget only as far as the window moved the feature beyond its noise: a servo at rest
        # keeps what it learnt
        forget = 1.0 - (1.0 - self.forget) * model**2 / np.maximum(model**2 + noise, 1e-300)
        self.sxx = forget * self.sxx + model**2
        self.sxy = forget * self.sxy + model * change
        prior = PRIOR * noise
        weight = np.maximum(self.sxx + prior, 1e-300)
        explained = (self.sxy**2 / weight).sum(axis=1)  # (delays,)
        # the shortest delay within DELAY_TIE of the best: a smooth command fits many delays
        self.delay_ticks = int(np.argmax(explained >= (1.0 - DELAY_TIE) * explained.max()))
        fit = (self.sxy[self.delay_ticks] + prior) / weight[self.delay_ticks]
        return np.where(self.sxx[self.delay_ticks] + prior > 0, fit, 1.0)
