"""servo_node over real DDS (separate processes, localhost only, own domain id)."""

import functools
import struct
import time

import numpy as np
import pytest

from dds import DOMAIN_ID, spin_until, start_node, stop

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import PoseStamped, Twist  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from sensor_msgs.msg import PointCloud2, PointField  # noqa: E402

from modal_servo.core.params import NODE_NAME, PARAMETERS, dump_yaml  # noqa: E402
from modal_servo.msgs.pointcloud import decode_xyz  # noqa: E402

RATE = 15.0


def padded_cloud_msg(points, big_endian=False):
    """Make a real PointCloud2: x, y, z float32 + rgb, 4 bytes of padding per point and row."""
    msg = PointCloud2()
    msg.header.frame_id = "camera"
    msg.height, msg.width = 1, len(points)
    msg.fields = [
        PointField(name="x", offset=0, datatype=7, count=1),
        PointField(name="y", offset=4, datatype=7, count=1),
        PointField(name="z", offset=8, datatype=7, count=1),
        PointField(name="rgb", offset=12, datatype=6, count=1),
    ]
    msg.is_bigendian = big_endian
    msg.point_step = 20
    msg.row_step = 20 * len(points) + 4
    e = ">" if big_endian else "<"
    msg.data = b"".join(struct.pack(e + "3fI4x", *p, 255) for p in points) + b"\0" * 4
    msg.is_dense = True
    return msg


def test_pointcloud_round_trip_over_dds(ros):
    node, executor = ros
    received = []
    sub = node.create_subscription(PointCloud2, "rt_points", received.append, 10)
    pub = node.create_publisher(PointCloud2, "rt_points", 10)
    pts = np.random.default_rng(0).uniform(-1, 1, (50, 3)).astype(np.float32)
    assert spin_until(executor, lambda: pub.get_subscription_count() > 0, 10)
    for big in (False, True):
        received.clear()
        pub.publish(padded_cloud_msg(pts, big))
        assert spin_until(executor, lambda: received, 10)
        out, problem = decode_xyz(received[0])
        assert problem == ""
        np.testing.assert_array_equal(out.astype(np.float32), pts)
    node.destroy_subscription(sub)
    node.destroy_publisher(pub)


def sheet_points(shift=0.0, n=150, seed=0):
    rng = np.random.default_rng(seed)
    xy = rng.uniform([-0.06, -0.05], [0.06, 0.05], (n, 2))
    return np.c_[xy[:, 0] + shift, xy[:, 1], 0.004 * np.sin(30 * xy[:, 0])]


def write_params(tmp_path, **overrides):
    values = {p.name: p.default for p in PARAMETERS}
    values.update(overrides)
    path = tmp_path / "servo.yaml"
    path.write_text(dump_yaml(values))
    return path


def test_stale_cloud_gives_zero_twist_within_two_periods(ros, tmp_path):
    node, executor = ros
    goal = tmp_path / "goal.npy"
    np.save(goal, sheet_points(shift=0.02))
    params = write_params(
        tmp_path,
        **{
            "goal_cloud_path": str(goal),
            "autostart": True,
            "safety.cloud_timeout": 0.3,
            "safety.pose_timeout": 0.3,
            "frames.camera_to_base": [0.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0],
            "controller.stop_on_convergence": False,
        },
    )
    proc = start_node("modal_servo.ros.servo_node", "--ros-args", "--params-file", str(params))
    twists = []
    sub = node.create_subscription(
        Twist,
        "twist_cmd",
        lambda m: twists.append(
            (time.monotonic(), np.array([m.linear.x, m.linear.y, m.linear.z]))
        ),
        50,
    )
    cloud_pub = node.create_publisher(PointCloud2, "points", qos_profile_sensor_data)
    pose_pub = node.create_publisher(PoseStamped, "ee_pose", qos_profile_sensor_data)
    # camera 0.5 m above the sheet looking down: flip y and z into the camera frame
    cam_pts = sheet_points() * [1, -1, -1] + [0, 0, 0.5]
    from modal_servo.msgs.pointcloud import encode_xyz

    def publish_inputs():
        cloud_pub.publish(encode_xyz(cam_pts, "camera"))
        pose = PoseStamped()
        pose.header.frame_id = "base_link"
        pose.pose.position.x = 0.06
        pose.pose.orientation.w = 1.0
        pose_pub.publish(pose)

    try:
        end = time.monotonic() + 25
        while time.monotonic() < end and not any(np.linalg.norm(v) > 1e-6 for _, v in twists):
            publish_inputs()
            spin_until(executor, lambda: False, 1 / RATE)
            assert proc.poll() is None, proc.stdout.read()
        assert any(np.linalg.norm(v) > 1e-6 for _, v in twists), "servo never moved"
        for _ in range(10):  # steady running
            publish_inputs()
            spin_until(executor, lambda: False, 1 / RATE)
        t_last = time.monotonic()
        spin_until(executor, lambda: False, 1.5)  # no more input
        deadline = t_last + 0.3 + 2 / RATE + 0.05  # timeout + two control periods (+ DDS delivery)
        late = [v for t, v in twists if t > deadline]
        assert late, "no twist after the input stopped"
        assert all(np.linalg.norm(v) == 0.0 for v in late)
        assert all(np.linalg.norm(v) <= 0.02 + 1e-9 for _, v in twists)  # speed limit
    finally:
        stop(proc)
        node.destroy_subscription(sub)
        node.destroy_publisher(cloud_pub)
        node.destroy_publisher(pose_pub)


@pytest.mark.parametrize(
    "bad, name",
    [
        ({"controller.k_s": -1.0}, "controller.k_s"),
        ({"graph.pose_mode": "banana"}, "graph.pose_mode"),
        (
            {"safety.workspace_min": [1.0, 0.0, 0.0], "safety.workspace_max": [0.0, 1.0, 1.0]},
            "safety.workspace_min",
        ),
        ({"graph.size": [0.03, 0.0, 0.01]}, "graph.size"),
    ],
)
def test_bad_parameter_file_fails_naming_the_parameter(tmp_path, bad, name):
    params = write_params(tmp_path, **bad)
    proc = start_node("modal_servo.ros.servo_node", "--ros-args", "--params-file", str(params))
    try:
        out, _ = proc.communicate(timeout=60)
    finally:
        stop(proc)
    assert proc.returncode == 2
    assert name in out and "Traceback" not in out


DEMO_S = 20  # s of wall-clock budget; both runs stop 1 s after they converge (about 10 s)


@functools.cache
def core_demo_run():
    """Return the core loop's run of the demo's scenario (made once for both demos)."""
    from modal_servo.sim.cells.loop import run_scenario
    from modal_servo.sim.cells.scenario import load_scenario

    sc = load_scenario("sheet_pull_right")
    sc.duration = DEMO_S
    return run_scenario(sc, {"controller.stop_on_convergence": True})


@pytest.mark.parametrize("raw", [False, True], ids=["segmented", "raw_scene"])
def test_demo_over_dds_matches_the_core_loop(tmp_path, raw):
    """
    Reach the core loop's Chamfer distance with the nodes as processes, within 1.0 mm.

    sim_cell, servo_node and bag_recorder, and with raw: sim_cell's raw scene through
    segmenter_node; both CDs: per-pixel mean of the last 10 frames vs the goal cloud. The nodes'
    latency may slow the demo, not change where it ends: both may run to convergence.
    """
    import json
    import subprocess
    import sys

    from dds import dds_env

    out = tmp_path / "demo.json"
    bag = tmp_path / "bag"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "modal_servo",
            "demo",
            "--duration",
            str(DEMO_S),
            "--json",
            str(out),
            "--bag",
            str(bag),
            "--domain-id",
            DOMAIN_ID,
            *(["--raw"] if raw else []),
        ],
        env=dds_env(),
        capture_output=True,
        text=True,
        timeout=400,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    demo = json.loads(out.read_text())
    assert set(demo) >= {
        "scenario",
        "converged",
        "final_cd_mm",
        "initial_cd_mm",
        "final_feature_error",
        "sim_time_s",
        "steps",
        "bag",
    }
    assert demo["final_cd_mm"] < 0.5 * demo["initial_cd_mm"]
    assert abs(demo["final_cd_mm"] - core_demo_run().final_mean_cd_mm) < 1.0
    # the bag is readable with both rosbags and the mcap library, with the recorded topics
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        topics = {c.topic for c in reader.connections}
        assert {"/points", "/ee_pose", "/twist_cmd", "/goal_points"} <= topics
        n_rosbags = reader.message_count
    with open(next(bag.glob("*.mcap")), "rb") as fh:
        n_mcap = sum(1 for _ in make_reader(fh).iter_messages())
    assert n_rosbags == n_mcap > 100
    # on sim_cell's clock the servo ticks once per frame (on wall-clock stamps 65-80 % of its
    # ticks reused a cloud; the segmenter's delay makes a few), and the gate lets a clean stream
    # pass
    from modal_servo.bag.io import TYPESTORE, read_messages

    moving = [
        json.loads(TYPESTORE.deserialize_cdr(raw, msgtype).data)
        for _, msgtype, _, raw in read_messages(bag, {f"/{NODE_NAME}/status"})
    ]
    moving = [st for st in moving if st["mode"] == "running"]
    reused = sum(st.get("open_loop_ticks", 0) > 0 for st in moving)
    gated = sum(st["holding"].startswith("gated") for st in moving)
    assert len(moving) > 50 and reused <= 0.25 * len(moving) and gated <= 0.05 * len(moving), (
        f"{reused} ticks on a reused cloud, {gated} gated, of {len(moving)}"
    )


def test_a_two_stage_task_runs_over_dds_stage_by_stage(tmp_path):
    """
    sheet_two_stage over DDS, run by task_runner (config/tasks/sheet_two_stage.yaml, RunTask).

    Between the stages the runner stops the servo, sim_cell changes the hold and makes the second
    goal (~/next_stage), and ServoToShape starts the servo again: a new graph and new grasps.
    Stage 1 converges (the runner goes on only then) and each stage ends within 1 mm of its own
    goal (the core loop: 0.29 and 0.05 mm; measured here 0.25-0.40 and 0.06-0.58 mm).

    Stage 2 either converges or runs out its 40 s: there the grasp, mid-sheet, drifts along the
    sheet at the noise floor (in the core loop without a stop, 2.2 mm off the goal's grasp at 5 s
    and 3.4 mm at 35 s, the CD 0.36 -> 0.67 mm), and where the
    grasp's own noise ratio stays above its bound the law never says it converged (1 run of 4
    under two busy loops, at 0.58 mm; CI twice, at 0.68 and 0.69 mm). The drift is the law's,
    docs/DECISIONS.md ("A mid-sheet grasp drifts along the sheet"), not the staging's.
    """
    import json
    import subprocess
    import sys

    from dds import dds_env

    out = tmp_path / "demo.json"
    proc = subprocess.run(
        [sys.executable, "-m", "modal_servo", "demo", "--scenario", "sheet_two_stage",
         "--lockstep", "--json", str(out), "--bag", str(tmp_path / "bag"),
         "--domain-id", DOMAIN_ID],
        env=dds_env(), capture_output=True, text=True, timeout=600,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "task_runner: stage 2 of 2 (arch): servo" in proc.stdout, proc.stdout[-3000:]
    demo = json.loads(out.read_text())
    assert demo["stopped_by"] in (
        "task succeeded: 2 stages converged",
        "task aborted: stage 2 (arch): aborted: timeout: 40.0 s",
    ), demo
    starts, finals = demo["stage_initial_true_cd_mm"], demo["stage_final_true_cd_mm"]
    assert len(finals) == 2 and starts[1] > 5.0, demo
    assert max(finals) < 1.0, demo


def test_two_arms_over_dds_end_where_the_core_loop_ends(tmp_path):
    """
    liver_2point over DDS: servo_node drives arm0 and arm1, sim_cell a gripper each.

    The noise-free surface CD ends within 0.5 mm of the core loop's on the same scenario and
    duration (in lockstep: 0.20 mm here, the core loop 0.46 mm), and the bag holds both arms'
    topics.
    """
    import json
    import subprocess
    import sys

    from dds import dds_env
    from rosbags.rosbag2 import Reader

    from modal_servo.sim.cells.loop import run_scenario
    from modal_servo.sim.cells.scenario import load_scenario

    seconds = 16.0
    scenario = load_scenario("liver_2point")
    scenario.duration = seconds
    core = run_scenario(scenario, {"controller.stop_on_convergence": True}).summary()
    out, bag = tmp_path / "demo.json", tmp_path / "bag"
    proc = subprocess.run(
        [sys.executable, "-m", "modal_servo", "demo", "--scenario", "liver_2point",
         "--duration", str(seconds), "--lockstep", "--json", str(out), "--bag", str(bag),
         "--domain-id", DOMAIN_ID],
        env=dds_env(), capture_output=True, text=True, timeout=600,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    demo = json.loads(out.read_text())
    assert demo["final_true_cd_mm"] < 0.5 * demo["initial_true_cd_mm"], demo
    print(f"liver_2point {seconds} s: DDS {demo['final_true_cd_mm']:.2f} mm, "
          f"core {core['final_true_cd_mm']:.2f} mm")
    assert abs(demo["final_true_cd_mm"] - core["final_true_cd_mm"]) < 0.5, (demo, core)
    with Reader(bag) as reader:
        topics = {c.topic for c in reader.connections}
    assert {"/arm0/ee_pose", "/arm1/ee_pose", "/arm0/twist_cmd", "/arm1/twist_cmd"} <= topics


def test_runtime_parameter_changes_are_validated_and_refused_whole(ros, tmp_path):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParametersAtomically

    node, executor = ros
    proc = start_node(
        "modal_servo.ros.servo_node", "--ros-args", "--params-file", str(write_params(tmp_path))
    )
    set_cli = node.create_client(
        SetParametersAtomically, f"/{NODE_NAME}/set_parameters_atomically"
    )
    get_cli = node.create_client(GetParameters, f"/{NODE_NAME}/get_parameters")

    def double(name, value):
        return Parameter(
            name=name,
            value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value),
        )

    def call(client, request):
        # a request sent as the service appears can be lost before its response reader matches
        # (service_is_ready is true a little early): these calls are idempotent, so ask again
        for _ in range(3):
            future = client.call_async(request)
            if spin_until(executor, future.done, 8):
                return future.result()
            client.remove_pending_request(future)
        raise AssertionError(f"no answer from {client.service_name} in 3 tries of 8 s")

    def get(name):
        return call(get_cli, GetParameters.Request(names=[name])).values[0].double_value

    try:
        assert spin_until(
            executor, lambda: set_cli.service_is_ready() and get_cli.service_is_ready(), 30
        )
        ok = call(
            set_cli, SetParametersAtomically.Request(parameters=[double("controller.k_s", 0.2)])
        ).result
        assert ok.successful and get("controller.k_s") == 0.2
        bad = call(
            set_cli,
            SetParametersAtomically.Request(
                parameters=[double("controller.k_s", 0.3), double("safety.max_linear_speed", 5.0)]
            ),
        ).result
        assert not bad.successful and "safety.max_linear_speed" in bad.reason
        assert get("controller.k_s") == 0.2  # refused whole: the valid half was not applied
    finally:
        stop(proc)


def test_gate_holds_the_arm_still_under_a_card_over_dds(tmp_path):
    """
    Issue 8 through the nodes.

    While servo_node reports 'gated' (card over half the sheet), the recorded end-effector poses
    stay within 3 mm.
    """
    import json
    import subprocess
    import sys

    from dds import dds_env
    from modal_servo.bag.io import TYPESTORE, read_messages

    bag = tmp_path / "bag"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "modal_servo",
            "demo",
            "--scenario",
            "sheet_card_50_far",
            "--duration",
            "10",
            "--bag",
            str(bag),
            "--domain-id",
            DOMAIN_ID,
            "--set",
            "controller.stop_on_convergence=false",
        ],
        env=dds_env(),
        capture_output=True,
        text=True,
        timeout=400,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    statuses, poses = [], []
    for topic, msgtype, stamp, raw in read_messages(bag, {f"/{NODE_NAME}/status", "/ee_pose"}):
        msg = TYPESTORE.deserialize_cdr(raw, msgtype)
        if topic == "/ee_pose":
            p = msg.pose.position
            poses.append((stamp, np.array([p.x, p.y, p.z])))
        else:
            statuses.append((stamp, json.loads(msg.data).get("holding", "").startswith("gated")))
    # the card's window: the longest run of consecutive 'gated' status messages
    best, run = (0, 0), None
    for i, (_, gated) in enumerate(statuses):
        run = (run if run is not None else i) if gated else None
        if run is not None and i + 1 - run > best[1] - best[0]:
            best = (run, i + 1)
    assert (
        best[1] - best[0] > 15
    ), f"gated for only {best[1] - best[0]} ticks"  # ~4 s of card at 15 Hz
    t0, t1 = statuses[best[0]][0], statuses[best[1] - 1][0]
    inside = [x for t, x in poses if t0 <= t <= t1]
    assert inside and max(np.linalg.norm(x - inside[0]) for x in inside) <= 0.003


class FollowingArm:
    """
    An arm that moves with the last twist it was sent, and a cloud that never changes.

    publish() sends servo_node its inputs: the fixed sheet cloud seen from 0.5 m above and the
    arm's pose, integrated on wall time from the twists received.
    """

    def __init__(self, node, start=(0.06, 0.0, 0.0)):
        from modal_servo.msgs.pointcloud import encode_xyz

        self.node, self.x, self.v, self.t = node, np.array(start, float), np.zeros(3), None
        self.start = self.x.copy()
        self.cloud = encode_xyz(sheet_points() * [1, -1, -1] + [0, 0, 0.5], "camera")
        self.sub = node.create_subscription(Twist, "twist_cmd", self._on_twist, 50)
        self.cloud_pub = node.create_publisher(PointCloud2, "points", qos_profile_sensor_data)
        self.pose_pub = node.create_publisher(PoseStamped, "ee_pose", qos_profile_sensor_data)

    def _on_twist(self, m):  # the arm integrates the commanded velocity
        now = time.monotonic()
        if self.t is not None:
            self.x = self.x + self.v * (now - self.t)
        self.v, self.t = np.array([m.linear.x, m.linear.y, m.linear.z]), now

    def publish(self):
        self.cloud_pub.publish(self.cloud)
        pose = PoseStamped()
        pose.header.frame_id = "base_link"
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = map(float, self.x)
        pose.pose.orientation.w = 1.0
        self.pose_pub.publish(pose)

    def travelled(self) -> float:
        """Return how far (m) the arm is from where it started."""
        return float(np.linalg.norm(self.x - self.start))

    def destroy(self):
        self.node.destroy_subscription(self.sub)
        self.node.destroy_publisher(self.cloud_pub)
        self.node.destroy_publisher(self.pose_pub)


def test_travel_limit_holds_the_arm_still_and_says_why_over_dds(ros, tmp_path):
    """
    Stop an arm that follows the twists towards a goal the cloud never reaches.

    It stops once it is safety.max_travel from where the servo started, and ~/status names the
    limit.
    """
    import json

    from std_msgs.msg import String

    node, executor = ros
    goal = tmp_path / "goal.npy"
    np.save(goal, sheet_points(shift=0.03))
    params = write_params(
        tmp_path,
        **{
            "goal_cloud_path": str(goal),
            "autostart": True,
            "safety.max_travel": 0.004,
            "frames.camera_to_base": [0.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0],
        },
    )
    proc = start_node("modal_servo.ros.servo_node", "--ros-args", "--params-file", str(params))
    arm = FollowingArm(node)
    statuses = []
    sub = node.create_subscription(
        String, f"/{NODE_NAME}/status", lambda m: statuses.append(json.loads(m.data)), 50
    )
    try:
        end = time.monotonic() + 40
        while time.monotonic() < end and not any(
            "travel limit" in s.get("holding", "") for s in statuses[-3:]
        ):
            arm.publish()
            spin_until(executor, lambda: False, 1 / RATE)
            assert proc.poll() is None, proc.stdout.read()
        holding = statuses[-1]["holding"] if statuses else ""
        assert "travel limit" in holding and "safety.max_travel" in holding, holding
        # stopped within a few periods at full speed past the limit: the node sees the pose a
        # period late, ticks once more, and this test's arm moves on wall time until the zero
        # twist is taken in (on a loaded machine a period more: 8.02 mm was measured once)
        assert 0.004 <= arm.travelled() <= 0.004 + 0.02 / RATE * 4, arm.travelled()
        spin_until(executor, lambda: False, 0.5)
        assert np.linalg.norm(arm.v) == 0.0  # and stays still
    finally:
        stop(proc)
        node.destroy_subscription(sub)
        arm.destroy()
