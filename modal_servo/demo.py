"""
`modal-servo demo`.

Runs sim_cell, servo_node and bag_recorder as separate processes over localhost-only DDS; makes the
goal, starts the servo, follows it to convergence, writes the result.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path


from .config import NODE_NAME, config_dir, dump_yaml, load_yaml, validate
from .frames import quaternion_xyzw

RECORDED = [
    "points",
    "ee_pose",
    "twist_cmd",
    "goal_points",
    f"/{NODE_NAME}/status",
    "/sim_cell/metrics",
]


def dds_env(domain_id: int | None = None) -> dict:
    """Environment that keeps DDS on this host, with its own domain id."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain_id if domain_id is not None else random.randint(100, 199))
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def use_localhost_dds(domain_id: int | None = None, keep_existing: bool = False) -> dict:
    """
    dds_env, applied to this process too (its own rclpy node joins the same domain).

    With keep_existing, an ROS_DOMAIN_ID already set wins over domain_id.
    """
    if keep_existing and os.environ.get("ROS_DOMAIN_ID"):
        domain_id = int(os.environ["ROS_DOMAIN_ID"])
    env = dds_env(domain_id)
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID")})
    return env


def servo_params_file(scenario, overrides: dict, directory: Path) -> Path:
    """Write servo.yaml + the scenario's overrides + the simulated camera's extrinsic."""
    values = load_yaml(config_dir() / "servo.yaml")
    values.update(scenario.servo)
    values.update(overrides)
    T = scenario.make_cell().camera_to_base
    values["frames.camera_to_base"] = [float(v) for v in list(T[:3, 3]) + list(quaternion_xyzw(T))]
    values["frames.camera_frame"] = "camera_optical_frame"
    validate(values)  # a bad override fails here, naming the parameter
    path = directory / "servo_demo.yaml"
    path.write_text(dump_yaml(values))
    return path


class Processes:
    """Child processes that are stopped (SIGINT, then SIGKILL) on exit."""

    def __init__(self, env, log_dir: Path):
        self.env, self.log_dir, self.procs = env, log_dir, []

    def start(self, name: str, module: str, *args: str):
        log = open(self.log_dir / f"{name}.log", "w")
        proc = subprocess.Popen(
            [sys.executable, "-m", module, *args],
            env=self.env,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        self.procs.append((name, proc, log))
        return proc

    def check(self):
        for name, proc, _ in self.procs:
            if proc.poll() is not None:
                tail = (self.log_dir / f"{name}.log").read_text()[-2000:]
                raise RuntimeError(f"{name} exited with code {proc.returncode}:\n{tail}")

    def stop(self, timeout: float = 10.0):
        for _, proc, _ in reversed(self.procs):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + timeout
        for _, proc, log in reversed(self.procs):
            try:
                proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            log.close()


def start_stack(scenario, scenario_arg: str, overrides: dict, bag: Path, domain_id=None):
    """
    Start sim_cell, servo_node and bag_recorder as processes on localhost DDS.

    Returns (Processes, the servo's params file).
    """
    work = Path(tempfile.mkdtemp(prefix="modal_servo_demo_"))
    env = use_localhost_dds(domain_id)
    params = servo_params_file(scenario, overrides, work)
    print(f"  DDS localhost only, ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}; logs in {work}")
    procs = Processes(env, work)
    procs.start(
        "sim_cell",
        "modal_servo.nodes.sim_cell_node",
        "--ros-args",
        "-p",
        f"scenario:={scenario_arg}",
    )
    procs.start(
        "servo_node", "modal_servo.nodes.servo_node", "--ros-args", "--params-file", str(params)
    )
    procs.start("bag_recorder", "modal_servo.nodes.bag_recorder", "-o", str(bag), *RECORDED)
    return procs, params


def run_demo(args) -> int:
    from .console import Progress, servo_overrides as _servo_overrides, write_json as _write_json
    from .sim.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    if args.duration:
        scenario.duration = args.duration
    bag = Path(args.bag or f"demo_{scenario.name}_bag").resolve()
    if bag.exists():
        import shutil

        shutil.rmtree(bag)
    print(f"demo: {scenario.name} - {scenario.description}")
    procs, params = start_stack(
        scenario, args.scenario, _servo_overrides(args), bag, args.domain_id
    )
    try:
        from .nodes.demo_driver import drive

        result, history = drive(
            scenario,
            procs,
            args.timeout or 3.0 * scenario.duration + 60.0,
            Progress,
            stop_when_converged=not args.full_duration,
        )
    finally:
        procs.stop()
    if bag.is_dir():  # the parameters the run used, for `modal-servo replay` and `report`
        import shutil

        shutil.copy(params, bag / "servo_params.yaml")
    result["bag"] = str(bag)
    print(
        f"{scenario.name}: {'converged' if result['converged'] else 'not converged'} after "
        f"{result['sim_time_s']:.1f} s simulated ({result['steps']} control steps)"
    )
    print(
        f"  noise-free surface Chamfer distance {result['initial_true_cd_mm']:.2f} -> "
        f"{result['final_true_cd_mm']:.2f} mm; grasp error {result['final_grasp_error_mm']:.2f} mm"
    )
    print(
        f"  camera cloud's Chamfer distance {result['initial_cd_mm']:.2f} -> "
        f"{result['final_cd_mm']:.2f} mm "
        f"(per-pixel mean of the last frames; per frame {result['final_frame_cd_mm']:.2f} mm)"
    )
    print(f"  bag: {bag}")
    png = args.png or str(bag) + "_report.png"
    if history["t"]:
        from .bag.report import bag_history
        from .plots import plot_run

        _, goal, last = bag_history(bag) if bag.is_dir() else (None, None, None)
        plot_run(history, png, f"{scenario.name} over DDS", goal, last)
        print(f"  report: {png}")
    _write_json(args.json, result)
    return 0
