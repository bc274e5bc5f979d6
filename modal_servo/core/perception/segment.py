"""
From a camera's raw cloud to the object alone, numpy/scipy only (the segmenter node's stages).

In the base frame: a crop box, an optional voxel grid, removal of the dominant near-horizontal
plane (the table) by RANSAC, an optional HSV colour window, and Euclidean clustering keeping the
largest cluster or the one nearest a point. The result is the indices of the kept input points,
so the node publishes them in the camera frame with the input's stamp.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..params import SEGMENTER_DEFAULTS as DEFAULTS

DENSE_VOXELS = 50_000_000  # voxels up to which the voxel grid is a dense array


@dataclass(frozen=True)
class SegmentParams:
    """The stages' settings (segmenter node parameters, YAML group by group); metres, degrees."""

    crop_min: tuple = tuple(DEFAULTS["crop.min"])  # crop box in the base frame (m)
    crop_max: tuple = tuple(DEFAULTS["crop.max"])
    voxel_size: float = DEFAULTS["voxel.size"]  # m; 0: no voxel grid
    plane_enabled: bool = DEFAULTS["plane.enabled"]
    plane_threshold: float = DEFAULTS["plane.threshold"]  # m: this close to the plane: table
    plane_max_tilt: float = DEFAULTS["plane.max_tilt"]  # deg, plane normal from the base z axis
    plane_min_fraction: float = DEFAULTS["plane.min_fraction"]  # fewer inliers: the plane is kept
    plane_iterations: int = DEFAULTS["plane.iterations"]
    colour_enabled: bool = DEFAULTS["colour.enabled"]  # HSV window, when the cloud has RGB
    hue_min: float = DEFAULTS["colour.hue_min"]  # 0-1 (hue_min > hue_max wraps through red)
    hue_max: float = DEFAULTS["colour.hue_max"]
    saturation_min: float = DEFAULTS["colour.saturation_min"]
    value_min: float = DEFAULTS["colour.value_min"]
    cluster_tolerance: float = DEFAULTS["cluster.tolerance"]  # m between neighbours of one cluster
    cluster_min_points: int = DEFAULTS["cluster.min_points"]
    cluster_select: str = DEFAULTS["cluster.select"]  # 'largest' or 'nearest' (to near_point)
    near_point: tuple = tuple(DEFAULTS["cluster.near_point"])  # base frame (m), for nearest
    seed: int = 0

    def __post_init__(self):
        lo, hi = np.asarray(self.crop_min, float), np.asarray(self.crop_max, float)
        if lo.shape != (3,) or hi.shape != (3,) or not (lo < hi).all():
            raise ValueError(f"crop.min must be below crop.max on every axis, got {lo}, {hi}")
        for name in ("voxel_size", "plane_threshold", "cluster_tolerance"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.cluster_tolerance <= 0:
            raise ValueError("cluster.tolerance must be > 0")
        if self.cluster_select not in ("largest", "nearest"):
            raise ValueError(f"cluster.select must be 'largest' or 'nearest', got "
                             f"'{self.cluster_select}'")


@dataclass
class Segmentation:
    """Which input points are the object, and what each stage kept."""

    indices: np.ndarray  # (l,) into the input cloud
    counts: dict = field(default_factory=dict)  # stage -> points after it
    problem: str = ""  # '' or why nothing is left


def rgb_to_hsv(rgb: np.ndarray) -> np.ndarray:
    """(n, 3) RGB in [0, 1] -> (n, 3) HSV in [0, 1]."""
    r, g, b = rgb.T
    v = rgb.max(axis=1)
    c = v - rgb.min(axis=1)
    s = np.divide(c, v, out=np.zeros_like(v), where=v > 0)
    safe = np.where(c > 0, c, 1.0)
    other = np.where(v == g, (b - r) / safe + 2, (r - g) / safe + 4)
    h = np.where(v == r, ((g - b) / safe) % 6, other)
    return np.stack([np.where(c > 0, h / 6.0, 0.0), s, v], axis=1)


def dominant_plane(points: np.ndarray, p: SegmentParams, rng) -> tuple[np.ndarray, np.ndarray]:
    """
    RANSAC on near-horizontal planes -> (unit normal (3,), offset) with n.x = offset.

    Hypotheses are drawn in one batch; the best is refined by least squares on its inliers.
    Returns a zero normal when no plane within plane_max_tilt is found.
    """
    n = len(points)
    if n < 3:
        return np.zeros(3), 0.0
    trios = points[rng.integers(0, n, (p.plane_iterations, 3))]  # (H, 3, 3)
    normals = np.cross(trios[:, 1] - trios[:, 0], trios[:, 2] - trios[:, 0])
    norm = np.linalg.norm(normals, axis=1)
    ok = norm > 1e-12
    normals = normals[ok] / norm[ok, None]
    normals *= np.sign(normals[:, 2:3] + 1e-12)  # up
    level = normals[:, 2] >= np.cos(np.radians(p.plane_max_tilt))
    normals, anchors = normals[level], trios[ok][level, 0]
    if len(normals) == 0:
        return np.zeros(3), 0.0
    offsets = np.einsum("hj,hj->h", normals, anchors)
    sample = points[rng.integers(0, n, min(n, 2000))]  # score on a subsample
    inliers = (np.abs(sample @ normals.T - offsets) < p.plane_threshold).sum(axis=0)
    best = int(np.argmax(inliers))
    normal, offset = normals[best], offsets[best]
    near = np.abs(points @ normal - offset) < p.plane_threshold
    if near.sum() >= 3:  # least-squares refinement on the inliers
        inliers = points[near]
        centre = inliers.mean(axis=0)
        local = inliers - centre
        normal = np.linalg.eigh(local.T @ local)[1][:, 0]  # the smallest principal axis
        normal *= np.sign(normal[2] + 1e-12)
        offset = float(centre @ normal)
    return normal, offset


def clusters(points: np.ndarray, tolerance: float) -> np.ndarray:
    """(n,) cluster label of each point: connected components of the tolerance-neighbour graph."""
    pairs = cKDTree(points).query_pairs(tolerance, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                       shape=(len(points), len(points)))
    return connected_components(graph, directed=False)[1]


def in_box(points: np.ndarray, lo, hi) -> np.ndarray:
    """(n,) mask of the points (n, 3) inside the box [lo, hi], one column at a time."""
    mask = np.ones(len(points), bool)
    for axis in range(3):
        column = points[:, axis]
        mask &= (column >= lo[axis]) & (column <= hi[axis])
    return mask


def voxel_representatives(points: np.ndarray, size: float) -> np.ndarray:
    """
    Sorted indices of one point per occupied voxel of edge `size` (m).

    Up to DENSE_VOXELS voxels in the points' (n, 3) extent, a dense key grid is written once and
    read back (no sort, no fill) and a voxel's last point in the cloud is kept; beyond that, the
    keys are sorted and its first point is kept. Column by column throughout (3x faster than on
    the (n, 3) array at 640x480).
    """
    cells = []
    for axis in range(3):
        column = points[:, axis]
        cells.append(((column - column.min()) * (1.0 / size)).astype(np.int64))
    span = [int(c.max()) + 1 for c in cells]
    keys = (cells[0] * span[1] + cells[1]) * span[2] + cells[2]  # one int per voxel
    order = np.arange(len(keys))
    if span[0] * span[1] * span[2] <= DENSE_VOXELS:
        last = np.empty(span[0] * span[1] * span[2], np.int64)
        last[keys] = order  # the last writer of a voxel wins
        return np.flatnonzero(last[keys] == order)
    order = np.argsort(keys, kind="stable")
    first = order[np.r_[True, keys[order][1:] != keys[order][:-1]]]
    return np.sort(first)


def segment(points_base: np.ndarray, p: SegmentParams, rgb: np.ndarray | None = None
            ) -> Segmentation:
    """
    Segment a finite cloud (n, 3) in the base frame, with optional colours (n, 3) in [0, 1].

    Returns the indices of the object's points, the count after each stage, and why the result
    is empty when it is.
    """
    rng = np.random.default_rng(p.seed)
    counts = {"input": len(points_base)}
    idx = np.flatnonzero(in_box(points_base, p.crop_min, p.crop_max))
    counts["crop"] = len(idx)
    if len(idx) == 0:
        return Segmentation(idx, counts, "nothing in the crop box")
    if p.voxel_size > 0:
        cropped = points_base if len(idx) == len(points_base) else points_base[idx]
        idx = idx[voxel_representatives(cropped, p.voxel_size)]
        counts["voxel"] = len(idx)
    if p.plane_enabled:
        normal, offset = dominant_plane(points_base[idx], p, rng)
        if normal.any():
            on_plane = np.abs(points_base[idx] @ normal - offset) < p.plane_threshold
            if on_plane.mean() >= p.plane_min_fraction:
                idx = idx[~on_plane]
        counts["plane"] = len(idx)
        if len(idx) == 0:
            return Segmentation(idx, counts, "nothing left off the table plane")
    if p.colour_enabled and rgb is not None:
        hsv = rgb_to_hsv(rgb[idx])
        hue = hsv[:, 0]
        in_hue = (hue >= p.hue_min) & (hue <= p.hue_max) if p.hue_min <= p.hue_max else \
            (hue >= p.hue_min) | (hue <= p.hue_max)
        idx = idx[in_hue & (hsv[:, 1] >= p.saturation_min) & (hsv[:, 2] >= p.value_min)]
        counts["colour"] = len(idx)
        if len(idx) == 0:
            return Segmentation(idx, counts, "no point in the colour window")
    labels = clusters(points_base[idx], p.cluster_tolerance)
    sizes = np.bincount(labels)
    big = np.flatnonzero(sizes >= p.cluster_min_points)
    if len(big) == 0:
        counts["cluster"] = 0
        return Segmentation(idx[:0], counts, f"no cluster of at least {p.cluster_min_points} "
                                             f"points (largest {sizes.max()})")
    if p.cluster_select == "nearest":
        d = np.linalg.norm(points_base[idx] - np.asarray(p.near_point), axis=1)
        nearest = np.full(labels.max() + 1, np.inf)
        np.minimum.at(nearest, labels, d)
        chosen = big[np.argmin(nearest[big])]
    else:
        chosen = big[np.argmax(sizes[big])]
    idx = idx[labels == chosen]
    counts["cluster"] = len(idx)
    return Segmentation(idx, counts)
