"""
Faults over real DDS: servo_node in its own process, fed by this test's camera and pose streams.

One run goes through the faults in turn and checks that servo_node stops (zero twist) within the
configured timeout plus two control periods, and moves again once the input is back:
camera stops for 2 s, pose stops for 1 s, the cloud loses 70 % of its points, the servo node is
killed and restarted (it must hold still until ~/start, with the goal it was sent before the kill:
goal.resume), and the recorder is killed with SIGKILL (its bag stays readable up to the last
flush). Measured times are printed (pytest -s).
"""

import json
import os
import signal
import time

import numpy as np
import pytest

from dds import spin_until, start_node, stop

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import PoseStamped, Twist  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from sensor_msgs.msg import PointCloud2  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from modal_servo.core.params import NODE_NAME, dump_yaml  # noqa: E402
from modal_servo.msgs.pointcloud import encode_xyz  # noqa: E402
from clouds import sheet  # noqa: E402

RATE, CLOUD_TIMEOUT, POSE_TIMEOUT = 15.0, 0.5, 0.2


class Cell:
    """
    This test's camera (15 Hz) and arm pose (100 Hz) publishers.

    With switches for the faults.
    """

    def __init__(self, node):
        self.node, self.rng = node, np.random.default_rng(0)
        self.camera = self.pose = True
        self.keep = 1.0  # fraction of points sent
        self.cloud_pub = node.create_publisher(
            type(encode_xyz(np.zeros((1, 3)))), "points", qos_profile_sensor_data
        )
        self.pose_pub = node.create_publisher(PoseStamped, "ee_pose", qos_profile_sensor_data)
        self.twists = []  # (monotonic s, |v|)
        self.status = {}
        node.create_subscription(Twist, "twist_cmd", self._on_twist, 10)
        node.create_subscription(
            String, f"/{NODE_NAME}/status", lambda m: self.status.update(json.loads(m.data)), 10
        )
        self.timers = [
            node.create_timer(1.0 / RATE, self._cloud),
            node.create_timer(0.01, self._pose),
        ]

    def _on_twist(self, msg):
        self.twists.append(
            (time.monotonic(), float(np.linalg.norm([msg.linear.x, msg.linear.y, msg.linear.z])))
        )

    def _cloud(self):
        if self.camera:
            pts = sheet(self.rng)
            pts = pts[: max(1, int(self.keep * len(pts)))]
            self.cloud_pub.publish(encode_xyz(pts, "camera", self.node.get_clock().now().to_msg()))

    def _pose(self):
        if self.pose:
            p = PoseStamped()
            p.header.stamp = self.node.get_clock().now().to_msg()
            p.header.frame_id, p.pose.position.x, p.pose.orientation.w = "base_link", 0.03, 1.0
            self.pose_pub.publish(p)

    def moving_since(self, t):
        return any(s > 1e-4 for when, s in self.twists if when > t)

    def first(self, t, moving: bool):
        """Seconds from t to the first twist after t that is moving (or zero)."""
        for when, s in self.twists:
            if when > t and (s > 1e-4) == moving:
                return when - t
        return float("inf")

    def all_zero(self, t0, t1):
        return all(s <= 1e-4 for when, s in self.twists if t0 < when <= t1)


def start(node, executor, attempts=3):
    """
    Call ~/start, again when it was refused because an input was stale.

    The inputs are aged by their stamps, so a process stalled on a loaded machine shows as a
    stale input for a moment; that refusal is retried.
    """
    for _ in range(attempts):
        response = call(node, executor, f"/{NODE_NAME}/start")
        if response.success or "stale" not in response.message:
            break
        spin_until(executor, lambda: False, 0.2)
    return response


def call(node, executor, name, tries=6, attempt=5.0):
    """
    Call a Trigger service; send it again, from a new client, when no answer came in `attempt` s.

    After a SIGKILL the dead server stays discovered until its lease runs out, so a new client can
    be "ready" with only the dead server matched, and its request is then never answered. The
    services called here are idempotent, so a second request is safe.
    """
    for _ in range(tries):
        client = node.create_client(Trigger, name)
        try:
            if not spin_until(executor, client.service_is_ready, attempt):
                continue
            future = client.call_async(Trigger.Request())
            if spin_until(executor, future.done, attempt):
                return future.result()
        finally:
            node.destroy_client(client)
    pytest.fail(f"{name}: not answered in {tries} tries")


def test_faults_stop_the_arm_and_it_recovers(ros, tmp_path):
    from modal_servo.bag.io import BagError, read_messages

    from scipy.spatial import cKDTree

    from modal_servo.core.runtime.goal_store import read_goal

    node, executor = ros
    goal = sheet(np.random.default_rng(1), bump=0.01)
    params = tmp_path / "servo.yaml"
    params.write_text(
        dump_yaml(
            {
                "goal.store": str(tmp_path / "state"),
                "goal.resume": True,
                "frames.camera_frame": "camera",
                "safety.cloud_timeout": CLOUD_TIMEOUT,
                "safety.pose_timeout": POSE_TIMEOUT,
                "controller.rate_hz": RATE,
            }
        )
    )
    cell = Cell(node)
    servo = start_node("modal_servo.ros.servo_node", "--ros-args", "--params-file", str(params))
    recorder = start_node(
        "modal_servo.ros.bag_recorder", "-o", str(tmp_path / "bag"), "twist_cmd", "points"
    )
    times = {}
    period = 1.0 / RATE

    def wait(seconds):
        spin_until(executor, lambda: False, seconds)

    def fault(name, switch, seconds, timeout):
        t = time.monotonic()
        switch(False)
        wait(seconds)
        t_back = time.monotonic()
        switch(True)
        assert spin_until(
            executor, lambda: cell.moving_since(t_back), 10
        ), f"no motion after {name} ended"
        stopped, resumed = cell.first(t, moving=False), cell.first(t_back, moving=True)
        times[name] = {"stop_s": stopped, "recover_s": resumed}
        assert (
            stopped <= timeout + 2 * period + 0.1
        ), f"{name}: zero twist only after {stopped:.2f} s"
        assert cell.all_zero(t + stopped, t_back), f"{name}: moved during the fault"

    goal_pub = node.create_publisher(PointCloud2, "goal_points", 10)  # volatile: sent, not kept
    try:
        assert spin_until(executor, lambda: cell.status.get("holding"), 60), "no servo status"
        assert not cell.status.get("goal"), "a goal before any was sent"
        for _ in range(60):  # until the subscription has matched and taken it
            goal_pub.publish(encode_xyz(goal, "camera", node.get_clock().now().to_msg()))
            if spin_until(executor, lambda: cell.status.get("goal"), 0.5):
                break
        node.destroy_publisher(goal_pub)  # from here on, the goal exists only where it is kept
        assert spin_until(
            executor,
            lambda: cell.status.get("goal")
            and cell.status.get("holding", "").startswith("not started"),
            60,
        ), f"servo_node did not come up with goal, cloud and pose: {cell.status}"
        assert start(node, executor).success
        assert spin_until(executor, lambda: cell.moving_since(time.monotonic() - 0.1), 10)
        wait(1.0)
        fault("camera stops 2 s", lambda on: setattr(cell, "camera", on), 2.0, CLOUD_TIMEOUT)
        wait(1.0)
        fault("pose stops 1 s", lambda on: setattr(cell, "pose", on), 1.0, POSE_TIMEOUT)
        wait(1.0)
        fault(
            "70 % of the points lost for 2 s",
            lambda on: setattr(cell, "keep", 1.0 if on else 0.3),
            2.0,
            0.0,
        )
        wait(2.0)

        t_dead = time.monotonic()
        os.kill(recorder.pid, signal.SIGKILL)  # the recorder dies mid-run
        recorder.wait(10)
        servo.send_signal(signal.SIGKILL)  # and so does the servo
        servo.wait(10)
        wait(0.5)  # take in the twists the old servo sent before it died
        stored = read_goal(tmp_path / "state")
        assert stored is not None, "the goal was not stored"
        off = cKDTree(goal).query(stored[0])[0]  # the stored points are the sent goal's
        assert len(stored[0]) >= 0.5 * len(goal) and off.max() < 1e-5
        cell.status.clear()
        t_kill = time.monotonic()
        servo = start_node(
            "modal_servo.ros.servo_node", "--ros-args", "--params-file", str(params)
        )
        assert spin_until(executor, lambda: any(w > t_kill + 0.5 for w, _ in cell.twists), 60)
        t_up = time.monotonic()
        wait(2.0)
        assert cell.all_zero(t_kill, time.monotonic()), "the restarted servo moved before ~/start"
        assert spin_until(executor, lambda: cell.status.get("goal"), 10), "the goal was lost"
        assert start(node, executor).success
        t_start = time.monotonic()
        assert spin_until(executor, lambda: cell.moving_since(t_start), 10)
        times["servo restarted"] = {
            "holding_s": time.monotonic() - t_up,
            "after_start_s": cell.first(t_start, True),
        }
    finally:
        stop(servo)
        stop(recorder)
        for timer in cell.timers:
            node.destroy_timer(timer)
    recovered, problem = 0, ""
    try:
        for _ in read_messages(tmp_path / "bag"):
            recovered += 1
    except BagError as exc:
        problem = str(exc)
    # flushed every second: all but the last second or so before the kill is readable
    expected = sum(1 for w, _ in cell.twists if w < t_dead - 1.5) + int(
        RATE * (t_dead - 1.5 - cell.twists[0][0])
    )
    times["recorder SIGKILL"] = {
        "recovered_messages": recovered,
        "expected_at_least": expected,
        "problem": problem,
    }
    print("\nfault timings:", json.dumps(times, indent=1))
    assert recovered >= 0.8 * expected
