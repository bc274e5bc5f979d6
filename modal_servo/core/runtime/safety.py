"""
The arm's safety limits on a servo's command: travel, turn, workspace box, separation, speed.

Measured from where the manipulation points and end effectors were at the first tick after the
start; each limit broken holds the arm still and names the parameter that set it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.frames import turn_angles
from ..params import DEFAULTS
from .status import HoldReason, Holding


@dataclass(frozen=True)
class SafetyParams:
    """The safety.* limits on a servo's command (m, rad, m/s, rad/s; the box in the base frame)."""

    max_linear_speed: float = DEFAULTS["safety.max_linear_speed"]
    max_angular_speed: float = DEFAULTS["safety.max_angular_speed"]
    max_travel: float = DEFAULTS["safety.max_travel"]
    max_turn: float = DEFAULTS["safety.max_turn"]
    min_separation: float = DEFAULTS["safety.min_separation"]
    workspace_min: tuple = tuple(DEFAULTS["safety.workspace_min"])
    workspace_max: tuple = tuple(DEFAULTS["safety.workspace_max"])


class SafetyLimits:
    """safety.max_travel, safety.max_turn and the workspace box (safety.workspace_min/max)."""

    def __init__(self, params: SafetyParams):
        self.params = params  # replaced whole when the parameters change
        self.reset()

    def reset(self):
        """Forget the start: the next check measures from there."""
        self.travel_origin = None  # (k, 3) base frame, where the manipulation points were
        self.turn_origin = None  # (k, 3, 3) base frame, the end effectors' rotations then
        self.turn = 0.0  # rad, the largest end-effector turn since then
        self.travels = self.turns = np.zeros(0)  # (k,) m and rad: each point's travel and turn

    def workspace(self) -> tuple[np.ndarray, np.ndarray, str]:
        """
        Return the manipulation points' box (lo (3,), hi (3,), base frame, m) and what sets it.

        safety.workspace_min/max, cut to where the servo started +- safety.max_travel on every
        axis (once started, with max_travel > 0): the tighter bound on each side holds.
        """
        p = self.params
        lo, hi = np.asarray(p.workspace_min, float), np.asarray(p.workspace_max, float)
        reach = p.max_travel
        if self.travel_origin is None or reach <= 0:
            return lo, hi, "safety.workspace_min/max"
        start_lo = self.travel_origin.min(axis=0) - reach
        start_hi = self.travel_origin.max(axis=0) + reach
        tighter = (start_lo > lo).any() or (start_hi < hi).any()
        looser = (start_lo < lo).any() or (start_hi > hi).any()
        source = (
            "start +- safety.max_travel and safety.workspace_min/max" if tighter and looser
            else "start +- safety.max_travel" if tighter else "safety.workspace_min/max"
        )
        return np.maximum(lo, start_lo), np.minimum(hi, start_hi), source

    def check(self, points: np.ndarray, rotations: np.ndarray) -> Holding | None:
        """
        Measure the manipulation points (k, 3) and end-effector rotations (k, 3, 3), base frame.

        Returns the hold of the first limit broken (travel, then workspace, then turn), or None.
        """
        p = self.params
        if self.travel_origin is None:
            self.travel_origin, self.turn_origin = points.copy(), rotations.copy()
        lo, hi, bound = self.workspace()
        self.travels = np.linalg.norm(points - self.travel_origin, axis=1)
        self.turns = turn_angles(self.turn_origin, rotations)
        travel, self.turn = float(self.travels.max()), float(self.turns.max())
        limit = p.max_travel
        if 0 < limit < travel:
            return Holding(HoldReason.TRAVEL, f"a manipulation point is {travel:.3f} m from "
                           f"where the servo started (safety.max_travel = {limit} m)")
        if ((points < lo) | (points > hi)).any():
            return Holding(HoldReason.WORKSPACE, f"the box of {bound}")
        if 0 < p.max_turn < self.turn:
            return Holding(HoldReason.TURN, f"an end effector has turned {self.turn:.3f} rad from "
                           f"where the servo started (safety.max_turn = {p.max_turn} rad)")
        return None


def keep_apart(points: np.ndarray, velocities: np.ndarray, distance: float) -> np.ndarray:
    """
    Velocities (k, 3) with no part that brings two points (k, 3) within `distance` closer.

    For every pair nearer than `distance` (m) that approaches, half of the approach speed along
    the line between them is taken from each; pairs apart, or separating, are left as they are.
    """
    k = len(points)
    if k < 2 or distance <= 0:
        return velocities
    i, j = np.triu_indices(k, 1)
    gap = points[i] - points[j]  # (P, 3)
    size = np.linalg.norm(gap, axis=1)
    u = gap / np.maximum(size, 1e-12)[:, None]
    closing = np.minimum(np.einsum("pd,pd->p", velocities[i] - velocities[j], u), 0.0)
    closing = np.where(size < distance, closing, 0.0)  # m/s, <= 0 where they approach
    out = velocities.copy()
    np.add.at(out, i, -0.5 * closing[:, None] * u)
    np.add.at(out, j, 0.5 * closing[:, None] * u)
    return out


def clamp_twists(twists: np.ndarray, max_linear: float, max_angular: float) -> np.ndarray:
    """
    Scale each (6,) twist so that |v| <= max_linear and |w| <= max_angular, direction kept.

    Norms by hypot: no underflow or overflow of the squares with absurd limits or commands.
    """
    lin = np.hypot.reduce(twists[:, :3], axis=1)
    ang = np.hypot.reduce(twists[:, 3:], axis=1)
    factor = np.minimum(
        1.0,
        np.minimum(max_linear / np.maximum(lin, 1e-300), max_angular / np.maximum(ang, 1e-300)),
    )
    return twists * factor[:, None]
