"""
ShapeServo: the whole servo computation (Algorithm 1) on numpy data, no ROS.

Inputs per tick: the segmented cloud (l, 3) and the k end-effector poses (4x4), both in the base
frame. Output: k end-effector twists [v, w] in the base frame, or zeros with the reason for
holding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import ServoConfig
from ..control.controller import AdaptiveRobustController, ControllerState, ConvergenceRule
from ..model.features import FeatureError, FeatureExtractor
from ..model.fit import fitted_graph_spec
from ..model.frames import graph_pose_end_effector, graph_pose_moments, invert, transform_points
from ..control.gate import MeasurementGate
from ..model.graph import ModalGraph, build_graph
from ..control.local_jacobian import LocalJacobianController
from ..control.position_features import PositionFeatures, index_stride
from .convergence import ConvergenceLatch
from .safety import SafetyLimits, clamp_twists, keep_apart
from .status import MOVING, HoldReason, Holding, Mode


@dataclass
class ServoOutput:
    twists: np.ndarray  # (k, 6) base frame [vx vy vz wx wy wz]
    holding: Holding  # MOVING ('') when moving, else why the command is zero
    state: ControllerState | None = None
    points_used: int = 0


@dataclass
class StartPlan:
    """Everything `ShapeServo.start` computes, made current by `apply_start`."""

    graph: ModalGraph
    stride: int
    graph_to_base: np.ndarray  # (4, 4)
    base_to_graph: np.ndarray  # (4, 4)
    extractor: FeatureExtractor
    controller: AdaptiveRobustController
    goal_points: np.ndarray  # (l*, 3) the goal s* was computed from, base frame
    positions: PositionFeatures | None  # graph frame, when controller.region_count > 0
    grasp0: np.ndarray  # (k, 3) graph frame, the manipulation points at start


class ShapeServo:
    def __init__(self, config: ServoConfig, graph: ModalGraph | None = None):
        self.config = config
        self.graph = graph or build_graph(config.graph)
        self.extractor: FeatureExtractor | None = None
        self.controller: AdaptiveRobustController | None = None
        self.goal_points: np.ndarray | None = None  # (l*, 3) base frame
        self.base_to_graph: np.ndarray | None = None
        self.graph_to_base: np.ndarray | None = None
        self.latch = ConvergenceLatch()  # holding as converged, or as stalled
        self.limits = SafetyLimits(config.safety)
        self.gate = MeasurementGate(config.gate, config.rate_hz)
        self._last_v = None  # (3k,) or (6k,) graph-frame command actually sent last tick
        self.stride = (
            1  # index stride thinning clouds to about features.max_points, fixed at start
        )
        self.positions: PositionFeatures | None = None  # graph frame (controller.region_count > 0)
        self.grasp0 = None  # (k, 3) graph frame, the manipulation points at start

    def _stride_for(self, count: int) -> int:
        return index_stride(count, self.config.values["features.max_points"])

    @property
    def started(self) -> bool:
        return self.controller is not None

    @property
    def mode(self) -> Mode:
        return self.latch.mode(self.started)

    def set_goal(self, goal_points_base: np.ndarray):
        pts = np.asarray(goal_points_base, dtype=float)
        pts = pts[np.isfinite(pts).all(axis=1)] if pts.ndim == 2 and pts.shape[1] == 3 else None
        if pts is None or len(pts) == 0:
            raise FeatureError("goal cloud is empty or has no finite (l, 3) points")
        self.goal_points = pts[:: self._stride_for(len(pts))]
        if self.started:  # new goal while running: re-target without re-initialising the graph
            goal_g = transform_points(self.base_to_graph, self.goal_points)
            if self.positions is not None:
                self.positions = self.make_positions(goal_g, self.grasp0)
                self.controller.region_weights = self.positions.weights
            self.controller.set_goal(
                feature_vector(self.extractor.features(goal_g), goal_g, self.positions)
            )
            self.latch.reset()

    def manipulation_points(self, ee_poses: np.ndarray) -> np.ndarray:
        """(k, 3) base frame: each end-effector pose (k, 4, 4) applied to its grasp offset."""
        offsets = np.asarray(self.config.values["frames.grasp_offset"], float).reshape(-1, 3)
        offsets = np.broadcast_to(offsets, (len(ee_poses), 3))  # one for all, or one per arm
        return np.einsum("kij,kj->ki", ee_poses[:, :3, :3], offsets) + ee_poses[:, :3, 3]

    def start(
        self,
        points: np.ndarray,
        ee_poses: np.ndarray,
        camera_position_base: np.ndarray,
        points_to_base: np.ndarray | None = None,
    ):
        """
        t0 of Algorithm 1: graph pose, support set N0, H, s*; raises FeatureError when impossible.

        points: (l, 3) in the base frame, or in the frame that the 4x4 points_to_base maps to it.
        """
        self.apply_start(
            self.plan_start(points, ee_poses, camera_position_base, points_to_base)
        )

    def plan_start(
        self,
        points: np.ndarray,
        ee_poses: np.ndarray,
        camera_position_base: np.ndarray,
        points_to_base: np.ndarray | None = None,
    ) -> StartPlan:
        """
        Do the work of `start` (graph fit and build, support set, H) without changing this servo.

        So that it can run elsewhere (servo_node: a worker process on a pickled copy) while ticks
        go on; `apply_start` makes it current.
        """
        goal = self.goal_points
        if goal is None:
            raise FeatureError("no goal: capture or load a goal cloud before starting")
        config = self.config
        ee_poses = np.asarray(ee_poses, float).reshape(-1, 4, 4)
        pts, stride = self._start_points(points, points_to_base)
        graph = self._start_graph(pts)
        size = graph.shape.size
        if config.pose_mode == "end_effector":
            T = graph_pose_end_effector(ee_poses[0, :3, :3], pts, size[2], camera_position_base)
        else:
            T = graph_pose_moments(pts, size, camera_position_base)
        base_to_graph = invert(T)
        ex = FeatureExtractor(graph, config.propagation, config.stiffness_scale)
        pts_g = transform_points(base_to_graph, pts)
        ex.initialize(pts_g)
        goal_g = transform_points(base_to_graph, goal)
        grasp_g = transform_points(base_to_graph, self.manipulation_points(ee_poses))
        # position features need the noise-floor law (config.calibration is set for it alone)
        positions = (
            self.make_positions(goal_g, grasp_g)
            if config.positions.region_count and config.calibration is not None
            else None
        )
        s_star = feature_vector(ex.features(goal_g), goal_g, positions)
        controller = self._make_law(ex, s_star, positions, grasp_g, pts_g)
        return StartPlan(
            graph, stride, T, base_to_graph, ex, controller, goal, positions, grasp_g
        )

    def _start_points(self, points, points_to_base) -> tuple[np.ndarray, int]:
        """Return the start cloud's finite points (base frame), thinned, and the stride fixed."""
        v = self.config.values
        pts = np.asarray(points, float)
        pts = pts[np.isfinite(pts).all(axis=1)]
        if len(pts) < v["features.min_points"]:
            raise FeatureError(
                f"only {len(pts)} valid points at start (features.min_points = "
                f"{v['features.min_points']})"
            )
        stride = self._stride_for(len(pts))
        pts = pts[::stride]
        return (pts if points_to_base is None else transform_points(points_to_base, pts)), stride

    def _start_graph(self, pts: np.ndarray) -> ModalGraph:
        """Return the graph to start on: fitted to the start cloud (graph.fit) or the fixed one."""
        if not self.config.values["graph.fit"]:
            return self.graph
        try:
            return build_graph(fitted_graph_spec(pts, self.config.graph))
        except ValueError as exc:
            raise FeatureError(f"graph.fit: the start cloud could not be fitted ({exc})") from exc

    def _make_law(self, ex, s_star, positions, grasp_g, pts_g):
        """Return the control law (controller.law) on the extractor's H and A, goal s_star."""
        config, v = self.config, self.config.values
        rotation = bool(v["controller.rotation"])
        H = ex.inversion(grasp_g, pts_g, rotation=rotation)
        rule = ConvergenceRule(
            rel_tol=v["controller.converge_rel_tol"],
            speed_tol=v["controller.converge_speed"],
            hold_ticks=v["controller.converge_ticks"],
        )
        if v["controller.law"] == "local_jacobian":
            law, extra = LocalJacobianController, {"params": config.local_jacobian}
        else:
            law, extra = AdaptiveRobustController, {
                "calibration": config.calibration,
                "region_weights": None if positions is None else positions.weights,
                "residual_points": 0 if positions is None else positions.residual_points,
                "grasp_offsets": ex.grasp_offsets(grasp_g, pts_g) if rotation else None,
                "turn_points": 0 if positions is None else positions.turn_points,
                "turn_strips": None if positions is None else positions.turn_strips,
            }
        try:
            return law(H, ex.A, s_star, config.gains, v["controller.rate_hz"],
                       config.safety.max_linear_speed, config.safety.max_angular_speed, rule,
                       rotation=rotation, **extra)
        except ValueError as exc:
            raise FeatureError(str(exc)) from exc

    def apply_start(self, plan: StartPlan):
        """Make a planned start current (re-targeted if the goal changed meanwhile)."""
        self.graph, self.stride = plan.graph, plan.stride
        self.graph_to_base, self.base_to_graph = plan.graph_to_base, plan.base_to_graph
        self.extractor, self.controller = plan.extractor, plan.controller
        self.positions, self.grasp0 = plan.positions, plan.grasp0
        self.latch.reset()
        self.gate.reset()
        self._last_v = np.zeros(plan.controller.H.shape[0])
        self.limits.reset()
        if not np.array_equal(self.goal_points, plan.goal_points):
            self.set_goal(self.goal_points)

    def apply_runtime_config(self, config: ServoConfig):
        """Apply new gains, limits and gate settings while running (graph and features stay)."""
        self.config = config
        self.limits.params = config.safety
        self.gate.p = config.gate
        if self.controller is not None:
            self.controller.gains = config.gains
            self.controller.max_linear_speed = config.safety.max_linear_speed
            self.controller.max_angular_speed = config.safety.max_angular_speed

    def stop(self):
        self.controller = None
        self.extractor = None
        self.latch.reset()

    def make_positions(self, goal_graph_frame: np.ndarray, grasp: np.ndarray) -> PositionFeatures:
        """Position features of a goal cloud (l, 3) and the grasps (k, 3), graph frame."""
        return self.config.positions.features(goal_graph_frame, grasp)

    def features(self, points_base: np.ndarray) -> np.ndarray:
        """(m,) features of a base-frame cloud, thinned by the stride fixed at start."""
        return self.extractor.features(
            transform_points(self.base_to_graph, points_base[:: self.stride])
        ).s

    def hold_still(self, k: int, why: Holding, state=None, points_used: int = 0) -> ServoOutput:
        """Zero twist for k end effectors, with the reason."""
        if self._last_v is not None:
            self._last_v = np.zeros_like(self._last_v)
        return ServoOutput(np.zeros((k, 6)), why, state, points_used)

    def step(
        self,
        points: np.ndarray,
        ee_poses: np.ndarray,
        adapt: bool = True,
        points_to_base: np.ndarray | None = None,
        speed_scale: float = 1.0,
        cloud_gap: float | None = None,
    ) -> ServoOutput:
        """
        One control tick. Never raises on bad data: holds still and says why.

        points: (l, 3) in the base frame, or in the frame points_to_base maps to it (transformed
        after thinning). speed_scale in [0, 1] multiplies both speed caps for this tick.
        cloud_gap: s between this cloud's stamp and the previous new cloud's, over which the gate
        predicts the features' change (None: one control period, a new cloud every tick).
        """
        ee_poses = np.asarray(ee_poses, float).reshape(-1, 4, 4)
        k, v = len(ee_poses), self.config.values
        if not self.started:
            return self.hold_still(k, Holding(HoldReason.NOT_STARTED))
        rows = 6 if v["controller.rotation"] else 3
        if k * rows != self.controller.H.shape[0]:
            n = self.controller.H.shape[0] // rows
            return self.hold_still(k, Holding(HoldReason.POSE_COUNT, f"got {k} for {n}"))
        try:
            finite, result = self._cloud_features(points, points_to_base)
        except FeatureError as exc:
            return self.hold_still(k, Holding(HoldReason.CLOUD_REJECTED, str(exc)))
        ctl = self.controller
        gap = ctl.dt if cloud_gap is None or not np.isfinite(cloud_gap) else max(cloud_gap, 0.0)
        predicted = ctl.predicted_rate(self._last_v) * gap
        artifact = self.gate.check(finite, result.s, predicted)
        if artifact:
            return self.hold_still(k, Holding(HoldReason.GATED, artifact), ctl.state)
        r = self.manipulation_points(ee_poses)
        limit = self.limits.check(r, ee_poses[:, :3, :3])
        stop_when_done = v["controller.stop_on_convergence"]
        grasp_g = transform_points(self.base_to_graph, r).ravel()
        turn_g = np.einsum("ij,kjl->kil", self.base_to_graph[:3, :3], ee_poses[:, :3, :3])
        ctl.speed_scale = clamped_scale(speed_scale)
        state = ctl.step(
            feature_vector(result, finite, self.positions, grasp_g),  # theta: applied motion
            adapt=adapt and limit is None and not (self.latch.latched and stop_when_done),
            grasp=grasp_g,
            orientations=turn_g,
            turn_weights=None if self.positions is None else self.positions.turn_weights(grasp_g),
        )
        if state.fault:
            return self.hold_still(k, Holding(HoldReason.FAULT, state.fault), state)
        if limit is not None:
            return self.hold_still(k, limit, state)
        done = self.latch.update(state, ctl, v) if stop_when_done else None
        if done is not None:
            return self.hold_still(k, done, state, result.points_used)
        twists = self._twists(state.v.reshape(k, rows), r, ee_poses)
        if not np.isfinite(twists).all():
            return self.hold_still(k, Holding(HoldReason.NON_FINITE), state)
        self._last_v = state.v.copy()
        return ServoOutput(twists, MOVING, state, result.points_used)

    def _cloud_features(self, points, points_to_base) -> tuple:
        """
        Return a cloud's finite points (l, 3, graph frame) and their FeatureResult.

        Raises FeatureError on a cloud the servo must not act on: too few points, or a centroid
        beyond features.outlier_radius (also inf from absurd coordinates).
        """
        v = self.config.values
        to_graph = (
            self.base_to_graph if points_to_base is None else self.base_to_graph @ points_to_base
        )
        pts_g = transform_points(to_graph, np.asarray(points)[:: self.stride].astype(float))
        finite = pts_g[np.isfinite(pts_g).all(axis=1)]
        if len(finite) < v["features.min_points"]:
            raise FeatureError(
                f"fewer than features.min_points = {v['features.min_points']} valid points"
            )
        reach = v["features.outlier_radius"] * max(self.graph.shape.size)
        offset = float(np.linalg.norm(finite.mean(axis=0)))
        if not offset <= reach:
            raise FeatureError(
                f"cloud centroid is {offset:.3g} m from the graph, beyond features.outlier_radius "
                f"({reach:.3f} m)"
            )
        return finite, self.extractor.features(pts_g)

    def _twists(self, per_point: np.ndarray, r: np.ndarray, ee_poses: np.ndarray) -> np.ndarray:
        """
        Return the end-effector twists (k, 6, base frame) of the law's command.

        per_point: (k, 3) or (k, 6) graph-frame velocities of the manipulation points r (k, 3,
        base frame); kept apart (safety.min_separation), moved to the end-effector origins and
        clamped to the speed caps times this tick's speed scale.
        """
        limits = self.config.safety
        k = len(r)
        R = self.graph_to_base[:3, :3]
        lin = per_point[:, :3] @ R.T
        ang = per_point[:, 3:] @ R.T if per_point.shape[1] == 6 else np.zeros((k, 3))
        lin = keep_apart(r, lin, limits.min_separation)
        # the command is the velocity of the manipulation point: move it to the end-effector origin
        lever = r - ee_poses[:, :3, 3]
        twists = np.concatenate([lin - np.cross(ang, lever), ang], axis=1)
        scale = self.controller.speed_scale
        return clamp_twists(twists, limits.max_linear_speed * scale,
                            limits.max_angular_speed * scale)


def feature_vector(
    result, points_graph: np.ndarray, positions: PositionFeatures | None, grasp=None
) -> np.ndarray:
    """
    Return the vector the law servos.

    The m modal features of `result`, then, with position features, the region means, surface
    residuals and turns of the same cloud (l, 3, graph frame) flattened, the turns about the
    grasps (3k,) or (k, 3) graph frame (None: where they started); s* is this of the goal cloud.
    """
    if positions is None:
        return result.s
    return np.concatenate([result.s, positions.values(points_graph, grasp)])


def cloud_tick_due(stamp: int, last: int | None, rate_hz: float) -> bool:
    """
    controller.tick_on_cloud.

    Does a cloud stamped `stamp` (ns) tick, after one that ticked at `last`? At most rate_hz by the
    camera's own stamps, so a burst after a delay ticks as it would have on time (and `modal-servo
    replay` decides the same).
    """
    return last is None or stamp - last >= 0.75e9 / rate_hz


def clamped_scale(speed_scale: float) -> float:
    """Return a speed scale clamped to [0, 1]; 0 where it is not finite (no motion)."""
    scale = float(speed_scale)
    return min(max(scale, 0.0), 1.0) if np.isfinite(scale) else 0.0
