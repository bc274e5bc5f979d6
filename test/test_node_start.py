"""
servo_node's ~/start runs the graph fit and build in a worker process.

The ticks (zero twists) go on meanwhile, the service answers once the servo runs, ~/stop drops a
start in progress, and a worker that dies fails that start only.

A ServoNode and a test node share a SingleThreadedExecutor; the worker's plan_start is slowed
down so that a blocked executor would show as a gap in the twists.
"""

import os
import signal
import threading
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import PoseStamped, Twist  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from sensor_msgs.msg import PointCloud2  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from modal_servo.core.params import NODE_NAME  # noqa: E402
from modal_servo.msgs.pointcloud import encode_xyz  # noqa: E402
from clouds import sheet  # noqa: E402
from dds import servo_node  # noqa: E402

RATE = 15.0
SLOW_START_S = 1.5


def slow_plan(servo, *args):
    """Prepare slowly, in the worker process (pickled by name, so at module level)."""
    time.sleep(SLOW_START_S)
    return servo.plan_start(*args)


@pytest.fixture
def cell():
    """(servo node, test node, executor, twists [(t, |v|)], publish_inputs())."""
    servo = servo_node(
        {"frames.camera_frame": "camera", "controller.stop_on_convergence": "false"}
    )
    rng = np.random.default_rng(0)
    servo.session.servo.set_goal(sheet(rng, bump=0.01))
    servo._start_worker.plan = slow_plan
    test = rclpy.create_node("start_test")
    executor = SingleThreadedExecutor()
    executor.add_node(servo)
    executor.add_node(test)
    twists = []
    test.create_subscription(
        Twist,
        "twist_cmd",
        lambda m: twists.append(
            (time.monotonic(), np.linalg.norm([m.linear.x, m.linear.y, m.linear.z]))
        ),
        100,
    )
    cloud_pub = test.create_publisher(PointCloud2, "points", qos_profile_sensor_data)
    pose_pub = test.create_publisher(PoseStamped, "ee_pose", qos_profile_sensor_data)
    cloud = encode_xyz(sheet(rng), "camera")
    pose = PoseStamped()
    pose.header.frame_id, pose.pose.position.x, pose.pose.orientation.w = "base_link", 0.03, 1.0

    def publish_inputs():
        cloud_pub.publish(cloud)
        pose_pub.publish(pose)

    stop = threading.Event()

    def feed():
        while not stop.wait(1 / RATE):
            publish_inputs()

    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()
    yield servo, test, executor, twists
    stop.set()
    feeder.join()
    executor.shutdown()
    servo.destroy_node()
    test.destroy_node()
    rclpy.try_shutdown()


def call(test, executor, name):
    client = test.create_client(Trigger, f"/{NODE_NAME}/{name}")
    assert client.wait_for_service(timeout_sec=10)
    future = client.call_async(Trigger.Request())
    executor.spin_until_future_complete(future, timeout_sec=30)
    assert future.done(), f"~/{name} did not answer"
    test.destroy_client(client)
    return future.result()


def start_pending(test, executor):
    """(client, future) of a ~/start call left running for 0.3 s (the slowed start takes 1.5 s)."""
    client = test.create_client(Trigger, f"/{NODE_NAME}/start")
    assert client.wait_for_service(timeout_sec=10)
    pending = client.call_async(Trigger.Request())
    spin_for(executor, 0.3)
    return client, pending


def spin_for(executor, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)


def test_start_keeps_ticking_zero_twists_and_answers_when_running(cell):
    servo, test, executor, twists = cell
    spin_for(executor, 1.0)  # inputs arrive
    t0 = time.monotonic()
    response = call(test, executor, "start")
    t1 = time.monotonic()
    assert response.success, response.message
    assert t1 - t0 >= SLOW_START_S  # it answered once the start had finished
    assert servo.session.servo.started
    during = [t for t, _ in twists if t0 <= t <= t1]
    assert len(during) >= 0.8 * SLOW_START_S * RATE, "the ticks stopped while the servo started"
    # a blocked executor leaves one 1.5 s gap; a loaded 2-core machine has shown 0.6 s once
    assert max(np.diff([t0] + during + [t1])) < 2 * SLOW_START_S / 3
    assert all(
        v == 0.0 for t, v in twists if t < t0 + SLOW_START_S
    )  # (a tick may commit it before the answer)
    spin_for(executor, 1.0)
    assert any(v > 0.0 for t, v in twists if t > t1), "the servo never moved after starting"


def test_stop_during_a_start_drops_it(cell):
    servo, test, executor, twists = cell
    spin_for(executor, 1.0)
    client, pending = start_pending(test, executor)
    assert servo.session.start_job is not None
    assert call(test, executor, "stop").success
    executor.spin_until_future_complete(pending, timeout_sec=30)
    assert not pending.result().success and "stop" in pending.result().message
    spin_for(executor, 1.0)
    assert not servo.session.servo.started
    assert all(v == 0.0 for _, v in twists)
    # a start right after a stop is a new start, not the cancelled one still finishing
    pending = client.call_async(Trigger.Request())
    spin_for(executor, 0.3)
    assert call(test, executor, "stop").success
    response = call(test, executor, "start")
    executor.spin_until_future_complete(pending, timeout_sec=30)
    assert not pending.result().success
    assert response.success, response.message
    assert servo.session.servo.started


def test_a_worker_that_dies_fails_that_start_only(cell):
    servo, test, executor, twists = cell
    spin_for(executor, 1.0)
    _, pending = start_pending(test, executor)
    os.kill(servo._start_worker.pid(), signal.SIGKILL)
    executor.spin_until_future_complete(pending, timeout_sec=30)
    assert not pending.result().success and "start failed" in pending.result().message
    assert not servo.session.servo.started
    assert all(v == 0.0 for _, v in twists)
    response = call(test, executor, "start")  # a new worker process
    assert response.success, response.message
    spin_for(executor, 1.0)
    assert any(v > 0.0 for _, v in twists), "the servo never moved after the second start"


@pytest.mark.parametrize("durability", ["volatile", "transient_local"])
def test_a_goal_from_a_volatile_or_a_latched_publisher_is_taken_once(durability):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    servo = servo_node({})
    try:
        test = rclpy.create_node("goal_test")
        executor = SingleThreadedExecutor()
        executor.add_node(servo)
        executor.add_node(test)
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=getattr(DurabilityPolicy, durability.upper()))
        pub = test.create_publisher(PointCloud2, "goal_points", qos)
        taken = []
        set_goal = servo.session.servo.set_goal
        servo.session.servo.set_goal = lambda points: (taken.append(len(points)),
                                                       set_goal(points))
        msg = encode_xyz(sheet(np.random.default_rng(1), bump=0.01), "base_link")
        end = time.monotonic() + 10
        while not taken and time.monotonic() < end:
            pub.publish(msg)
            executor.spin_once(timeout_sec=0.1)
        for _ in range(20):  # the latched copy arrives on both subscriptions
            executor.spin_once(timeout_sec=0.02)
        assert len(taken) == 1 and servo.session.servo.goal_points is not None
    finally:
        executor.shutdown()
        servo.destroy_node()
        rclpy.try_shutdown()


def test_a_worker_whose_node_exits_before_it_is_up_ends_too():
    """A node that fails right after start-up must not leave its worker behind."""
    import subprocess
    import sys

    code = (
        "import os\n"
        "from modal_servo.ros.start_worker import StartWorker\n"
        "worker = StartWorker()\n"
        "print(*worker._pool._processes, flush=True)\n"
        "os._exit(0)\n"  # gone before the worker has imported anything
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60)
    (pid,) = map(int, out.stdout.split())

    def running() -> bool:  # a zombie waiting for its new parent to reap it has ended
        try:
            with open(f"/proc/{pid}/stat") as fh:
                return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
        except OSError:
            return False

    end = time.monotonic() + 60
    while time.monotonic() < end and running():
        time.sleep(0.2)
    alive = running()
    if alive:
        os.kill(pid, signal.SIGKILL)
    assert not alive, "the worker outlived its node"


def test_a_renamed_parameter_given_to_the_node_under_its_old_name_still_counts():
    """-p controller.regions:=3 and controller.law:=calibrated: read as their new names."""
    import json
    import subprocess
    import sys

    from dds import dds_env

    code = (
        "import json, rclpy\n"
        "from modal_servo.ros.servo_node import ServoNode\n"
        "rclpy.init(args=['--ros-args', '-p', 'controller.regions:=3',\n"
        "                 '-p', 'controller.law:=calibrated'])\n"
        "node = ServoNode()\n"
        "values = {k: node.values[k] for k in ('controller.region_count', 'controller.law')}\n"
        "values['config'] = node.session.config.positions.region_count\n"
        "print(json.dumps(values), flush=True)\n"
        "node.destroy_node()\n"
        "rclpy.try_shutdown()\n"
    )  # its own process: a ServoNode never spun, collected after shutdown, may crash the suite
    out = subprocess.run([sys.executable, "-c", code], env=dds_env(), capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    values = json.loads(out.stdout.strip().splitlines()[-1])
    assert values == {"controller.region_count": 3, "controller.law": "noise_floor", "config": 3}
    assert "'controller.regions' is now 'controller.region_count'" in out.stderr
