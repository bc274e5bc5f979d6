"""bag_recorder and bag_player over real DDS; bag readers; damaged bags."""

import signal

import numpy as np
import pytest

from dds import spin_until, start_node, stop

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402

from modal_servo.core.params import NODE_NAME  # noqa: E402
from modal_servo.msgs.pointcloud import encode_xyz  # noqa: E402

LATCHED = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)


def record(ros, tmp_path, n=40):
    node, executor = ros
    bag = tmp_path / "bag"
    cloud_pub = node.create_publisher(type(encode_xyz(np.zeros((1, 3)))), "rec_points", 10)
    pose_pub = node.create_publisher(PoseStamped, "rec_pose", 10)
    goal_pub = node.create_publisher(type(encode_xyz(np.zeros((1, 3)))), "rec_goal", LATCHED)
    goal_pub.publish(encode_xyz(np.ones((5, 3)), "base_link"))
    proc = start_node(
        "modal_servo.ros.bag_recorder", "-o", str(bag), "rec_points", "rec_pose", "rec_goal"
    )
    sent = []
    try:
        assert spin_until(
            executor,
            lambda: cloud_pub.get_subscription_count() > 0
            and pose_pub.get_subscription_count() > 0,
            30,
        ), (
            proc.stdout.read() if proc.poll() else ""
        )
        spin_until(executor, lambda: False, 0.5)
        rng = np.random.default_rng(0)
        for i in range(n):
            msg = encode_xyz(rng.uniform(-1, 1, (300, 3)), "camera")
            pose = PoseStamped()
            pose.header.frame_id = "base_link"
            pose.pose.position.x = float(i)
            cloud_pub.publish(msg)
            pose_pub.publish(pose)
            sent.append((msg, pose))
            spin_until(executor, lambda: False, 0.02)
        spin_until(executor, lambda: False, 1.0)
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=20)
        for pub in (cloud_pub, pose_pub, goal_pub):
            node.destroy_publisher(pub)
    assert proc.returncode == 0, out
    return bag, sent


def test_record_round_trip_with_rosbags_and_mcap(ros, tmp_path):
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader

    import yaml

    bag, sent = record(ros, tmp_path)
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert (info["version"], info["ros_distro"], info["storage_identifier"]) == (
        9,
        "jazzy",
        "mcap",
    )
    with Reader(bag) as reader:
        by_topic = {}
        for conn, stamp, raw in reader.messages():
            by_topic.setdefault(conn.topic, []).append((stamp, bytes(raw)))
        types = {c.topic: c.msgtype for c in reader.connections}
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert types == {
        "/rec_points": "sensor_msgs/msg/PointCloud2",
        "/rec_pose": "geometry_msgs/msg/PoseStamped",
        "/rec_goal": "sensor_msgs/msg/PointCloud2",
    }
    # the bytes DDS delivered, stored as they came: they decode to exactly the messages sent
    # (byte-wise they differ only in CDR alignment padding, which the standard leaves unspecified)
    assert all(
        deserialize_message(raw, type(c)) == c
        for (_, raw), (c, _) in zip(by_topic["/rec_points"], sent)
    )
    assert all(
        deserialize_message(raw, type(p)) == p
        for (_, raw), (_, p) in zip(by_topic["/rec_pose"], sent)
    )
    assert len(by_topic["/rec_points"]) == len(by_topic["/rec_pose"]) == len(sent)
    assert len(by_topic["/rec_goal"]) == 1  # latched message recorded
    assert qos["/rec_goal"][0].durability.name == "TRANSIENT_LOCAL"  # offered QoS kept
    stamps = [s for s, _ in by_topic["/rec_points"]]
    assert stamps == sorted(stamps)
    with open(next(bag.glob("*.mcap")), "rb") as fh:
        mc = [(ch.topic, msg.log_time, msg.data) for _, ch, msg in make_reader(fh).iter_messages()]
    assert sorted((t, s) for t, s, _ in mc) == sorted(
        (t, s) for t, v in by_topic.items() for s, _ in v
    )


def test_player_replays_every_message_with_latched_goal(ros, tmp_path):
    node, executor = ros
    bag, sent = record(ros, tmp_path / "rec")
    got_points, got_goal = [], []
    node.create_subscription(
        type(encode_xyz(np.zeros((1, 3)))), "replayed_points", got_points.append, 100
    )
    # --loop keeps the player (and so its latched goal) alive for the late joiner below
    proc = start_node(
        "modal_servo.ros.bag_player",
        str(bag),
        "--rate",
        "2.0",
        "--delay",
        "30",
        "--loop",
        "--remap",
        "/rec_points:=/replayed_points",
    )
    try:
        assert spin_until(
            executor, lambda: len(got_points) >= len(sent), 90
        ), f"{len(got_points)} of {len(sent)}"
        node.create_subscription(
            type(encode_xyz(np.zeros((1, 3)))), "rec_goal", got_goal.append, LATCHED
        )
        assert spin_until(
            executor, lambda: got_goal, 20
        )  # late joiner still gets the latched goal
    finally:
        stop(proc)
    assert got_points[: len(sent)] == [c for c, _ in sent]  # same messages, same order


def test_player_pause_resume_clock_topics_and_start_offset(ros, tmp_path):
    from rosgraph_msgs.msg import Clock
    from std_srvs.srv import Trigger

    from modal_servo.bag.io import read_messages

    node, executor = ros
    bag, sent = record(ros, tmp_path / "rec")
    recorded = [stamp for _, _, stamp, _ in read_messages(bag, {"/rec_pose"})]
    offset = 0.3  # s after the first selected message
    expected = [i for i, stamp in enumerate(recorded) if (stamp - recorded[0]) * 1e-9 >= offset]
    assert 0 < len(expected) < len(recorded)
    poses, clocks, points = [], [], []
    subscriptions = [
        node.create_subscription(PoseStamped, "rec_pose", poses.append, 100),
        node.create_subscription(Clock, "/clock", clocks.append, 100),
        node.create_subscription(
            type(encode_xyz(np.zeros((1, 3)))), "rec_points", points.append, 100
        ),
    ]
    pause = node.create_client(Trigger, "/bag_player/pause")
    resume = node.create_client(Trigger, "/bag_player/resume")

    def call(client):
        assert spin_until(executor, client.service_is_ready, 20)
        future = client.call_async(Trigger.Request())
        assert spin_until(executor, future.done, 10) and future.result().success

    # at a quarter of the recorded speed the poses come ~80 ms apart
    proc = start_node(
        "modal_servo.ros.bag_player",
        str(bag),
        "--topics",
        "/rec_pose",
        "--clock",
        "--rate",
        "0.25",
        "--start-offset",
        str(offset),
        "--delay",
        "30",
    )
    try:
        assert spin_until(executor, lambda: len(poses) >= 3, 60), f"{len(poses)} poses"
        call(pause)
        spin_until(executor, lambda: False, 0.3)  # what was in flight arrives
        held = len(poses)
        spin_until(executor, lambda: False, 1.5)
        assert len(poses) == held < len(expected)  # nothing played while paused
        call(resume)
        assert spin_until(executor, lambda: proc.poll() is not None, 60), "player did not finish"
        spin_until(executor, lambda: False, 0.5)
    finally:
        stop(proc)
        for (
            sub
        ) in (
            subscriptions
        ):  # the module's node is shared: leave no subscriber to later tests' topics
            node.destroy_subscription(sub)
        for client in (pause, resume):
            node.destroy_client(client)
    assert [p.pose.position.x for p in poses] == [
        float(i) for i in expected
    ]  # offset and order kept
    assert points == []  # --topics selected the poses only
    clock_ns = np.array([c.clock.sec * 10**9 + c.clock.nanosec for c in clocks])
    # /clock runs at its own rate (40 Hz wall, as ros2 bag play --clock), in the bag's time: from
    # the
    # offset to the last message, never backwards (not even across the pause)
    assert len(clock_ns) > 2 * len(poses)
    assert np.all(np.diff(clock_ns) >= 0)
    assert recorded[0] + offset * 1e9 - 1e6 <= clock_ns[0] <= recorded[expected[0]] + 1e6
    assert clock_ns[-1] <= recorded[-1] + 1e6


def test_truncated_bag_is_reported_with_what_was_recovered(ros, tmp_path):
    from modal_servo.bag.io import BagError, read_messages

    bag, sent = record(ros, tmp_path / "rec")
    mcap_file = next(bag.glob("*.mcap"))
    data = mcap_file.read_bytes()
    mcap_file.write_bytes(data[: len(data) // 2])
    (bag / "metadata.yaml").unlink()  # as if the recorder had been killed
    recovered = 0
    with pytest.raises(BagError, match=mcap_file.name):
        for _ in read_messages(bag):
            recovered += 1
    assert 0 < recovered < 2 * len(sent) + 1


def test_bag_played_into_servo_node_gives_the_twists_of_offline_replay(ros, tmp_path):
    """Play a bag into servo_node over DDS: the twists of `modal-servo replay`."""
    import json
    from pathlib import Path

    from std_msgs.msg import String

    from modal_servo.bag.replay import PARAMS_FILE, replay_bag
    from modal_servo.core.params import dump_yaml, load_yaml

    node, executor = ros
    bag = Path(__file__).resolve().parents[1] / "bags" / "sheet_pull_right"
    values = load_yaml(bag / PARAMS_FILE)
    values.update({"controller.tick_on_cloud": True, "autostart": True})
    params = tmp_path / "servo.yaml"
    params.write_text(dump_yaml(values))
    # offline first: it also puts the fitted graph in the cache servo_node shares
    # (MODAL_SERVO_CACHE).
    # During a cold build (~1 s) servo_node holds still for the clouds that arrive, ticks an
    # offline
    # replay cannot know about; from the cache the start is done before the next cloud.
    offline = replay_bag(bag, values, mode="cloud")
    ticks = []
    node.create_subscription(
        String,
        f"/{NODE_NAME}/status",
        lambda m: ticks.append(json.loads(m.data)) if '"inputs"' in m.data else None,
        100,
    )
    # on the bag's clock: the inputs' header stamps age on /clock as they did live
    servo = start_node(
        "modal_servo.ros.servo_node",
        "--ros-args",
        "--params-file",
        str(params),
        "-p",
        "use_sim_time:=true",
    )
    player = None
    try:
        assert spin_until(executor, lambda: node.count_publishers(f"/{NODE_NAME}/status") > 0, 60)
        # quarter speed (267 ms a cloud): a start from the cache (tens of ms) is done before the
        # next cloud even on a loaded machine (at half speed a loaded CI once started 9 clouds
        # late); stamps, and so the ticks, are those of the bag at any rate
        player = start_node(
            "modal_servo.ros.bag_player",
            str(bag),
            "--topics",
            "/points",
            "/ee_pose",
            "/goal_points",
            "--delay",
            "30",
            "--rate",
            "0.25",
            "--clock",
        )
        assert spin_until(
            executor, lambda: player.poll() is not None, 180
        ), "player did not finish"
        spin_until(executor, lambda: False, 1.0)
    finally:
        stop(servo)
        if player is not None:
            stop(player)
    by_cloud = {c: (p, t) for (c, p), t in zip(offline.inputs, offline.twists)}
    assert len(ticks) >= 0.9 * len(offline.t) >= 40
    # started on the same cloud, or on the next one: on sim_cell's clock a frame and its pose
    # share a log time, and the player may deliver the cloud before the pose it needs
    assert ticks[0]["start_inputs"][0] in (offline.start_inputs[0], offline.inputs[0][0])
    matched = [
        (np.array(s["twist"]), by_cloud[s["inputs"][0]][1])
        for s in ticks
        if s["inputs"][0] in by_cloud
    ]
    assert len(matched) >= 0.9 * len(ticks)
    moving = sum(np.linalg.norm(t[:3]) > 1e-3 for t, _ in matched)
    assert moving >= 10
    # the same inputs give the same twists: replayed on exactly the cloud and pose servo_node
    # ticked
    # on (a pose delivered after the cloud that follows it in the bag makes servo_node tick on the
    # previous pose, where the one-per-cloud replay takes the newest; measured once: 3e-4 m/s)
    exact = replay_bag(bag, values, statuses=ticks)
    assert exact.inputs == [s["inputs"] for s in ticks]
    diff = max(np.abs(np.array(s["twist"]) - b).max() for s, b in zip(ticks, exact.twists))
    assert diff < 1e-9, f"largest twist difference {diff:.3e} m/s over {len(ticks)} ticks"


def test_a_full_disk_stops_the_recording_with_an_error_and_the_recorder_stays_up(ros, tmp_path):
    """
    A write that fails stops the recording, not the node.

    The disk is full for the recorder: its files may not grow past 64 KB (RLIMIT_FSIZE, a write
    then fails with EFBIG as it would with ENOSPC). Clouds of 3000 points (36 KB) fill that in
    about two chunks.
    """
    import json
    import resource
    import subprocess
    import sys

    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from std_msgs.msg import String

    from dds import dds_env

    node, executor = ros
    limit = 64 * 1024

    def small_disk():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    cloud_pub = node.create_publisher(type(encode_xyz(np.zeros((1, 3)))), "full_points", 10)
    status, diagnostics = [], []
    node.create_subscription(
        String, "/bag_recorder/status", lambda m: status.append(json.loads(m.data)), 10
    )
    node.create_subscription(
        DiagnosticArray,
        "/diagnostics",
        lambda m: diagnostics.extend(s for s in m.status if s.name.startswith("bag_recorder")),
        10,
    )
    proc = subprocess.Popen(
        [sys.executable, "-m", "modal_servo.ros.bag_recorder", "-o", str(tmp_path / "bag"),
         "full_points"],
        env=dds_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        preexec_fn=small_disk,
    )
    rng = np.random.default_rng(0)
    try:
        assert spin_until(executor, lambda: cloud_pub.get_subscription_count() > 0, 30)
        assert spin_until(executor, lambda: status and status[-1]["recording"], 10)
        failed = lambda: status and status[-1]["problem"]  # noqa: E731
        for _ in range(100):  # 10 s at 10 Hz, about 3.6 MB offered
            cloud_pub.publish(encode_xyz(rng.uniform(-1, 1, (3000, 3)), "camera"))
            if spin_until(executor, failed, 0.1):
                break
        assert failed(), f"no error after {limit} bytes of clouds: {status[-1:]}"
        assert not status[-1]["recording"] and "too large" in status[-1]["problem"]
        assert spin_until(
            executor, lambda: diagnostics and diagnostics[-1].level == DiagnosticStatus.ERROR, 3
        )
        spin_until(executor, lambda: False, 1.5)
        assert proc.poll() is None, "the recorder exited on a full disk"
        assert status[-1]["problem"]  # still saying so, each second
    finally:
        stop(proc)
        node.destroy_publisher(cloud_pub)
    out = proc.stdout.read()
    assert proc.returncode == 1 and "recording stopped" in out, out
