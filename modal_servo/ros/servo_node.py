"""
servo_node: PointCloud2 + PoseStamped in, Twist / TwistStamped out at controller.rate_hz.

A thin shell around modal_servo.core.servo.ShapeServo: it decodes and transforms messages, keeps
the freshest data with their arrival times, holds still (zero twist) whenever anything is missing,
stale or invalid, and says why in ~/status, /diagnostics and throttled log lines.
"""

from __future__ import annotations

import json
import os
import sys
import time
from concurrent.futures import Future as WorkerFuture
from dataclasses import dataclass

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.task import Future
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String
from std_srvs.srv import Trigger

from ..core.config import NODE_NAME, PARAMETER_TABLE, ConfigError, ServoConfig
from ..core.features import FeatureError
from ..core.frames import pose_from_xyzquat, pose_matrix, transform_points
from ..msgs.pointcloud import decode_xyz, encode_xyz
from ..core.servo import ShapeServo, cloud_tick_due
from ..msgs.messages import stamp_ns, twist_message
from .params import declare_all, from_ros, make_change_validator
from .start_worker import StartWorker


@dataclass
class Stamped:
    """Freshest input: value, arrival (monotonic s) and header stamp (ns, 0 if none)."""

    value: np.ndarray
    received: float
    stamp_ns: int
    to_base: np.ndarray | None = None  # cloud: (4, 4) camera -> base at its stamp
    problem: str = ""  # why it cannot be used (frames.source = tf: no transform at its stamp)

    def age(self, clock_ns: int, now: float) -> float:
        """
        Seconds since the header stamp on the node clock (sim time under use_sim_time).

        or since arrival (monotonic `now`) for an unstamped input.
        """
        return (clock_ns - self.stamp_ns) * 1e-9 if self.stamp_ns else now - self.received


@dataclass
class StartJob:
    """A start running in the worker process (ShapeServo.prepare_start)."""

    future: WorkerFuture  # -> StartPlan
    inputs: list  # header stamps (ns) [cloud, pose] it started from
    generation: int  # ~/stop and ~/reset since the node began; a stale job is dropped
    autostart: bool = False  # launched by a tick (autostart), not by ~/start or ~/reset
    outcome: str | None = None  # None while running, '' once committed, else why it failed


NO_GOAL = "no goal (call ~/capture_goal, publish goal_points or set goal_cloud_path)"
LATCHED = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)


def load_goal_file(path: str) -> np.ndarray:
    """(l, 3) goal points from .npy, or PLY/PCD through Open3D."""
    if path.endswith(".npy"):
        pts = np.load(path)
    else:
        import open3d as o3d

        pts = np.asarray(o3d.io.read_point_cloud(path).points)
    pts = np.asarray(pts, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise ValueError(
            f"goal_cloud_path {path}: expected a non-empty (l, 3) cloud, got shape {pts.shape}"
        )
    return pts


class ServoNode(Node):
    def __init__(self, transform_lookup=None, **node_options):
        """
        Declare the parameters, topics and services.

        transform_lookup: (target, source, stamp_ns) -> (4, 4), raising LookupError; used with
        frames.source = tf instead of tf2 (tests inject one). node_options go to rclpy's Node (e.g.
        parameter_overrides).
        """
        super().__init__(NODE_NAME, **node_options)
        self.values = declare_all(self)  # raises ConfigError naming the parameter
        self.config = ServoConfig.from_values(self.values)
        t0 = time.perf_counter()
        self.servo = ShapeServo(self.config)
        g = self.servo.graph
        self.get_logger().info(
            f"modal graph: {g.num_nodes} nodes, {g.num_modes} modes, "
            f"{'cache' if g.from_cache else 'solved'} in {1e3 * (time.perf_counter() - t0):.0f} ms"
        )
        self.camera_to_base = pose_from_xyzquat(self.values["frames.camera_to_base"])
        self.lookup = None  # frames.source = tf: (target, source, stamp_ns) -> (4, 4)
        if self.values["frames.source"] == "tf":
            self.lookup = transform_lookup or self._tf_lookup()
        self.ee_from_tf = self.lookup is not None and bool(self.values["frames.ee_frame"])
        self._cloud_frame = ""  # frame_id of the clouds (a goal in it is a camera-frame goal)
        self.cloud: Stamped | None = None  # (l, 3) points, camera frame
        self.pose: Stamped | None = None  # (1, 4, 4) end-effector pose, base frame
        self.start_inputs = None  # (cloud, pose) header stamps (ns) the servo started from
        self._last_tick = -1e9  # monotonic s of the last control tick
        self._last_cloud_tick = (
            None  # header stamp (ns) of the last cloud that ticked (tick_on_cloud)
        )
        self.holding = "waiting for goal, cloud and pose"
        self._last_log = {}
        self._last_twist_time = None  # monotonic s of the last twist published
        self.late_twists = 0  # twists published more than two periods after the previous one
        self.max_twist_gap = 0.0  # s
        self._start_worker = StartWorker(preload=self.values["graph.fit"])
        self._start_job: StartJob | None = None
        self._generation = 0
        self.add_on_set_parameters_callback(
            make_change_validator(self, lambda: self.values, lambda: self.servo.started)
        )
        self.add_post_set_parameters_callback(self._on_params_set)

        self.create_subscription(PointCloud2, "points", self._on_points, qos_profile_sensor_data)
        if not self.ee_from_tf:
            self.create_subscription(
                PoseStamped, "ee_pose", self._on_pose, qos_profile_sensor_data
            )
        self.create_subscription(PointCloud2, "goal_points", self._on_goal, LATCHED)
        twist_type = TwistStamped if self.values["twist_stamped"] else Twist
        self.twist_pub = self.create_publisher(twist_type, "twist_cmd", 10)
        self.status_pub = self.create_publisher(String, "~/status", 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.graph_pub = self.create_publisher(PointCloud2, "~/graph_points", 1)
        # ~/start and ~/reset await the worker process; in the node's default (mutually exclusive)
        # group
        # they would keep the ticks and ~/stop from running until the graph is built
        services = ReentrantCallbackGroup()
        self.create_service(
            Trigger, "~/capture_goal", self._srv_capture_goal, callback_group=services
        )
        self.create_service(Trigger, "~/start", self._srv_start, callback_group=services)
        self.create_service(Trigger, "~/stop", self._srv_stop, callback_group=services)
        self.create_service(Trigger, "~/reset", self._srv_reset, callback_group=services)
        self.timer = self.create_timer(1.0 / self.values["controller.rate_hz"], self._on_timer)
        self._tick_count = 0
        if self.values["goal_cloud_path"]:
            self.servo.set_goal(load_goal_file(self.values["goal_cloud_path"]))
            self.get_logger().info(f"goal loaded from {self.values['goal_cloud_path']}")

    # ---- helpers --------------------------------------------------------------------------
    def _tf_lookup(self):
        from .tf_lookup import TfLookup

        try:
            return TfLookup(self)
        except ImportError as exc:
            raise ConfigError(
                f"frames.source = tf needs tf2_ros (ROS 2 Jazzy's, e.g. apt install "
                f"ros-jazzy-tf2-ros, then source it); it is not importable here: {exc}"
            ) from exc

    def _now(self) -> float:
        return time.monotonic()

    def _warn_throttled(self, key: str, text: str, period: float = 2.0):
        now = self._now()
        if now - self._last_log.get(key, -1e9) >= period:
            self._last_log[key] = now
            self.get_logger().warning(text)

    def _on_params_set(self, params):
        """Apply an accepted change (already validated whole by the set-parameters callback)."""
        for p in params:
            self.values[p.name] = from_ros(p.value, PARAMETER_TABLE[p.name].default)
        self.config = ServoConfig.from_values(self.values)
        self.servo.apply_runtime_config(self.config)
        self.get_logger().info(
            "parameters changed: " + ", ".join(f"{p.name}={p.value}" for p in params)
        )

    # ---- inputs ---------------------------------------------------------------------------
    def _on_points(self, msg: PointCloud2):
        expected = self.values["frames.camera_frame"]
        if expected and msg.header.frame_id != expected:
            self._warn_throttled(
                "frame",
                f"cloud rejected: frame_id '{msg.header.frame_id}' is not "
                f"frames.camera_frame '{expected}'",
            )
            return
        points, problem = decode_xyz(msg)
        if problem:
            self._warn_throttled("cloud", f"cloud rejected: {problem}")
            return
        stamp = stamp_ns(msg.header)
        self._cloud_frame = msg.header.frame_id
        self.cloud = Stamped(
            points, self._now(), stamp, *self._cloud_to_base(msg.header.frame_id, stamp)
        )
        if self.ee_from_tf:  # the end effector where it was when the cloud was taken
            try:
                T = self.lookup(
                    self.values["frames.base_frame"], self.values["frames.ee_frame"], stamp
                )
                self.pose = Stamped(T[None], self._now(), stamp)
            except LookupError as exc:
                self.pose = Stamped(
                    np.eye(4)[None], self._now(), stamp, problem=f"end-effector pose: {exc}"
                )
        key = stamp or time.monotonic_ns()  # unstamped clouds tick on their arrival time
        if self.values["controller.tick_on_cloud"] and cloud_tick_due(
            key, self._last_cloud_tick, self.values["controller.rate_hz"]
        ):
            self._last_cloud_tick = key
            self._control()

    def _cloud_to_base(self, frame_id: str, stamp: int) -> tuple:
        """(camera -> base (4, 4) or None, problem) for a cloud in `frame_id` taken at `stamp`."""
        if self.lookup is None:
            return self.camera_to_base, ""
        try:
            return self.lookup(self.values["frames.base_frame"], frame_id, stamp), ""
        except LookupError as exc:
            self._warn_throttled("tf", f"cloud unusable: {exc}")
            return None, f"camera -> base: {exc}"

    def _on_pose(self, msg: PoseStamped):
        base = self.values["frames.base_frame"]
        if msg.header.frame_id and msg.header.frame_id != base:
            self._warn_throttled(
                "pose_frame",
                f"pose rejected: frame_id '{msg.header.frame_id}' is not "
                f"frames.base_frame '{base}'",
            )
            return
        p, q = msg.pose.position, msg.pose.orientation
        try:
            T = pose_matrix([p.x, p.y, p.z], [q.x, q.y, q.z, q.w])
        except ValueError as exc:
            self._warn_throttled("pose", f"pose rejected: {exc}")
            return
        if not np.isfinite(T).all():
            self._warn_throttled("pose", "pose rejected: non-finite position")
            return
        self.pose = Stamped(T[None], self._now(), stamp_ns(msg.header))

    def _on_goal(self, msg: PointCloud2):
        points, problem = decode_xyz(msg)
        if problem:
            self._warn_throttled("goal", f"goal rejected: {problem}")
            return
        frame = msg.header.frame_id
        if frame in ("", self.values["frames.base_frame"]):
            goal = points
        elif self.lookup is not None:
            to_base, problem = self._cloud_to_base(frame, stamp_ns(msg.header))
            if problem:
                self.get_logger().error(f"goal rejected: frame_id '{frame}': {problem}")
                return
            goal = transform_points(to_base, points)
        elif frame == (self.values["frames.camera_frame"] or self._cloud_frame or frame):
            goal = transform_points(
                self.camera_to_base, points
            )  # the camera's (any, before a cloud)
        else:
            self.get_logger().error(
                f"goal rejected: frame_id '{frame}' is neither frames.base_frame "
                f"'{self.values['frames.base_frame']}' nor the camera frame "
                f"'{self.values['frames.camera_frame'] or self._cloud_frame}'"
            )
            return
        self.servo.set_goal(goal)
        self.get_logger().info(f"goal received: {len(goal)} points")

    # ---- services -------------------------------------------------------------------------
    def _fresh(self) -> str:
        """
        '' when both inputs are present and fresh, else why not.

        Ages are taken from the header stamps against the node clock, so a bag played with --clock
        under use_sim_time ages as live.
        """
        if self.cloud is None:
            return "no cloud received"
        if self.pose is None:
            return "no end-effector pose received"
        if self.cloud.problem or self.pose.problem:
            return self.cloud.problem or self.pose.problem
        return self._stale("cloud", self.cloud, "safety.cloud_timeout") or self._stale(
            "pose", self.pose, "safety.pose_timeout"
        )

    def _stale(self, name: str, item: Stamped, timeout: str) -> str:
        """'' when `item` is no older than the parameter `timeout` (s), else why not."""
        age, limit = (
            item.age(self.get_clock().now().nanoseconds, self._now()),
            self.values[timeout],
        )
        if age > limit:
            return f"{name} stale ({age:.2f} s > {timeout})"
        if age < -limit:
            return (
                f"{name} stamped {-age:.2f} s ahead of the node clock (clocks not synchronised, "
                f"or use_sim_time without /clock)"
            )
        return ""

    def _srv_capture_goal(self, request, response):
        if self.cloud is None or self._stale("cloud", self.cloud, "safety.cloud_timeout"):
            response.success, response.message = False, "no fresh cloud to capture"
            return response
        try:
            if self.cloud.problem:
                raise FeatureError(self.cloud.problem)
            self.servo.set_goal(transform_points(self.cloud.to_base, self.cloud.value))
        except FeatureError as exc:
            response.success, response.message = False, str(exc)
            return response
        response.success, response.message = True, f"goal captured: {len(self.cloud.value)} points"
        return response

    def _launch_start(self, autostart: bool = False) -> str:
        """Begin a start in the worker process with the freshest inputs; '' or why it cannot."""
        if self._start_job is not None and self._start_job.generation == self._generation:
            return ""  # one is running already (a cancelled one is left to finish and be dropped)
        problem = self._fresh()
        if problem:
            return problem
        if self.servo.goal_points is None:
            return NO_GOAL
        future = self._start_worker.submit(
            self.servo,
            self.cloud.value,
            self.pose.value,
            self.cloud.to_base[:3, 3],
            self.cloud.to_base,
        )
        self._start_job = StartJob(
            future, [self.cloud.stamp_ns, self.pose.stamp_ns], self._generation, autostart
        )
        return ""

    def _settle_start(self, job: StartJob | None):
        """
        On the executor thread.

        Once `job` has finished, set its outcome and commit it, unless ~/stop or ~/reset came
        meanwhile.
        """
        if job is None or job.outcome is not None or not job.future.done():
            return
        if job is self._start_job:
            self._start_job = None
        try:
            plan = job.future.result()
        except FeatureError as exc:
            job.outcome = str(exc)
        except Exception as exc:  # a bug must not take the node down: hold still and say so
            self.get_logger().error(f"start failed unexpectedly: {exc!r}")
            job.outcome = f"start failed: {exc!r}"
        else:
            job.outcome = "cancelled by ~/stop" if job.generation != self._generation else ""
        if job.outcome:
            if job.autostart:
                self._warn_throttled("autostart", f"autostart failed: {job.outcome}")
            return
        self.servo.commit_start(plan)
        self.start_inputs = job.inputs
        if job.autostart:
            self.get_logger().info("servo autostarted")
        if self.values["graph.fit"]:
            g = self.servo.graph
            self.get_logger().info(
                f"graph.fit: graph of size {list(g.shape.size)} m, squareness "
                f"{list(g.shape.squareness)} ({'cache' if g.from_cache else 'solved'})"
            )

    async def _start(self) -> str:
        """
        Start and wait for it without blocking the executor.

        Ticks keep sending zero twists while the graph is fitted and built (0.1-1 s). '' or why the
        start failed.
        """
        problem = self._launch_start()
        if problem:
            return problem
        job = self._start_job
        finished = Future(executor=self.executor)
        job.future.add_done_callback(lambda _: finished.set_result(None))
        await finished
        self._settle_start(job)
        return job.outcome

    async def _srv_start(self, request, response):
        if self.servo.started:
            response.success, response.message = True, "already running"
            return response
        problem = await self._start()
        response.success = not problem
        response.message = problem or "servoing"
        if problem:
            self.get_logger().warning(f"start refused: {problem}")
        else:
            self.get_logger().info("servo started")
        return response

    def _srv_stop(self, request, response):
        self._generation += 1  # a start still running is dropped when it finishes
        self.servo.stop()
        self._publish_twist(np.zeros(6))
        response.success, response.message = True, "stopped"
        return response

    async def _srv_reset(self, request, response):
        was_running = self.servo.started
        self._generation += 1
        self.servo.stop()
        self._publish_twist(np.zeros(6))
        if was_running:
            problem = await self._start()
            response.success, response.message = (
                not problem,
                problem or "re-initialised at the current shape",
            )
        else:
            response.success, response.message = True, "reset (not running)"
        return response

    # ---- control tick ---------------------------------------------------------------------
    def _on_timer(self):
        """
        Tick at rate_hz.

        With controller.tick_on_cloud the clouds drive the ticks and the timer only sends a zero
        twist (without stepping the servo) when none came for 1.5 periods.
        """
        if not self.values["controller.tick_on_cloud"]:
            self._control()
            return
        late = 1.5 / self.values["controller.rate_hz"]
        if self._now() - self._last_tick < late:
            return
        self._hold(self._fresh() or f"no cloud for {late:.2f} s (controller.tick_on_cloud)")
        self._publish_twist(np.zeros(6))
        self._publish_status(None)

    def _control(self):
        """One control tick: step the servo on the freshest inputs, publish twist and status."""
        self._tick_count += 1
        self._last_tick = self._now()
        state = inputs = None
        twist = np.zeros(6)
        problem = self._fresh()
        if not self.servo.started:
            self._settle_start(self._start_job)
            if self._start_job is None and self.values["autostart"]:
                self._launch_start(autostart=True)  # unless inputs or goal are missing
            if not self.servo.started:
                if self._start_job is not None:
                    problem = "starting (graph fit and build)"
                elif self.servo.goal_points is None:
                    problem = NO_GOAL
                self._hold(problem or "not started (call ~/start)")
                self._publish_twist(twist)
                self._publish_status(None)
                return
        if problem:
            self._hold(problem)
        else:
            out = self.servo.step(
                self.cloud.value, self.pose.value, points_to_base=self.cloud.to_base
            )
            inputs = [self.cloud.stamp_ns, self.pose.stamp_ns]
            state = out.state
            if out.holding:
                self._hold(out.holding)
            else:
                self.holding = ""
                twist = out.twists[0]
        self._publish_twist(twist)
        self._publish_status(state, inputs, twist)
        if self._tick_count % max(1, int(self.values["controller.rate_hz"] // 2)) == 0:
            self._publish_graph()

    def _hold(self, why: str):
        """Record (and log, throttled per kind of reason) why this tick's twist is zero."""
        if why != "converged":
            self._warn_throttled(
                "hold:" + why.split(":")[0].split(" (")[0], f"holding still: {why}"
            )
        self.holding = why

    def _publish_twist(self, v):
        now = self._now()
        if self._last_twist_time is not None:  # the node's own account of late commands
            gap = now - self._last_twist_time
            self.max_twist_gap = max(self.max_twist_gap, gap)
            if gap > 2.0 / self.values["controller.rate_hz"]:
                self.late_twists += 1
                self._warn_throttled(
                    "late",
                    f"twist_cmd late: {1e3 * gap:.0f} ms since the previous one "
                    f"({self.late_twists} so far; the node was starved of CPU or busy)",
                )
        self._last_twist_time = now
        stamped = self.values["twist_stamped"]
        self.twist_pub.publish(
            twist_message(
                v,
                stamped,
                self.values["frames.base_frame"],
                self.get_clock().now().to_msg() if stamped else None,
            )
        )

    def _publish_status(self, state, inputs=None, twist=None):
        """
        Publish ~/status (JSON) and, once a second, /diagnostics.

        inputs: header stamps (ns) [cloud, pose] this tick stepped on (for `modal-servo replay`);
        twist: the (6,) command it published.
        """
        mode = "running" if self.servo.started else "idle"
        if self.servo.converged:
            mode = "converged"
        status = {
            "mode": mode,
            "holding": self.holding,
            "goal": self.servo.goal_points is not None,
            "tick": self._tick_count,
            "late_twists": self.late_twists,
            "max_twist_gap_ms": round(1e3 * self.max_twist_gap, 1),
        }
        if inputs is not None:
            status.update(
                inputs=inputs, start_inputs=self.start_inputs, twist=[float(a) for a in twist]
            )
        if state is not None:
            status.update(
                {
                    "e_s_norm": float(np.linalg.norm(state.e_s)),
                    "z_norm": float(np.linalg.norm(state.z)),
                    "theta_min": float(state.theta.min()),
                    "theta_max": float(state.theta.max()),
                    "saturation": float(state.saturation),
                    "law_phase": state.phase,
                    "noise_ratio": (
                        float(state.noise_ratio) if np.isfinite(state.noise_ratio) else None
                    ),
                    "s": state.s.tolist(),
                    "s_star": state.s_star.tolist(),
                    "v": state.v.tolist(),
                }
            )
        self.status_pub.publish(String(data=json.dumps(status)))
        if self._tick_count % max(1, int(self.values["controller.rate_hz"])) == 0:
            d = DiagnosticStatus(name="modal_servo: servo_node", hardware_id="shape_servo")
            d.level = (
                DiagnosticStatus.OK
                if not self.holding or mode == "converged"
                else DiagnosticStatus.WARN
            )
            d.message = self.holding or mode
            d.values = [
                KeyValue(key=k, value=str(v)) for k, v in status.items() if not isinstance(v, list)
            ]
            arr = DiagnosticArray(status=[d])
            arr.header.stamp = self.get_clock().now().to_msg()
            self.diag_pub.publish(arr)

    def destroy_node(self):
        self._start_worker.shutdown()
        super().destroy_node()

    def _publish_graph(self):
        """Publish the graph's boundary displaced by Phi s (modal features), base frame, RViz."""
        s = self.servo
        if not s.started or s.controller.state is None:
            return
        g = s.graph
        b = g.mesh.boundary
        nodes = g.mesh.nodes[b] + np.einsum(
            "njm,m->nj", g.modes[b], s.controller.state.s[: g.num_modes]
        )
        self.graph_pub.publish(
            encode_xyz(
                transform_points(s.graph_to_base, nodes),
                self.values["frames.base_frame"],
                self.get_clock().now().to_msg(),
            )
        )


def main(args=None):
    # twists, status and diagnostics are small: Fast DDS sends them from the publishing thread
    # rather than handing them to its asynchronous writer thread (faster cloud -> twist, measured
    # in docs/DECISIONS.md, "Publication mode"); the user's own choice is kept
    os.environ.setdefault("RMW_FASTRTPS_PUBLICATION_MODE", "SYNCHRONOUS")
    rclpy.init(args=args)
    try:
        node = ServoNode()
    except (ConfigError, ValueError) as exc:
        print(f"servo_node: configuration error: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        try:
            node._publish_twist(np.zeros(6))
        except Exception:  # context may already be shut down
            pass
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
