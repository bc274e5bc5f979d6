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
  exp(-|g - grasp_i| / (length x RMS radius)) (nearest goal point 1; length is
  controller.residual_length).

At the goal every feature is zero; where the surface near a manipulation point has moved along
its normal, that point's feature is the motion (test_surface_residuals.py).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .regions import rms_radius

NORMAL_NEIGHBOURS = 12
TURN_LENGTH = 0.3  # the turns' weights fall off over this share of the goal's RMS radius
TURN_OBSERVABLE = 0.02  # point-to-plane directions under this share of the largest: unseen


class SurfaceResiduals:
    """k manipulation points' residuals of a cloud (l, 3) -> (k, 3), graph frame, m."""

    def __init__(self, goal_points: np.ndarray, grasp_points: np.ndarray, length: float = 1.0,
                 goal_counts: np.ndarray | None = None, normal_points: np.ndarray | None = None):
        """
        length: share of the goal's RMS radius over which the residuals' weights fall off.

        goal_counts: (G,) how many points each goal point stands for (cube means; None: 1 each).
        normal_points: (G', 3) the goal cloud the normals are estimated on, each goal point
        taking that of its nearest (None: the goal points themselves).
        """
        self.goal = np.asarray(goal_points, float)
        self.goal_counts = (np.ones(len(self.goal)) if goal_counts is None
                            else np.asarray(goal_counts, float))
        self.tree = cKDTree(self.goal)
        grasp = np.asarray(grasp_points, float).reshape(-1, 3)
        self.count = len(grasp)
        self.length = rms_radius(self.goal, goal_counts)  # m
        if normal_points is None:
            self.normals = surface_normals(self.goal, self.tree)  # (G, 3)
        else:
            source = np.asarray(normal_points, float)
            tree = cKDTree(source)
            self.normals = surface_normals(source, tree)[tree.query(self.goal)[1]]
        self.weights = self.near_weights(grasp, length)  # (G, k)

    def near_weights(self, grasp_points: np.ndarray, length: float) -> np.ndarray:
        """
        (G, k) weights of the goal points near each grasp (k, 3): exp(-d / (length x RMS radius)).

        d is a goal point's distance to the grasp less that of the goal point nearest to it.
        """
        grasp = np.asarray(grasp_points, float).reshape(-1, 3)
        d = np.linalg.norm(self.goal[:, None, :] - grasp[None], axis=2)
        return np.exp(-(d - d.min(axis=0)) / max(length * self.length, 1e-9))

    def _along_normal(self, offsets: np.ndarray, goal_index: np.ndarray) -> np.ndarray:
        n = self.normals[goal_index]
        return np.einsum("li,li->l", offsets, n)[:, None] * n

    def pairs(self, points: np.ndarray, counts: np.ndarray | None = None) -> tuple:
        """
        Both pairings of a finite cloud (l, 3) with the goal, strays left out.

        counts: (l,) how many points each cloud point stands for (cube means; None: 1 each).
        Returns (goal index (P,), offset p - g (P, 3) m, weight (P,)) of every cloud -> goal and
        goal -> cloud pair, a pair weighing as many points as its first member stands for.
        """
        pts = np.asarray(points, float)
        if len(pts) == 0:
            return np.zeros(0, int), np.zeros((0, 3)), np.zeros(0)
        # a pair further apart than self.length is a stray: the queries stop looking there
        dist, g = self.tree.query(pts, distance_upper_bound=self.length)  # cloud -> goal
        near = dist <= self.length
        # goal -> cloud: a tree of this cloud alone, built unbalanced (2.5x faster, same pairs)
        dist_back, p = cKDTree(pts, balanced_tree=False, compact_nodes=False).query(
            self.goal, distance_upper_bound=self.length
        )
        back = np.flatnonzero(dist_back <= self.length)
        index = np.concatenate([g[near], back])
        offset = np.concatenate([pts[near] - self.goal[g[near]], pts[p[back]] - self.goal[back]])
        cloud_counts = np.ones(len(pts)) if counts is None else np.asarray(counts, float)
        weight = np.concatenate([cloud_counts[near], self.goal_counts[back]])
        return index, offset, weight

    def residuals(self, points: np.ndarray, pairs=None) -> np.ndarray:
        """
        (k, 3) weighted normal offsets of a finite cloud (l, 3) from the goal; NaN: no pairs.

        pairs: `self.pairs(points)` where already made.
        """
        index, offset, weight = self.pairs(points) if pairs is None else pairs
        if len(index) == 0:
            return np.full((self.count, 3), np.nan)
        w = self.weights[index] * weight[:, None]  # (P, k)
        total = w.T @ self._along_normal(offset, index)
        return total / np.maximum(w.sum(axis=0), 1e-300)[:, None]

    def turns(self, points: np.ndarray, grasp_points: np.ndarray, pairs=None) -> np.ndarray:
        """
        (k, 3) rad: each manipulation point's turn of the seen surface from the goal's.

        The rotation part of a weighted point-to-plane fit (one linearised ICP step) about the
        point's current position (grasp_points (k, 3) or (3k,), graph frame): the offsets
        d = (p - g) . n of both pairings against t . n + w . ((g - grasp) x n), weighted over
        TURN_LENGTH from the goal surface nearest that position, where the grasp ends (about its
        start the fit would read the goal's surface as far from the gripper as the move). A turn
        about a flat surface's own normal, or a rod's axis, moves no surface along its normal:
        such directions (eigenvalues under TURN_OBSERVABLE x the largest, levers in units of the
        goal's RMS radius) are left out, never divided by. NaN where nothing is seen. pairs:
        `self.pairs(points)` where already made.
        """
        grasp = np.asarray(grasp_points, float).reshape(-1, 3)
        index, offset, weight = self.pairs(points) if pairs is None else pairs
        if len(index) == 0:
            return np.full((len(grasp), 3), np.nan)
        n = self.normals[index]  # (P, 3)
        d = np.einsum("pi,pi->p", offset, n)  # (P,)
        lever = self.goal[index][:, None, :] - grasp[None]  # (P, k, 3)
        rows = np.concatenate(
            [np.broadcast_to(n[:, None], lever.shape), np.cross(lever, n[:, None]) / self.length],
            axis=2,
        )  # (P, k, 6)
        w = self.near_weights(grasp, TURN_LENGTH)[index] * weight[:, None]  # (P, k)
        weighted = (rows * w[:, :, None]).transpose(1, 2, 0)  # (k, 6, P)
        normal = weighted @ rows.transpose(1, 0, 2)  # (k, 6, 6)
        right = weighted @ d  # (k, 6)
        return solve_seen(normal, right, TURN_OBSERVABLE)[:, 3:] / self.length

    def turn_weights(self, grasp_points: np.ndarray, visibility: float) -> np.ndarray:
        """
        (k, 3, 3) how much of each turn direction to command at the grasps (k, 3), graph frame.

        The turn directions' visibility is the goal side of the turn fit (turns): the eigenvalues
        of sum w (lever x n)(lever x n)^T over the goal surface near each grasp. A direction seen
        less than `visibility` x the best-seen one (a flat patch's normal, a rod's axis) is
        weighted in proportion, the others 1: the learnt turn gain's skew part, or a reading
        of a strongly bent surface, may not turn a gripper about an axis its surface cannot show.
        """
        grasp = np.asarray(grasp_points, float).reshape(-1, 3)
        w = self.near_weights(grasp, TURN_LENGTH) * self.goal_counts[:, None]  # (G, k)
        lever = np.cross(self.goal[:, None, :] - grasp[None], self.normals[:, None]) / self.length
        seen = np.einsum("gk,gki,gkj->kij", w, lever, lever)  # (k, 3, 3)
        values, vectors = np.linalg.eigh(seen)
        best = np.maximum(values[:, -1:], 1e-300)
        share = np.clip(values / (max(visibility, 1e-12) * best), 0.0, 1.0)  # (k, 3)
        return np.einsum("kij,kj,klj->kil", vectors, share, vectors)

    def patch_aspect(self, grasp_points: np.ndarray) -> np.ndarray:
        """
        (k,) second over first principal spread of the goal patch the turn fit reads at each grasp.

        The patch is the goal surface under the turn weights (TURN_LENGTH) about the grasps (k, 3):
        about 0.1 on a wire, 0.4-0.5 on a tube, 0.7 or more on sheets, blocks and livers.
        """
        grasp = np.asarray(grasp_points, float).reshape(-1, 3)
        w = self.near_weights(grasp, TURN_LENGTH) * self.goal_counts[:, None]  # (G, k)
        w = w / w.sum(axis=0)
        centred = self.goal[:, None, :] - np.einsum("gk,gi->ki", w, self.goal)[None]  # (G, k, 3)
        spread = np.linalg.eigvalsh(np.einsum("gk,gki,gkj->kij", w, centred, centred))  # ascending
        return np.sqrt(np.maximum(spread[:, 1], 0.0) / np.maximum(spread[:, 2], 1e-300))


def surface_normals(points: np.ndarray, tree: cKDTree) -> np.ndarray:
    """(G, 3) unit normals of a cloud (G, 3) by PCA of each point's NORMAL_NEIGHBOURS, any sign."""
    count = min(NORMAL_NEIGHBOURS, len(points))
    _, near = tree.query(points, k=list(range(1, count + 1)))  # (G, count)
    local = points[near] - points[near].mean(axis=1, keepdims=True)
    _, axes = np.linalg.eigh(np.einsum("gni,gnj->gij", local, local))
    return axes[:, :, 0]  # the smallest principal axis


def solve_seen(matrices: np.ndarray, right: np.ndarray, cut: float) -> np.ndarray:
    """
    (k, n): x solving each symmetric (n, n) system of matrices (k, n, n) = right (k, n).

    Only in the directions it sees: eigen-directions with eigenvalues under cut x the largest
    are left out (x has no part along them), never divided by.
    """
    values, vectors = np.linalg.eigh(matrices)
    seen = values > cut * np.maximum(values[:, -1:], 1e-300)
    inverse = np.where(seen, 1.0 / np.where(seen, values, 1.0), 0.0)  # (k, n)
    return np.einsum("kij,kj,klj,kl->ki", vectors, inverse, vectors, right)
