"""
Rigid transforms and the graph-frame rules (paper Section 7.1, docs/method.md 2).

Poses are 4x4 homogeneous matrices T_a_b (frame b expressed in frame a); quaternions are ROS order
[x, y, z, w]. The graph frame {g} is fixed at t0 with +z toward the camera.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def pose_matrix(position, quaternion_xyzw) -> np.ndarray:
    T = np.eye(4)
    q = np.asarray(quaternion_xyzw, dtype=float)
    n = np.linalg.norm(q)
    if not np.isfinite(n) or n < 1e-9:
        raise ValueError(f"quaternion {list(q)} has zero or non-finite norm")
    T[:3, :3] = Rotation.from_quat(q / n).as_matrix()
    T[:3, 3] = position
    return T


def pose_from_xyzquat(values) -> np.ndarray:
    """[x, y, z, qx, qy, qz, qw] -> 4x4."""
    values = list(values)
    if len(values) != 7:
        raise ValueError(f"expected [x, y, z, qx, qy, qz, qw], got {len(values)} values")
    return pose_matrix(values[:3], values[3:])


def quaternion_xyzw(T: np.ndarray) -> np.ndarray:
    return Rotation.from_matrix(T[:3, :3]).as_quat()


def invert(T: np.ndarray) -> np.ndarray:
    Ti = np.eye(4)
    Ti[:3, :3] = T[:3, :3].T
    Ti[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return Ti


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(l, 3) points in frame b -> frame a, with T = T_a_b."""
    out = points @ T[:3, :3].T
    out += T[:3, 3]  # in place: a second (l, 3) array costs 2x the product at 640x480
    return out


def turn_angles(start: np.ndarray, now: np.ndarray) -> np.ndarray:
    """(k,) rad: the angle of each rotation now (k, 3, 3) relative to start (k, 3, 3)."""
    cos = 0.5 * (np.einsum("kij,kij->k", start, now) - 1.0)  # (trace(start^T now) - 1) / 2
    return np.arccos(np.clip(cos, -1.0, 1.0))


def look_at(position, target, up) -> np.ndarray:
    """Camera optical frame (z forward, x right, y down) at `position` looking at `target`."""
    z = np.asarray(target, float) - position
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("camera up vector is parallel to the viewing direction")
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    T[:3, 3] = position
    return T


def _face_camera(R: np.ndarray, centroid: np.ndarray, camera_position: np.ndarray) -> np.ndarray:
    """Flip R by pi about its x axis when its z axis points away from the camera."""
    if np.dot(camera_position - centroid, R[:, 2]) < 0:
        R = R @ np.diag([1.0, -1.0, -1.0])
    return R


def graph_pose_end_effector(ee_rotation, points, a_z, camera_position) -> np.ndarray:
    """
    Experiments' rule.

    R = end-effector rotation at t0 (z toward the camera), origin = centroid - a_z z.
    """
    centroid = np.asarray(points).mean(axis=0)
    R = _face_camera(np.asarray(ee_rotation, float), centroid, np.asarray(camera_position, float))
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = centroid - a_z * R[:, 2]
    return T


def graph_pose_moments(points, graph_size, camera_position) -> np.ndarray:
    """
    Moment rule (Pentland): centroid and principal axes.

    The largest-variance axis goes to the graph's largest semi-axis, and so on; z toward the
    camera; origin offset by a_z like the experiments' rule so the measured surface lies on the
    graph's upper surface.
    """
    points = np.asarray(points, float)
    centroid = points.mean(axis=0)
    evals, evecs = np.linalg.eigh(np.cov((points - centroid).T))
    by_variance = evecs[:, np.argsort(evals)[::-1]]  # columns: largest .. smallest variance
    order = np.argsort(np.asarray(graph_size))[::-1]  # graph axes largest .. smallest
    R = np.zeros((3, 3))
    R[:, order] = by_variance
    if np.linalg.det(R) < 0:
        R[:, order[1]] *= -1.0
    R = _face_camera(R, centroid, np.asarray(camera_position, float))
    if np.linalg.det(R) < 0:
        R[:, 0] *= -1.0
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = centroid - graph_size[2] * R[:, 2]
    return T
