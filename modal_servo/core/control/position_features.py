"""
The position features the calibrated law servoes beside the modal ones (not in the paper).

K goal-region means (regions.py), then, with controller.residual_share > 0, k surface residuals
(surface_residuals.py), and with controller.rotation k surface turns (rad, the same module), all
(., 3) in the graph frame and flattened after the modal features in s. `weights` (k, K + k) is
how AdaptiveRobustController turns the position errors into each manipulation point's motion:
(1 - share) x the region weights, then share x the identity (each point against its own
residual), so that every row still sums to 1 and the loop's gain along a surface's normal, which
both kinds see whole, stays that of the region means alone. Each point turns against its own
surface turn (controller.turn_share).

All of them are means, so with a `budget` (controller.position_points > 0) they read a cloud
(and the goal) thinned to at most that many points by an index stride: their cost stops growing
with the cloud, and their noise grows as 1 / sqrt(budget).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .regions import RegionMeans
from .surface_residuals import SurfaceResiduals
from ..params import DEFAULTS


@dataclass(frozen=True)
class PositionFeatureParams:
    """The controller.* parameters of the position features (lengths in goal RMS radii)."""

    regions: int = DEFAULTS["controller.regions"]
    residual_share: float = DEFAULTS["controller.residual_share"]
    rotation: bool = DEFAULTS["controller.rotation"]
    turn_share: float = DEFAULTS["controller.turn_share"]
    position_points: int = DEFAULTS["controller.position_points"]
    residual_length: float = DEFAULTS["controller.residual_length"]
    single_residual_length: float = DEFAULTS["controller.single_residual_length"]

    def features(self, goal_points: np.ndarray, grasp_points: np.ndarray) -> "PositionFeatures":
        """Return the position features of a goal cloud (l, 3) and the grasps (k, 3)."""
        grasp = np.asarray(grasp_points, float).reshape(-1, 3)
        return PositionFeatures(
            goal_points, grasp, self.regions, self.residual_share,
            turns=self.rotation and self.turn_share > 0, budget=self.position_points,
            residual_length=(self.single_residual_length if len(grasp) == 1
                             else self.residual_length),
        )


class PositionFeatures:
    """Region means and surface residuals of a goal cloud (l, 3) and the k grasps (k, 3)."""

    def __init__(
        self,
        goal_points: np.ndarray,
        grasp_points: np.ndarray,
        regions: int,
        share: float,
        turns: bool = False,
        budget: int = DEFAULTS["controller.position_points"],
        residual_length: float = DEFAULTS["controller.residual_length"],
    ):
        self.budget = int(budget)  # points read of a cloud or the goal, at most (0: all)
        goal_points = thinned(np.asarray(goal_points, float), self.budget)
        grasp = np.asarray(grasp_points, float).reshape(-1, 3)
        self.grasp = grasp  # (k, 3) the grasps at start: the turns' centres unless given
        self.regions = RegionMeans(goal_points, regions)
        self.residuals = (SurfaceResiduals(goal_points, grasp, residual_length)
                          if share > 0 or turns else None)
        self.share = share
        self.turn_points = len(grasp) if turns else 0  # how many surface turns follow
        region_weights = self.regions.weights(grasp)
        if share <= 0:
            self.weights = region_weights  # (k, K)
        else:
            self.weights = np.concatenate(
                [(1.0 - share) * region_weights, share * np.eye(len(grasp))], axis=1
            )  # (k, K + k)

    @property
    def residual_points(self) -> int:
        """How many of the last position features are surface residuals (one per grasp)."""
        return 0 if self.share <= 0 else self.residuals.count

    def values(self, points: np.ndarray, grasp_points: np.ndarray | None = None) -> np.ndarray:
        """
        (3 (K + k + k'),) region means, residuals, then turns of a finite cloud (l, 3).

        grasp_points: (k, 3) or (3k,) the grasps now, the surface turns' centres (None: at start).
        """
        points = thinned(points, self.budget)
        parts = [self.regions.means(points).ravel()]
        if self.residuals is None:
            return parts[0]
        pairs = self.residuals.pairs(points)  # one pairing for the residuals and the turns
        if self.residual_points:
            parts.append(self.residuals.residuals(points, pairs).ravel())
        if self.turn_points:
            centres = self.grasp if grasp_points is None else grasp_points
            parts.append(self.residuals.turns(points, centres, pairs).ravel())
        return np.concatenate(parts)


def index_stride(count: int, budget: int) -> int:
    """Return the smallest index stride leaving at most `budget` of `count` points (0: all)."""
    return max(1, -(-count // budget)) if budget > 0 else 1


def thinned(points: np.ndarray, budget: int) -> np.ndarray:
    """(<= budget, 3): every n-th point of a cloud (l, 3), n the smallest stride that fits."""
    return points[:: index_stride(len(points), budget)]
