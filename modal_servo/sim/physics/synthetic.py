"""Synthetic inputs of the benchmarks and probes: a curved sheet seen by a camera above it."""

from __future__ import annotations

import numpy as np

from ...core.perception.segment import SegmentParams

CAMERA_TO_BASE = [0.0, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0]  # looking down at the object, 0.3 m above
# the segmenter that finds raw_scene's sheet: the box around the table, 5 mm voxels
RAW_SEGMENT = SegmentParams(crop_min=(-0.35, -0.35, -0.1), crop_max=(0.35, 0.35, 0.3),
                            voxel_size=0.005, cluster_tolerance=0.012)


def synthetic_sheet(count: int, rng, noise: float = 0.001, deform: float = 0.0) -> np.ndarray:
    """(count, 3) points in the base frame on a 0.12 x 0.09 m gently curved sheet at z = 0."""
    xy = rng.uniform([-0.06, -0.045], [0.06, 0.045], (count, 2))
    z = 0.003 * np.sin(40 * xy[:, 0]) + deform * (xy[:, 0] + 0.06) ** 2 / 0.0144
    return np.c_[xy, z + rng.normal(0, noise, count)]


def raw_scene(count: int, rng) -> np.ndarray:
    """
    Return (count, 3) points of a raw scene in the base frame.

    A 0.6 m table at z = 0 (60 %), a lifted 16 x 12 cm sheet (25 %) and three clutter boxes
    (15 %), 1 mm noise.
    """
    n_table, n_sheet = int(0.6 * count), int(0.25 * count)
    n_box = count - n_table - n_sheet
    table = np.c_[rng.uniform(-0.3, 0.3, (n_table, 2)), np.zeros(n_table)]
    xy = rng.uniform([-0.08, -0.06], [0.08, 0.06], (n_sheet, 2))
    sheet = np.c_[xy, 0.02 + 0.01 * np.sin(20 * xy[:, 0])]
    centres = np.array([[0.2, 0.0, 0.02], [-0.2, 0.1, 0.02], [0.0, -0.22, 0.02]])
    boxes = centres[rng.integers(0, 3, n_box)] + rng.uniform(-0.02, 0.02, (n_box, 3))
    points = np.concatenate([table, sheet, boxes])
    return points + rng.normal(0, 0.001, points.shape)
