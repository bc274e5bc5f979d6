"""Evaluation metrics (docs/method.md 7)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def chamfer_distance(points: np.ndarray, desired: np.ndarray) -> float:
    """d_CD = mean_x min_y |x - y| + mean_y min_x |y - x|; (l, 3), (l*, 3) m -> m."""
    if len(points) == 0 or len(desired) == 0:
        return float("nan")
    d1, _ = cKDTree(desired).query(points)
    d2, _ = cKDTree(points).query(desired)
    return float(d1.mean() + d2.mean())


def mesh_error(nodes: np.ndarray, desired_nodes: np.ndarray) -> float:
    """e_x: squared error summed over all object mesh nodes, m^2."""
    d = np.asarray(nodes) - np.asarray(desired_nodes)
    return float(np.einsum("ij,ij->", d, d))


def oscillation_amplitude(series, tail: float = 0.2) -> float:
    """Return the peak-to-peak amplitude of a series' last `tail` fraction, less its trend."""
    y = np.asarray(series, dtype=float)
    y = y[np.isfinite(y)]
    n = max(3, int(len(y) * tail))
    if len(y) < 3:
        return float("nan")
    y = y[-n:]
    t = np.arange(len(y))
    y = y - np.polyval(np.polyfit(t, y, 1), t)
    return float(y.max() - y.min())
