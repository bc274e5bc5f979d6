"""Closed loop in the core (no DDS): simulated cell -> ShapeServo (or a baseline) -> cell."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ...core.runtime.config import ServoConfig
from ...core.model.frames import transform_points, turn_angles
from ...core.model.graph import ModalGraph, build_graph
from ...core.model.metrics import chamfer_distance, mesh_error, oscillation_amplitude
from ...core.runtime.servo import ShapeServo
from ..physics.effects import CellEffects, EffectsRuntime
from .history import RunHistory
from .scenario import Scenario, make_events
from .surface_distance import SurfaceDistance


@dataclass
class Goal:
    cloud_base: np.ndarray  # (l*, 3) goal cloud as the camera saw it (per-pixel mean), base frame
    pixels: np.ndarray  # (l*,) lattice index of each goal point
    mesh_nodes: np.ndarray  # (N, 3) object nodes at the goal (simulation ground truth)
    grasp_positions: np.ndarray  # (k, 3)
    grasp_rotations: np.ndarray  # (k, 3, 3) the grippers' orientations at the goal


def make_goal(cell, scenario: Scenario) -> Goal:
    """Make a goal the paper's way: move the grasp, record the cloud, return to rest."""
    positions, rotations = scenario.goal_poses(cell)
    cell.move_grippers_to(positions, rotations)
    if scenario.goal_events:  # e.g. a probe that shapes the goal but is absent while servoing
        run_events = cell.events
        cell.events = make_events(scenario.goal_events)
        for e in cell.events:
            cell.time = 0.5 * (e.start + e.end)  # full push depth
            cell.step(0.0)
        cell.events = run_events
    frames = [cell.observe(noise=True) for _ in range(max(1, scenario.goal_frames))]
    cloud, pixels = pixel_mean_cloud(cell, frames)
    goal = Goal(cloud, pixels, cell.x.copy(), np.array([g.position for g in cell.grippers]),
                np.array([g.rotation for g in cell.grippers]))
    cell.reset()
    cell.camera.rng = np.random.default_rng(
        scenario.seed + 7
    )  # servo-time noise independent of the goal's
    return goal


def pixel_mean_cloud(cell, frames):
    """
    Return the per-pixel mean over frames, as a base-frame cloud.

    frames: (points (l, 3) camera frame, pixels (l,)) pairs. Averaging a static scene over frames
    is what a user does when capturing a goal; leaked points (pixel -1) are dropped.
    """
    pix = np.concatenate([f[1] for f in frames])
    rng = np.concatenate([np.linalg.norm(f[0], axis=1) for f in frames])
    ok = pix >= 0
    pixels, inverse = np.unique(pix[ok], return_inverse=True)
    depth = np.bincount(inverse, weights=rng[ok]) / np.bincount(inverse)
    return (
        transform_points(cell.camera_to_base, cell.camera.ray_dirs_cam[pixels] * depth[:, None]),
        pixels,
    )


class GroundTruth:
    """
    Metrics the simulation knows and a real cell does not.

    Per-frame and per-pixel-mean Chamfer distance to the goal cloud, noise-free surface CD
    (surface_distance.py) and the nearest-vertex CD of the mesh nodes, mesh error e_x, grasp
    error e_d.
    """

    def __init__(self, cell, goal: Goal, mean_frames: int = 10):
        self.cell, self.goal, self.mean_frames = cell, goal, mean_frames
        self.goal_surface = goal.mesh_nodes[np.unique(cell.faces)]
        self.surface = SurfaceDistance(cell.faces, goal.mesh_nodes)
        self.recent = []  # last observations (points camera frame, pixels)

    def frame(self, pts_cam: np.ndarray, pixels: np.ndarray) -> dict:
        cell, goal = self.cell, self.goal
        self.recent = (self.recent + [(pts_cam, pixels)])[-self.mean_frames:]
        e_x = mesh_error(cell.x, goal.mesh_nodes)
        grasp = np.array([g.position for g in cell.grippers])
        return {
            "cd_mm": 1e3
            * chamfer_distance(transform_points(cell.camera_to_base, pts_cam), goal.cloud_base),
            "true_cd_mm": 1e3 * self.surface.chamfer(cell.x),
            "node_cd_mm": 1e3 * chamfer_distance(cell.surface_points(), self.goal_surface),
            "e_x": e_x,
            "mesh_rms_mm": 1e3 * np.sqrt(e_x / len(cell.x)),
            "e_d_mm": 1e3 * float(np.linalg.norm(grasp - goal.grasp_positions)),
            "turn_error_deg": float(np.degrees(turn_angles(
                goal.grasp_rotations, np.array([g.rotation for g in cell.grippers])).max())),
        }

    def mean_cloud(self) -> np.ndarray:
        return pixel_mean_cloud(self.cell, self.recent)[0]

    def mean_cd_mm(self) -> float:
        """CD (mm) of the per-pixel mean of the last frames vs the goal (captured the same way)."""
        return (
            1e3 * chamfer_distance(self.mean_cloud(), self.goal.cloud_base)
            if self.recent
            else float("nan")
        )


@dataclass
class RunResult:
    scenario: str
    controller: str
    converged: bool
    converge_time: float  # s, nan if never
    history: RunHistory = field(default_factory=RunHistory)  # the curves, per tick
    wall_seconds: float = 0.0
    final_mean_cd_mm: float = float(
        "nan"
    )  # CD of the per-pixel mean of the last frames vs the goal
    goal_cloud: np.ndarray | None = None
    final_cloud: np.ndarray | None = None
    goal_grasp: np.ndarray | None = None  # (k, 3) m, where the grasp points were at the goal
    unturned_cd_mm: float = float("nan")  # a goal with turns: its shape's CD without them

    def final(self, key: str, tail_ticks: int = 15) -> float:
        v = np.asarray(self.history[key], dtype=float)[-tail_ticks:]
        v = v[np.isfinite(v)]
        return float(v.mean()) if len(v) else float("nan")

    def stage_values(self, key: str = "true_cd_mm", tail_ticks: int = 15) -> tuple[list, list]:
        """Return `key` at each stage's first tick and its mean over the stage's last ticks."""
        stage = np.asarray(self.history["stage"])
        v = np.asarray(self.history[key], dtype=float)
        starts, finals = [], []
        for s in np.unique(stage):
            starts.append(float(v[stage == s][0]))
            tail = v[stage == s][-tail_ticks:]
            tail = tail[np.isfinite(tail)]
            finals.append(float(tail.mean()) if len(tail) else float("nan"))
        return starts, finals

    def summary(self) -> dict:
        h = self.history
        stage_starts, stage_finals = self.stage_values()
        return {  # the noise-free surface Chamfer distance first: the shape error that counts
            "final_true_cd_mm": self.final("true_cd_mm"),
            "initial_true_cd_mm": float(h["true_cd_mm"][0]) if h["true_cd_mm"] else float("nan"),
            "stage_final_true_cd_mm": stage_finals,  # a staged task's, stage by stage
            "stage_initial_true_cd_mm": stage_starts,
            "final_node_cd_mm": self.final("node_cd_mm"),
            "scenario": self.scenario,
            "controller": self.controller,
            "converged": self.converged,
            "converge_time_s": self.converge_time,
            "initial_cd_mm": float(h["cd_mm"][0]) if h["cd_mm"] else float("nan"),
            "final_cd_mm": self.final_mean_cd_mm,
            "final_frame_cd_mm": self.final("cd_mm"),
            "final_mesh_error": self.final("e_x"),
            "final_mesh_rms_mm": self.final("mesh_rms_mm"),
            "final_grasp_error_mm": self.final("e_d_mm"),
            "final_turn_error_deg": self.final("turn_error_deg"),
            "unturned_cd_mm": self.unturned_cd_mm,
            "final_feature_error": self.final("e_s"),
            "oscillation_mesh_rms_mm": oscillation_amplitude(h["mesh_rms_mm"]),
            "max_speed": float(np.nanmax(h["speed"])) if h["speed"] else 0.0,
            "sim_time_s": float(h["t"][-1]) if h["t"] else 0.0,
            "steps": len(h["t"]),
            "wall_seconds": self.wall_seconds,
        }


def run_scenario(
    scenario: Scenario,
    servo_values: dict | None = None,
    graph: ModalGraph | None = None,
    controller: str = "modal",
    progress=None,
    stop_on_convergence: bool = False,
    effects: CellEffects | None = None,
) -> RunResult:
    """
    Run one scenario to its duration, stage after stage for a staged task.

    controller: 'modal' | 'modal_plain' | 'cartesian' | 'online_basis' | 'oracle' (the grasps
    moved straight to their goal positions, simulation truth: is the goal reachable at all?).
    progress: callable(fraction, history), every tick. stop_on_convergence: a stage ends when
    the law says it converged. effects: a real cell's stream, latency and robot (default: none).

    A later stage changes the hold where the object is (SimulatedCell.begin_stage), makes its
    goal the paper's way from there and starts a new law on the same graph: the paper's 7.3.5.
    The history's `stage` says which stage each tick belongs to; the result's goal and clouds
    are the last stage's.
    """
    t_wall = time.perf_counter()
    config = run_config(scenario, servo_values, controller)
    if controller in ("modal", "modal_plain"):
        graph = graph or build_graph(config.graph)
    cell = scenario.make_cell()
    real = EffectsRuntime(effects or CellEffects(), len(cell.grippers), scenario.seed)
    plan = scenario.stage_plan()
    total_steps = sum(int(round(stage.duration * config.rate_hz)) for stage, _ in plan)
    history = RunHistory()
    converge_time, converged = float("nan"), True

    def tick_progress(history):
        if progress is not None:
            progress(len(history["t"]) / total_steps, history)

    for index, (stage, hold) in enumerate(plan):
        if hold is not None:
            cell.begin_stage(**hold)
        goal = make_goal(cell, stage)
        law = make_law(controller, config, graph, goal, cell, stage)
        truth = GroundTruth(cell, goal, stage.goal_frames)
        unturned = unturned_cd_mm(cell, goal, truth) if stage.goal_rotation_rpy else float("nan")
        converge_time = servo_stage(cell, law, controller, truth, real, stage, config.rate_hz,
                                    history, index, tick_progress, stop_on_convergence)
        converged &= not np.isnan(converge_time)
    return RunResult(
        scenario.name,
        controller,
        converged,
        converge_time if converged else float("nan"),
        history,
        time.perf_counter() - t_wall,
        truth.mean_cd_mm(),
        goal.cloud_base,
        truth.mean_cloud(),
        goal.grasp_positions,
        unturned,
    )


def run_config(scenario: Scenario, servo_values: dict | None, controller: str) -> ServoConfig:
    """
    Return a run's servo configuration: the scenario's values, then `servo_values`.

    controller.stop_on_convergence defaults to false here (a run lasts its duration);
    'modal_plain' drops the adaptation and the robust term (the paper's 6.2.3).
    """
    from dataclasses import replace

    values = dict(scenario.servo)
    values.update(servo_values or {})
    values.setdefault("controller.stop_on_convergence", False)
    config = ServoConfig.from_values(values)
    if controller == "modal_plain":
        config.gains = replace(config.gains, adaptive=False, robust=False)
    return config


def make_law(controller: str, config: ServoConfig, graph, goal: Goal, cell, scenario):
    """Return the law a run servoes with, set on its goal (run_scenario's `controller`)."""
    if controller == "cartesian":
        from ...core.runtime.baselines.cartesian import CartesianDiminishingRigidity

        return CartesianDiminishingRigidity(goal.cloud_base, goal.pixels, config.values)
    if controller == "online_basis":
        from ...core.runtime.baselines.online_basis import OnlineBasisModal

        return OnlineBasisModal(cell.object, cell.faces, goal.cloud_base, config.values)
    if controller == "oracle":
        from .oracle import GraspOracle

        return GraspOracle(
            goal.grasp_positions,
            config.values["safety.max_linear_speed"],
            goal_rotations=goal.grasp_rotations if scenario.goal_rotation_rpy else None,
        )
    law = ShapeServo(config, graph)
    law.set_goal(goal.cloud_base)
    return law


def servo_stage(cell, law, controller: str, truth: GroundTruth, real: EffectsRuntime,
                stage: Scenario, rate: float, history: RunHistory, index: int, progress,
                stop_on_convergence: bool) -> float:
    """
    Servo one stage for its duration, a tick per camera frame, into `history`.

    Return the time (s since the run began) at which the law said it converged, nan if never.
    """
    dt = 1.0 / rate
    T_cb = cell.camera_to_base
    k = len(cell.grippers)
    t0 = history["t"][-1] + dt if history["t"] else 0.0
    converge_time = float("nan")
    for step in range(int(round(stage.duration * rate))):
        pts_cam, pix = real.delayed(real.stream(*cell.observe()))
        pts = transform_points(T_cb, pts_cam)
        ee = np.stack([cell.gripper_pose(i) for i in range(k)])
        theta = (float("nan"), float("nan"))
        phase = ""  # the law's phase (controller.law = local_jacobian: probe, step, polish, done)
        if controller in ("cartesian", "online_basis"):
            twists, e_norm, z_norm, holding = law.step(pts, pix, ee)
        elif controller == "oracle":
            grips = cell.grippers
            twists = law.twists([g.position for g in grips], [g.rotation for g in grips])
            holding = ""
            e_norm = z_norm = float("nan")
        else:
            if not law.started:
                law.start(pts, ee, cell.camera.spec.position)
            out = law.step(pts, ee)
            twists, holding, st = out.twists, out.holding, out.state
            e_norm = z_norm = float("nan")
            if st is not None:
                e_norm, z_norm = float(np.linalg.norm(st.e_s)), float(np.linalg.norm(st.z))
                theta = (float(st.theta.min()), float(st.theta.max()))
                phase = st.phase
                if st.converged and np.isnan(converge_time):
                    converge_time = t0 + step * dt
        cell.command(real.actuate(twists, dt))
        history.append(**truth.frame(pts_cam, pix))
        history.append(
            t=t0 + step * dt, stage=index, e_s=e_norm, z=z_norm, theta_min=theta[0],
            theta_max=theta[1], speed=float(np.linalg.norm(twists[:, :3], axis=1).max()),
            angular_speed=float(np.linalg.norm(twists[:, 3:], axis=1).max()), points=len(pts),
            holding=holding, phase=phase,
            grasp=np.array([g.position for g in cell.grippers]).ravel().tolist())
        cell.step(dt)
        progress(history)
        if stop_on_convergence and not np.isnan(converge_time):
            break
    return converge_time


def unturned_cd_mm(cell, goal: Goal, truth: GroundTruth) -> float:
    """
    Return the noise-free surface CD (mm) of the goal's grasp positions held without its turns.

    What the turn adds to the shape: where it is small, no shape servo can tell the gripper's
    orientation (a grasp of a few nodes turns them in place). The cell is back at rest after.
    """
    cell.move_grippers_to(goal.grasp_positions)
    cd = 1e3 * truth.surface.chamfer(cell.x)
    cell.reset()
    return cd
