"""
Measurement gate: hold still instead of chasing an artifact (occlusion, leak, dropped frame).

Not in the paper (its error curves show bumps at occlusions). Three tests on every cloud:
- point count: l(t) differs from the median of the recent clean counts by more than `count_jump`
  of it and by more than `count_sigma` robust standard deviations of those counts (1.4826 MAD),
  so a stream whose count flickers by nature (a random sampling filter, a flickering mask) is
  not taken for an artifact; the test starts once `learn_ticks` counts of distinct frames are
  known (a frame ticked twice, as a camera slower than the loop or a latency gives, would shrink
  the spread it learns);
- innovation: the feature change is not what the commanded motion predicts (s_dot = W H^T v):
  ||s - s_good - W H^T v dt|| above `innovation` x its running mean + half the predicted change;
- extent: more than `extent_fraction` of the points lie beyond the recent extent of the object
  (its bounding box grown by `extent_margin` of its size).
While gated the servo holds still and the controller (z, theta) is frozen at the last good state.
It resumes after `settle_ticks` consecutive clean ticks; after `max_hold` s of self-consistent
measurements it accepts them as the new truth (e.g. a permanent change of the object).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from .feature_noise import MAD_TO_SIGMA
from ..params import DEFAULTS


@dataclass(frozen=True)
class GateParams:
    enabled: bool = DEFAULTS["gate.enabled"]
    count_jump: float = DEFAULTS["gate.count_jump"]
    count_sigma: float = DEFAULTS["gate.count_sigma"]
    count_window: int = 45  # ... over this many clean ticks
    innovation: float = DEFAULTS["gate.innovation"]
    extent_margin: float = DEFAULTS["gate.extent_margin"]
    extent_fraction: float = DEFAULTS["gate.extent_fraction"]
    settle_ticks: int = DEFAULTS["gate.settle_ticks"]
    max_hold: float = DEFAULTS["gate.max_hold"]
    learn_ticks: int = 10  # ticks to learn the innovation scale before the innovation test is used
    smoothing: float = 0.1  # running-estimate weight of a new clean tick


class MeasurementGate:
    def __init__(self, params: GateParams, rate_hz: float):
        self.p = params
        self.dt = 1.0 / rate_hz
        self.reset()

    def reset(self):
        self.counts = deque(maxlen=self.p.count_window)  # l(t) of the recent clean frames
        self.last_frame = None  # (count, (3,) coordinate sum) of the last frame counted
        self.innovation_scale = None  # running mean of the innovation norm on clean ticks
        self.s_good = None  # (m,) features of the last clean tick
        self.box = None  # (2, 3) bounding box of the last clean cloud
        self.clean_ticks = 0
        self.gated_ticks = 0
        self.stable_ticks = 0  # consecutive gated ticks whose features agree with each other
        self.clean_streak = 0  # consecutive clean ticks while gated (settling)
        self.s_previous = None
        self.gated_change = None  # running mean of the feature change between ticks
        self.reason = ""
        self.checked_frame = None  # (count, coordinate sum) of the last cloud checked ...
        self.verdict = ""  # ... and what check() said of it

    @property
    def gated(self) -> bool:
        return bool(self.reason)

    def _problems(self, points, s, predicted_ds) -> list[str]:
        p = self.p
        out = []
        count = len(points)
        if len(self.counts) >= p.learn_ticks:
            counts = np.asarray(self.counts, float)
            median = float(np.median(counts))
            spread = MAD_TO_SIGMA * float(np.median(np.abs(counts - median)))
            if abs(count - median) > max(p.count_jump * median, p.count_sigma * spread):
                out.append(
                    f"point count jumped from ~{median:.0f} to {count} (limit +-"
                    f"{max(p.count_jump * median, p.count_sigma * spread):.0f})"
                )
        lo, hi = self.box
        grow = p.extent_margin * (hi - lo) + 0.005
        outside = np.any((points < lo - grow) | (points > hi + grow), axis=1).mean()
        if outside > p.extent_fraction:
            out.append(
                f"{100 * outside:.0f}% of the points lie outside the object's recent extent"
            )
        if self.innovation_scale is not None and self.clean_ticks >= p.learn_ticks:
            expected = self.s_good + (predicted_ds if not self.gated else 0.0)
            innovation = float(np.linalg.norm(s - expected))
            limit = p.innovation * self.innovation_scale + 0.5 * float(
                np.linalg.norm(predicted_ds)
            )
            if innovation > limit:
                out.append(
                    f"feature change {innovation:.2g} not explained by the commanded motion "
                    f"(limit {limit:.2g})"
                )
        return out

    def check(self, points: np.ndarray, s: np.ndarray, predicted_ds: np.ndarray) -> str:
        """
        Return '' when the measurement may drive the robot, else why it may not.

        points: (l, 3) graph frame; s: (m,); predicted_ds: (m,) W H^T v times the time since
        the previous cloud checked. The same cloud again (a tick faster than the camera) gets the
        same answer and teaches nothing.
        """
        if not self.p.enabled:
            return ""
        frame = (len(points), points.sum(axis=0).tobytes())
        if frame != self.checked_frame:
            self.checked_frame = frame
            self.verdict = self._check(points, s, predicted_ds)
        return self.verdict

    def _check(self, points: np.ndarray, s: np.ndarray, predicted_ds: np.ndarray) -> str:
        """Check a new cloud (see check)."""
        if self.s_good is None:
            self._accept(points, s, predicted_ds, first=True)
            return ""
        problems = self._problems(points, s, predicted_ds)
        stable = False
        if self.s_previous is not None:
            change = float(np.linalg.norm(s - self.s_previous))
            # before any clean innovation was learnt (gated from the second tick on), the gated
            # ticks' own mean change is the scale: still self-consistent, never stuck
            a = self.p.smoothing
            self.gated_change = (
                change if self.gated_change is None else (1 - a) * self.gated_change + a * change
            )
            scale = (
                self.innovation_scale if self.innovation_scale is not None else self.gated_change
            )
            stable = change <= self.p.innovation * scale
        self.s_previous = s.copy()
        if not problems:
            if self.gated:
                self.clean_streak += 1
                if self.clean_streak < self.p.settle_ticks:
                    return f"{self.reason} (settling {self.clean_streak}/{self.p.settle_ticks})"
                self.reason = ""
            self._accept(points, s, predicted_ds)
            return ""
        if self.gated:
            self.clean_streak = 0
            self.gated_ticks += 1
            self.stable_ticks = self.stable_ticks + 1 if stable else 0
            if (
                self.gated_ticks * self.dt >= self.p.max_hold
                and self.stable_ticks >= self.p.settle_ticks
            ):
                self.reason = ""
                self._accept(
                    points, s, predicted_ds, first=True
                )  # a lasting change: the new truth
                return ""
            return self.reason
        self.reason = "; ".join(problems)
        self.gated_ticks = 0
        self.stable_ticks = 0
        self.clean_streak = 0
        return self.reason

    def _accept(self, points, s, predicted_ds, first=False):
        a = self.p.smoothing
        if first:
            self.counts.clear()
            self.last_frame = None
        frame = self.checked_frame  # this cloud's fingerprint, made by check()
        if frame != self.last_frame:  # the same frame again tells nothing of the count's spread
            self.counts.append(len(points))
            self.last_frame = frame
        if not first:
            innovation = float(np.linalg.norm(s - self.s_good - predicted_ds))
            self.innovation_scale = (
                innovation
                if self.innovation_scale is None
                else (1 - a) * self.innovation_scale + a * innovation
            )
            self.clean_ticks += 1
        if first:
            self.clean_ticks = 0 if self.innovation_scale is None else self.clean_ticks
        self.s_good = s.copy()
        # the object's recent extent: grows at once to every clean cloud, shrinks slowly (so random
        # subsets of the points and a moving object both stay inside)
        box = np.stack([points.min(axis=0), points.max(axis=0)])
        if first or self.box is None:
            self.box = box
        else:
            shrunk = (1 - a) * self.box + a * box
            self.box = np.stack([np.minimum(shrunk[0], box[0]), np.maximum(shrunk[1], box[1])])
