"""
Goal-region means: coarse, correspondence-free position features (not in the paper).

The modal features are few, global and low-order: on some cells they fall along a path that
leads the grasp away from the goal, or stop falling millimetres short of it (DECISIONS:
Randomized cells). Region means are local and many:

- at start the goal cloud is split into K regions by k-means (fixed seed), all in the graph frame;
- every cloud's points go to the region whose goal centre is nearest (no correspondences), and
  each region's mean is a feature (K, 3); a point further from its centre than twice the region's
  goal radius plus a quarter of the goal's RMS radius is a stray (background, a leak) and left
  out; a region the cloud leaves empty has no mean (NaN: no data, which the law reads as no
  error and leaves out of its noise ratio);
- at the goal every mean is the goal's; where the object has moved, the points that fill a
  region come from further along the motion, so the region errors point the way the object went
  (on average; a single region's can lean a little against it, test_regions.py).

`weights` ties each manipulation point to the regions near it (diminishing rigidity,
exp(-distance / length)), which is how `AdaptiveRobustController` turns region errors into motion.
"""

from __future__ import annotations

import numpy as np
from scipy.cluster.vq import kmeans2


def rms_radius(points: np.ndarray, weights: np.ndarray | None = None) -> float:
    """RMS distance (m) of a cloud's points (l, 3) from their centroid, weighted by (l,) or 1."""
    centre = np.average(points, axis=0, weights=weights)
    return float(np.sqrt(np.average(((points - centre) ** 2).sum(axis=1), weights=weights)))


class RegionMeans:
    """K goal regions; `means` of a cloud (l, 3) -> (K, 3), graph frame, m."""

    def __init__(self, goal_points: np.ndarray, count: int, seed: int = 0):
        pts = np.asarray(goal_points, float)
        count = int(min(count, len(pts)))
        centres, _ = kmeans2(pts, count, minit="++", seed=np.random.default_rng(seed))
        self.centres = centres  # (K, 3) m
        self.count = count
        self.length = rms_radius(pts)  # m
        distance, label = self.nearest_centre(pts)
        radius = np.zeros(count)
        np.maximum.at(radius, label, distance)
        self.reach = 2.0 * radius + 0.25 * self.length  # (K,) m, beyond it a point is a stray
        self.goal_means = self._means(pts, fallback=centres)  # (K, 3)

    def nearest_centre(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(distance (l,) m, label (l,)) of each point's nearest region centre, by brute force."""
        # |p - c|^2 = |p|^2 - 2 p.c + |c|^2 over the K centres: K is small, no tree needed
        squared = (pts * pts).sum(axis=1)[:, None] - 2.0 * pts @ self.centres.T
        squared += (self.centres * self.centres).sum(axis=1)[None]  # (l, K)
        label = squared.argmin(axis=1)
        return np.sqrt(np.maximum(squared[np.arange(len(pts)), label], 0.0)), label

    def _means(self, pts: np.ndarray, fallback: np.ndarray) -> np.ndarray:
        distance, label = self.nearest_centre(pts)
        near = distance <= self.reach[label]
        pts, label = pts[near], label[near]
        counts = np.bincount(label, minlength=self.count)
        sums = np.stack(
            [np.bincount(label, weights=pts[:, a], minlength=self.count) for a in range(3)], axis=1
        )
        means = fallback.copy()
        seen = counts > 0
        means[seen] = sums[seen] / counts[seen, None]
        return means

    def means(self, points: np.ndarray) -> np.ndarray:
        """(K, 3) region means of a finite cloud (l, 3); NaN for a region left empty."""
        empty = np.full_like(self.goal_means, np.nan)
        return self._means(np.asarray(points, float), fallback=empty)

    def weights(self, grasp_points: np.ndarray) -> np.ndarray:
        """(k, K), rows summing to 1: exp(-|goal mean - grasp| / RMS radius of the goal)."""
        d = np.linalg.norm(
            np.asarray(grasp_points, float)[:, None, :] - self.goal_means[None], axis=2
        )
        w = np.exp(-(d - d.min(axis=1, keepdims=True)) / max(self.length, 1e-9))
        return w / w.sum(axis=1, keepdims=True)
