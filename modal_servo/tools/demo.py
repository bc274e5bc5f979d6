"""
`modal-servo demo`.

Runs sim_cell, servo_node and bag_recorder as separate processes over localhost-only DDS; makes the
goal, starts the servo, follows it to convergence, writes the result.
"""

from __future__ import annotations

import tempfile
from pathlib import Path


from ..core.params import NODE_NAME, config_dir, dump_yaml, load_yaml, validate
from ..core.model.frames import quaternion_xyzw
from ..ros.harness.processes import Processes, use_localhost_dds

RECORDED = [
    "points",
    "goal_points",
    f"/{NODE_NAME}/status",
    "/sim_cell/metrics",
]


def demo_arms(scenario) -> list:
    """Return the manipulators of a scenario's cell: [''] for one gripper, else arm0, arm1..."""
    count = len(scenario.make_cell().grippers)
    return [""] if count == 1 else [f"arm{i}" for i in range(count)]


def arm_topics(arms: list) -> list:
    """Return every arm's ee_pose and twist_cmd topics."""
    from ..msgs.messages import arm_topic

    return [arm_topic(a, t) for a in arms for t in ("ee_pose", "twist_cmd")]


def servo_params_file(scenario, overrides: dict, directory: Path) -> Path:
    """Write servo.yaml + the scenario's overrides + the simulated camera's extrinsic."""
    values = load_yaml(config_dir() / "servo.yaml")
    values.update(scenario.servo)
    values["manipulators"] = demo_arms(scenario)
    values.update(overrides)
    T = scenario.make_cell().camera_to_base
    values["frames.camera_to_base"] = [float(v) for v in list(T[:3, 3]) + list(quaternion_xyzw(T))]
    values["frames.camera_frame"] = "camera_optical_frame"
    validate(values)  # a bad override fails here, naming the parameter
    path = directory / "servo_demo.yaml"
    path.write_text(dump_yaml(values))
    return path


def segmenter_params_file(scenario, directory: Path) -> Path:
    """
    Write the segmenter's parameters for the simulated raw scene.

    The crop box is the object's rest bounding box grown by 15 cm, the camera extrinsic the
    simulated camera's, the colour window the simulated object's orange, and the cluster
    tolerance twice the camera lattice's spacing.
    """
    cell = scenario.make_cell()
    T = cell.camera_to_base
    lo, hi = cell.x.min(axis=0) - 0.15, cell.x.max(axis=0) + 0.15
    pose = [float(v) for v in list(T[:3, 3]) + list(quaternion_xyzw(T))]
    values = {"frames.camera_to_base": pose,
              "frames.camera_frame": "camera_optical_frame",
              "crop.min": [float(v) for v in lo], "crop.max": [float(v) for v in hi],
              "colour.enabled": True, "colour.hue_min": 0.03, "colour.hue_max": 0.13,
              "colour.saturation_min": 0.5, "cluster.tolerance": 0.03, "cluster.min_points": 10}
    path = directory / "segmenter_demo.yaml"
    path.write_text(dump_yaml(values, node_name="segmenter"))
    return path


def demo_task(scenario, task: str | None) -> str | None:
    """
    Return the task file task_runner runs for a staged scenario, or None (the demo sequences).

    task: given (--task), 'none', or None: config/tasks/<scenario>.yaml where the scenario is
    staged, that file exists and modal_servo_interfaces is built.
    """
    from ..core.runtime.task import load_task, task_dir
    from ..msgs.typed import TYPED

    if task == "none":
        return None
    if task is None:
        path = task_dir() / f"{scenario.name}.yaml"
        if not (scenario.stages and TYPED and path.is_file()):
            return None
        task = str(path)
    if not TYPED:
        raise ValueError("--task needs modal_servo_interfaces (RunTask): build it with "
                         "modal_servo_interfaces/build.sh, or give --task none")
    return load_task(task).path  # a bad task file fails here, naming the stage and field


def start_stack(scenario, scenario_arg: str, overrides: dict, bag: Path, domain_id=None,
                raw: bool = False, lockstep: bool = False, task: bool = False):
    """
    Start sim_cell, servo_node and bag_recorder (with raw: and the segmenter) on localhost DDS.

    lockstep: the simulation steps once the servo has answered each frame, and the servo ticks on
    each cloud (controller.tick_on_cloud), so that CPU load slows the run down instead of changing
    it. task: task_runner too. Returns (Processes, the servo's params file).
    """
    work = Path(tempfile.mkdtemp(prefix="modal_servo_demo_"))
    env = use_localhost_dds(domain_id)
    if lockstep:
        overrides = {"controller.tick_on_cloud": True, **overrides}
    params = servo_params_file(scenario, overrides, work)
    print(f"  DDS localhost only, ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}; logs in {work}")
    procs = Processes(env, work)
    # sim_cell's clock drives every node (use_sim_time): a step slower than real time slows the
    # loop instead of changing it
    sim_time = ["-p", "use_sim_time:=true"]
    arms = demo_arms(scenario)
    sim = ["--ros-args", "-p", f"scenario:={scenario_arg}", "-p", "clock:=true"]
    sim += ["-p", f"manipulators:=[{', '.join(arms)}]"] if arms != [""] else []
    sim += ["-p", "raw_scene:=true"] if raw else []
    sim += ["-p", "lockstep:=true"] if lockstep else []
    procs.start("sim_cell", "modal_servo.ros.sim_cell_node", *sim)
    if raw:  # the raw scene goes through the segmenter to the servo's points
        seg = segmenter_params_file(scenario, work)
        procs.start("segmenter", "modal_servo.ros.segmenter_node", "--ros-args",
                    "--params-file", str(seg), *sim_time)
    procs.start(
        "servo_node", "modal_servo.ros.servo_node", "--ros-args", "--params-file", str(params),
        *sim_time,
    )
    if task:
        procs.start("task_runner", "modal_servo.ros.task_runner")
    procs.start("bag_recorder", "modal_servo.ros.bag_recorder", "-o", str(bag), *RECORDED,
                *arm_topics(arms),
                "--ros-args", *sim_time)
    return procs, params


def run_demo(*, scenario_name: str, duration: float | None = None, bag: str | None = None,
             raw: bool = False, lockstep: bool = False,
             json_path: str | None = None, png_path: str | None = None,
             full_duration: bool = False, timeout: float | None = None,
             domain_id: int | None = None, task: str | None = None,
             overrides: dict | None = None) -> int:
    """Run the closed-loop demo (sim_cell, servo_node, bag_recorder over localhost DDS)."""
    from .support.console import Progress, write_json as _write_json
    from ..sim.cells.scenario import load_scenario

    scenario = load_scenario(scenario_name)
    task = demo_task(scenario, task)
    if duration:
        scenario.duration = duration
    bag = Path(bag or f"demo_{scenario.name}_bag").resolve()
    if bag.exists():
        import shutil

        shutil.rmtree(bag)
    print(f"demo: {scenario.name} - {scenario.description}{' (lockstep)' if lockstep else ''}")
    if task:
        print(f"  task: {task}, run by task_runner (RunTask)")
    procs, params = start_stack(scenario, scenario_name, overrides or {}, bag, domain_id, raw,
                                lockstep, task=bool(task))
    try:
        from ..ros.harness.demo_driver import drive

        result, history = drive(
            scenario,
            procs,
            # sim_cell runs at 0.1-0.5x real time
            timeout or 8.0 * sum(stage.duration for stage, _ in scenario.stage_plan()) + 60.0,
            Progress,
            stop_when_converged=not full_duration,
            task=task,
        )
    finally:
        procs.stop()
    if bag.is_dir():  # the parameters the run used, for `modal-servo replay` and `report`
        import shutil

        shutil.copy(params, bag / "servo_params.yaml")
    result["bag"] = str(bag)
    print(format_result(scenario.name, result))
    print(f"  bag: {bag}")
    png = png_path or str(bag) + "_report.png"
    if history["t"]:
        from .report import bag_history
        from .support.plots import plot_run

        _, goal, last = bag_history(bag) if bag.is_dir() else (None, None, None)
        plot_run(history, png, f"{scenario.name} over DDS", goal, last)
        print(f"  report: {png}")
    _write_json(json_path, result)
    return 0


def format_result(name: str, result: dict) -> str:
    """Return the lines the demo prints of its result (drive's JSON): the surface CD first."""
    from .run import stage_lines

    lines = [
        f"{name}: {'converged' if result['converged'] else 'not converged'} after "
        f"{result['sim_time_s']:.1f} s simulated ({result['steps']} control steps; stopped by "
        f"{result['stopped_by']})",
        f"  noise-free surface Chamfer distance {result['initial_true_cd_mm']:.2f} -> "
        f"{result['final_true_cd_mm']:.2f} mm (mesh nodes' nearest-vertex CD "
        f"{result['final_node_cd_mm']:.2f} mm); "
        f"grasp error {result['final_grasp_error_mm']:.2f} mm",
    ]
    lines += stage_lines(result)
    lines.append(
        f"  camera cloud's Chamfer distance {result['initial_cd_mm']:.2f} -> "
        f"{result['final_cd_mm']:.2f} mm "
        f"(per-pixel mean of the last frames; per frame {result['final_frame_cd_mm']:.2f} mm)"
    )
    return "\n".join(lines)


def add_arguments(parser):
    from .run import DEFAULT_SCENARIO

    parser.add_argument("--scenario", default=DEFAULT_SCENARIO)
    parser.add_argument("--json", help="write the result JSON here")
    parser.add_argument("--png", default=None, help="report figure (default: next to the bag)")
    parser.add_argument(
        "--bag", default=None, help="bag folder to record (default: ./demo_<scenario>_bag)"
    )
    parser.add_argument(
        "--duration", type=float, default=None, help="simulated seconds (default: scenario's)"
    )
    parser.add_argument("--timeout", type=float, default=None,
                        help="wall-clock limit in seconds (default: 8 x the scenario's duration "
                             "+ 60)")
    parser.add_argument("--raw", action="store_true",
                        help="the raw scene (table, clutter, grippers) through segmenter_node")
    parser.add_argument("--lockstep", action="store_true",
                        help="step the simulation once the servo has answered each frame (the "
                             "servo ticks on each cloud): CPU load slows the run instead of "
                             "changing it")
    parser.add_argument("--full-duration", action="store_true",
                        help="run the whole scenario (default: end 1 s after convergence)")
    parser.add_argument(
        "--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: random 100-199)"
    )
    parser.add_argument("--task", default=None,
                        help="a staged scenario's task file, run by task_runner's RunTask action "
                             "(default: config/tasks/<scenario>.yaml where it exists and "
                             "modal_servo_interfaces is built; 'none': the demo's own "
                             "sequencing)")


def run(args) -> int:
    from .support.console import servo_overrides

    return run_demo(scenario_name=args.scenario, duration=args.duration, bag=args.bag,
                    raw=args.raw, lockstep=args.lockstep,
                    json_path=args.json, png_path=args.png, full_duration=args.full_duration,
                    timeout=args.timeout, domain_id=args.domain_id, task=args.task,
                    overrides=servo_overrides(args))
