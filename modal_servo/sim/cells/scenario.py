"""
Scenarios.

The files config/scenarios/*.yaml describe an object, a camera, a goal made the paper's way (move
the grasp to a target, record the cloud, return to rest), disturbances and servo overrides, and
for a staged task (paper 7.3.5) the later stages: a new hold, a new goal, the servo started again.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..physics.camera import CameraSpec
from ..physics.cell import Event, SimulatedCell
from ..physics.objects import make_object


def scenario_dir() -> Path:
    """Return $MODAL_SERVO_SCENARIOS if set, else config/scenarios of the package (config_dir)."""
    import os

    from ...core.params import config_dir

    given = os.environ.get("MODAL_SERVO_SCENARIOS", "")
    if given:
        if not Path(given).is_dir():
            raise FileNotFoundError(f"MODAL_SERVO_SCENARIOS={given} is not a folder")
        return Path(given)
    return config_dir() / "scenarios"


@dataclass
class Scenario:
    name: str
    description: str = ""
    object: dict = field(default_factory=lambda: {"kind": "sheet"})
    camera: dict = field(default_factory=dict)
    goal_translation: list = field(
        default_factory=lambda: [[0.0, 0.03, 0.0]]
    )  # per grasp point, m, base
    goal_rotation_rpy: list | None = None  # per grasp point, rad
    goal_frames: int = 10  # goal cloud = per-pixel mean depth over this many frames
    duration: float = 30.0  # s of simulated time
    servo: dict = field(default_factory=dict)  # servo parameter overrides (dotted names)
    events: list = field(default_factory=list)
    goal_events: list = field(
        default_factory=list
    )  # pushes held while the goal is recorded (unreachable goals)
    reachable: bool = True
    formulation: str = "neohookean"
    seed: int = 0
    solver_tolerance: float = 5e-5  # m, FEM Newton step at which equilibrium is reached
    stages: list = field(default_factory=list)  # later stages of a staged task (STAGE_KEYS)

    @classmethod
    def from_dict(cls, d: dict) -> "Scenario":
        goal = d.get("goal", {})
        known = {
            "name",
            "description",
            "object",
            "camera",
            "goal",
            "goal_frames",
            "duration",
            "servo",
            "events",
            "goal_events",
            "reachable",
            "formulation",
            "seed",
            "stages",
        }
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"scenario {d.get('name', '?')}: unknown keys {sorted(unknown)}")
        for i, stage in enumerate(d.get("stages", [])):
            wrong = set(stage) - STAGE_KEYS
            if wrong or "grasp_at" not in stage:
                raise ValueError(
                    f"scenario {d['name']}: stages[{i}] needs grasp_at and takes only "
                    f"{sorted(STAGE_KEYS)}; got {sorted(stage)}"
                )
        return cls(
            name=d["name"],
            description=d.get("description", ""),
            object=dict(d.get("object", {"kind": "sheet"})),
            camera=dict(d.get("camera", {})),
            goal_translation=goal.get("translation", [[0.0, 0.03, 0.0]]),
            goal_rotation_rpy=goal.get("rotation_rpy"),
            goal_frames=int(d.get("goal_frames", 10)),
            duration=float(d.get("duration", 30.0)),
            servo=dict(d.get("servo", {})),
            events=list(d.get("events", [])),
            goal_events=list(d.get("goal_events", [])),
            reachable=bool(d.get("reachable", True)),
            formulation=d.get("formulation", "neohookean"),
            seed=int(d.get("seed", 0)),
            stages=[dict(stage) for stage in d.get("stages", [])],
        )

    def stage_plan(self) -> list:
        """
        Return the stages as (scenario of the stage's goal and duration, hold change or None).

        The first stage is this scenario with no hold change; each later one is a dict of
        SimulatedCell.begin_stage's arguments.
        """
        plan = [(replace(self, stages=[]), None)]
        for stage in self.stages:
            goal = stage.get("goal", {})
            plan.append((
                replace(
                    self,
                    description=stage.get("description", ""),
                    goal_translation=goal.get("translation", [[0.0, 0.0, 0.0]]),
                    goal_rotation_rpy=goal.get("rotation_rpy"),
                    duration=float(stage.get("duration", self.duration)),
                    events=list(stage.get("events", [])),
                    stages=[],
                ),
                {
                    "grasp_at": stage["grasp_at"],
                    "fix_grasped": bool(stage.get("fix_grasped", True)),
                    "events": make_events(stage.get("events", [])),
                },
            ))
        return plan

    def make_cell(self, seed: int | None = None) -> SimulatedCell:
        obj_kw = dict(self.object)
        kind = obj_kw.pop("kind")
        obj = make_object(kind, **obj_kw)
        cam_kw = {k: tuple(v) if isinstance(v, list) else v for k, v in self.camera.items()}
        return SimulatedCell(
            obj,
            CameraSpec(**cam_kw),
            formulation=self.formulation,
            seed=self.seed if seed is None else seed,
            events=make_events(self.events),
            solver_tolerance=self.solver_tolerance,
        )

    def goal_poses(self, cell: SimulatedCell):
        """Target gripper positions (k, 3) and rotations (k, 3, 3) or None."""
        from scipy.spatial.transform import Rotation

        start = np.array([g.position for g in cell.grippers])
        trans = np.asarray(self.goal_translation, float).reshape(-1, 3)
        if len(trans) != len(start):
            raise ValueError(
                f"scenario {self.name}: goal.translation has {len(trans)} rows for "
                f"{len(start)} grasp points"
            )
        rots = None
        if self.goal_rotation_rpy is not None:
            rpy = np.asarray(self.goal_rotation_rpy, float).reshape(-1, 3)
            rots = [Rotation.from_euler("xyz", r).as_matrix() for r in rpy]
        return start + trans, rots


STAGE_KEYS = {"description", "grasp_at", "fix_grasped", "goal", "duration", "events"}


def make_events(specs: list) -> list:
    return [
        Event(**{k: tuple(v) if isinstance(v, list) else v for k, v in e.items()}) for e in specs
    ]


def scenario_names() -> list[str]:
    return sorted(p.stem for p in scenario_dir().glob("*.yaml"))


def load_scenario(name_or_path: str) -> Scenario:
    """Read a scenario file; a bare name is config/scenarios/<name>.yaml. Raises ConfigError."""
    from ...core.params import named_yaml

    return Scenario.from_dict(named_yaml(name_or_path, scenario_dir(), "scenario")[1])
