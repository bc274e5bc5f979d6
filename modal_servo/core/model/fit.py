"""
Superquadric recovery from a rest cloud (Solina & Bajcsy 1990), paper Section 4.1 second example.

Minimises sum_o (sqrt(a_x a_y a_z) (F(o)^a1 - 1))^2 over size, squareness and pose, starting from
the cloud's moments (centroid, principal axes, extents).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from .superquadric import Superquadric


@dataclass
class SuperquadricFit:
    shape: Superquadric
    pose: np.ndarray  # (4, 4) superquadric frame in the cloud's frame
    rms_residual: float  # rms of (F^a1 - 1) at the solution
    points_used: int


def fit_superquadric(points, squareness_bounds=(0.1, 1.9)) -> SuperquadricFit:
    """(l, 3) points (at least 12 finite ones) on the object's surface -> SuperquadricFit."""
    pts = np.asarray(points, dtype=float)
    pts = (
        pts[np.isfinite(pts).all(axis=1)]
        if pts.ndim == 2 and pts.shape[1] == 3
        else np.empty((0, 3))
    )
    if len(pts) < 12:
        raise ValueError(f"superquadric fit needs at least 12 finite points, got {len(pts)}")
    centroid = pts.mean(axis=0)
    evals, evecs = np.linalg.eigh(np.cov((pts - centroid).T))
    R0 = evecs[:, ::-1]
    if np.linalg.det(R0) < 0:
        R0[:, 2] *= -1

    def residual(x, R0):
        size, sq, t, R = (
            np.exp(x[:3]),
            x[3:5],
            x[5:8],
            R0 @ Rotation.from_rotvec(x[8:11]).as_matrix(),
        )
        p = np.abs((pts - t) @ R) / size
        F = (p[:, 0] ** (2 / sq[1]) + p[:, 1] ** (2 / sq[1])) ** (sq[1] / sq[0]) + p[:, 2] ** (
            2 / sq[0]
        )
        return np.sqrt(np.prod(size)) * (F ** sq[0] - 1.0)

    best = None
    for shift in range(3):  # each principal axis in turn as the superquadric z axis
        R_init = np.roll(R0, shift, axis=1)
        size0 = np.maximum(np.abs((pts - centroid) @ R_init).max(axis=0), 1e-4)
        x0 = np.concatenate([np.log(size0), [1.0, 1.0], centroid, np.zeros(3)])
        span = 2 * size0.max()
        lo = np.concatenate(
            [np.log(size0 * 0.2), [squareness_bounds[0]] * 2, centroid - span, [-np.pi] * 3]
        )
        hi = np.concatenate(
            [np.log(size0 * 5.0), [squareness_bounds[1]] * 2, centroid + span, [np.pi] * 3]
        )
        sol = least_squares(residual, x0, bounds=(lo, hi), x_scale="jac", args=(R_init,))
        if best is None or sol.cost < best[0].cost:
            best = (sol, R_init)
    sol, R0 = best
    x = sol.x
    R = R0 @ Rotation.from_rotvec(x[8:11]).as_matrix()
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, x[5:8]
    shape = Superquadric(tuple(np.exp(x[:3])), tuple(np.clip(x[3:5], 0.01, 2.0)))
    rms = float(np.sqrt(np.mean((sol.fun / np.sqrt(np.prod(np.exp(x[:3])))) ** 2)))
    return SuperquadricFit(shape, T, rms, len(pts))


def graph_spec_from_cloud(points, **graph_kwargs):
    """
    Graph from rest-shape measurements (Section 4.1).

    Fit a superquadric to the rest cloud and size the graph from it. Returns (GraphSpec, pose (4,
    4) of the fitted frame, SuperquadricFit). graph_kwargs: the other GraphSpec fields (node_count,
    material, modes).
    """
    from .graph import GraphSpec

    fit = fit_superquadric(points)
    spec = GraphSpec(size=fit.shape.size, squareness=fit.shape.squareness, **graph_kwargs)
    return spec, fit.pose, fit


def fitted_graph_spec(points, base):
    """
    `graph.fit`.

    The graph spec `base` (a GraphSpec) resized to the superquadric fitted to a rest cloud. The
    semi-axes are put in the paper's order (middle, largest, smallest: z, the thinnest axis, faces
    the camera) and rounded (0.1 mm, 0.01) so that refits of the same object hit the graph cache.
    Raises ValueError when the cloud cannot be fitted.
    """
    from dataclasses import replace

    fit = fit_superquadric(points)
    small, middle, large = sorted(fit.shape.size)
    size = tuple(max(1e-4, round(float(a), 4)) for a in (middle, large, small))
    squareness = tuple(round(float(e), 2) for e in fit.shape.squareness)
    return replace(base, size=size, squareness=squareness)
