"""
What the randomized cells add.

Point streams, cloud latency, robot lag and gain, grasps anywhere.
"""

import numpy as np
import pytest

from modal_servo.sim.physics.effects import CellEffects, EffectsRuntime
from modal_servo.sim.physics.objects import make_object


def cloud(rng, n=2000):
    return rng.uniform([-0.05, -0.05, 0.4], [0.05, 0.05, 0.45], (n, 3)), np.arange(n)


def test_subset_stream_keeps_half_to_all_points_and_changes_every_frame():
    rng = np.random.default_rng(0)
    fx = EffectsRuntime(CellEffects(stream="subset"), 1)
    pts, pix = cloud(rng)
    counts = [len(fx.stream(pts, pix)[0]) for _ in range(200)]
    assert 0.45 * len(pts) < min(counts) and max(counts) <= len(pts)
    assert np.std(counts) > 0.1 * len(pts)


def test_voxel_stream_keeps_one_centroid_per_occupied_voxel():
    rng = np.random.default_rng(1)
    fx = EffectsRuntime(CellEffects(stream="voxel", voxel_size=0.005), 1)
    pts, pix = cloud(rng)
    out, out_pix = fx.stream(pts, pix)
    keys = np.floor(out / 0.005).astype(int)
    assert len(np.unique(keys, axis=0)) == len(out) < len(pts)  # centroids stay in their voxel
    assert len(out_pix) == len(out)


def test_latency_delivers_each_cloud_that_many_ticks_late():
    fx = EffectsRuntime(CellEffects(latency_ticks=2), 1)
    assert [fx.delayed(i) for i in range(6)] == [0, 0, 0, 1, 2, 3]


def test_robot_tracks_with_first_order_lag_and_per_axis_gain():
    fx = EffectsRuntime(CellEffects(robot_lag=0.1, robot_gain=(1.2, 1.0, 0.8)), 1)
    cmd = np.array([[0.01, 0.01, 0.01, 0.0, 0.0, 0.0]])
    first = fx.actuate(cmd, 0.1)[0, :3]
    np.testing.assert_allclose(first, (1 - np.exp(-1)) * np.array([0.012, 0.01, 0.008]))
    for _ in range(50):
        last = fx.actuate(cmd, 0.1)[0, :3]
    np.testing.assert_allclose(last, [0.012, 0.01, 0.008], rtol=1e-6)


@pytest.mark.parametrize("kind", ["sheet", "wire", "tube", "block", "liver"])
def test_grasps_anywhere_on_the_free_part_are_disjoint_and_free(kind):
    obj = make_object(
        kind,
        grasp_at=(
            [[0.3, -0.2, 0.5], [0.3, 0.3, 0.5]]
            if kind in ("sheet", "liver", "block")
            else [[0.3, 0.0, 0.0]]
        ),
    )
    taken = np.concatenate(obj.grasp_groups)
    assert len(np.unique(taken)) == len(taken) and not obj.fixed[taken].any()
    assert all(len(g) > 0 for g in obj.grasp_groups)
    np.testing.assert_allclose(
        [obj.nodes[g].mean(axis=0) for g in obj.grasp_groups], obj.grasp_points, atol=0.02
    )
