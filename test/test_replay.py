"""
`modal-servo replay` offline.

Shipped sample bags, bags written like `ros2 bag record`, damaged bags.
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from modal_servo.bag.io import TYPESTORE, BagError, read_messages, topic_qos, topic_types
from modal_servo.bag.replay import replay_bag

SAMPLES = Path(__file__).resolve().parents[1] / "bags"
SAMPLE_BAGS = sorted(p for p in SAMPLES.iterdir() if (p / "metadata.yaml").exists())
INPUT_TOPICS = ("/points", "/ee_pose", "/goal_points")


def test_sample_bags_are_shipped_small():
    assert len(SAMPLE_BAGS) >= 2
    for bag in SAMPLE_BAGS:
        assert sum(f.stat().st_size for f in bag.iterdir()) < 5e6, bag
        assert (bag / "servo_params.yaml").exists()


@pytest.mark.parametrize("bag", SAMPLE_BAGS, ids=lambda p: p.name)
def test_replay_reproduces_servo_node_twists_on_sample_bags(bag):
    rep = replay_bag(bag)
    assert rep.mode == "status" and not rep.problem
    pairs = [(c, r) for c, r in zip(rep.twists, rep.recorded) if r is not None]
    assert len(pairs) >= 50 and len(pairs) >= 0.95 * len(rep.twists)
    moving = [r for _, r in pairs if np.linalg.norm(r[:3]) > 1e-3]
    assert len(moving) >= 10  # the run really moved the arm
    diff = max(np.abs(c - r).max() for c, r in pairs)
    assert diff < 1e-9, diff


def test_the_two_arm_sample_bag_replays_each_arm_on_its_own_pose():
    """bags/liver_2point: arm0 and arm1 each read their ee_pose; a tick's twists are both."""
    bag = SAMPLES / "liver_2point"
    rep = replay_bag(bag)
    assert rep.twists[0].shape == (12,) and all(len(i) == 3 for i in rep.inputs)
    recorded = np.array([r for r in rep.recorded if r is not None]).reshape(-1, 2, 6)
    assert (np.linalg.norm(recorded[:, :, :3], axis=2) > 1e-3).sum(axis=0).min() >= 10
    # without servo_node's statuses: one tick per cloud on each arm's newest pose, the
    # recorded twists paired per arm by time
    by_cloud = replay_bag(bag, mode="cloud")
    assert by_cloud.mode == "cloud" and len(by_cloud.t) >= 100
    paired = [r for r in by_cloud.recorded if r is not None]
    assert len(paired) >= 0.8 * len(by_cloud.t) and paired[0].shape == (12,)


def _ros2_qos_yaml(durability: str, reliability: str) -> str:
    never = "\n    sec: 9223372036\n    nsec: 854775807"
    return (
        f"- history: keep_last\n  depth: 1\n  reliability: {reliability}\n  durability: "
        f"{durability}\n"
        f"  deadline:{never}\n  lifespan:{never}\n  liveliness: automatic\n"
        f"  liveliness_lease_duration:{never}\n  avoid_ros_namespace_conventions: false"
    )


def write_ros2_bag_record_style(source: Path, target: Path, topics=INPUT_TOPICS) -> int:
    """
    Write a bag laid out as Jazzy's `ros2 bag record -s mcap` writes it.

    Metadata version 9 with string QoS enums and ros_distro, `<name>_0.mcap` with the ros2 profile,
    ros2msg schemas and offered_qos_profiles in the channel metadata.
    """
    from mcap.writer import Writer

    target.mkdir()
    messages = list(read_messages(source, topics=list(topics)))
    types = {t: m for t, m, _, _ in messages}
    qos = {
        t: _ros2_qos_yaml(
            "transient_local" if t.endswith("goal_points") else "volatile",
            "reliable" if t.endswith("goal_points") else "best_effort",
        )
        for t in types
    }
    name = target.name + "_0.mcap"
    with open(target / name, "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2", library="rosbag2_storage_mcap")
        channels = {}
        for topic, msgtype in types.items():
            schema = w.register_schema(
                msgtype, "ros2msg", TYPESTORE.generate_msgdef(msgtype)[0].encode()
            )
            channels[topic] = w.register_channel(
                topic, "cdr", schema, {"offered_qos_profiles": qos[topic]}
            )
        for i, (topic, _, stamp, raw) in enumerate(messages):
            w.add_message(
                channels[topic], log_time=stamp, data=bytes(raw), publish_time=stamp, sequence=i
            )
        w.finish()
    t0, t1 = messages[0][2], messages[-1][2]
    counts = {t: sum(1 for m in messages if m[0] == t) for t in types}
    topic_entries = "".join(
        f"    - topic_metadata:\n        name: {t}\n        type: {types[t]}\n        "
        "serialization_format: cdr\n"
        f"        offered_qos_profiles:\n"
        + "".join(f"          {line}\n" for line in qos[t].splitlines())
        + f"        type_description_hash: RIHS01_{'0' * 64}\n      message_count: {counts[t]}\n"
        for t in types
    )
    (target / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n"
        f"  duration:\n    nanoseconds: {t1 - t0}\n  starting_time:\n    nanoseconds_since_epoch: "
        f"{t0}\n"
        f"  message_count: {len(messages)}\n  topics_with_message_count:\n{topic_entries}"
        f'  compression_format: ""\n  compression_mode: ""\n  relative_file_paths:\n    - {name}\n'
        f"  files:\n    - path: {name}\n      starting_time:\n        nanoseconds_since_epoch: "
        f"{t0}\n"
        f"      duration:\n        nanoseconds: {t1 - t0}\n      message_count: {len(messages)}\n"
        "  custom_data: ~\n  ros_distro: jazzy\n"
    )
    return len(messages)


def test_bag_written_like_ros2_bag_record_is_read_and_replayed(tmp_path):
    source = SAMPLES / "sheet_pull_right"
    bag = tmp_path / "rosbag2_2026_12_13-10_00_00"
    count = write_ros2_bag_record_style(source, bag)
    assert (
        sum(1 for _ in read_messages(bag)) == count
    )  # read through rosbags' reader, not the recovery path
    assert topic_types(bag) == {
        "/points": "sensor_msgs/msg/PointCloud2",
        "/ee_pose": "geometry_msgs/msg/PoseStamped",
        "/goal_points": "sensor_msgs/msg/PointCloud2",
    }
    qos = topic_qos(bag)
    assert (
        qos["/goal_points"][0].durability.name == "TRANSIENT_LOCAL"
    )  # the player re-offers it latched
    assert qos["/points"][0].reliability.name == "BEST_EFFORT"
    values = {"features.normalize": "points"}
    ours = replay_bag(source, values, mode="cloud")
    theirs = replay_bag(bag, values)  # no status in the bag: one tick per cloud
    assert theirs.mode == "cloud" and len(theirs.t) == len(ours.t) >= 50
    assert np.abs(np.array(theirs.twists) - np.array(ours.twists)).max() == 0.0


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "modal_servo", *args], capture_output=True, text=True, timeout=120
    )


def test_replay_cli_on_a_corrupt_bag_names_the_file_without_traceback(tmp_path):
    bag = tmp_path / "broken"
    bag.mkdir()
    source = next((SAMPLES / "sheet_pull_right").glob("*.mcap"))
    data = bytearray(source.read_bytes())
    third = len(data) // 3
    data[third:] = b"\x00" * (len(data) - third)  # zeroed from a third on
    (bag / source.name).write_bytes(bytes(data))
    res = _cli("replay", str(bag))
    out = res.stdout + res.stderr
    assert "Traceback" not in out
    assert source.name in out and "readable messages" in out
    assert res.returncode == 0  # what was readable is replayed, with a warning
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "x.mcap").write_bytes(b"not an mcap file at all")
    res = _cli("replay", str(empty))
    assert res.returncode == 2 and "Traceback" not in res.stdout + res.stderr
    assert "x.mcap" in res.stdout + res.stderr


def test_reading_a_folder_that_is_no_bag_raises_bag_error(tmp_path):
    with pytest.raises(BagError, match=str(tmp_path)):
        list(read_messages(tmp_path))
