"""
Goal-region means (regions.py).

Correspondence-free, and their errors point the way the object moved.
"""

import numpy as np
import pytest

from clouds import sheet
from modal_servo.core.control.regions import RegionMeans


@pytest.fixture
def goal():
    return sheet(np.random.default_rng(0), n=2000)


def test_the_goal_cloud_itself_has_no_error_in_any_order_or_subset(goal):
    regions = RegionMeans(goal, 8)
    np.testing.assert_allclose(regions.means(goal), regions.goal_means, atol=1e-15)
    rng = np.random.default_rng(1)
    shuffled = goal[rng.permutation(len(goal))]
    np.testing.assert_allclose(regions.means(shuffled), regions.goal_means, atol=1e-15)
    subset = goal[rng.random(len(goal)) < 0.6]  # a random 60 % of the points: small errors only
    assert np.abs(regions.means(subset) - regions.goal_means).max() < 2e-3


def test_a_moved_object_moves_the_regions_its_way(goal):
    regions = RegionMeans(goal, 8)
    for shift in ([0.01, 0, 0], [0, -0.008, 0], [0, 0, 0.005], [0.006, 0.006, -0.003]):
        shift = np.asarray(shift)
        error = regions.means(goal + shift) - regions.goal_means  # (K, 3)
        mean = error.mean(axis=0)
        # within 37 degrees: motion along the surface is seen weaker than across it
        assert mean @ shift > 0.8 * np.linalg.norm(mean) * np.linalg.norm(shift)
        assert mean @ shift > 0.2 * shift @ shift  # and at least a fifth of it
        assert (error @ shift > -0.25 * shift @ shift).all()  # no region far against it


def test_a_region_the_cloud_leaves_empty_has_no_data(goal):
    regions = RegionMeans(goal, 8)
    half = goal[goal[:, 0] < 0]  # the camera sees only the -x half
    means = regions.means(half)
    empty = np.bincount(regions.nearest_centre(half)[1], minlength=8) == 0
    assert empty.any()
    assert np.isnan(means[empty]).all() and np.isfinite(means[~empty]).all()


def test_weights_favour_the_regions_near_each_grasp(goal):
    regions = RegionMeans(goal, 8)
    grasps = np.array([[0.03, 0.0, 0.0025], [-0.03, 0.04, 0.0025]])
    w = regions.weights(grasps)
    np.testing.assert_allclose(w.sum(axis=1), 1.0)
    for j, r in enumerate(grasps):
        nearest = np.argmin(np.linalg.norm(regions.goal_means - r, axis=1))
        assert w[j].argmax() == nearest


def test_stray_points_far_from_every_region_are_left_out(goal):
    regions = RegionMeans(goal, 8)
    strays = np.random.default_rng(2).uniform(0.3, 0.5, (40, 3))  # background 30-50 cm away
    np.testing.assert_allclose(
        regions.means(np.vstack([goal, strays])), regions.goal_means, atol=1e-15
    )


def translated_object_loop(values, ticks=300):
    """
    Servo a sheet that moves rigidly with its one grasp point (the plant).

    Servoed from 1.4 cm off its goal by ShapeServo with `values`; returns |grasp - goal grasp| (m)
    per tick.
    """
    from modal_servo.core.runtime.config import ServoConfig
    from modal_servo.core.runtime.servo import ShapeServo

    rng = np.random.default_rng(3)
    goal_grasp = np.array([0.03, 0.0, 0.0025])
    servo = ShapeServo(ServoConfig.from_values({"gate.enabled": False, **values}))
    servo.set_goal(sheet(rng, n=1000))
    r = goal_grasp + [0.008, -0.008, 0.008]
    pose = np.eye(4)[None]
    errors = []
    for tick in range(ticks):
        pose[0, :3, 3] = r
        cloud = sheet(rng) + (r - goal_grasp)
        if tick == 0:
            servo.start(cloud, pose, np.array([0.0, 0.0, 0.3]))
        out = servo.step(cloud, pose)
        r = r + out.twists[0, :3] / servo.config.rate_hz
        errors.append(np.linalg.norm(r - goal_grasp))
    return np.array(errors)


def test_region_means_alone_bring_a_moved_object_back_and_hold_still():
    errors = translated_object_loop(
        {"controller.region_count": 8, "controller.modal_term": "never"}
    )
    assert errors[-30:].max() < 1.5e-3  # m, from 13 mm
    assert np.ptp(errors[-30:]) < 1e-4  # at rest: the noise no longer drives the arm
