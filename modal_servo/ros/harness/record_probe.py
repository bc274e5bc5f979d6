"""
Recording benchmark for `modal-servo bench --record`: does bag_recorder keep every message.

A probe publishes clouds (reliable, depth 10, like most camera drivers) and 100 Hz poses for a
while; a bag_recorder process records them; the bag is then read back and counted per topic.
Each measurement runs in its own process, because Fast DDS reads its XML profile once per process.
"""

from __future__ import annotations

import argparse
import json
import shutil
import signal
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ...bag.io import read_messages
from ...msgs.pointcloud import encode_xyz
from .probe_process import run_probe


def measure_recording(
    points: int, seconds: float, cloud_hz: float = 15.0, pose_hz: float = 100.0, progress=None
) -> dict:
    """
    -> {'sent': {topic: n}, 'recorded': {topic: n}, 'dropped': n, 'bag_mb', 'mb_per_s', 'seconds'}.

    points = 307200 publishes organized 640 x 480 clouds with NaN holes.
    """
    import rclpy
    from geometry_msgs.msg import PoseStamped

    from .processes import Processes, use_localhost_dds

    env = use_localhost_dds(keep_existing=True)
    work = Path(tempfile.mkdtemp(prefix="modal_servo_record_bench_"))
    bag = work / "bag"
    clouds = _bench_clouds(points, np.random.default_rng(2))
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("modal_servo_record_probe", context=context)
    pubs = (node.create_publisher(type(clouds[0]), "bench_points", 10),
            node.create_publisher(PoseStamped, "bench_pose", 10))
    procs = Processes(env, work)
    recorder = procs.start(
        "bag_recorder", "modal_servo.ros.bag_recorder", "-o", str(bag), "bench_points",
        "bench_pose",
    )
    try:
        _wait_for_subscribers(pubs, procs)
        sent, elapsed = _publish(node, pubs, clouds, seconds, cloud_hz, pose_hz,
                                 lambda fraction, at: progress and progress(
                                     fraction, f"{points} points, {at:.0f} of {seconds:.0f} s"))
        time.sleep(2.0)  # let the last messages arrive
    finally:
        recorder.send_signal(signal.SIGINT)
        try:
            recorder.wait(60)
        finally:
            procs.stop()
            node.destroy_node()
            rclpy.try_shutdown(context=context)
    recorded = {t: 0 for t in sent}
    for topic, _, _, _ in read_messages(bag):
        recorded[topic] = recorded.get(topic, 0) + 1
    size = sum(f.stat().st_size for f in bag.iterdir()) / 1e6
    shutil.rmtree(work)  # up to gigabytes at full resolution
    return {
        "points": points,
        "seconds": elapsed,
        "sent": sent,
        "recorded": recorded,
        "dropped": sum(sent.values()) - sum(recorded.get(t, 0) for t in sent),
        "bag_mb": size,
        "mb_per_s": size / elapsed,
    }


def _bench_clouds(points: int, rng) -> list:
    """Four clouds of `points` (307200: organized 640 x 480 with 20 % NaN holes)."""
    organized = points == 307200
    clouds = []
    for _ in range(4):
        pts = rng.uniform(-0.1, 0.1, (points, 3)) + [0, 0, 0.4]
        if organized:
            pts[rng.random(points) < 0.2] = np.nan
        clouds.append(encode_xyz(pts, "camera", shape=(480, 640) if organized else None))
    return clouds


def _wait_for_subscribers(pubs, procs, timeout: float = 60.0):
    """Wait until bag_recorder subscribes to every publisher, then 1 s for the matching."""
    deadline = time.monotonic() + timeout
    while any(p.get_subscription_count() == 0 for p in pubs):
        time.sleep(0.1)
        procs.check()
        if time.monotonic() > deadline:
            raise RuntimeError(f"bag_recorder did not subscribe within {timeout:.0f} s")
    time.sleep(1.0)  # let the recorder's subscriptions match


def _publish(node, pubs, clouds: list, seconds: float, cloud_hz: float, pose_hz: float,
             report) -> tuple[dict, float]:
    """Publish clouds and poses for `seconds`; return (messages sent per topic, seconds taken)."""
    from geometry_msgs.msg import PoseStamped

    cloud_pub, pose_pub = pubs
    sent = {"/bench_points": 0, "/bench_pose": 0}
    pose = PoseStamped()
    pose.header.frame_id = "base_link"
    t0 = time.monotonic()
    next_cloud = next_pose = t0
    next_report = t0 + 10
    while time.monotonic() - t0 < seconds:
        now = time.monotonic()
        if now >= next_pose:
            pose.header.stamp = node.get_clock().now().to_msg()
            pose_pub.publish(pose)
            sent["/bench_pose"] += 1
            next_pose += 1.0 / pose_hz
        if now >= next_cloud:
            msg = clouds[sent["/bench_points"] % len(clouds)]
            msg.header.stamp = node.get_clock().now().to_msg()
            cloud_pub.publish(msg)
            sent["/bench_points"] += 1
            next_cloud += 1.0 / cloud_hz
        if now >= next_report:
            report((now - t0) / seconds, now - t0)
            next_report += 10
        time.sleep(max(0.0, min(next_pose, next_cloud) - time.monotonic()))
    return sent, time.monotonic() - t0


def measure_in_subprocess(points: int, seconds: float, fastdds_profile: str | None = None) -> dict:
    """Run measure_recording in a fresh process, with an optional Fast DDS profile."""
    return run_probe(
        "modal_servo.ros.harness.record_probe",
        ["--points", points, "--seconds", seconds],
        fastdds_profile,
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="record_probe", description=__doc__.split("\n")[0])
    parser.add_argument(
        "--points", type=int, default=300, help="points per cloud (307200: 640 x 480 organized)"
    )
    parser.add_argument("--seconds", type=float, default=30.0)
    opts = parser.parse_args(argv)

    def progress(fraction, text):
        print(f"  record: {text}", file=sys.stderr, flush=True)

    print(json.dumps(measure_recording(opts.points, opts.seconds, progress=progress)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
