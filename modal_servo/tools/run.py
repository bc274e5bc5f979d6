"""`modal-servo run`: the closed loop in the core (no DDS) on a simulated scenario."""

from __future__ import annotations

from .support.console import Progress, servo_overrides, write_json

DEFAULT_SCENARIO = "sheet_pull_right"  # the scenario every scenario command starts with
CONTROLLERS = ("modal", "modal_plain", "cartesian", "online_basis")


def add_arguments(parser):
    parser.add_argument("--scenario", default=DEFAULT_SCENARIO)
    parser.add_argument("--controller", default="modal", choices=CONTROLLERS)
    parser.add_argument(
        "--duration", type=float, default=None,
        help="simulated seconds (default: scenario's; a staged task's first stage)"
    )
    parser.add_argument("--json")
    parser.add_argument("--png")


def run(args) -> int:
    from ..sim.cells.loop import run_scenario
    from ..sim.cells.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    if args.duration:
        scenario.duration = args.duration
    bar = Progress(f"{scenario.name} ({args.controller})")

    def progress(fraction, history):
        bar(fraction, f"t={history['t'][-1]:5.1f}s CD={history['cd_mm'][-1]:6.2f}mm")

    result = run_scenario(
        scenario, servo_overrides(args), controller=args.controller, progress=progress
    )
    bar.done()
    summary = result.summary()
    print(format_summary(summary))
    write_json(args.json, summary)
    if args.png:
        from .support.plots import plot_run

        title = f"{scenario.name} ({args.controller})"
        plot_run(result.history, args.png, title, result.goal_cloud, result.final_cloud)
        print(f"report figure: {args.png}")
    return 0


def stage_lines(s: dict) -> list:
    """Return the stage-by-stage CD line of a staged run's summary (run or demo), or none."""
    if len(s["stage_final_true_cd_mm"]) < 2:
        return []
    return ["  stage by stage, to each stage's goal: " + ", ".join(
        f"{a:.2f} -> {b:.2f} mm"
        for a, b in zip(s["stage_initial_true_cd_mm"], s["stage_final_true_cd_mm"])
    )]


def format_summary(s: dict) -> str:
    """Return a run's summary (RunResult.summary()) as the lines `modal-servo run` prints."""
    lines = [
        f"{s['scenario']}: {'converged' if s['converged'] else 'not converged'}"
        + (f" at {s['converge_time_s']:.1f} s" if s["converged"] else ""),
        f"  noise-free surface Chamfer distance {s['initial_true_cd_mm']:.2f} -> "
        f"{s['final_true_cd_mm']:.2f} mm (mesh nodes {s['final_node_cd_mm']:.2f} mm); "
        f"camera cloud's {s['initial_cd_mm']:.2f} -> {s['final_cd_mm']:.2f} mm (per frame "
        f"{s['final_frame_cd_mm']:.2f} mm)",
    ]
    lines += stage_lines(s)
    lines.append(
        f"  grasp error {s['final_grasp_error_mm']:.2f} mm and "
        f"{s['final_turn_error_deg']:.1f} deg, mesh rms {s['final_mesh_rms_mm']:.2f} mm, "
        f"max speed {1e3 * s['max_speed']:.1f} mm/s, {s['steps']} steps in "
        f"{s['wall_seconds']:.1f} s"
    )
    return "\n".join(lines)
