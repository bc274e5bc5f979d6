"""
Surface residuals: how far the seen surface is from the goal's, along the goal's normals.

Region means (regions.py) see where the material is, and a motion along the surface shows in
them; what the surface Chamfer distance counts, and what they see only in part (a region's mean
also moves with what the camera sees of its faces), is the surface's offset along its normal.
These features measure that offset near each manipulation point, with no correspondences:

- at start every goal point gets the normal of its 12 nearest goal points (PCA), all in the graph
  frame;
- each cloud point p is paired with its nearest goal point g, and each goal point g with its
  nearest cloud point p; a pair more than the goal's RMS radius apart is left out (a stray);
- the residual of a pair is its offset along g's normal, ((p - g) . n_g) n_g, so a slide along
  the surface counts for nothing, as it does in the surface Chamfer distance;
- manipulation point i's feature is the mean residual of both pairings, weighted by
  exp(-|g - grasp_i| / RMS radius) (nearest goal point 1).

At the goal every feature is zero; where the surface near a manipulation point has moved along
its normal, that point's feature is the motion (test_surface_residuals.py).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .regions import rms_radius

NORMAL_NEIGHBOURS = 12


class SurfaceResiduals:
    """k manipulation points' residuals of a cloud (l, 3) -> (k, 3), graph frame, m."""

    def __init__(self, goal_points: np.ndarray, grasp_points: np.ndarray):
        self.goal = np.asarray(goal_points, float)
        self.tree = cKDTree(self.goal)
        grasp = np.asarray(grasp_points, float).reshape(-1, 3)
        self.count = len(grasp)
        self.length = rms_radius(self.goal)  # m
        count = min(NORMAL_NEIGHBOURS, len(self.goal))
        _, near = self.tree.query(self.goal, k=list(range(1, count + 1)))  # (G, count)
        local = self.goal[near] - self.goal[near].mean(axis=1, keepdims=True)
        _, axes = np.linalg.eigh(np.einsum("gni,gnj->gij", local, local))
        self.normals = axes[:, :, 0]  # (G, 3) the smallest principal axis, sign arbitrary
        d = np.linalg.norm(self.goal[:, None, :] - grasp[None], axis=2)
        self.weights = np.exp(-(d - d.min(axis=0)) / max(self.length, 1e-9))  # (G, k)

    def _along_normal(self, offsets: np.ndarray, goal_index: np.ndarray) -> np.ndarray:
        n = self.normals[goal_index]
        return np.einsum("li,li->l", offsets, n)[:, None] * n

    def residuals(self, points: np.ndarray) -> np.ndarray:
        """(k, 3) weighted normal offsets of a finite cloud (l, 3) from the goal; 0: no pairs."""
        pts = np.asarray(points, float)
        total = np.zeros((self.count, 3))
        weight = np.zeros(self.count)
        if len(pts) == 0:
            return total
        dist, g = self.tree.query(pts)  # cloud -> goal
        near = dist <= self.length
        g = g[near]
        total += self.weights[g].T @ self._along_normal(pts[near] - self.goal[g], g)
        weight += self.weights[g].sum(axis=0)
        dist, p = cKDTree(pts).query(self.goal)  # goal -> cloud
        g = np.flatnonzero(dist <= self.length)
        total += self.weights[g].T @ self._along_normal(pts[p[g]] - self.goal[g], g)
        weight += self.weights[g].sum(axis=0)
        return total / np.maximum(weight, 1e-300)[:, None]
