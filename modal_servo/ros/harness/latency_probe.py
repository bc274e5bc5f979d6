"""
End-to-end latency over DDS for `modal-servo bench --dds`: cloud published -> twist received.

servo_node runs as its own process with controller.tick_on_cloud (so a cloud is answered at once,
not at the next timer tick); this probe publishes poses at 100 Hz and clouds at 15 Hz and times,
on one monotonic clock, each cloud's publish to the first twist_cmd received after it. With
`raw`, the clouds are a depth camera's: raw 640x480 scenes (table, clutter, the sheet) at 30 Hz
on `raw_points`, through segmenter_node (its own process) to servo_node at 30 Hz; the
segmenter's own time per frame comes from its `~/status`. Both
sides publish synchronously (RMW_FASTRTPS_PUBLICATION_MODE, as servo_node sets it by default) so
that Fast DDS's writer thread is not part of what is timed, unless the caller chose a mode.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ...sim.physics.synthetic import (
    CAMERA_TO_BASE,
    RAW_SEGMENT,
    raw_scene,
    synthetic_sheet,
)
from ...core.params import NODE_NAME, dump_yaml
from ...core.perception.segment import segment
from ...core.model.frames import pose_from_xyzquat, transform_points
from ...msgs.messages import stamp_ns
from ...msgs.pointcloud import encode_xyz
from .probe_process import latency_stats, run_probe


def measure_latency(points: int = 300, seconds: float = 30.0, rate_hz: float | None = None,
                    raw: bool = False) -> dict:
    """
    -> {'p50', 'p99', 'max'} ms, 'samples', 'unanswered' (clouds no twist answered).

    Starts a fresh servo_node (with raw, and segmenter_node, on 640x480 scenes); rate_hz: the
    clouds' and the servo's (default 15 Hz, with raw 30 Hz). DDS stays on this host (the caller's
    ROS_DOMAIN_ID, else a random one).
    """
    rate_hz = rate_hz or (30.0 if raw else 15.0)
    if raw:
        points = 307200
    os.environ.setdefault("RMW_FASTRTPS_PUBLICATION_MODE", "SYNCHRONOUS")  # read at rclpy.init
    from .processes import Processes, use_localhost_dds

    work = Path(tempfile.mkdtemp(prefix="modal_servo_latency_"))
    goal, clouds = _probe_clouds(points, raw, np.random.default_rng(1))
    procs = Processes(use_localhost_dds(keep_existing=True), work)
    _start_nodes(procs, work, goal, rate_hz, raw)
    probe = None
    try:
        probe = _Probe(clouds, raw)
        probe.wait_for_servo(procs)
        probe.stream(seconds, rate_hz)
    finally:
        procs.stop()
        if probe is not None:
            probe.close()
    return probe.result(points, rate_hz)


def _probe_clouds(points: int, raw: bool, rng) -> tuple[np.ndarray, list]:
    """Return the goal (base frame) and the clouds to publish (camera frame, PointCloud2)."""
    base_to_camera = np.linalg.inv(pose_from_xyzquat(CAMERA_TO_BASE))
    if raw:  # the sheet the segmenter finds, lifted 1 cm, is the goal
        scenes = [raw_scene(points, rng) for _ in range(4)]
        goal = scenes[0][segment(scenes[0], RAW_SEGMENT).indices] + [0.0, 0.0, 0.01]
        return goal, [encode_xyz(transform_points(base_to_camera, p), "camera", shape=(480, 640))
                      for p in scenes]
    goal = synthetic_sheet(points, rng, deform=0.01)
    return goal, [encode_xyz(transform_points(base_to_camera, synthetic_sheet(points, rng)),
                             "camera") for _ in range(8)]


def _start_nodes(procs, work: Path, goal: np.ndarray, rate_hz: float, raw: bool):
    """Start servo_node on the goal (ticking on each cloud) and, with raw, segmenter_node."""
    np.save(work / "goal.npy", goal)
    params = work / "servo.yaml"
    params.write_text(dump_yaml({
        "controller.tick_on_cloud": True, "autostart": True, "gate.enabled": False,
        "frames.camera_to_base": CAMERA_TO_BASE, "controller.rate_hz": rate_hz,
        "goal_cloud_path": str(work / "goal.npy"),
    }))
    procs.start(
        "servo_node", "modal_servo.ros.servo_node", "--ros-args", "--params-file", str(params)
    )
    if raw:
        seg_params = work / "segmenter.yaml"
        seg_params.write_text(dump_yaml({
            "frames.camera_to_base": CAMERA_TO_BASE, "crop.min": list(RAW_SEGMENT.crop_min),
            "crop.max": list(RAW_SEGMENT.crop_max), "voxel.size": RAW_SEGMENT.voxel_size,
            "cluster.tolerance": RAW_SEGMENT.cluster_tolerance}, node_name="segmenter"))
        procs.start("segmenter", "modal_servo.ros.segmenter_node", "--ros-args",
                    "--params-file", str(seg_params))


class _Probe:
    """The probe's DDS node: publishes poses and clouds, times each cloud to its answer."""

    def __init__(self, clouds: list, raw: bool):
        import rclpy
        from geometry_msgs.msg import PoseStamped, Twist
        from rclpy.qos import qos_profile_sensor_data
        from std_msgs.msg import String

        self.rclpy, self.clouds, self.raw = rclpy, clouds, raw
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("modal_servo_latency_probe", context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.cloud_pub = self.node.create_publisher(
            type(clouds[0]), "raw_points" if raw else "points", qos_profile_sensor_data
        )
        self.pose_pub = self.node.create_publisher(PoseStamped, "ee_pose", qos_profile_sensor_data)
        self.sent, self.latencies = [], []  # publish times (monotonic s); latencies (s)
        self.answered = set()
        self.published = {}  # raw: header stamp (ns) of each timed cloud -> its publish time
        self.segmenter_ms = []  # (received, monotonic s; the segmenter's ms for that frame)
        self.timed_from = float("inf")  # monotonic s, the end of the warm-up
        if raw:  # the servo's timer also sends (zero) twists: match the clouds by their stamps
            self.node.create_subscription(String, f"/{NODE_NAME}/status", self._on_status, 50)
            self.node.create_subscription(String, "/segmenter/status", lambda m: (
                self.segmenter_ms.append((time.monotonic(), json.loads(m.data)["ms"]))), 50)
        else:
            self.node.create_subscription(Twist, "twist_cmd", self._on_twist, 10)
        self.pose = PoseStamped()
        self.pose.header.frame_id = "base_link"
        self.pose.pose.position.x, self.pose.pose.orientation.w = 0.06, 1.0

    def _on_twist(self, _msg):
        now = time.monotonic()
        if self.sent and len(self.sent) - 1 not in self.answered:
            self.answered.add(len(self.sent) - 1)
            self.latencies.append(now - self.sent[-1])

    def _on_status(self, msg):  # raw: the tick that stepped on a cloud names its stamp
        inputs = json.loads(msg.data).get("inputs")
        if inputs and inputs[0] in self.published:
            self.latencies.append(time.monotonic() - self.published.pop(inputs[0]))

    def wait_for_servo(self, procs, timeout: float = 60.0):
        """Spin until servo_node (and, raw, the segmenter's output) is subscribed."""
        deadline = time.monotonic() + timeout
        while (self.cloud_pub.get_subscription_count() == 0
               or self.node.count_subscribers("ee_pose") == 0
               or (self.raw and self.node.count_publishers("points") == 0)):
            self.executor.spin_once(timeout_sec=0.1)
            procs.check()
            if time.monotonic() > deadline:
                raise RuntimeError(f"servo_node did not subscribe within {timeout:.0f} s")

    def stream(self, seconds: float, rate_hz: float):
        """Poses at 100 Hz and clouds at rate_hz; after 2 s of warm-up, `seconds` timed."""
        t_next_pose = t_next_cloud = time.monotonic() + 1.0
        warmup_until = t_next_cloud + 2.0  # the servo starts and the DDS paths warm up
        self.timed_from = warmup_until
        end = t_next_cloud + seconds + 2.0
        while time.monotonic() < end:
            now = time.monotonic()
            if now >= t_next_pose:
                self.pose.header.stamp = self.node.get_clock().now().to_msg()
                self.pose_pub.publish(self.pose)
                t_next_pose += 0.01
            if now >= t_next_cloud:
                self._publish_cloud(timed=now >= warmup_until)
                t_next_cloud += 1.0 / rate_hz
            self.executor.spin_once(
                timeout_sec=max(0.0, min(t_next_pose, t_next_cloud) - time.monotonic())
            )
        self.executor.spin_once(timeout_sec=0.2)

    def _publish_cloud(self, timed: bool):
        msg = self.clouds[len(self.sent) % len(self.clouds)]
        msg.header.stamp = self.node.get_clock().now().to_msg()
        if not timed:
            self.sent.append(float("nan"))
            self.answered.add(len(self.sent) - 1)
        else:
            self.sent.append(time.monotonic())
            if self.raw:
                self.published[stamp_ns(msg.header)] = self.sent[-1]
        self.cloud_pub.publish(msg)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)

    def result(self, points: int, rate_hz: float) -> dict:
        """Latency statistics (ms), clouds answered and not, and the segmenter's time."""
        timed = sum(1 for t in self.sent if t == t)
        result = latency_stats(self.latencies)
        result.update(samples=len(self.latencies), unanswered=timed - len(self.latencies),
                      points=points, rate_hz=rate_hz, raw=self.raw)
        if self.raw:  # the frames the segmenter finished after the warm-up
            timed_ms = [ms for at, ms in self.segmenter_ms if at >= self.timed_from]
            result["segmenter"] = dict(latency_stats(np.array(timed_ms) * 1e-3),
                                       frames=len(timed_ms))
        return result


def measure_in_subprocess(points: int, seconds: float, fastdds_profile: str | None = None,
                          raw: bool = False, rate_hz: float | None = None) -> dict:
    """Run measure_latency in a fresh process, with an optional Fast DDS profile."""
    return run_probe(
        "modal_servo.ros.harness.latency_probe",
        ["--points", points, "--seconds", seconds] + (["--raw"] if raw else [])
        + (["--rate", rate_hz] if rate_hz else []),
        fastdds_profile,
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="latency_probe", description=__doc__.split("\n")[0])
    parser.add_argument("--points", type=int, default=300)
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--raw", action="store_true",
                        help="640x480 raw scenes through segmenter_node (at 30 Hz by default)")
    parser.add_argument("--rate", type=float, default=None, help="Hz (default 15; --raw: 30)")
    opts = parser.parse_args(argv)
    print(json.dumps(measure_latency(opts.points, opts.seconds, opts.rate, raw=opts.raw)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
