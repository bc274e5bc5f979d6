"""
The position features the noise-floor law servoes beside the modal ones (not in the paper).

K goal-region means (regions.py), then, with controller.residual_share > 0, k surface residuals
(surface_residuals.py), and with controller.rotation k surface turns (rad, the same module), all
(., 3) in the graph frame and flattened after the modal features in s. `weights` (k, K + k) is
how AdaptiveRobustController turns the position errors into each manipulation point's motion:
(1 - share) x the region weights, then share x the identity (each point against its own
residual), so that every row still sums to 1 and the loop's gain along a surface's normal, which
both kinds see whole, stays that of the region means alone. Each point turns against its own
surface turn (controller.turn_share), backed on a strip (a wire) by the region means' rotation
(controller.strip_ratio).

The residuals and turns pair every point with the goal, both ways, about 1 us a pair. With a
`budget` (controller.position_points > 0) a cloud of more points than that is paired as the means
of cubes sized at start so that the goal fills about `budget` of them, each weighing the points
it holds (the goal the same, its normals still estimated on every goal point): the pairing's
cost stops growing with the cloud and, as the means average rather than drop points, its noise
does not grow. The region means read every point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .regions import RegionMeans
from .surface_residuals import SurfaceResiduals
from ..params import DEFAULTS

CUBE_ITERATIONS = 6  # of the cube edge's fixed-point search at start (about 1 % off its count)


@dataclass(frozen=True)
class PositionFeatureParams:
    """The controller.* parameters of the position features (lengths in goal RMS radii)."""

    region_count: int = DEFAULTS["controller.region_count"]
    residual_share: float = DEFAULTS["controller.residual_share"]
    rotation: bool = DEFAULTS["controller.rotation"]
    turn_share: float = DEFAULTS["controller.turn_share"]
    position_points: int = DEFAULTS["controller.position_points"]
    residual_length: float = DEFAULTS["controller.residual_length"]
    single_residual_length: float = DEFAULTS["controller.single_residual_length"]
    turn_visibility: float = DEFAULTS["controller.turn_visibility"]
    strip_ratio: float = DEFAULTS["controller.strip_ratio"]

    def features(self, goal_points: np.ndarray, grasp_points: np.ndarray) -> "PositionFeatures":
        """Return the position features of a goal cloud (l, 3) and the grasps (k, 3)."""
        grasp = np.asarray(grasp_points, float).reshape(-1, 3)
        return PositionFeatures(
            goal_points, grasp, self.region_count, self.residual_share,
            turns=self.rotation and self.turn_share > 0, budget=self.position_points,
            residual_length=(self.single_residual_length if len(grasp) == 1
                             else self.residual_length),
            turn_visibility=self.turn_visibility, strip_ratio=self.strip_ratio,
        )


class PositionFeatures:
    """Region means and surface residuals of a goal cloud (l, 3) and the k grasps (k, 3)."""

    def __init__(
        self,
        goal_points: np.ndarray,
        grasp_points: np.ndarray,
        region_count: int,
        share: float,
        turns: bool = False,
        budget: int = DEFAULTS["controller.position_points"],
        residual_length: float = DEFAULTS["controller.residual_length"],
        turn_visibility: float = DEFAULTS["controller.turn_visibility"],
        strip_ratio: float = DEFAULTS["controller.strip_ratio"],
    ):
        self.budget = int(budget)  # above this many points a cloud is paired as cube means
        goal_points = np.asarray(goal_points, float)
        grasp = np.asarray(grasp_points, float).reshape(-1, 3)
        self.grasp = grasp  # (k, 3) the grasps at start: the turns' centres unless given
        self.regions = RegionMeans(goal_points, region_count)
        self.cube = cube_size(goal_points, self.budget)  # m, 0: every point paired
        goal, goal_counts = self.paired(goal_points)  # the normals still from every point
        normal_points = None if goal_counts is None else goal_points
        self.residuals = (
            SurfaceResiduals(goal, grasp, residual_length, goal_counts, normal_points)
            if share > 0 or turns else None
        )
        self.share = share
        self.turn_points = len(grasp) if turns else 0  # how many surface turns follow
        self.turn_visibility = float(turn_visibility)
        # (k,) grasps whose turn fit's goal patch is a strip (a wire): see controller.strip_ratio
        self.turn_strips = (
            self.residuals.patch_aspect(grasp) < strip_ratio if turns
            else np.zeros(len(grasp), bool)
        )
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
        points = np.asarray(points, float)
        parts = [self.regions.means(points).ravel()]
        if self.residuals is None:
            return parts[0]
        pairs = self.residuals.pairs(*self.paired(points))  # one for the residuals and turns
        if self.residual_points:
            parts.append(self.residuals.residuals(points, pairs).ravel())
        if self.turn_points:
            centres = self.grasp if grasp_points is None else grasp_points
            parts.append(self.residuals.turns(points, centres, pairs).ravel())
        return np.concatenate(parts)

    def turn_weights(self, grasp_points: np.ndarray) -> np.ndarray | None:
        """
        (k, 3, 3) weights of each grasp's turn command by what its goal surface shows, graph frame.

        grasp_points: (k, 3) or (3k,) the grasps now. None without surface turns or with
        controller.turn_visibility 0 (every direction whole).
        """
        if not self.turn_points or self.turn_visibility <= 0:
            return None
        return self.residuals.turn_weights(grasp_points, self.turn_visibility)

    def paired(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """
        Return what of a cloud (l, 3) the residuals pair: (points, None) or (V, 3) means, counts.

        The cube means past the budget, every point within it.
        """
        if self.cube <= 0 or len(points) <= self.budget:
            return points, None
        return cube_means(points, self.cube)


def index_stride(count: int, budget: int) -> int:
    """Return the smallest index stride leaving at most `budget` of `count` points (0: all)."""
    return max(1, -(-count // budget)) if budget > 0 else 1


def cube_size(goal_points: np.ndarray, budget: int) -> float:
    """
    Edge (m) of the cubes a goal cloud (G, 3) fills about `budget` of; 0 with no budget.

    Found on the goal itself, a surface's count of cubes going as 1 / edge^2; a goal of fewer
    points than that gives the edge at which half of its points would share a cube, scaled.
    """
    if budget <= 0 or len(goal_points) < 2:
        return 0.0
    target = min(budget, len(goal_points) // 2)
    extent = np.ptp(goal_points, axis=0).max()
    size = max(extent / np.sqrt(target), 1e-9)
    for _ in range(CUBE_ITERATIONS):
        size *= np.sqrt(len(cube_means(goal_points, size)[1]) / target)
    return float(size * np.sqrt(target / budget))


def cube_means(points: np.ndarray, size: float) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) means and (V,) counts of the points (l, 3) in each occupied cube of edge size (m)."""
    cells = np.floor(points / size).astype(np.int64)
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 1
    key = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
    if span.prod() <= 16 * len(points) + 4096:  # a dense table of the cubes: no sort
        counts = np.bincount(key, minlength=int(span.prod()))
        occupied = np.flatnonzero(counts)
        table = np.zeros(len(counts), np.int64)
        table[occupied] = np.arange(len(occupied))
        label, counts = table[key], counts[occupied]
    else:
        _, label, counts = np.unique(key, return_inverse=True, return_counts=True)
    sums = np.stack(
        [np.bincount(label, weights=points[:, a], minlength=len(counts)) for a in range(3)], axis=1
    )
    return sums / counts[:, None], counts
