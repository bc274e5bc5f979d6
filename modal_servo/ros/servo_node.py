"""
servo_node: PointCloud2 + PoseStamped in, Twist / TwistStamped out at controller.rate_hz.

Message plumbing: `ServoSession` (core/runtime/session.py) takes every decision; this node
converts the messages, runs the starts in a worker process, and publishes twist, status,
diagnostics and graph.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos import qos_profile_sensor_data as SENSOR
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Bool, String
from std_srvs.srv import Trigger

from ..core.params import NODE_NAME
from ..core.runtime.config import ServoConfig
from ..core.runtime.session import ServoSession
from ..core.runtime.status import HoldReason
from ..msgs.messages import (
    arm_topic,
    diagnostic_array,
    moveit_servo_halt,
    stamp_ns,
    twist_message,
)
from ..msgs.pointcloud import decode_xyz, encode_xyz
from ..msgs.typed import TYPED, ServoStatus, servo_status_message
from .params import declare_all, watch_parameters
from .run import run_node, wrap_future
from .start_worker import StartWorker
from .tf_lookup import tf_lookup

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
GOAL_VOLATILE = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)
# the camera's QoS (best effort), keeping the newest cloud only: never servo on an old one
NEWEST_CLOUD = QoSProfile(depth=1, reliability=SENSOR.reliability, durability=SENSOR.durability,
                          history=SENSOR.history)


class ServoNode(Node):
    def __init__(self, transform_lookup=None, on_twist=None, on_warning=None, **node_options):
        """
        Declare the parameters, topics and services around a ServoSession.

        transform_lookup replaces tf2 for frames.source = tf; on_twist(twists (k, 6)) sees every
        command published, on_warning(text) every warning, logged or throttled (tests).
        """
        super().__init__(NODE_NAME, **node_options)
        self._on_twist, self._on_warning = on_twist, on_warning
        self.values = v = declare_all(self)  # raises ConfigError naming the parameter
        lookup = None
        if v["frames.source"] == "tf":
            lookup = transform_lookup or tf_lookup(self, v["frames.tf_timeout"])
        if v["frames.source"] == "parameter" and v["frames.camera_to_base"] == [
                0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]:
            self.get_logger().warning(
                "frames.camera_to_base is the identity: clouds are taken as already in "
                f"{v['frames.base_frame']}; set the hand-eye calibration or frames.source: tf")
        self._start_worker = StartWorker(preload=v["graph.fit"])
        t0 = time.perf_counter()
        self.session = ServoSession(ServoConfig.from_values(v), lookup, self._start_worker.submit)
        g, ms = self.session.servo.graph, 1e3 * (time.perf_counter() - t0)
        self.get_logger().info(f"graph: {g.num_nodes} nodes, {g.num_modes} modes in {ms:.0f} ms")
        self._last_tick, self._last_log = -1e9, {}  # node-clock s of the last tick; log times
        self._graph_every = max(1, int(v["controller.rate_hz"] // 2))  # ticks (2 Hz)
        watch_parameters(self, v, lambda: self.session.servo.started,
                         lambda values: self.session.apply_config(ServoConfig.from_values(values)))
        self.create_subscription(PointCloud2, "points", self._on_points, NEWEST_CLOUD)
        if not self.session.ee_from_tf:  # else the end effector comes from TF
            for arm, name in enumerate(self.session.arms):
                self.create_subscription(PoseStamped, arm_topic(name, "ee_pose"),
                                         lambda m, arm=arm: self._on_pose(m, arm), SENSOR)
        # a latched goal (transient local) and a plain one (volatile) both arrive; the second
        # copy of a latched one is dropped by its stamp and size
        self._last_goal = None
        for qos in (LATCHED, GOAL_VOLATILE):
            self.create_subscription(PointCloud2, "goal_points", self._on_goal, qos)
        if v["safety.require_enable"]:  # a deadman: no motion unless it is held
            self.create_subscription(Bool, "enable", lambda m: self.session.on_enable(
                m.data, time.monotonic()), 10)
        if v["moveit.status_topic"]:  # hold while MoveIt Servo halts the robot
            self.create_subscription(moveit_status_type(), v["moveit.status_topic"],
                                     self._on_moveit_status, 10)
        twist_type = TwistStamped if v["twist_stamped"] else Twist
        self.twist_pubs = [self.create_publisher(twist_type, arm_topic(name, "twist_cmd"), 10)
                           for name in self.session.arms]
        self.status_pub = self.create_publisher(String, "~/status", 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.graph_pub = self.create_publisher(PointCloud2, "~/graph_points", 1)
        group = ReentrantCallbackGroup()  # ~/start and ~/reset await the worker; ticks go on
        for name in ("capture_goal", "start", "stop", "reset"):
            self.create_service(Trigger, f"~/{name}", getattr(self, f"_srv_{name}"),
                                callback_group=group)
        self.typed_status_pub = self.action = None
        if TYPED:  # modal_servo_interfaces is built: the typed status and ServoToShape too
            from .servo_action import ServoToShapeServer

            self.typed_status_pub = self.create_publisher(ServoStatus, "~/servo_status", 10)
            self.action = ServoToShapeServer(self)
        self.timer = self.create_timer(1.0 / v["controller.rate_hz"], self._on_timer)

    def _on_moveit_status(self, msg):
        halted = moveit_servo_halt(msg.code, msg.message)
        if halted != self.session.driver_halt.detail:  # log the changes only
            self.get_logger().warning(f"holding: {halted}" if halted else "MoveIt Servo moves")
        self.session.on_driver_status(halted)

    def _times(self) -> tuple[int, float]:  # node clock (ns; sim time under use_sim_time), s
        return self.get_clock().now().nanoseconds, time.monotonic()

    def _clock_s(self) -> float:
        """Return the node clock in s: the loop's own time (sim time under use_sim_time)."""
        return self.get_clock().now().nanoseconds * 1e-9

    def _warn_throttled(self, key: str, text: str, period: float = 2.0):
        if self._on_warning is not None:
            self._on_warning(text)
        if time.monotonic() - self._last_log.get(key, -1e9) >= period:
            self._last_log[key] = time.monotonic()
            self.get_logger().warning(text)

    def _on_points(self, msg: PointCloud2):
        points, problem = decode_xyz(msg, dtype=np.float32)  # converted after the servo's stride
        problem = problem or self.session.on_cloud(
            points, msg.header.frame_id, stamp_ns(msg.header), time.monotonic())
        if problem:
            self._warn_throttled("cloud", f"cloud rejected: {problem}")
        elif self.values["controller.tick_on_cloud"] and \
                self.session.cloud_tick_due(time.monotonic_ns()):
            self._control()

    def _on_pose(self, msg: PoseStamped, arm: int = 0):
        p, q = msg.pose.position, msg.pose.orientation
        problem = self.session.on_pose([p.x, p.y, p.z], [q.x, q.y, q.z, q.w], msg.header.frame_id,
                                       stamp_ns(msg.header), time.monotonic(), arm)
        if problem:
            name = self.session.arms[arm]
            self._warn_throttled(f"pose{arm}", f"pose{' of ' + name if name else ''} rejected: "
                                 f"{problem}")

    def _on_goal(self, msg: PointCloud2):
        stamp = stamp_ns(msg.header)
        key = (stamp, msg.header.frame_id, msg.width * msg.height, bytes(msg.data[:64]))
        if key == self._last_goal:  # the same goal through the other subscription
            return
        self._last_goal = key
        problem = self.set_goal(msg)
        if problem:
            return self.get_logger().error(f"goal rejected: {problem}")
        self.get_logger().info(f"goal received: {msg.width * msg.height} points")

    def set_goal(self, msg: PointCloud2) -> str:
        """Make a goal cloud (its own frame) the goal; return why it cannot be ('' if it can)."""
        points, problem = decode_xyz(msg)
        return problem or self.session.on_goal(points, msg.header.frame_id, stamp_ns(msg.header))

    def _srv_capture_goal(self, request, response):
        response.success, response.message = self.session.capture_goal(*self._times())
        return response

    def _apply_start(self, job=None) -> str | None:
        """Settle the session's start job (None: still running or none) and log how it went."""
        job = job or self.session.start_job
        outcome = self.session.apply_start(job)
        if job is not None and outcome:
            self._warn_throttled("start", f"start failed: {outcome}")
        elif job is not None and outcome == "":
            self.get_logger().info("servo started" + (" (autostart)" if job.autostart else ""))
        return outcome

    async def _start(self) -> str:
        """Start and wait without blocking the executor (the ticks send zero twists meanwhile)."""
        problem = self.session.plan_start(*self._times())
        if problem:
            return str(problem)
        job = self.session.start_job
        await wrap_future(job.future, self.executor)
        return self._apply_start(job)

    async def _srv_start(self, request, response):
        problem = "" if self.session.servo.started else await self._start()
        response.success, response.message = not problem, problem or "servoing"
        if problem:
            self.get_logger().warning(f"start refused: {problem}")
        return response

    def stop_servo(self):
        """Hold still: the session stops (a start in progress is dropped), a zero twist goes."""
        self.session.stop()
        self._publish_twist(self._zero())

    def _srv_stop(self, request, response):
        self.stop_servo()
        response.success, response.message = True, "stopped"
        return response

    async def _srv_reset(self, request, response):
        was_running = self.session.servo.started
        self._srv_stop(request, response)
        problem = (await self._start()) if was_running else ""
        response.success = not problem
        response.message = problem or ("re-initialised at the current shape" if was_running
                                       else "reset (not running)")
        return response

    def _on_timer(self):
        """Tick; with controller.tick_on_cloud, only a zero twist once the clouds have stopped."""
        if not self.values["controller.tick_on_cloud"]:
            return self._control()
        if self._clock_s() - self._last_tick >= 1.5 / self.values["controller.rate_hz"]:
            self._publish_twist(self._zero())
            self._publish_status(self.session.idle_tick(*self._times()))

    def _control(self):
        """One control tick: step the session, publish twist, status and (2 Hz) the graph."""
        self._last_tick = self._clock_s()
        self._apply_start()
        twist, out, inputs = self.session.tick(*self._times(), autostart=self.values["autostart"])
        holding = self.session.holding
        if holding and holding.reason is not HoldReason.CONVERGED:
            self._warn_throttled(f"hold:{holding.reason.name}", f"holding still: {holding}")
        self._publish_twist(twist)
        self._publish_status(self.session.status(out, inputs, twist))
        if self.session.tick_count % self._graph_every == 0 and \
                (points := self.session.graph_points()) is not None:  # 2 Hz, only when sent
            frame, stamp = self.values["frames.base_frame"], self.get_clock().now().to_msg()
            self.graph_pub.publish(encode_xyz(points, frame, stamp))

    def _zero(self) -> np.ndarray:
        """(k, 6) zero twists, one per arm."""
        return np.zeros((len(self.twist_pubs), 6))

    def _publish_twist(self, twists):
        """Publish each arm's twist of `twists` (k, 6), base frame."""
        late = self.session.note_twist(self._clock_s())
        if late:
            self._warn_throttled("late", late)
        stamped, frame = self.values["twist_stamped"], self.values["frames.base_frame"]
        stamp = self.get_clock().now().to_msg() if stamped else None
        for pub, v in zip(self.twist_pubs, np.reshape(twists, (-1, 6))):
            pub.publish(twist_message(v, stamped, frame, stamp))
        if self._on_twist is not None:
            self._on_twist(np.array(twists, float))

    def _publish_status(self, status):
        self.status_pub.publish(String(data=status.to_json()))
        if self.typed_status_pub is not None:
            self.typed_status_pub.publish(servo_status_message(
                status, self.session.arms, self.values["frames.base_frame"],
                self.get_clock().now().to_msg()))
            self.action.on_status(status)
        if status.tick % max(1, int(self.values["controller.rate_hz"])) == 0:
            self.diag_pub.publish(diagnostic_array(status, self.get_clock().now().to_msg()))

    def destroy_node(self):
        self._start_worker.shutdown()
        super().destroy_node()


def moveit_status_type():
    """moveit_msgs/msg/ServoStatus, or a ConfigError naming moveit.status_topic without it."""
    from ..core.params import ConfigError

    try:
        from moveit_msgs.msg import ServoStatus
    except ImportError as exc:
        raise ConfigError(
            "moveit.status_topic needs moveit_msgs (apt install ros-jazzy-moveit-msgs, then "
            f"source it); it is not importable here: {exc}. Empty: off"
        ) from exc
    return ServoStatus


def main(args=None):
    # send from the publishing thread (docs/DECISIONS.md, "Publication mode"), unless set
    os.environ.setdefault("RMW_FASTRTPS_PUBLICATION_MODE", "SYNCHRONOUS")
    return run_node(ServoNode, "servo_node", args, on_exit=lambda n: n._publish_twist(n._zero()))


if __name__ == "__main__":
    sys.exit(main())
