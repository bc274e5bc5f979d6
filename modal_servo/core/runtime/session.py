"""
ServoSession: every decision servo_node takes, without ROS.

The node and offline replay drive the same session, so they take the same decisions. It keeps the
freshest cloud and end-effector pose (with their header stamps), checks their frames and ages,
places goals, runs starts (in a worker process through `submit`, or inline), steps the servo, keeps
the command timing, and builds the `Status`. The node only converts messages and publishes;
`bag/replay.py` feeds it a bag's messages.
"""

from __future__ import annotations

from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..params import ConfigError
from .config import ServoConfig
from ..model.features import FeatureError
from ..model.frames import pose_from_xyzquat, pose_matrix, transform_points
from .goal_store import read_goal, store_folder, write_goal
from ..model.metrics import chamfer_distance
from .servo import ServoOutput, ShapeServo, cloud_tick_due
from .status import MOVING, HoldReason, Holding, Status

NO_GOAL = Holding(
    HoldReason.NO_GOAL, "call ~/capture_goal, publish goal_points or set goal_cloud_path"
)


@dataclass
class Stamped:
    """Freshest input: value, arrival (monotonic s) and header stamp (ns, 0 if none)."""

    value: np.ndarray
    received: float
    stamp_ns: int
    to_base: np.ndarray | None = None  # cloud: (4, 4) camera -> base at its stamp
    problem: Holding = MOVING  # why it cannot be used (frames.source = tf: no transform)

    def age(self, clock_ns: int, now: float) -> float:
        """
        Return the seconds since the header stamp on the node clock.

        Sim time under use_sim_time; the arrival (monotonic `now`) for an unstamped input.
        """
        return (clock_ns - self.stamp_ns) * 1e-9 if self.stamp_ns else now - self.received


@dataclass
class StartJob:
    """A start running in the worker (ShapeServo.plan_start)."""

    future: Future  # -> StartPlan
    inputs: list  # header stamps (ns) [cloud, pose] it started from
    generation: int  # stops and resets since the session began; a stale job is dropped
    autostart: bool = False  # launched by a tick (autostart), not by a start request
    outcome: str | None = None  # None while running, '' once applied, else why it failed


def load_goal_file(path: str) -> np.ndarray:
    """Load (l, 3) goal points from .npy, or from PLY/PCD through Open3D."""
    if path.endswith(".npy"):
        pts = np.load(path)
    else:
        import open3d as o3d

        pts = np.asarray(o3d.io.read_point_cloud(path).points)
    pts = np.asarray(pts, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise ValueError(f"goal_cloud_path {path}: expected a non-empty (l, 3) cloud, "
                         f"got shape {pts.shape}")
    return pts


def inline_submit(servo: ShapeServo, *args) -> Future:
    """Prepare a start in this process (replay, tests): an already finished Future."""
    future = Future()
    try:
        future.set_result(servo.plan_start(*args))
    except Exception as exc:  # the node's worker hands errors back the same way
        future.set_exception(exc)
    return future


class ServoSession:
    """
    The servo node's state and rules, ROS-free.

    lookup: (target, source, stamp_ns) -> (4, 4), raising LookupError (frames.source = tf);
    submit: (servo, cloud, pose, camera position, camera_to_base) -> Future of a StartPlan.
    """

    def __init__(self, config: ServoConfig, lookup=None, submit=inline_submit):
        self.config, self.values = config, config.values
        self.servo = ShapeServo(config)
        self.camera_to_base = pose_from_xyzquat(self.values["frames.camera_to_base"])
        self.lookup = lookup if self.values["frames.source"] == "tf" else None
        self.ee_from_tf = self.lookup is not None and bool(self.values["frames.ee_frame"])
        self.arms = list(self.values["manipulators"])  # one manipulation point each, in order
        if self.ee_from_tf and len(self.arms) > 1:
            raise ConfigError(
                "frames.ee_frame gives one end effector from TF, but 'manipulators' names "
                f"{len(self.arms)}: leave frames.ee_frame empty and publish each <name>/ee_pose"
            )
        self.submit = submit
        self.cloud: Stamped | None = None  # (l, 3) camera frame
        self.poses: list = [None] * len(self.arms)  # Stamped (1, 4, 4) per arm, base frame
        self.cloud_frame = ""  # frame_id of the clouds (a goal in it is a camera-frame goal)
        self.start_inputs = None  # (cloud, pose) header stamps the servo started from
        self.start_job: StartJob | None = None
        self.generation = 0
        self.holding = Holding(HoldReason.WAITING)
        self.tick_count = 0
        self.late_twists, self.max_twist_gap, self._last_twist = 0, 0.0, None
        self._last_cloud_tick = None  # header stamp (ns) of the last cloud that ticked
        self._stepped_cloud = None  # (header stamp ns, arrival s) of the cloud last stepped on
        self.open_loop_ticks = 0  # ticks in a row that stepped on that same cloud again
        self.tick_clock_ns = 0  # the node clock at the last tick (ns)
        self.driver_halt = MOVING  # why the robot driver halted (on_driver_status), if it did
        self.enable = (False, -1e9)  # safety.require_enable: (held, received at, s)
        self.goal_store_problem = ""  # why the last goal could not be written, if it could not
        if self.values["goal_cloud_path"]:
            self.servo.set_goal(load_goal_file(self.values["goal_cloud_path"]))
        elif self.values["goal.resume"]:  # the goal kept before a restart
            stored = read_goal(store_folder(self.values["goal.store"]))
            if stored is not None:
                self.servo.set_goal(stored[0])

    @property
    def pose(self) -> Stamped | None:
        """
        Every arm's end effector as one input: (k, 4, 4), the oldest stamp; None if one is missing.

        Assigning sets the one arm's (replay, TF).
        """
        if any(p is None for p in self.poses):
            return None
        if len(self.poses) == 1:
            return self.poses[0]
        oldest = min(self.poses, key=lambda p: (p.stamp_ns, p.received))
        problem = next((p.problem for p in self.poses if p.problem), MOVING)
        value = np.concatenate([p.value for p in self.poses])
        return Stamped(value, oldest.received, oldest.stamp_ns, problem=problem)

    @pose.setter
    def pose(self, stamped: Stamped | None):
        if len(self.poses) != 1:
            raise ValueError("with several manipulators, set each arm's pose (on_pose)")
        self.poses[0] = stamped

    @property
    def rate_hz(self) -> float:
        return self.values["controller.rate_hz"]

    def apply_config(self, config: ServoConfig):
        """Take new runtime parameters (already validated)."""
        self.config, self.values = config, config.values
        self.servo.apply_runtime_config(config)

    # ---- inputs -------------------------------------------------------------------------------
    def on_cloud(self, points: np.ndarray, frame_id: str, stamp_ns: int, now: float) -> str:
        """Keep a decoded cloud (camera frame); '' or why it was refused."""
        expected = self.values["frames.camera_frame"]
        if expected and frame_id != expected:
            return f"frame_id '{frame_id}' is not frames.camera_frame '{expected}'"
        self.cloud_frame = frame_id
        self.cloud = Stamped(points, now, stamp_ns)
        self._look_up_cloud_frames()
        return str(self.cloud.problem)

    def _look_up_cloud_frames(self):
        """
        frames.source = tf: the cloud's camera -> base, and the end effector, at its stamp.

        A transform not there yet (a wrist camera's cloud often arrives before its TF) is looked
        up again at each tick until the cloud is stale: the tick holds only if it still fails.
        """
        cloud = self.cloud
        cloud.to_base, cloud.problem = self.to_base(self.cloud_frame, cloud.stamp_ns)
        if self.ee_from_tf:  # the end effector where it was when the cloud was taken
            base, ee = self.values["frames.base_frame"], self.values["frames.ee_frame"]
            try:
                pose = self.lookup(base, ee, cloud.stamp_ns)[None]
                self.pose = Stamped(pose, cloud.received, cloud.stamp_ns)
            except LookupError as exc:
                why = Holding(HoldReason.TRANSFORM, f"end-effector pose: {exc}")
                self.pose = Stamped(np.eye(4)[None], cloud.received, cloud.stamp_ns, problem=why)

    def cloud_tick_due(self, now_ns: int) -> bool:
        """Tell whether the cloud just kept ticks (controller.tick_on_cloud; at most rate_hz)."""
        key = self.cloud.stamp_ns or now_ns  # unstamped clouds tick on their arrival time
        if not cloud_tick_due(key, self._last_cloud_tick, self.rate_hz):
            return False
        self._last_cloud_tick = key
        return True

    def to_base(self, frame_id: str, stamp_ns: int) -> tuple:
        """(frame -> base (4, 4) or None, problem) for data in `frame_id` at `stamp_ns`."""
        if self.lookup is None:
            return self.camera_to_base, MOVING
        try:
            return self.lookup(self.values["frames.base_frame"], frame_id, stamp_ns), MOVING
        except LookupError as exc:
            return None, Holding(HoldReason.TRANSFORM, f"camera -> base: {exc}")

    def on_pose(
        self, position, quaternion, frame_id: str, stamp_ns: int, now: float, arm: int = 0
    ) -> str:
        """Keep arm `arm`'s end-effector pose (base frame); '' or why it was refused."""
        base = self.values["frames.base_frame"]
        if frame_id and frame_id != base:
            return f"frame_id '{frame_id}' is not frames.base_frame '{base}'"
        try:
            T = pose_matrix(position, quaternion)
        except ValueError as exc:
            return str(exc)
        if not np.isfinite(T).all():
            return "non-finite position"
        self.poses[arm] = Stamped(T[None], now, stamp_ns)
        return ""

    def on_goal(self, points: np.ndarray, frame_id: str, stamp_ns: int) -> str:
        """Set the goal from a cloud in the base frame, the camera frame or (tf) any frame."""
        if frame_id in ("", self.values["frames.base_frame"]):
            goal = points
        elif self.lookup is not None:
            to_base, problem = self.to_base(frame_id, stamp_ns)
            if problem:
                return f"frame_id '{frame_id}': {problem}"
            goal = transform_points(to_base, points)
        elif frame_id == (self.values["frames.camera_frame"] or self.cloud_frame or frame_id):
            goal = transform_points(
                self.camera_to_base, points
            )  # the camera's (any, before a cloud)
        else:
            camera = self.values["frames.camera_frame"] or self.cloud_frame
            return (
                f"frame_id '{frame_id}' is neither frames.base_frame "
                f"'{self.values['frames.base_frame']}' nor the camera frame '{camera}'"
            )
        try:
            self.servo.set_goal(goal)
        except FeatureError as exc:
            return str(exc)
        self._store_goal(stamp_ns)
        return ""

    def _store_goal(self, stamp_ns: int):
        """Keep the goal on disk (goal.store) at once; a goal.resume restart reads it back."""
        try:
            write_goal(store_folder(self.values["goal.store"]), self.servo.goal_points,
                       self.values["frames.base_frame"], stamp_ns)
        except OSError as exc:  # a read-only or full disk must not lose the goal in memory
            self.goal_store_problem = f"goal not stored: {exc}"
        else:
            self.goal_store_problem = ""

    def capture_goal(self, clock_ns: int, now: float) -> tuple[bool, str]:
        """Take the freshest cloud as the goal: (ok, message)."""
        if self.cloud is None or self._stale("cloud", self.cloud, clock_ns, now):
            return False, "no fresh cloud to capture"
        if self.cloud.problem:
            return False, str(self.cloud.problem)
        try:
            self.servo.set_goal(transform_points(self.cloud.to_base, self.cloud.value))
        except FeatureError as exc:
            return False, str(exc)
        self._store_goal(self.cloud.stamp_ns)
        stored = f"; {self.goal_store_problem}" if self.goal_store_problem else ""
        return True, f"goal captured: {len(self.cloud.value)} points{stored}"

    def goal_from_file(self, path: str) -> str:
        """Set the goal from a file (load_goal_file; relative: under goal.store); the problem."""
        full = Path(path).expanduser()
        if not full.is_absolute():
            full = store_folder(self.values["goal.store"]) / full
        try:
            self.servo.set_goal(load_goal_file(str(full)))
        except (OSError, ValueError, FeatureError) as exc:
            return f"goal file {full}: {exc}"
        self._store_goal(0)
        return ""

    def seen_error(self) -> float:
        """Chamfer distance (m) of the last cloud, base frame, to the goal; NaN without either."""
        if self.cloud is None or self.cloud.problem or self.servo.goal_points is None:
            return float("nan")
        seen = transform_points(self.cloud.to_base, self.cloud.value)
        return chamfer_distance(seen, self.servo.goal_points)

    def on_driver_status(self, halted: str):
        """
        Take the robot driver's state: '' when it moves, else why it halted.

        MoveIt Servo halts for a singularity, a collision or a joint bound (moveit.status_topic):
        the servo holds meanwhile instead of commanding a robot that does not move.
        """
        self.driver_halt = Holding(HoldReason.DRIVER, halted) if halted else MOVING

    def on_enable(self, held: bool, now: float):
        """safety.require_enable: the enable input (a deadman) is `held`, received at `now` (s)."""
        self.enable = (bool(held), now)

    def _enabled(self, now: float) -> Holding:
        """Return MOVING unless safety.require_enable and the enable input is not held now."""
        if not self.values["safety.require_enable"]:
            return MOVING
        held, at = self.enable
        if not held:
            return Holding(
                HoldReason.DISABLED, "the enable input is released (safety.require_enable)"
            )
        if now - at > self.values["safety.enable_timeout"]:
            return Holding(HoldReason.DISABLED, f"no enable message for {now - at:.2f} s > "
                           "safety.enable_timeout")
        return MOVING

    def fresh(self, clock_ns: int, now: float) -> Holding:
        """Return MOVING when both inputs are present, usable and fresh, else why not."""
        if self.driver_halt:
            return self.driver_halt
        disabled = self._enabled(now)
        if disabled:
            return disabled
        if self.cloud is None:
            return Holding(HoldReason.NO_CLOUD)
        for name, pose in zip(self.arms, self.poses):
            if pose is None:
                return Holding(HoldReason.NO_POSE, f"'{name}'" if name else "")
        if self.cloud.problem:
            return self.cloud.problem
        for pose in self.poses:
            if pose.problem:
                return pose.problem
        stale = self._stale("cloud", self.cloud, clock_ns, now)
        for name, pose in zip(self.arms, self.poses):  # a stale arm holds every arm
            stale = stale or self._stale("pose", pose, clock_ns, now, name)
        return stale

    def _stale(
        self, name: str, item: Stamped, clock_ns: int, now: float, arm: str = ""
    ) -> Holding:
        """Return MOVING when `item` is no older than its timeout, else why not (arm: whose)."""
        timeout = f"safety.{name}_timeout"
        age, limit = item.age(clock_ns, now), self.values[timeout]
        whose = f"'{arm}': " if arm else ""
        if age > limit:
            kind = HoldReason.STALE_CLOUD if name == "cloud" else HoldReason.STALE_POSE
            return Holding(kind, f"{whose}{age:.2f} s > {timeout}")
        if age < -limit:
            return Holding(
                HoldReason.CLOCK,
                f"the {name}{' of ' + repr(arm) if arm else ''}, by {-age:.2f} s (clocks not "
                "synchronised, or use_sim_time without /clock)",
            )
        return MOVING

    # ---- starts -------------------------------------------------------------------------------
    def plan_start(self, clock_ns: int, now: float, autostart: bool = False) -> Holding:
        """Have the worker plan a start on the freshest inputs; MOVING, or why it cannot."""
        if self.start_job is not None and self.start_job.generation == self.generation:
            return MOVING  # one is running already (a cancelled one is left to finish, dropped)
        problem = self.fresh(clock_ns, now)
        if problem:
            return problem
        if self.servo.goal_points is None:
            return NO_GOAL
        to_base = self.cloud.to_base
        future = self.submit(
            self.servo, self.cloud.value, self.pose.value, to_base[:3, 3], to_base
        )
        inputs = self._inputs()
        self.start_job = StartJob(future, inputs, self.generation, autostart)
        return MOVING

    def apply_start(self, job: StartJob | None = None) -> str | None:
        """
        Apply `job`'s plan (the running one's by default) once it is made, unless stopped since.

        Returns None while it runs (or when there is none), '' once applied, else why it failed.
        """
        job = self.start_job if job is None else job
        if job is None or job.outcome is not None or not job.future.done():
            return None if job is None else job.outcome
        if job is self.start_job:
            self.start_job = None
        try:
            plan = job.future.result()
        except FeatureError as exc:
            job.outcome = str(exc)
        except Exception as exc:  # a bug must not take the node down: hold still and say so
            job.outcome = f"start failed: {exc!r}"
        else:
            job.outcome = "cancelled by ~/stop" if job.generation != self.generation else ""
        if not job.outcome:
            self.servo.apply_start(plan)
            self.start_inputs = job.inputs
        return job.outcome

    def stop(self):
        """Hold still; a start still running is dropped when it finishes."""
        self.generation += 1
        self.servo.stop()

    # ---- ticks --------------------------------------------------------------------------------
    def _inputs(self) -> list:
        """Header stamps (ns) of the inputs in use: [cloud, every arm's pose]."""
        return [self.cloud.stamp_ns] + [p.stamp_ns for p in self.poses]

    def tick(self, clock_ns: int, now: float, autostart: bool = False) -> tuple:
        """
        One control tick on the freshest inputs.

        Returns (twists (k, 6), one per arm, ServoOutput or None, the inputs' stamps or None).
        """
        hold = np.zeros((len(self.arms), 6))
        self.tick_count += 1
        self.tick_clock_ns = int(clock_ns)
        if self.lookup is not None and self.cloud is not None and (
            self.cloud.problem or (self.ee_from_tf and self.pose.problem)
        ):
            self._look_up_cloud_frames()  # the transform may have come since the cloud
        problem = self.fresh(clock_ns, now)
        if not self.servo.started:
            self.apply_start()
            if self.start_job is None and autostart:
                self.plan_start(
                    clock_ns, now, autostart=True
                )  # unless inputs or goal are missing
            if not self.servo.started:
                if self.start_job is not None:
                    problem = Holding(HoldReason.STARTING, "graph fit and build")
                elif self.servo.goal_points is None:
                    problem = NO_GOAL
                self.holding = problem or Holding(HoldReason.NOT_STARTED, "call ~/start")
                return hold, None, None
        if problem:
            self.holding = problem
            return hold, None, None
        out: ServoOutput = self.servo.step(
            self.cloud.value, self.pose.value, points_to_base=self.cloud.to_base,
            speed_scale=self.speed_scale(clock_ns, now), cloud_gap=self._cloud_gap(),
        )
        self.holding = out.holding
        cloud = (self.cloud.stamp_ns, self.cloud.received)
        self.open_loop_ticks = self.open_loop_ticks + 1 if cloud == self._stepped_cloud else 0
        self._stepped_cloud = cloud
        twists = hold if out.holding else out.twists
        return twists, out, self._inputs()

    def _cloud_gap(self) -> float | None:
        """Return the seconds since the cloud last stepped on (stamps, else arrivals), or None."""
        if self._stepped_cloud is None:
            return None
        stamp_ns, received = self._stepped_cloud
        if self.cloud.stamp_ns and stamp_ns:
            return (self.cloud.stamp_ns - stamp_ns) * 1e-9
        return self.cloud.received - received

    def speed_scale(self, clock_ns: int, now: float) -> float:
        """Share of the speed caps for the cloud's age: 1 at its stamp, 0 at cloud_timeout."""
        age = self.cloud.age(clock_ns, now)
        return float(np.clip(1.0 - age / self.values["safety.cloud_timeout"], 0.0, 1.0))

    def idle_tick(self, clock_ns: int, now: float):
        """controller.tick_on_cloud with no cloud for 1.5 periods: hold still -> Status."""
        late = 1.5 / self.rate_hz
        self.holding = self.fresh(clock_ns, now) or Holding(
            HoldReason.NO_CLOUD_TICK, f"{late:.2f} s (controller.tick_on_cloud)"
        )
        return self.status()

    def note_twist(self, now: float) -> str:
        """Account for a twist published now; a warning when it came late (else '')."""
        late = ""
        if self._last_twist is not None:
            gap = now - self._last_twist
            self.max_twist_gap = max(self.max_twist_gap, gap)
            if gap > 2.0 / self.rate_hz:
                self.late_twists += 1
                late = (
                    f"twist_cmd late: {1e3 * gap:.0f} ms since the previous one "
                    f"({self.late_twists} so far; the node was starved of CPU or busy)"
                )
        self._last_twist = now
        return late

    def status(self, out: ServoOutput | None = None, inputs=None, twist=None) -> Status:
        """Return the status after a tick, with inputs and command when it stepped the servo."""
        status = Status(self.servo.mode, str(self.holding), self.holding.reason,
                        self.servo.goal_points is not None, self.tick_count, self.late_twists,
                        round(1e3 * self.max_twist_gap, 1))
        if inputs is not None:
            status.inputs, status.start_inputs = inputs, self.start_inputs
            status.twist = [float(a) for a in np.ravel(twist)]
            status.clock_ns = self.tick_clock_ns
        state = out.state if out is not None else None
        if state is not None:
            noise = float(state.noise_ratio) if np.isfinite(state.noise_ratio) else None
            status.law = {
                "e_s_norm": float(np.linalg.norm(state.e_s)),
                "z_norm": float(np.linalg.norm(state.z)),
                "theta_min": float(state.theta.min()), "theta_max": float(state.theta.max()),
                "saturation": float(state.saturation), "law_phase": state.phase.value,
                "noise_ratio": noise, "s": state.s.tolist(), "s_star": state.s_star.tolist(),
                "v": state.v.tolist(), "turn_rad": float(self.servo.limits.turn),
                "travel_per_arm_m": self.servo.limits.travels.tolist(),
                "turn_per_arm_rad": self.servo.limits.turns.tolist(),
                "speed_scale": self.servo.controller.speed_scale}
            lo, hi, bound = self.servo.limits.workspace()
            status.law.update(workspace_min=lo.tolist(), workspace_max=hi.tolist(),
                              workspace_bound=bound, open_loop_ticks=self.open_loop_ticks)
        return status

    def graph_points(self) -> np.ndarray | None:
        """Return the graph's boundary displaced by Phi s (modal features), base frame, or None."""
        s = self.servo
        if not s.started or s.controller.state is None:
            return None
        g = s.graph
        b = g.mesh.boundary
        nodes = g.mesh.nodes[b] + np.einsum(
            "njm,m->nj", g.modes[b], s.controller.state.s[: g.num_modes]
        )
        return transform_points(s.graph_to_base, nodes)
