"""
sim_cell: the simulated robot-camera cell behind real ROS interfaces.

Subscribes twist_cmd (Twist or TwistStamped, base frame, velocity of the end effector); publishes
points (camera frame) at camera_rate_hz, ee_pose (base frame) at pose_rate_hz (with
`manipulators`, <name>/twist_cmd and <name>/ee_pose for gripper after gripper), the goal on
goal_points (latched) after ~/make_goal, and simulation ground truth on ~/metrics (JSON). A
staged scenario's ~/next_stage changes the hold and publishes the next stage's goal.
"""

from __future__ import annotations

import json
import sys
import threading
import time

import numpy as np
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String
from std_srvs.srv import Trigger

from ..core.model.frames import quaternion_xyzw
from ..msgs.messages import arm_topic, twist_vector
from ..msgs.pointcloud import encode_xyz, encode_xyzrgb
from ..sim.cells.loop import GroundTruth, make_goal
from ..sim.cells.scenario import load_scenario
from .run import run_node

LATCHED = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
SIM_PARAMETERS = {  # name: (default, description)
    "scenario": (
        "sheet_pull_right",
        "scenario name (config/scenarios) or path to a scenario YAML",
    ),
    "camera_rate_hz": (15.0, "rate of points and of the simulation step (Hz)"),
    "pose_rate_hz": (50.0, "rate of ee_pose (Hz; with clock, one pose with each frame)"),
    "twist_stamped": (False, "subscribe TwistStamped instead of Twist"),
    "frames.base_frame": ("base_link", "frame of ee_pose and of twist_cmd (as servo_node's)"),
    "frames.camera_frame": ("camera_optical_frame", "frame_id of points (as servo_node's)"),
    "gripper": (0, "which gripper the single-arm topics drive"),
    "manipulators": ([""], "names of the arms, one gripper each in order: <name>/twist_cmd and "
                     "<name>/ee_pose (as servo_node's); ['']: one arm on twist_cmd and ee_pose, "
                     "gripper `gripper`"),
    "raw_scene": (False, "publish the raw scene (table, clutter, grippers, colour) on raw_points "
                  "instead of the segmented object on points"),
    "make_goal_after": (
        0.0,
        "s after start-up to make and publish the goal by itself; 0: on ~/make_goal only",
    ),
    "lockstep": (False, "step the simulation only once servo_node has answered the last frame, "
                 "on that answer's command (its ~/status): a loaded machine runs the same loop, "
                 "only slower"),
    "lockstep_timeout": (0.5, "s to wait for the answer before stepping on the newest twist_cmd"),
    "servo_status": ("/modal_servo/status", "servo_node's ~/status topic (lockstep)"),
    "clock": (False, "publish the simulation's own time on /clock, 1 / camera_rate_hz more each "
              "frame, and stamp points, poses and the goal with it: run the other nodes with "
              "use_sim_time:=true, and a machine slower than real time slows the loop instead "
              "of changing it"),
}


class SimCellNode(Node):
    def __init__(self):
        super().__init__("sim_cell")
        self.params = self._declared_parameters()
        self.scenario = load_scenario(self.params["scenario"])
        self.stages = self.scenario.stage_plan()  # [(stage's scenario, hold change or None)]
        self.stage = 0  # the stage the cell is in
        self.cell = self.scenario.make_cell()
        self.goal = self.truth = None
        self.arms = list(self.params["manipulators"])
        self.driven = self._driven_grippers()  # the gripper each arm drives
        twist_type = TwistStamped if self.params["twist_stamped"] else Twist
        # commands never queue up: only the newest counts
        for arm, name in enumerate(self.arms):
            self.create_subscription(twist_type, arm_topic(name, "twist_cmd"),
                                     lambda m, arm=arm: self._on_twist(m, arm), 1)
        self.points_pub = self.create_publisher(PointCloud2, "points", qos_profile_sensor_data)
        self.raw_pub = self.create_publisher(PointCloud2, "raw_points", qos_profile_sensor_data)
        self.pose_pubs = [
            self.create_publisher(PoseStamped, arm_topic(name, "ee_pose"), qos_profile_sensor_data)
            for name in self.arms
        ]
        self.goal_pub = self.create_publisher(PointCloud2, "goal_points", LATCHED)
        self.metrics_pub = self.create_publisher(String, "~/metrics", 10)
        self.dt = 1.0 / self.params["camera_rate_hz"]
        # clock: the simulation's time (ns), from the wall time at start-up on
        self.sim_ns = self.get_clock().now().nanoseconds
        self.clock_pub = (
            self.create_publisher(Clock, "/clock", 10) if self.params["clock"] else None
        )
        self._publish_camera_tf()
        self.create_service(Trigger, "~/make_goal", self._srv_make_goal)
        self.create_service(Trigger, "~/reset", self._srv_reset)
        self.create_service(Trigger, "~/next_stage", self._srv_next_stage)
        # The simulation runs in its own thread, not in an executor callback (spun by one
        # thread): a long callback with messages waiting for its group made rclpy's
        # MultiThreadedExecutor spin hot and the step several times slower. Callbacks stay short
        # (a goal excepted); the lock keeps goals and resets out of a step.
        self.cell_lock = threading.Lock()
        self.answered = threading.Event()  # lockstep: the awaited frame has its answer
        self.awaited = None  # lockstep: (stamp ns, servo tick count) of the frame awaiting it
        self.answer = np.zeros((len(self.arms), 6))  # lockstep: the commands that answered it
        self.latest_twist = np.zeros((len(self.arms), 6))  # the newest twist_cmd of each arm
        self.servo_tick = 0  # lockstep: the newest servo status's tick count
        if self.params["lockstep"]:
            self.create_subscription(String, self.params["servo_status"], self._on_servo_status,
                                     10)
        self.running = True
        self.sim_thread = threading.Thread(target=self._simulate, name="simulation", daemon=True)
        # poses keep flowing while the simulation thread steps (not while a goal is made); on the
        # simulation's clock, time stands still between frames: one pose with each frame
        if not self.clock_pub:
            self.create_timer(1.0 / self.params["pose_rate_hz"], self._publish_pose)
        self._goal_timer = None
        if self.params["make_goal_after"] > 0:
            self._goal_timer = self.create_timer(
                self.params["make_goal_after"], self._make_goal_once
            )
        self.get_logger().info(f"simulating {self.scenario.name}: {self.scenario.description}"
                               f"{' (lockstep)' if self.params['lockstep'] else ''}")
        self.sim_thread.start()

    def _declared_parameters(self) -> dict:
        """Declare SIM_PARAMETERS; ValueError naming a rate or delay out of range."""
        params = {
            name: self.declare_parameter(
                name, default, ParameterDescriptor(description=text)
            ).value
            for name, (default, text) in SIM_PARAMETERS.items()
        }
        for name in ("camera_rate_hz", "pose_rate_hz", "lockstep_timeout"):
            if not params[name] > 0:
                raise ValueError(f"parameter '{name}' must be > 0, got {params[name]}")
        if not params["make_goal_after"] >= 0:
            raise ValueError(
                f"parameter 'make_goal_after' must be >= 0, got {params['make_goal_after']}"
            )
        return params

    def _driven_grippers(self) -> list:
        """Return the scenario gripper each arm of `manipulators` drives."""
        count = len(self.cell.grippers)
        if self.arms == [""]:
            return [int(self.params["gripper"])]
        if len(self.arms) <= count and all(self.arms):
            return list(range(len(self.arms)))
        raise ValueError(f"parameter 'manipulators' must name at most the scenario's {count} "
                         f"gripper(s), or be ['']; got {self.arms}")

    def destroy_node(self):
        self.running = False
        self.answered.set()
        self.sim_thread.join(timeout=5.0)
        return super().destroy_node()

    def _on_twist(self, msg, arm: int = 0):
        self.latest_twist[arm] = twist_vector(msg)

    def _on_servo_status(self, msg: String):
        """
        Lockstep: take the command of the status that answers the awaited frame.

        That is the first control tick after the frame (its tick count grew): it names the frame's
        stamp among its inputs when it stepped the servo, and none when it held still.
        """
        status = json.loads(msg.data)
        awaited, tick = self.awaited, int(status.get("tick", 0))
        self.servo_tick = max(self.servo_tick, tick)
        if awaited is not None and tick > awaited[1] and not self.answered.is_set():
            inputs = status.get("inputs")
            if not inputs or inputs[0] == awaited[0]:
                twist = np.asarray(status.get("twist", []), float)
                self.answer = (twist.reshape(-1, 6) if twist.size == self.answer.size
                               else np.zeros_like(self.answer))
                self.answered.set()

    def _make_goal(self) -> str:
        """Make the stage's goal (deform, record, return to its start) and publish it, latched."""
        t0 = time.perf_counter()
        stage = self.stages[self.stage][0]
        with self.cell_lock:
            self.goal = make_goal(self.cell, stage)
            self.truth = GroundTruth(self.cell, self.goal, stage.goal_frames)
        self.goal_pub.publish(
            encode_xyz(
                self.goal.cloud_base,
                self.params["frames.base_frame"],
                self._now().to_msg(),
            )
        )
        seconds = time.perf_counter() - t0
        return f"goal made and published: {len(self.goal.cloud_base)} points ({seconds:.1f} s)"

    def _make_goal_once(self):
        self._goal_timer.cancel()
        self.get_logger().info(f"make_goal_after: {self._make_goal()}")

    def _publish_camera_tf(self):
        """Latch base -> camera on /tf_static, so that RViz places `points` (tf2_msgs needed)."""
        try:
            from tf2_msgs.msg import TFMessage
        except ImportError:  # no tf2_msgs (a PyPI-only install): the frames are parameters
            self.get_logger().info("tf2_msgs not importable: no camera transform on /tf_static")
            return
        static = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.tf_static_pub = self.create_publisher(TFMessage, "/tf_static", static)
        self.tf_static_pub.publish(TFMessage(transforms=[camera_transform(
            self.params["frames.base_frame"], self.params["frames.camera_frame"],
            self.cell.camera_to_base, self._now().to_msg())]))

    def _srv_make_goal(self, request, response):
        response.success, response.message = True, self._make_goal()
        return response

    def _srv_next_stage(self, request, response):
        """Change the hold where the object is now (a staged task) and make the next goal."""
        if self.stage + 1 >= len(self.stages):
            response.success = False
            response.message = f"no later stage: scenario {self.scenario.name} has " + (
                f"{len(self.stages)} stages" if len(self.stages) > 1 else "one stage")
            return response
        with self.cell_lock:
            self.stage += 1
            self.cell.begin_stage(**self.stages[self.stage][1])
        response.success = True
        response.message = f"stage {self.stage + 1} of {len(self.stages)}: " + self._make_goal()
        return response

    def _srv_reset(self, request, response):
        with self.cell_lock:
            self.cell.reset()
        response.success = True
        response.message = f"cell at the start of stage {self.stage + 1}" if self.stage else (
            "cell at rest")
        return response

    def _simulate(self):
        """
        Run the simulation thread: a frame, then a step of dt, every dt (or slower, not faster).

        Free-running, the step uses the newest twist_cmd at once. In lockstep it waits for the
        servo's answer to the frame (at most lockstep_timeout, then the newest twist_cmd).
        """
        lockstep, due = self.params["lockstep"], time.monotonic()
        while self.running:
            with self.cell_lock:
                now = self._now()
                if lockstep or self.clock_pub:  # the pose of this frame first
                    self._publish_pose()
                if lockstep:  # then the frame awaits its answer
                    self.answered.clear()
                    self.awaited = (now.nanoseconds, self.servo_tick)
                self._publish_frame(now)
                if self.clock_pub:  # the frame is out before its time comes: no stale tick
                    self.clock_pub.publish(Clock(clock=now.to_msg()))
            if lockstep and self.answered.wait(self.params["lockstep_timeout"]):
                twist = self.answer
            else:
                twist = self.latest_twist.copy()
            with self.cell_lock:
                twists = np.zeros((len(self.cell.grippers), 6))
                twists[self.driven] = twist
                self.cell.command(twists)
                self.cell.step(self.dt)
                self.sim_ns += round(self.dt * 1e9)
            due = max(due + self.dt, time.monotonic())
            time.sleep(max(0.0, due - time.monotonic()))

    def _publish_frame(self, now):
        """Publish the camera's frame stamped `now` (rclpy Time) and the truth's metrics."""
        stamp, frame = now.to_msg(), self.params["frames.camera_frame"]
        if self.params["raw_scene"]:  # the whole scene with colour; the truth from its object
            pts_cam, pixels, kinds, rgb = self.cell.observe_raw()
            self.raw_pub.publish(encode_xyzrgb(pts_cam, rgb, frame, stamp))
            pts_cam, pixels = pts_cam[kinds == 0], pixels[kinds == 0]
        else:
            pts_cam, pixels = self.cell.observe()
            self.points_pub.publish(encode_xyz(pts_cam, frame, stamp))
        if self.truth is not None:
            m = self.truth.frame(pts_cam, pixels)
            m.update(
                t=self.cell.time,
                stage=self.stage,
                points=len(pts_cam),
                mean_cd_mm=self.truth.mean_cd_mm(),
                speed=max(float(np.linalg.norm(self.cell.grippers[g].command[:3]))
                          for g in self.driven),
                stalls=self.cell.stalls,
            )
            self.metrics_pub.publish(String(data=json.dumps(m)))

    def _now(self) -> Time:
        """Return the time to stamp with: the simulation's (clock), else the node clock's."""
        return Time(nanoseconds=self.sim_ns) if self.clock_pub else self.get_clock().now()

    def _publish_pose(self):
        """Publish every arm's end-effector pose, stamped now."""
        for pub, gripper in zip(self.pose_pubs, self.driven):
            pub.publish(self._pose_message(self.cell.gripper_pose(gripper)))

    def _pose_message(self, T: np.ndarray) -> PoseStamped:
        msg = PoseStamped()
        msg.header.stamp = self._now().to_msg()
        msg.header.frame_id = self.params["frames.base_frame"]
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (
            float(v) for v in T[:3, 3]
        )
        q = quaternion_xyzw(T)
        (
            msg.pose.orientation.x,
            msg.pose.orientation.y,
            msg.pose.orientation.z,
            msg.pose.orientation.w,
        ) = (float(v) for v in q)
        return msg


def camera_transform(base_frame: str, camera_frame: str, camera_to_base, stamp):
    """Return the TransformStamped base_frame -> camera_frame of a (4, 4) camera pose."""
    from geometry_msgs.msg import TransformStamped

    tf = TransformStamped()
    tf.header.stamp, tf.header.frame_id, tf.child_frame_id = stamp, base_frame, camera_frame
    t = tf.transform.translation
    t.x, t.y, t.z = (float(v) for v in camera_to_base[:3, 3])
    q = tf.transform.rotation
    q.x, q.y, q.z, q.w = (float(v) for v in quaternion_xyzw(camera_to_base[:3, :3]))
    return tf


def main(args=None):
    return run_node(SimCellNode, "sim_cell", args)


if __name__ == "__main__":
    sys.exit(main())
