"""sim_cell in lockstep over real DDS: it steps on the servo's answer to each frame, not before."""

import json

import numpy as np
import pytest

from dds import spin_until, start_node, stop

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from sensor_msgs.msg import PointCloud2  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from modal_servo.msgs.messages import stamp_ns  # noqa: E402


def test_lockstep_steps_on_the_answer_with_its_command(ros):
    node, executor = ros
    frames, poses = [], []
    node.create_subscription(PointCloud2, "points", frames.append, qos_profile_sensor_data)
    node.create_subscription(PoseStamped, "ee_pose", poses.append, qos_profile_sensor_data)
    status = node.create_publisher(String, "/modal_servo/status", 10)
    sim = start_node("modal_servo.ros.sim_cell_node", "--ros-args", "-p", "lockstep:=true",
                     "-p", "lockstep_timeout:=30.0")
    try:
        assert spin_until(executor, lambda: frames and status.get_subscription_count(), 60)
        spin_until(executor, lambda: False, 1.5)
        assert len(frames) == 1  # unanswered: no step, no second frame
        x0 = poses[-1].pose.position.x
        v = 0.015  # m/s along x, the answer's command
        for tick in (1, 2, 3):
            count = len(frames)
            stamp = stamp_ns(frames[-1].header)
            stale = {"tick": tick - 1, "twist": [-1.0, 0, 0, 0, 0, 0]}  # an older tick's status
            status.publish(String(data=json.dumps(stale)))
            status.publish(String(data=json.dumps(
                {"tick": tick, "inputs": [stamp, 0], "twist": [v, 0, 0, 0, 0, 0]})))
            assert spin_until(executor, lambda: len(frames) > count, 10)
            assert len(frames) == count + 1
        spin_until(executor, lambda: False, 0.3)
        moved = poses[-1].pose.position.x - x0
        np.testing.assert_allclose(moved, 3 * v / 15.0, rtol=0.05)  # three steps of dt = 1/15 s
    finally:
        stop(sim)
