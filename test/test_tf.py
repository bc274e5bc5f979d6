"""
frames.source = tf through an injected lookup (tf2_ros is not on PyPI).

The node servos exactly as with the same transform given as parameters, holds still when a lookup
fails, and refuses a goal in a frame it cannot place.
"""

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from modal_servo.core.frames import pose_from_xyzquat, transform_points  # noqa: E402
from modal_servo.msgs.pointcloud import encode_xyz  # noqa: E402
from clouds import sheet  # noqa: E402

CAMERA = [0.4, -0.1, 0.6, 0.924, -0.383, 0.0, 0.0]  # camera pose in the base frame
EE = [0.03, 0.01, 0.0, 0.0, 0.0, 0.0, 1.0]  # end-effector pose in the base frame
COMMON = {
    "gate.enabled": False,
    "safety.cloud_timeout": 60.0,
    "safety.pose_timeout": 60.0,
    "frames.camera_frame": "cam",
}


class FakeTf:
    """
    (target, source, stamp_ns) -> (4, 4) for base_link <- cam and base_link <- tool0.

    Stamps in `missing` have no data (as tf2 before the first transform, or on extrapolation).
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


@pytest.fixture(scope="module")
def rclpy_init():
    rclpy.init()
    yield
    rclpy.try_shutdown()


def make_node(values, lookup=None):
    from modal_servo.ros.servo_node import ServoNode

    params = [Parameter(k, value=v) for k, v in {**COMMON, **values}.items()]
    node = ServoNode(transform_lookup=lookup, parameter_overrides=params)
    node.published = []
    node._publish_twist = lambda v: node.published.append(np.array(v, float))
    return node


def cloud_message(node, points_base, stamp_ns):
    msg = encode_xyz(
        transform_points(np.linalg.inv(pose_from_xyzquat(CAMERA)), points_base), "cam"
    )
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    return msg


def start(node):
    assert node._launch_start() == ""
    node._start_job.future.result()
    node._settle_start(node._start_job)
    assert node.servo.started


def test_tf_source_servos_as_the_same_transform_given_as_parameters(rclpy_init):
    rng = np.random.default_rng(3)
    goal, now = sheet(rng, bump=0.01), sheet(rng)
    tf = FakeTf()
    by_param = make_node({"frames.camera_to_base": CAMERA})
    by_tf = make_node({"frames.source": "tf", "frames.ee_frame": "tool0"}, lookup=tf)
    try:
        stamp = by_tf.get_clock().now().nanoseconds
        pose = PoseStamped()
        pose.header.frame_id = "base_link"
        (
            pose.pose.position.x,
            pose.pose.position.y,
            pose.pose.position.z,
            pose.pose.orientation.x,
            pose.pose.orientation.y,
            pose.pose.orientation.z,
            pose.pose.orientation.w,
        ) = EE
        pose.header.stamp.sec, pose.header.stamp.nanosec = divmod(stamp, 10**9)
        by_param._on_pose(pose)
        for node in (by_param, by_tf):
            node._on_goal(cloud_message(node, goal, stamp))  # a goal in the camera frame
            node._on_points(cloud_message(node, now, stamp))
            start(node)
        np.testing.assert_allclose(by_tf.servo.goal_points, by_param.servo.goal_points, atol=1e-12)
        np.testing.assert_allclose(by_tf.pose.value, by_param.pose.value, atol=1e-12)
        assert ("base_link", "tool0", stamp) in tf.calls  # the end effector at the cloud's time
        for k in range(5):
            later = stamp + (k + 1) * 66_000_000
            for node in (by_param, by_tf):
                node._on_points(cloud_message(node, now + 0.002 * k, later))
                node._control()
        assert len(by_tf.published) == len(by_param.published) == 5
        assert max(np.linalg.norm(v[:3]) for v in by_tf.published) > 1e-4  # it moves
        np.testing.assert_allclose(by_tf.published, by_param.published, atol=1e-12)
    finally:
        by_param.destroy_node()
        by_tf.destroy_node()


def test_failed_lookup_holds_still_and_says_why(rclpy_init):
    rng = np.random.default_rng(4)
    tf = FakeTf()
    node = make_node({"frames.source": "tf", "frames.ee_frame": "tool0"}, lookup=tf)
    try:
        stamp = node.get_clock().now().nanoseconds
        node._on_goal(encode_xyz(sheet(rng, bump=0.01), "base_link"))
        node._on_points(cloud_message(node, sheet(rng), stamp))
        start(node)
        tf.missing.add(stamp + 66_000_000)
        node._on_points(cloud_message(node, sheet(rng), stamp + 66_000_000))
        node._control()
        assert np.all(node.published[-1] == 0)
        assert node.holding.startswith("camera -> base: "), node.holding
        assert "extrapolation" in node.holding
        node._on_points(
            cloud_message(node, sheet(rng), stamp + 132_000_000)
        )  # the transform is back
        node._control()
        assert node.holding == "" or "converged" in node.holding
    finally:
        node.destroy_node()


def test_goal_in_an_unknown_frame_is_refused(rclpy_init):
    rng = np.random.default_rng(5)
    for values, lookup in (
        ({"frames.camera_to_base": CAMERA}, None),
        ({"frames.source": "tf"}, FakeTf()),
    ):
        node = make_node(values, lookup)
        try:
            node._on_goal(encode_xyz(sheet(rng), "nowhere"))
            assert node.servo.goal_points is None
            node._on_goal(encode_xyz(sheet(rng), "base_link"))
            assert node.servo.goal_points is not None
        finally:
            node.destroy_node()


def test_tf_source_without_tf2_is_refused_by_name(rclpy_init):
    from modal_servo.core.config import ConfigError

    try:
        import tf2_ros  # noqa: F401
    except ImportError:
        with pytest.raises(ConfigError, match="frames.source = tf needs tf2_ros"):
            make_node({"frames.source": "tf"})
    else:
        pytest.skip("tf2_ros is installed: the node would use it")
