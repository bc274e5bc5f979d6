"""
frames.source = tf, on the ServoSession with an injected lookup (tf2_ros is not on PyPI).

The session servos exactly as with the same transform given as parameters, holds still when a
lookup fails (and says why), and refuses a goal in a frame it cannot place.
"""

import numpy as np
import pytest

from clouds import sheet
from modal_servo.core.runtime.config import ServoConfig
from modal_servo.core.model.frames import pose_from_xyzquat, transform_points
from modal_servo.core.runtime.session import ServoSession
from modal_servo.core.runtime.status import HoldReason

CAMERA = [0.4, -0.1, 0.6, 0.924, -0.383, 0.0, 0.0]  # camera pose in the base frame
EE = [0.03, 0.01, 0.0, 0.0, 0.0, 0.0, 1.0]  # end-effector pose in the base frame
COMMON = {"gate.enabled": False, "frames.camera_frame": "cam"}
T0 = 1_000_000_000_000  # ns, the first cloud's stamp
PERIOD = 66_000_000  # ns


class FakeTf:
    """
    Answer base_link <- cam and base_link <- tool0, as tf2 would.

    Stamps in `missing` have no data (tf2 before the first transform, or extrapolation).
    """

    def __init__(self):
        self.frames = {"cam": pose_from_xyzquat(CAMERA), "tool0": pose_from_xyzquat(EE)}
        self.missing, self.calls = set(), []

    def __call__(self, target, source, stamp_ns):
        self.calls.append((target, source, stamp_ns))
        if target != "base_link" or source not in self.frames:
            raise LookupError(f"unknown frame '{source}'")
        if stamp_ns in self.missing:
            raise LookupError("extrapolation into the future")
        return self.frames[source]


def session(values, lookup=None) -> ServoSession:
    return ServoSession(ServoConfig.from_values({**COMMON, **values}), lookup)


def camera_points(points_base):
    return transform_points(np.linalg.inv(pose_from_xyzquat(CAMERA)), points_base)


def feed(s: ServoSession, points_base, stamp, pose=True):
    """Feed a cloud (and, without tf, the pose) taken at `stamp`, received at once."""
    assert s.on_cloud(camera_points(points_base), "cam", stamp, stamp * 1e-9) == ""
    if pose and not s.ee_from_tf:
        assert s.on_pose(EE[:3], EE[3:], "base_link", stamp, stamp * 1e-9) == ""


def start(s: ServoSession, stamp):
    assert s.plan_start(stamp, stamp * 1e-9) == ""
    assert s.apply_start() == ""  # inline: done at once
    assert s.servo.started


def test_tf_source_servos_as_the_same_transform_given_as_parameters():
    rng = np.random.default_rng(3)
    goal, now = sheet(rng, bump=0.01), sheet(rng)
    tf = FakeTf()
    by_param = session({"frames.camera_to_base": CAMERA})
    by_tf = session({"frames.source": "tf", "frames.ee_frame": "tool0"}, lookup=tf)
    for s in (by_param, by_tf):
        assert s.on_goal(camera_points(goal), "cam", T0) == ""  # a goal in the camera frame
        feed(s, now, T0)
        start(s, T0)
    np.testing.assert_allclose(by_tf.servo.goal_points, by_param.servo.goal_points, atol=1e-12)
    np.testing.assert_allclose(by_tf.pose.value, by_param.pose.value, atol=1e-12)
    assert ("base_link", "tool0", T0) in tf.calls  # the end effector at the cloud's time
    twists = {id(by_param): [], id(by_tf): []}
    for k in range(14):  # nothing moves before the noise is known (10 clouds)
        stamp = T0 + (k + 1) * PERIOD
        for s in (by_param, by_tf):
            feed(s, now + 0.002 * k, stamp)
            twists[id(s)].append(s.tick(stamp, stamp * 1e-9)[0])
    assert max(np.linalg.norm(v[:3]) for v in twists[id(by_tf)]) > 1e-4  # it moves
    np.testing.assert_allclose(twists[id(by_tf)], twists[id(by_param)], atol=1e-12)


def test_failed_lookup_holds_still_and_says_why():
    rng = np.random.default_rng(4)
    tf = FakeTf()
    s = session({"frames.source": "tf", "frames.ee_frame": "tool0"}, lookup=tf)
    assert s.on_goal(sheet(rng, bump=0.01), "base_link", T0) == ""
    feed(s, sheet(rng), T0)
    start(s, T0)
    tf.missing.add(T0 + PERIOD)
    problem = s.on_cloud(camera_points(sheet(rng)), "cam", T0 + PERIOD, (T0 + PERIOD) * 1e-9)
    assert "extrapolation" in problem  # the node logs it; the cloud is kept, with its problem
    twist, out, _ = s.tick(T0 + PERIOD, (T0 + PERIOD) * 1e-9)
    assert out is None and not twist.any()
    assert s.holding.reason is HoldReason.TRANSFORM and "extrapolation" in s.holding, s.holding
    assert s.status().hold is HoldReason.TRANSFORM
    feed(s, sheet(rng), T0 + 2 * PERIOD)  # the transform is back
    s.tick(T0 + 2 * PERIOD, (T0 + 2 * PERIOD) * 1e-9)
    assert s.holding.reason in (HoldReason.NONE, HoldReason.CONVERGED), s.holding


def test_goal_in_an_unknown_frame_is_refused():
    rng = np.random.default_rng(5)
    for values, lookup in (({"frames.camera_to_base": CAMERA}, None),
                           ({"frames.source": "tf"}, FakeTf())):
        s = session(values, lookup)
        problem = s.on_goal(sheet(rng), "nowhere", T0)
        assert "nowhere" in problem and s.servo.goal_points is None
        assert s.on_goal(sheet(rng), "base_link", T0) == ""
        assert s.servo.goal_points is not None


def test_tf_source_without_tf2_is_refused_by_name():
    from modal_servo.core.params import ConfigError
    from modal_servo.ros.tf_lookup import tf_lookup

    try:
        import tf2_ros  # noqa: F401
    except ImportError:
        with pytest.raises(ConfigError, match="frames.source = tf needs the Python tf2_ros"):
            tf_lookup(node=None)
    else:
        pytest.skip("tf2_ros is installed: the node would use it")


def test_a_transform_that_comes_after_its_cloud_is_looked_up_again_before_holding():
    """A wrist camera's cloud often arrives before its TF: the tick retries, and servoes."""
    rng = np.random.default_rng(6)
    tf = FakeTf()
    s = session({"frames.source": "tf", "frames.ee_frame": "tool0"}, lookup=tf)
    assert s.on_goal(sheet(rng, bump=0.01), "base_link", T0) == ""
    feed(s, sheet(rng), T0)
    start(s, T0)
    late = T0 + PERIOD
    tf.missing.add(late)
    assert "extrapolation" in s.on_cloud(camera_points(sheet(rng)), "cam", late, late * 1e-9)
    tf.missing.discard(late)  # the transform arrives before the tick
    s.tick(late + 10_000_000, (late + 10_000_000) * 1e-9)
    assert s.holding.reason is not HoldReason.TRANSFORM, s.holding
    assert s.cloud.to_base is not None and not s.cloud.problem
    assert ("base_link", "cam", late) in tf.calls[-3:]
