"""`modal-servo`: demo, run, study, conditioning, graph, bench, soak, replay, report."""

from __future__ import annotations

import argparse
import sys
import time

from .tools.console import Progress, write_json as _write_json

DEFAULT_SCENARIO = "sheet_pull_right"


def _servo_overrides(args) -> dict:
    """Return flat servo values from args.params (YAML) then args.set (NAME=VALUE), if given."""
    values = {}
    if getattr(args, "params", None):
        from .core.params import load_yaml

        values.update(load_yaml(args.params))
    for item in getattr(args, "set", None) or []:
        import yaml

        name, _, text = item.partition("=")
        values[name.strip()] = yaml.safe_load(text)
    return values


# ---- graph ------------------------------------------------------------------------------------
def cmd_interface(args) -> int:
    from .tools.interface_doc import interface_markdown

    print(interface_markdown(), end="")
    return 0


def cmd_graph(args) -> int:
    from .core.runtime.config import ServoConfig
    from .core.params import load_yaml
    from .core.model.graph import build_graph

    values = load_yaml(args.params) if args.params else {}
    config = ServoConfig.from_values(values)
    t0 = time.perf_counter()
    graph = build_graph(config.graph, use_cache=not args.no_cache)
    summary = graph.summary()
    summary["build_seconds"] = time.perf_counter() - t0
    ev = graph.eigenvalues
    print(
        f"modal graph: {summary['nodes']} nodes ({summary['boundary_nodes']} boundary), "
        f"{summary['tets']} tets, "
        f"{graph.num_modes} modes "
        f"{list(graph.mode_numbers)[:8]}{' ...' if graph.num_modes > 8 else ''}"
    )
    print(f"  size {graph.shape.size} m, squareness {graph.shape.squareness}")
    print(
        f"  eigenvalues: rigid {ev[:min(6, len(ev))].max():.2e} (max), first elastic "
        f"{graph.first_elastic_eigenvalue:.4e}, last {ev[-1]:.4e}"
    )
    print(f"  mean squared boundary edge length dbar = {graph.mean_edge_sqdist:.4f} rad^2")
    print(
        f"  built in {summary['build_seconds'] * 1e3:.1f} ms "
        f"({'cache' if graph.from_cache else 'cold solve'})"
    )
    _write_json(args.json, summary)
    if args.png:
        from .tools.plots import plot_graph

        plot_graph(graph, args.png)
        print(f"  figure: {args.png}")
    return 0


# ---- run (core loop, no DDS) -------------------------------------------------------------------
def cmd_run(args) -> int:
    from .sim.cells.loop import run_scenario
    from .sim.cells.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    if args.duration:
        scenario.duration = args.duration
    bar = Progress(f"{scenario.name} ({args.controller})")

    def progress(fraction, history):
        bar(fraction, f"t={history['t'][-1]:5.1f}s CD={history['cd_mm'][-1]:6.2f}mm")

    result = run_scenario(
        scenario, _servo_overrides(args), controller=args.controller, progress=progress
    )
    bar.done()
    summary = result.summary()
    _print_summary(summary)
    _write_json(args.json, summary)
    if args.png:
        from .tools.plots import plot_run

        plot_run(
            result.history,
            args.png,
            f"{scenario.name} ({args.controller})",
            result.goal_cloud,
            result.final_cloud,
        )
        print(f"report figure: {args.png}")
    return 0


def _print_summary(s: dict):
    print(
        f"{s['scenario']}: {'converged' if s['converged'] else 'not converged'}"
        + (f" at {s['converge_time_s']:.1f} s" if s["converged"] else "")
    )
    print(
        f"  noise-free surface Chamfer distance {s['initial_true_cd_mm']:.2f} -> "
        f"{s['final_true_cd_mm']:.2f} mm (mesh nodes {s['final_node_cd_mm']:.2f} mm); "
        f"camera cloud's {s['initial_cd_mm']:.2f} -> {s['final_cd_mm']:.2f} mm (per frame "
        f"{s['final_frame_cd_mm']:.2f} mm)"
    )
    if len(s["stage_final_true_cd_mm"]) > 1:
        print("  stage by stage, to each stage's goal: " + ", ".join(
            f"{a:.2f} -> {b:.2f} mm"
            for a, b in zip(s["stage_initial_true_cd_mm"], s["stage_final_true_cd_mm"])
        ))
    print(
        f"  grasp error {s['final_grasp_error_mm']:.2f} mm and "
        f"{s['final_turn_error_deg']:.1f} deg, mesh rms {s['final_mesh_rms_mm']:.2f} mm, "
        f"max speed {1e3 * s['max_speed']:.1f} mm/s, {s['steps']} steps in "
        f"{s['wall_seconds']:.1f} s"
    )


# ---- study ------------------------------------------------------------------------------------
def cmd_study(args) -> int:
    from .tools.study import run_studies

    return run_studies(only=args.only, quick=args.quick, seeds=args.seeds, json_path=args.json,
                       png_path=args.png, overrides=_servo_overrides(args))


# ---- conditioning (simulation: can the features see the goal, does the law converge) -----------
def cmd_conditioning(args) -> int:
    import numpy as np

    from .sim.cells.jacobian import measure_conditioning
    from .sim.cells.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    bar = Progress(f"{scenario.name} conditioning")
    result = measure_conditioning(scenario, _servo_overrides(args), progress=bar)
    bar.done()
    ev = result.loop_eigenvalues
    print(
        f"{scenario.name}: feature Jacobian at the goal, {result.jacobian.shape[0]} features x "
        f"{result.jacobian.shape[1]} grasp coordinates"
    )
    print(
        f"  seen per cm of grasp motion, in frames' noise (weakest last): "
        f"{np.array2string(result.snr_per_cm, precision=2)}"
    )
    print(
        "  weakest motion (per grasp point, base frame): "
        f"{np.array2string(result.weakest_motion, precision=2)}"
    )
    print(
        f"  closed-loop rates of the paper's law, real part / largest |eigenvalue|: "
        f"{np.array2string(ev.real / np.abs(ev).max(), precision=4)}"
    )
    if ev.real.min() <= 0:
        print("  a rate <= 0: the law does not converge along that direction")
    _write_json(args.json, result.summary())
    return 0


# ---- sweep (randomized cells, core loop) -------------------------------------------------------
def cmd_sweep(args) -> int:
    from .tools.sweep import format_tables, run_sweep, shipped_values, write_outputs

    if args.runs is not None and args.runs < 1:
        raise ValueError("--runs must be at least 1")
    runs = args.runs or (6 if args.quick else 60)
    duration = args.duration or (12.0 if args.quick else 20.0)
    values = shipped_values()
    values.update(_servo_overrides(args))
    bar = Progress(f"sweep ({runs} cells, {duration:.0f} s each)")

    def progress(fraction, record):
        d = record["draw"]
        text = f"last: run {d['run']} {d['kind']}{d['points']} " + (
            "error" if "error" in record else f"tail CD {record['tail_cd_mm']:.2f} mm"
        )
        bar(fraction, text)

    summary, records = run_sweep(
        runs, args.seed, duration, values, workers=args.workers, progress=progress,
        oracle=args.oracle, turn_share=args.turn_share, cells=args.cells, cluster=args.cluster,
    )
    bar.done()
    print(format_tables(summary, records))
    write_outputs(summary, records, args.json, args.png)
    for path in (args.json, args.png):
        if path:
            print(f"wrote {path}")
    return 0


# ---- demo, bench, replay, report: in their own modules ------------------------------------------
def cmd_demo(args) -> int:
    from .tools.demo import run_demo

    return run_demo(scenario_name=args.scenario, duration=args.duration, bag=args.bag,
                    raw=args.raw, lockstep=args.lockstep,
                    json_path=args.json, png_path=args.png, full_duration=args.full_duration,
                    timeout=args.timeout, domain_id=args.domain_id, task=args.task,
                    overrides=_servo_overrides(args))


def cmd_bench(args) -> int:
    from .tools.bench import run_bench

    return run_bench(quick=args.quick, json_path=args.json, dds=args.dds, record=args.record,
                     record_minutes=args.record_minutes)


def cmd_soak(args) -> int:
    from .tools.soak import run_soak

    return run_soak(scenario_name=args.scenario, minutes=args.minutes, bag=args.bag,
                    json_path=args.json, domain_id=args.domain_id)


def cmd_replay(args) -> int:
    from .tools.replay import run_replay

    return run_replay(bag=args.bag, tick=args.tick, compare=args.compare, json_path=args.json,
                      overrides=_servo_overrides(args))


def cmd_report(args) -> int:
    from .tools.report import run_report

    return run_report(bag=args.bag, png_path=args.png)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="modal-servo", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    def servo_args(sp):
        sp.add_argument(
            "--params",
            help="servo parameters YAML (modal_servo: ros__parameters: ..., as config/servo.yaml)",
        )
        sp.add_argument(
            "--set", action="append", metavar="NAME=VALUE", help="override one servo parameter"
        )

    sp = sub.add_parser(
        "demo", help="closed-loop demo over DDS: sim_cell + servo_node + bag_recorder"
    )
    sp.add_argument("--scenario", default=DEFAULT_SCENARIO)
    sp.add_argument("--json", help="write the result JSON here")
    sp.add_argument("--png", default=None, help="report figure (default: next to the bag)")
    sp.add_argument(
        "--bag", default=None, help="bag folder to record (default: ./demo_<scenario>_bag)"
    )
    sp.add_argument(
        "--duration", type=float, default=None, help="simulated seconds (default: scenario's)"
    )
    sp.add_argument("--timeout", type=float, default=None,
                    help="wall-clock limit in seconds (default: 8 x the scenario's duration + 60)")
    sp.add_argument("--raw", action="store_true",
                    help="the raw scene (table, clutter, grippers) through segmenter_node")
    sp.add_argument("--lockstep", action="store_true",
                    help="step the simulation once the servo has answered each frame (the servo "
                         "ticks on each cloud): CPU load slows the run instead of changing it")
    sp.add_argument(
        "--full-duration",
        action="store_true",
        help="run the whole scenario (default: end 1 s after convergence)",
    )
    sp.add_argument(
        "--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: random 100-199)"
    )
    sp.add_argument("--task", default=None,
                    help="a staged scenario's task file, run by task_runner's RunTask action "
                         "(default: config/tasks/<scenario>.yaml where it exists and "
                         "modal_servo_interfaces is built; 'none': the demo's own sequencing)")
    servo_args(sp)
    sp.set_defaults(func=cmd_demo)

    sp = sub.add_parser("run", help="closed loop in the core (no DDS) on a simulated scenario")
    sp.add_argument("--scenario", default=DEFAULT_SCENARIO)
    sp.add_argument(
        "--controller",
        default="modal",
        choices=["modal", "modal_plain", "cartesian", "online_basis"],
    )
    sp.add_argument(
        "--duration", type=float, default=None,
        help="simulated seconds (default: scenario's; a staged task's first stage)"
    )
    sp.add_argument("--json")
    sp.add_argument("--png")
    servo_args(sp)
    sp.set_defaults(func=cmd_run)

    sp = sub.add_parser("study", help="the paper's simulation studies (Section 6) as a table")
    sp.add_argument("--json")
    sp.add_argument("--png", default="study.png")
    sp.add_argument("--quick", action="store_true", help="shorter runs (CI)")
    sp.add_argument("--only", nargs="*", help="study ids to run (1-6)")
    sp.add_argument(
        "--seeds",
        type=int,
        default=1,
        help="run every case with this many noise and sampling seeds; the table gives the "
        "mean and its 95 %% interval (Student t; the JSON also has the range; default 1: seed 0)",
    )
    servo_args(sp)  # applied to every case, over its own settings
    sp.set_defaults(func=cmd_study)

    sp = sub.add_parser(
        "sweep",
        help="the shipped defaults on randomized simulated cells (object, camera, "
        "point stream, latency, robot lag): success rate, runaways, tail CD",
    )
    sp.add_argument(
        "--runs", type=int, default=None, help="number of cells (default 60; --quick: 6)"
    )
    sp.add_argument(
        "--seed", type=int, default=0, help="seed of the draws (same seed, same cells)"
    )
    sp.add_argument(
        "--duration",
        type=float,
        default=None,
        help="simulated seconds per run (default 20; " "--quick: 12)",
    )
    sp.add_argument("--quick", action="store_true", help="6 short runs (a few minutes)")
    sp.add_argument(
        "--oracle",
        action="store_true",
        help="also move each cell's grasps straight to their goal (simulation truth) and report "
        "which goals grasp positions alone can reach (twice the time)",
    )
    sp.add_argument("--workers", type=int, default=2, help="processes running cells in parallel "
                    "(here, or in --cluster local)")
    sp.add_argument("--cluster", default=None, metavar="ADDRESS",
                    help="run the cells on a Dask distributed scheduler (tcp://host:8786) or "
                    "'local' (a Dask cluster of --workers processes here); default: a process "
                    "pool here")
    sp.add_argument("--turn-share", type=float, default=None,
                    help="share of cells whose goal also turns the grippers (default 1/3; 0: "
                    "translations only, as before turns were drawn)")
    sp.add_argument("--cells", choices=("mixed", "roll"), default="mixed",
                    help="mixed: every object, 1-3 grasps (default); roll: sheets held across "
                    "their free end, turned 10-30 degrees about their long axis and moved")
    sp.add_argument("--json")
    sp.add_argument("--png")
    servo_args(sp)
    sp.set_defaults(func=cmd_sweep)

    sp = sub.add_parser(
        "conditioning",
        help="simulation: how well the features see the goal and how fast "
        "the paper's law converges along each grasp motion",
    )
    sp.add_argument("--scenario", default=DEFAULT_SCENARIO)
    sp.add_argument("--json")
    servo_args(sp)
    sp.set_defaults(func=cmd_conditioning)

    sp = sub.add_parser("interface", help="servo_node's topics, services and parameters as "
                        "Markdown (docs/interface.md)")
    sp.set_defaults(func=cmd_interface)

    sp = sub.add_parser("graph", help="build (or load) a modal graph and print its summary")
    sp.add_argument("--params", help="servo parameters YAML")
    sp.add_argument("--json")
    sp.add_argument("--png")
    sp.add_argument("--no-cache", action="store_true")
    sp.set_defaults(func=cmd_graph)

    sp = sub.add_parser("bench", help="per-stage latency benchmark")
    sp.add_argument("--json")
    sp.add_argument("--quick", action="store_true")
    sp.add_argument("--dds", action="store_true", help="also measure end-to-end latency over DDS")
    sp.add_argument(
        "--record",
        action="store_true",
        help="also count bag_recorder's drops: 300-point clouds for --record-minutes, 640x480 for "
             "30 s",
    )
    sp.add_argument("--record-minutes", type=float, default=10.0)
    sp.set_defaults(func=cmd_bench)

    sp = sub.add_parser(
        "soak", help="the demo stack for many minutes, the scenario looping (benchmark)"
    )
    sp.add_argument("--scenario", default=DEFAULT_SCENARIO)
    sp.add_argument("--minutes", type=float, default=20.0)
    sp.add_argument("--bag", default=None, help="bag folder (default: ./soak_<scenario>_bag)")
    sp.add_argument("--json")
    sp.add_argument("--domain-id", type=int, default=None)
    sp.set_defaults(func=cmd_soak)

    sp = sub.add_parser("replay", help="run the servo core offline over a bag")
    sp.add_argument("bag")
    sp.add_argument("--json")
    sp.add_argument(
        "--compare", action="store_true", help="compare with the twists recorded in the bag"
    )
    sp.add_argument(
        "--tick",
        choices=("auto", "status", "cloud"),
        default="auto",
        help="tick on servo_node's recorded inputs (status), once per cloud (cloud), or status "
        "when the bag has them (auto)",
    )
    servo_args(sp)
    sp.set_defaults(func=cmd_replay)

    sp = sub.add_parser("report", help="the paper's figures for a recorded run")
    sp.add_argument("bag")
    sp.add_argument("--png", required=True)
    sp.set_defaults(func=cmd_report)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except (ValueError, FileNotFoundError) as exc:
        print(f"modal-servo {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
