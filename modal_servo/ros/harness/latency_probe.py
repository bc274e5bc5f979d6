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
    import rclpy
    from geometry_msgs.msg import PoseStamped, Twist
    from rclpy.qos import qos_profile_sensor_data
    from std_msgs.msg import String

    from .processes import Processes, use_localhost_dds

    rng = np.random.default_rng(1)
    work = Path(tempfile.mkdtemp(prefix="modal_servo_latency_"))
    base_to_camera = np.linalg.inv(pose_from_xyzquat(CAMERA_TO_BASE))
    if raw:  # the sheet the segmenter finds, lifted 1 cm, is the goal
        scenes = [raw_scene(points, rng) for _ in range(4)]
        goal = scenes[0][segment(scenes[0], RAW_SEGMENT).indices] + [0.0, 0.0, 0.01]
        clouds = [encode_xyz(transform_points(base_to_camera, p), "camera", shape=(480, 640))
                  for p in scenes]
    else:
        goal = synthetic_sheet(points, rng, deform=0.01)
        clouds = [encode_xyz(transform_points(base_to_camera, synthetic_sheet(points, rng)),
                             "camera") for _ in range(8)]
    np.save(work / "goal.npy", goal)
    params = work / "servo.yaml"
    params.write_text(
        dump_yaml(
            {
                "controller.tick_on_cloud": True,
                "autostart": True,
                "gate.enabled": False,
                "frames.camera_to_base": CAMERA_TO_BASE,
                "controller.rate_hz": rate_hz,
                "goal_cloud_path": str(work / "goal.npy"),
            }
        )
    )
    env = use_localhost_dds(keep_existing=True)
    procs = Processes(env, work)
    procs.start(
        "servo_node", "modal_servo.ros.servo_node", "--ros-args", "--params-file", str(params)
    )
    segmenter_ms = []
    if raw:
        seg_params = work / "segmenter.yaml"
        seg_params.write_text(dump_yaml({
            "frames.camera_to_base": CAMERA_TO_BASE, "crop.min": list(RAW_SEGMENT.crop_min),
            "crop.max": list(RAW_SEGMENT.crop_max), "voxel.size": RAW_SEGMENT.voxel_size,
            "cluster.tolerance": RAW_SEGMENT.cluster_tolerance}, node_name="segmenter"))
        procs.start("segmenter", "modal_servo.ros.segmenter_node", "--ros-args",
                    "--params-file", str(seg_params))
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("modal_servo_latency_probe", context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    cloud_pub = node.create_publisher(
        type(clouds[0]), "raw_points" if raw else "points", qos_profile_sensor_data
    )
    pose_pub = node.create_publisher(PoseStamped, "ee_pose", qos_profile_sensor_data)
    sent, latencies = [], []  # publish times (monotonic s); latencies (s)
    answered = set()

    published = {}  # raw: header stamp (ns) of each timed cloud -> its publish time (monotonic s)

    def on_twist(_msg):
        now = time.monotonic()
        if sent and len(sent) - 1 not in answered:
            answered.add(len(sent) - 1)
            latencies.append(now - sent[-1])

    def on_status(msg):  # raw: the tick that stepped on a cloud names its stamp in its inputs
        inputs = json.loads(msg.data).get("inputs")
        if inputs and inputs[0] in published:
            latencies.append(time.monotonic() - published.pop(inputs[0]))

    if raw:  # the servo's timer also sends (zero) twists: match the clouds by their stamps
        node.create_subscription(String, f"/{NODE_NAME}/status", on_status, 50)
        node.create_subscription(String, "/segmenter/status", lambda m: segmenter_ms.append(
            json.loads(m.data)["ms"]), 50)
    else:
        node.create_subscription(Twist, "twist_cmd", on_twist, 10)
    pose = PoseStamped()
    pose.header.frame_id = "base_link"
    pose.pose.position.x, pose.pose.orientation.w = 0.06, 1.0
    try:
        deadline = time.monotonic() + 60
        while cloud_pub.get_subscription_count() == 0 or node.count_subscribers("ee_pose") == 0 \
                or (raw and node.count_publishers("points") == 0):
            executor.spin_once(timeout_sec=0.1)
            procs.check()
            if time.monotonic() > deadline:
                raise RuntimeError("servo_node did not subscribe within 60 s")
        t_next_pose = t_next_cloud = time.monotonic() + 1.0
        warmup_until = t_next_cloud + 2.0  # the servo starts and the DDS paths warm up
        end = t_next_cloud + seconds + 2.0
        while time.monotonic() < end:
            now = time.monotonic()
            if now >= t_next_pose:
                pose.header.stamp = node.get_clock().now().to_msg()
                pose_pub.publish(pose)
                t_next_pose += 0.01
            if now >= t_next_cloud:
                msg = clouds[len(sent) % len(clouds)]
                msg.header.stamp = node.get_clock().now().to_msg()
                if now < warmup_until:
                    sent.append(float("nan"))  # not timed
                    answered.add(len(sent) - 1)
                else:
                    sent.append(time.monotonic())
                    if raw:
                        published[stamp_ns(msg.header)] = sent[-1]
                cloud_pub.publish(msg)
                t_next_cloud += 1.0 / rate_hz
            executor.spin_once(
                timeout_sec=max(0.0, min(t_next_pose, t_next_cloud) - time.monotonic())
            )
        executor.spin_once(timeout_sec=0.2)
    finally:
        procs.stop()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    timed = sum(1 for t in sent if t == t)
    result = (
        latency_stats(latencies)
        if latencies
        else {"p50": float("nan"), "p99": float("nan"), "max": float("nan")}
    )
    result.update(samples=len(latencies), unanswered=timed - len(latencies), points=points,
                  rate_hz=rate_hz, raw=raw)
    if raw:  # the frames after the warm-up (~3 s of the rate)
        result["segmenter"] = latency_stats(np.array(segmenter_ms[int(3 * rate_hz):]) * 1e-3)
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
