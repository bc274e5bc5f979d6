"""
The segmenter's stages on synthetic raw scenes with known labels.

A table (level or tilted), the object, clutter on the table and grippers on the object, with noise
and colour: precision and recall of the object's points >= 0.95.
"""

import numpy as np
import pytest

from modal_servo.core.perception.segment import SegmentParams, rgb_to_hsv, segment

OBJECT, TABLE, CLUTTER, GRIPPER = range(4)
COLOURS = {OBJECT: (0.95, 0.55, 0.1), TABLE: (0.6, 0.6, 0.6), CLUTTER: (0.2, 0.4, 0.9),
           GRIPPER: (0.15, 0.15, 0.15)}


def box_surface(rng, centre, size, n):
    """Sample n points on the top and sides of an axis-aligned box standing on z = 0."""
    c, s = np.asarray(centre, float), np.asarray(size, float)
    u = rng.uniform(-0.5, 0.5, (n, 3)) * s
    face = rng.integers(0, 5, n)  # 0: top, 1-4: sides
    u[face == 0, 2] = 0.5 * s[2]
    u[face == 1, 0], u[face == 2, 0] = 0.5 * s[0], -0.5 * s[0]
    u[face == 3, 1], u[face == 4, 1] = 0.5 * s[1], -0.5 * s[1]
    return c + u + [0, 0, 0.5 * s[2]]


def scene(seed=0, tilt_deg=0.0, noise=0.001, grippers=False, clutter=3):
    """(points (n, 3) base frame, rgb (n, 3), labels (n,)) of a raw scene."""
    rng = np.random.default_rng(seed)
    parts = []
    table = np.c_[rng.uniform(-0.3, 0.3, (6000, 2)), np.zeros(6000)]
    parts.append((table, TABLE))
    xy = rng.uniform([-0.08, -0.06], [0.08, 0.06], (2500, 2))  # a 16 x 12 cm sheet, lifted
    sheet = np.c_[xy, 0.02 + 0.01 * np.sin(20 * xy[:, 0]) + 0.15 * xy[:, 0] ** 2]
    parts.append((sheet, OBJECT))
    for k in range(clutter):  # boxes on the table, away from the object
        angle = 2 * np.pi * k / max(clutter, 1) + rng.uniform(0, 0.5)
        centre = [0.2 * np.cos(angle), 0.2 * np.sin(angle), 0.0]
        parts.append((box_surface(rng, centre, rng.uniform(0.03, 0.06, 3), 600), CLUTTER))
    if grippers:  # jaws touching the sheet's free edge
        for y in (-0.03, 0.03):
            jaw = box_surface(rng, [0.085, y, 0.01], [0.02, 0.02, 0.04], 300)
            parts.append((jaw, GRIPPER))
    points = np.concatenate([p for p, _ in parts])
    labels = np.concatenate([np.full(len(p), lab) for p, lab in parts])
    points += rng.normal(0, noise, points.shape)
    t = np.radians(tilt_deg)
    R = np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])
    rgb = np.array([COLOURS[lab] for lab in labels]) + rng.normal(0, 0.03, (len(labels), 3))
    rgb = np.clip(rgb, 0, 1)
    return points @ R.T, rgb, labels


def precision_recall(indices, labels):
    picked = np.zeros(len(labels), bool)
    picked[indices] = True
    truth = labels == OBJECT
    return (picked & truth).sum() / max(picked.sum(), 1), (picked & truth).sum() / truth.sum()


PARAMS = SegmentParams(crop_min=(-0.35, -0.35, -0.1), crop_max=(0.35, 0.35, 0.3),
                       cluster_tolerance=0.012)


@pytest.mark.parametrize("seed, tilt, noise",
                         [(0, 0.0, 0.001), (1, 10.0, 0.002), (2, 5.0, 0.0005)])
def test_object_is_found_among_table_and_clutter(seed, tilt, noise):
    points, _, labels = scene(seed, tilt, noise)
    result = segment(points, PARAMS)
    precision, recall = precision_recall(result.indices, labels)
    assert result.problem == ""
    assert precision >= 0.95 and recall >= 0.95, (precision, recall, result.counts)


def test_colour_window_separates_the_grippers_touching_the_object():
    points, rgb, labels = scene(3, grippers=True)
    plain = segment(points, PARAMS)
    assert precision_recall(plain.indices, labels)[0] < 0.95  # the jaws join the sheet's cluster
    hue = rgb_to_hsv(np.array([COLOURS[OBJECT]]))[0, 0]
    params = SegmentParams(**{**PARAMS.__dict__, "colour_enabled": True, "hue_min": hue - 0.05,
                              "hue_max": hue + 0.05, "saturation_min": 0.4})
    precision, recall = precision_recall(segment(points, params, rgb).indices, labels)
    assert precision >= 0.95 and recall >= 0.95, (precision, recall)


def test_voxel_grid_and_nearest_cluster():
    points, _, labels = scene(4)
    params = SegmentParams(**{**PARAMS.__dict__, "voxel_size": 0.005, "cluster_select": "nearest",
                              "near_point": (0.2, 0.0, 0.02)})  # next to a clutter box
    result = segment(points, params)
    assert result.counts["voxel"] < result.counts["crop"]
    assert (labels[result.indices] == CLUTTER).all()  # the cluster nearest the point
    params = SegmentParams(**{**params.__dict__, "near_point": (0.05, 0.0, 0.03)})
    assert precision_recall(segment(points, params).indices, labels)[0] >= 0.95


def test_voxel_grid_keeps_one_point_per_occupied_voxel(monkeypatch):
    from modal_servo.core.perception import segment as seg

    rng = np.random.default_rng(3)
    points = rng.uniform(-0.1, 0.1, (5000, 3))
    size = 0.02
    kept = seg.voxel_representatives(points, size)
    assert (np.diff(kept) > 0).all()  # sorted, no repeats
    cells = np.floor((points - points.min(axis=0)) / size).astype(int)
    occupied = {tuple(c) for c in cells}
    assert {tuple(c) for c in cells[kept]} == occupied and len(kept) == len(occupied)
    monkeypatch.setattr(seg, "DENSE_VOXELS", 0)  # the sorted path: the same voxels
    sorted_kept = seg.voxel_representatives(points, size)
    assert {tuple(c) for c in cells[sorted_kept]} == occupied and len(sorted_kept) == len(kept)


def test_empty_results_say_why():
    points, _, _ = scene(5)
    far = SegmentParams(crop_min=(5, 5, 5), crop_max=(6, 6, 6))
    assert segment(points, far).problem == "nothing in the crop box"
    tiny = SegmentParams(**{**PARAMS.__dict__, "cluster_min_points": 100000})
    result = segment(points, tiny)
    assert len(result.indices) == 0 and result.problem.startswith("no cluster of at least")
    table_only = points[np.abs(points[:, 2]) < 0.003]
    assert segment(table_only, PARAMS).problem == "nothing left off the table plane"


def test_bad_parameters_are_refused_by_name():
    with pytest.raises(ValueError, match="crop.min"):
        SegmentParams(crop_min=(1, 0, 0), crop_max=(0, 1, 1))
    with pytest.raises(ValueError, match="cluster.select"):
        SegmentParams(cluster_select="biggest")
