"""Several arms in one servo: `manipulators`, per-arm poses and twists, safety.min_separation."""

import numpy as np
import pytest

from modal_servo.core.params import ConfigError
from modal_servo.core.runtime.config import ServoConfig
from modal_servo.core.runtime.safety import keep_apart
from modal_servo.core.runtime.session import ServoSession
from modal_servo.core.runtime.status import HoldReason

PERIOD, T0 = 66_000_000, 10**12
GRASPS = {"left": [0.025, -0.03, 0.0025], "right": [0.025, 0.03, 0.0025]}


@pytest.mark.parametrize("arms", [[], ["left", "left"], ["1arm"], ["left", ""], ["a/b"]])
def test_bad_manipulator_names_are_refused_naming_the_parameter(arms):
    with pytest.raises(ConfigError, match="manipulators"):
        ServoConfig.from_values({"manipulators": arms})


def test_two_arms_each_get_their_twist_and_a_stale_arm_holds_both():
    from clouds import sheet

    rng = np.random.default_rng(3)
    s = ServoSession(ServoConfig.from_values(
        {"gate.enabled": False, "graph.fit": False, "manipulators": list(GRASPS)}))
    goal, far = sheet(rng), sheet(rng, bump=0.03)

    def feed(stamp, arms=GRASPS):
        assert s.on_cloud(far + rng.normal(0, 2e-4, far.shape), "", stamp, stamp * 1e-9) == ""
        for arm, name in enumerate(GRASPS):
            if name in arms:
                assert s.on_pose(GRASPS[name], [0, 0, 0, 1], "base_link", stamp, stamp * 1e-9,
                                 arm) == ""

    assert s.on_goal(goal, "", T0) == ""
    feed(T0, arms=["left"])
    assert s.plan_start(T0, T0 * 1e-9).reason is HoldReason.NO_POSE  # the right arm is missing
    assert "'right'" in s.fresh(T0, T0 * 1e-9)
    feed(T0)
    assert s.plan_start(T0, T0 * 1e-9) == "" and s.apply_start() == ""
    for k in range(1, 12):
        stamp = T0 + k * PERIOD
        feed(stamp)
        twists, out, inputs = s.tick(stamp, stamp * 1e-9)
    assert twists.shape == (2, 6) and len(inputs) == 3  # the cloud and each arm's pose
    assert (np.linalg.norm(twists[:, :3], axis=1) > 1e-3).all()  # both arms lift their edge
    assert len(s.status(out, inputs, twists).twist) == 12
    for k in range(12, 17):  # the right arm's driver stops publishing: 5 ticks > pose_timeout
        stamp = T0 + k * PERIOD
        feed(stamp, arms=["left"])
        twists, _, _ = s.tick(stamp, stamp * 1e-9)
    assert s.holding.reason is HoldReason.STALE_POSE and "'right'" in s.holding
    assert not twists.any()


def test_min_separation_takes_out_only_what_brings_two_points_closer():
    points = np.array([[0.0, 0.0, 0.0], [0.02, 0.0, 0.0], [0.5, 0.0, 0.0]])
    towards = np.array([[0.01, 0.004, 0.0], [-0.01, 0.0, 0.002], [-0.01, 0.0, 0.0]])
    kept = keep_apart(points, towards, 0.03)
    np.testing.assert_allclose(kept[:2, 0], [0.0, 0.0], atol=1e-15)  # the closing part
    np.testing.assert_allclose(kept[:2, 1:], towards[:2, 1:])  # sideways motion stays
    np.testing.assert_allclose(kept[2], towards[2])  # the far point is not near anyone
    np.testing.assert_allclose(keep_apart(points, -towards, 0.03), -towards)  # separating
    np.testing.assert_allclose(keep_apart(points, towards, 0.01), towards)  # beyond the bound
    np.testing.assert_allclose(keep_apart(points, towards, 0.0), towards)  # off


def test_each_arm_may_have_its_own_grasp_offset():
    from modal_servo.core.runtime.servo import ShapeServo

    turned = np.eye(4)[None].repeat(2, axis=0)
    turned[1, :3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # the right flange turned 90 deg
    turned[:, :3, 3] = [[0.0, 0.1, 0.0], [0.0, -0.1, 0.0]]
    config = ServoConfig.from_values({"manipulators": ["left", "right"], "graph.fit": False,
                                      "frames.grasp_offset": [0.0, 0.0, 0.1, 0.05, 0.0, 0.0]})
    points = ShapeServo(config).manipulation_points(turned)
    np.testing.assert_allclose(points, [[0.0, 0.1, 0.1], [0.0, -0.05, 0.0]], atol=1e-12)
    shared = ServoConfig.from_values({"manipulators": ["left", "right"], "graph.fit": False,
                                      "frames.grasp_offset": [0.0, 0.0, 0.1]})
    np.testing.assert_allclose(ShapeServo(shared).manipulation_points(turned)[:, 2], 0.1)
    for wrong in ([0.0, 0.1], [0.0] * 9):
        with pytest.raises(ConfigError, match="frames.grasp_offset"):
            ServoConfig.from_values({"manipulators": ["left", "right"],
                                     "frames.grasp_offset": wrong})
