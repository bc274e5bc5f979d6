"""
Staged tasks (the paper's 7.3.5 and 7.3.6): a task file is a list of stages, run in order.

Each stage has its own goal, its own grasps and its own hold. The servo starts again at every
stage, from the shape the object has then: its graph and its grasps are made anew (one
ServoToShape run per stage; task_runner sequences them). A stage is:

    - name: arch                       # default "stage N"
      description: the pulled edge fixed where it is; the gripper on the middle of the sheet
      goal: {topic: true}              # the newest goal on goal_points no earlier stage used
      # goal: {topic: true, request: /sim_cell/make_goal}   ... after calling a Trigger for it
      # goal: {file: arch.ply}         # a goal file (PLY, PCD, .npy; relative: goal.store)
      # goal: {capture: true}          # the shape shown now (servo_node ~/capture_goal),
      #                                  captured before the regrasp
      regrasp: operator                # wait for task_runner's ~/regrasped (a person regrasps)
      # regrasp: {service: /sim_cell/next_stage}   the cell regrasps (a Trigger)
      # regrasp: none                  # the default for the first stage
      parameters: {frames.grasp_offset: [0.0, 0.0, 0.1]}   # servo_node's, for this stage
      tolerance: 0.002                 # m; also done once the seen CD is this close (0: off)
      timeout: 60.0                    # s of servoing before the stage aborts (0: none)

Pure Python: the file is read and checked here, every error naming the stage and the field.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..params import ConfigError, config_dir, named_yaml, validate

GOAL_KINDS = ("topic", "file", "capture")
STAGE_KEYS = {"name", "description", "goal", "regrasp", "parameters", "tolerance", "timeout"}


@dataclass(frozen=True)
class Stage:
    """One stage of a task: where its goal comes from, who regrasps, how long it may servo."""

    name: str
    goal: str  # topic, file or capture
    description: str = ""
    goal_file: str = ""  # goal == file: the file
    goal_request: str = ""  # goal == topic: a Trigger service that makes the goal appear
    regrasp: str = "none"  # none, operator or service
    regrasp_service: str = ""  # regrasp == service: the Trigger service
    parameters: dict = field(default_factory=dict)  # servo_node parameters set before the stage
    tolerance: float = 0.0  # m
    timeout: float = 0.0  # s


@dataclass(frozen=True)
class Task:
    name: str
    stages: tuple
    description: str = ""
    path: str = ""


def task_dir() -> Path:
    """Return config/tasks of the package (config_dir)."""
    return config_dir() / "tasks"


def task_names() -> list[str]:
    return sorted(p.stem for p in task_dir().glob("*.yaml"))


def load_task(name_or_path: str) -> Task:
    """Read and check a task file; a bare name is config/tasks/<name>.yaml. Raises ConfigError."""
    path, doc = named_yaml(name_or_path, task_dir(), "task")
    return task_from_dict(doc or {}, default_name=path.stem, path=str(path))


def task_from_dict(doc, default_name: str = "task", path: str = "") -> Task:
    """Check a task's dict (a task file's content) and return the Task."""
    where = f"task {path or default_name}"
    if not isinstance(doc, dict) or not isinstance(doc.get("stages"), list) or not doc["stages"]:
        raise ConfigError(f"{where}: needs 'stages', a non-empty list")
    unknown = sorted(set(doc) - {"name", "description", "stages"})
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(unknown)}")
    stages = tuple(_stage(s, i, where) for i, s in enumerate(doc["stages"]))
    return Task(str(doc.get("name", default_name)), stages, str(doc.get("description", "")),
                path)


def _stage(doc, index: int, where: str) -> Stage:
    here = f"{where}, stage {index + 1}"
    if not isinstance(doc, dict):
        raise ConfigError(f"{here}: must be a map")
    unknown = sorted(set(doc) - STAGE_KEYS)
    if unknown:
        raise ConfigError(f"{here}: unknown key(s) {', '.join(unknown)}; "
                          f"known: {', '.join(sorted(STAGE_KEYS))}")
    kw = {"name": str(doc.get("name", f"stage {index + 1}")),
          "description": str(doc.get("description", ""))}
    goal = doc.get("goal")
    kinds = [k for k in GOAL_KINDS if isinstance(goal, dict) and goal.get(k)]
    if len(kinds) != 1 or set(goal) - {*GOAL_KINDS, "request"}:
        raise ConfigError(f"{here}: 'goal' must be one of {{topic: true}}, {{file: PATH}} or "
                          f"{{capture: true}}; got {goal!r}")
    kw["goal"] = kinds[0]
    if kinds[0] == "file":
        if not isinstance(goal["file"], str):
            raise ConfigError(f"{here}: goal.file must be a path, got {goal['file']!r}")
        kw["goal_file"] = goal["file"]
    if "request" in goal:
        if kinds[0] != "topic" or not _is_service(goal["request"]):
            raise ConfigError(f"{here}: goal.request is a Trigger service name beside "
                              f"goal.topic, got {goal['request']!r}")
        kw["goal_request"] = goal["request"]
    regrasp = doc.get("regrasp", "none" if index == 0 else "operator")
    if isinstance(regrasp, dict) and set(regrasp) == {"service"} and \
            _is_service(regrasp["service"]):
        kw["regrasp"], kw["regrasp_service"] = "service", regrasp["service"]
    elif regrasp in ("none", "operator", None):
        kw["regrasp"] = regrasp or "none"
    else:
        raise ConfigError(f"{here}: 'regrasp' must be none, operator or {{service: NAME}}; "
                          f"got {regrasp!r}")
    parameters = doc.get("parameters", {}) or {}
    if not isinstance(parameters, dict):
        raise ConfigError(f"{here}: 'parameters' must be a map of servo_node parameters")
    try:
        checked = validate(parameters)  # ranges and types; numbers made floats where they are
    except ConfigError as exc:
        raise ConfigError(f"{here}: parameters: {exc}") from exc
    kw["parameters"] = {name: checked[name] for name in parameters}
    for key in ("tolerance", "timeout"):
        value = doc.get(key, 0.0)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0:
            raise ConfigError(f"{here}: '{key}' must be a number >= 0, got {value!r}")
        kw[key] = float(value)
    return Stage(**kw)


def _is_service(name) -> bool:
    return isinstance(name, str) and bool(name.strip()) and " " not in name
