"""
`modal-servo sweep`: the shipped servo defaults on randomized simulated cells.

Each run draws a cell (sim/cells/random_cell.py), makes a reachable goal the paper's way, and
runs the core loop with config/servo.yaml as shipped, changing only what a user sets for a cell:
the frames (here the camera pose, known exactly), the rate and the speed cap. The score of a run
is the noise-free surface Chamfer distance (simulation truth), never the noisy cloud's.
"""

from __future__ import annotations

import time

import numpy as np

from .support.plots import pyplot

SUCCESS_CD_MM = 2.0  # success: median noise-free surface CD over the tail <= this
TAIL_S = 5.0  # s, the tail over which a run is judged
RUNAWAY_MM = 10.0  # a manipulation point ever this much further from its goal than at the start
TURN_RUNAWAY_DEG = 10.0  # a gripper ever this much further from its goal's orientation
POINT_SHARES = (0.5, 0.25, 0.25)  # share of runs with 1, 2, 3 grasp points
CELLS = ("mixed", "roll")  # the sweep's cell classes: see plan_draws


def plan_draws(
    runs: int, seed: int, duration: float, turn_share: float | None = None, cells: str = "mixed"
) -> list[dict]:
    """
    Draw `runs` cells from one seed; grasp-point counts in POINT_SHARES, interleaved.

    turn_share: share of cells whose goal also turns the grippers (default TURN_SHARE).
    cells: "mixed" (every object, 1-3 grasps) or "roll" (sheets held across their free end and
    turned about their long axis: random_cell.draw_roll_cell).
    """
    from ..sim.cells.random_cell import TURN_SHARE, draw_cell, draw_roll_cell

    if cells not in CELLS:
        raise ValueError(f"cells must be one of {CELLS}, got {cells!r}")
    share = TURN_SHARE if turn_share is None else turn_share
    rng = np.random.default_rng(seed)
    if cells == "roll":
        return [dict(draw_roll_cell(rng, duration), run=j) for j in range(runs)]
    counts = np.round(np.cumsum(POINT_SHARES) * runs).astype(int)
    points = [1 + int(np.searchsorted(counts, i, side="right")) for i in range(runs)]
    order = np.argsort([(i * 0.618034) % 1.0 for i in range(runs)], kind="stable")
    return [
        dict(draw_cell(rng, points[i], duration, share), run=int(j)) for j, i in enumerate(order)
    ]


def run_one(draw: dict, servo_values: dict, oracle: bool = False) -> dict:
    """
    One sweep run: the draw's cell with `servo_values`.

    Returns the run's record (JSON-ready). oracle: also run the cell with the grasps moved straight
    to their goal positions (sim/cells/oracle.py) and record its tail CD: is the goal reachable
    at all?
    """
    from ..core.model.features import FeatureError
    from ..sim.physics.fem import InversionError
    from ..sim.cells.loop import run_scenario
    from ..sim.cells.random_cell import cell_from_draw

    draw = dict(draw)
    values = dict(servo_values)
    values["safety.max_linear_speed"] = draw["max_linear_speed"]
    values["controller.rotation"] = bool(draw.get("goal_turn"))  # as a user sets it for a turn
    values["controller.stop_on_convergence"] = values.get("controller.stop_on_convergence", True)
    t0 = time.perf_counter()
    for _ in range(4):  # a goal the object cannot take without tearing: a smaller move
        scenario, effects = cell_from_draw(draw)
        try:
            result = run_scenario(scenario, values, effects=effects)
            break
        except InversionError:
            draw["goal_translation"] = (0.6 * np.asarray(draw["goal_translation"])).tolist()
        except FeatureError as exc:  # e.g. the camera sees too little of the object to start
            return {"draw": draw, "error": f"servo could not start: {exc}"}
        except (
            Exception
        ) as exc:  # noqa: BLE001 - one broken cell must not end a long sweep; it is reported
            return {"draw": draw, "error": f"{type(exc).__name__}: {exc}"}
    else:
        return {"draw": draw, "error": "goal not reachable without inverting the mesh"}
    record = dict(score_run(result), draw=draw)
    if oracle:
        truth = score_run(run_scenario(scenario, values, controller="oracle", effects=effects))
        record["oracle_tail_cd_mm"] = truth["tail_cd_mm"]
        record["reachable"] = truth["success"]
    return dict(record, wall_seconds=time.perf_counter() - t0)


def score_run(result) -> dict:
    """Per-run metrics of a RunResult (see docs/results.md, the sweep); distances in mm."""
    h = result.history
    t = np.asarray(h["t"])
    cd = np.asarray(h["true_cd_mm"])
    tail = t >= t[-1] - TAIL_S
    grasp = np.asarray(h["grasp"]).reshape(len(t), -1, 3)
    goal = result.goal_grasp  # (k, 3) m
    dist = np.linalg.norm(grasp - goal, axis=2)  # (T, k) m
    excess = (dist - dist[0]).max() * 1e3
    below = np.flatnonzero(cd <= SUCCESS_CD_MM)
    holding = np.asarray(h["holding"], dtype=object)
    speed = np.asarray(h["speed"])
    i_tail = np.flatnonzero(tail)[0]
    tail_cd = float(np.median(cd[tail]))
    node_cd = np.asarray(h["node_cd_mm"])
    turn = np.asarray(h["turn_error_deg"])
    turn_excess = float((turn - turn[0]).max())
    return {
        "success": bool(tail_cd <= SUCCESS_CD_MM),
        "tail_cd_mm": tail_cd,
        "initial_cd_mm": float(cd[0]),
        # nearest-vertex CD of the mesh nodes: also counts material sliding along the surface
        "tail_node_cd_mm": float(np.median(node_cd[tail])),
        "time_to_2mm_s": float(t[below[0]]) if len(below) else None,
        "runaway": bool(excess > RUNAWAY_MM or turn_excess > TURN_RUNAWAY_DEG),
        "max_excess_distance_mm": float(excess),
        "initial_turn_error_deg": float(turn[0]),
        "tail_turn_error_deg": float(np.median(turn[tail])),
        "max_excess_turn_deg": turn_excess,
        # a goal with turns: the CD of its shape without them, and whether they matter to it
        "unturned_cd_mm": _finite_or_none(result.unturned_cd_mm),
        "turn_matters": bool(result.unturned_cd_mm > SUCCESS_CD_MM),
        "gated_fraction": float(np.mean([str(w).startswith("gated") for w in holding])),
        "tail_median_speed_mm_s": float(1e3 * np.median(speed[tail])),
        "tail_grasp_drift_mm": float(
            1e3 * np.linalg.norm(grasp[-1] - grasp[i_tail], axis=1).max()
        ),
        "final_grasp_error_mm": float(1e3 * dist[-1].max()),
        "converged": bool(result.converged),
        "holding_last": str(holding[-1]),
    }


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def summarize(records: list[dict]) -> dict:
    ok = [r for r in records if "error" not in r]
    by_points = {}
    for k in ("1", "2", "3"):
        sel = [r["success"] for r in ok if str(r["draw"]["points"]) == k]
        by_points[k] = float(np.mean(sel)) if sel else None
    winners = [r for r in ok if r["success"]]
    oracle = bool(ok) and all("reachable" in r for r in ok)  # sweep --oracle
    reachable = [r for r in ok if r["reachable"]] if oracle else None
    turning = [r for r in ok if r["draw"].get("goal_turn")]
    turned_winners = [r["tail_turn_error_deg"] for r in turning if r["success"]]
    # the turns that change the shape by more than the success bound: the ones a shape servo
    # can see, hence be asked to reach
    seen = [r for r in turning if r.get("turn_matters")]
    seen_winners = [r["tail_turn_error_deg"] for r in seen if r["success"]]
    return {
        "runs": len(records),
        # the cells whose goal also turns the grippers (controller.rotation: true)
        "turn_runs": len(turning),
        "success_rate_turn": (
            float(np.mean([r["success"] for r in turning])) if turning else None
        ),
        "median_tail_turn_error_success_deg": (
            float(np.median(turned_winners)) if turned_winners else None
        ),
        "p90_tail_turn_error_success_deg": (
            float(np.percentile(turned_winners, 90)) if turned_winners else None
        ),
        "turn_runs_that_matter": len(seen),
        "success_rate_turn_that_matters": (
            float(np.mean([r["success"] for r in seen])) if seen else None
        ),
        "median_tail_turn_error_that_matters_deg": (
            float(np.median(seen_winners)) if seen_winners else None
        ),
        "success_rate": float(np.mean([r["success"] for r in ok])) if ok else 0.0,
        "success_rate_by_points": by_points,
        "runaways": int(sum(r["runaway"] for r in ok)),
        "p90_tail_cd_mm": float(np.percentile([r["tail_cd_mm"] for r in ok], 90)) if ok else None,
        "median_tail_cd_mm": float(np.median([r["tail_cd_mm"] for r in ok])) if ok else None,
        "median_tail_node_cd_mm": (
            float(np.median([r["tail_node_cd_mm"] for r in ok])) if ok else None
        ),
        # success judged on the nearest-vertex CD of the nodes instead (the earlier metric)
        "success_rate_node_cd": (
            float(np.mean([r["tail_node_cd_mm"] <= SUCCESS_CD_MM for r in ok])) if ok else None
        ),
        "gated_fraction_clean": float(np.mean([r["gated_fraction"] for r in ok])) if ok else None,
        "median_tail_speed_success_mm_s": (
            float(np.median([r["tail_median_speed_mm_s"] for r in winners])) if winners else None
        ),
        "errors": len(records) - len(ok),
        # with --oracle: the cells whose goal the grasp positions alone reach, and the success
        # rate on those
        "reachable_runs": None if reachable is None else len(reachable),
        "success_rate_reachable": (
            float(np.mean([r["success"] for r in reachable])) if reachable else None
        ),
    }


def by_condition(records: list[dict]) -> list[tuple[str, str, int, float, float]]:
    """(condition, value, runs, success rate, median tail CD mm) rows."""
    ok = [r for r in records if "error" not in r]
    conditions = {
        "points": lambda d: str(d["points"]),
        "object": lambda d: d["kind"],
        "stream": lambda d: d["stream"],
        "latency": lambda d: f"{d['latency_ticks']} ticks",
        "robot lag": lambda d: "< 50 ms" if d["robot_lag"] < 0.05 else ">= 50 ms",
        "scale": lambda d: "< 1" if d["scale"] < 1 else ">= 1",
        "goal": lambda d: d.get("goal_class") or ("turn" if d.get("goal_turn") else "free"),
    }
    rows = []
    for name, key in conditions.items():
        groups: dict[str, list] = {}
        for r in ok:
            groups.setdefault(key(r["draw"]), []).append(r)
        for value in sorted(groups):
            g = groups[value]
            rows.append(
                (
                    name,
                    value,
                    len(g),
                    float(np.mean([r["success"] for r in g])),
                    float(np.median([r["tail_cd_mm"] for r in g])),
                )
            )
    return rows


def format_tables(summary: dict, records: list[dict]) -> str:
    """Return the sweep's tables as printed: one row a run, success by condition, the summary."""
    lines = [
        "run  object  k  stream   lat  lag_ms  scale  stiff  tail_CD_mm  2mm_at_s  gated  "
        "speed_mm_s  drift_mm  oracle_mm  turn_deg  result"
    ]
    lines += [_run_row(r) for r in records]
    lines.append("")
    lines.append("condition  value      runs  success  median_tail_CD_mm")
    for name, value, n, rate, cd in by_condition(records):
        lines.append(f"{name:10s} {value:10s} {n:4d}  {100 * rate:6.0f}%  {cd:8.2f}")
    s = summary
    bp = s["success_rate_by_points"]
    lines.append("")
    lines.append(
        f"success {100 * s['success_rate']:.0f}% of {s['runs']} (1 point: {_pct(bp['1'])}, 2: "
        f"{_pct(bp['2'])}, 3: {_pct(bp['3'])}); runaways {s['runaways']}; tail CD (noise-free) "
        "median "
        f"{_num(s['median_tail_cd_mm'])} mm, p90 {_num(s['p90_tail_cd_mm'])} mm; gated "
        f"{100 * (s['gated_fraction_clean'] or 0):.1f}% of ticks; tail speed of successful runs "
        f"{_num(s['median_tail_speed_success_mm_s'])} mm/s"
    )
    lines.append(
        f"by the mesh nodes' nearest-vertex CD instead (it also counts material sliding inside "
        f"the surface): success {_pct(s['success_rate_node_cd'])}, median tail "
        f"{_num(s['median_tail_node_cd_mm'])} mm"
    )
    if s["turn_runs"]:
        lines.append(
            f"goals with a turn: {s['turn_runs']} runs, success {_pct(s['success_rate_turn'])}; "
            f"tail gripper orientation error of the successful ones median "
            f"{_num(s['median_tail_turn_error_success_deg'])} deg, p90 "
            f"{_num(s['p90_tail_turn_error_success_deg'])} deg"
        )
        lines.append(
            f"  of which the turn changes the shape by > {SUCCESS_CD_MM} mm (turn_deg *): "
            f"{s['turn_runs_that_matter']} runs, success "
            f"{_pct(s['success_rate_turn_that_matters'])}, orientation error of the successful "
            f"ones median {_num(s['median_tail_turn_error_that_matters_deg'])} deg"
        )
    if s.get("reachable_runs") is not None:
        lines.append(
            f"oracle (grasps moved straight to their goal): {s['reachable_runs']} of "
            f"{s['runs'] - s['errors']} goals reachable by grasp positions alone; success on "
            f"those {_pct(s['success_rate_reachable'])}"
        )
    return "\n".join(lines)


def _run_row(r: dict) -> str:
    """Return one run's row of the sweep's table."""
    d = r["draw"]
    if "error" in r:
        return f"{d['run']:3d}  {d['kind']:6s}  {d['points']}  error: {r['error']}"
    t2 = f"{r['time_to_2mm_s']:.1f}" if r["time_to_2mm_s"] is not None else "-"
    return (
        f"{d['run']:3d}  {d['kind']:6s}  {d['points']}  {d['stream']:7s}  "
        f"{d['latency_ticks']:3d}  "
        f"{1e3 * d['robot_lag']:6.0f}  {d['scale']:5.2f}  {d['stiffness']:5.2f}  "
        f"{r['tail_cd_mm']:10.2f}  {t2:>8s}  {r['gated_fraction']:5.2f}  "
        f"{r['tail_median_speed_mm_s']:10.2f}  {r['tail_grasp_drift_mm']:8.2f}  "
        f"{_num(r.get('oracle_tail_cd_mm')):>9s}  {_turn(r):>8s}  "
        f"{'ok' if r['success'] else 'FAIL'}{' RUNAWAY' if r['runaway'] else ''}"
        f"{' UNREACHABLE' if r.get('reachable') is False else ''}"
    )


def _turn(record: dict) -> str:
    """
    Return 'initial->tail' orientation error (deg) of a goal with a turn, else '-'.

    Marked * where the turn changes the goal's shape by more than the success bound.
    """
    if not record["draw"].get("goal_turn"):
        return "-"
    seen = "*" if record.get("turn_matters") else ""
    return f"{record['initial_turn_error_deg']:.0f}->{record['tail_turn_error_deg']:.1f}{seen}"


def _pct(x):
    return "-" if x is None else f"{100 * x:.0f}%"


def _num(x):
    return "-" if x is None else f"{x:.2f}"


def _worker(job):
    draw, values, oracle = job
    return run_one(draw, values, oracle)


def run_sweep(
    runs: int,
    seed: int,
    duration: float,
    servo_values: dict,
    workers: int = 2,
    progress=None,
    oracle: bool = False,
    turn_share: float | None = None,
    cells: str = "mixed",
    cluster: str | None = None,
) -> tuple[dict, list[dict]]:
    """
    Run `runs` randomized cells (in `workers` processes); returns (summary, records by run).

    oracle: also run each cell with the grasps moved straight to their goal (twice the time).
    cells: the class of cells drawn (plan_draws). cluster: a Dask scheduler's address, or
    'local' (tools/support/cluster.py), instead of the local process pool.
    """
    draws = plan_draws(runs, seed, duration, turn_share, cells)
    jobs = [(d, servo_values, oracle) for d in draws]
    records = []
    if cluster:
        from .support.cluster import cluster_map

        records = cluster_map(_worker, jobs, cluster, workers, progress,
                              describe=lambda job, error: {"draw": job[0], "error": error})
    elif workers <= 1:
        for job in jobs:
            records.append(_worker(job))
            if progress:
                progress(len(records) / len(jobs), records[-1])
    else:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(workers) as pool:
            for rec in pool.imap_unordered(_worker, jobs):
                records.append(rec)
                if progress:
                    progress(len(records) / len(jobs), rec)
    records.sort(key=lambda r: r["draw"]["run"])
    return summarize(records), records


def shipped_values() -> dict:
    """config/servo.yaml as shipped (flat dotted names)."""
    from ..core.params import config_dir, load_yaml

    return load_yaml(config_dir() / "servo.yaml")


def write_outputs(summary: dict, records: list[dict], json_path=None, png_path=None):
    from .support.console import write_json

    write_json(json_path, {"summary": summary, "runs": records})
    if png_path:
        plot_sweep(records, summary, png_path)


def plot_sweep(records: list, summary: dict, path):
    """Plot a sweep: tail CD (mm) by object and grasp points, and success by condition."""
    plt = pyplot()

    ok = [r for r in records if "error" not in r]
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 4.5))
    kinds = sorted({r["draw"]["kind"] for r in ok})
    for r in ok:
        d = r["draw"]
        x = (
            kinds.index(d["kind"])
            + 0.25 * (d["points"] - 2)
            + np.random.default_rng(d["run"]).uniform(-0.06, 0.06)
        )
        ax.scatter(
            x, r["tail_cd_mm"], c=f"C{d['points'] - 1}", marker="x" if r["runaway"] else "o", s=22
        )
    for k in (1, 2, 3):
        ax.scatter([], [], c=f"C{k - 1}", label=f"{k} grasp point{'s' if k > 1 else ''}")
    ax.axhline(SUCCESS_CD_MM, color="k", lw=0.8, ls="--")
    ax.set_xticks(range(len(kinds)), kinds)
    ax.set_yscale("log")
    ax.set_ylabel("tail noise-free surface CD (mm)")
    ax.set_title(
        f"{summary['runs']} randomized cells: success {100 * summary['success_rate']:.0f}%"
    )
    ax.legend(fontsize=8)
    rows = by_condition(records)
    labels = [f"{name}: {value} ({n})" for name, value, n, _, _ in rows]
    bx.barh(range(len(rows)), [100 * rate for _, _, _, rate, _ in rows], color="C0")
    bx.set_yticks(range(len(rows)), labels, fontsize=7)
    bx.invert_yaxis()
    bx.set_xlabel("success (%)")
    bx.set_xlim(0, 100)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def add_arguments(parser):
    parser.add_argument(
        "--runs", type=int, default=None, help="number of cells (default 60; --quick: 6)"
    )
    parser.add_argument(
        "--seed", type=int, default=0, help="seed of the draws (same seed, same cells)"
    )
    parser.add_argument(
        "--duration", type=float, default=None,
        help="simulated seconds per run (default 20; --quick: 12)",
    )
    parser.add_argument("--quick", action="store_true", help="6 short runs (a few minutes)")
    parser.add_argument(
        "--oracle", action="store_true",
        help="also move each cell's grasps straight to their goal (simulation truth) and report "
        "which goals grasp positions alone can reach (twice the time)",
    )
    parser.add_argument("--workers", type=int, default=2, help="processes running cells in "
                        "parallel (here, or in --cluster local)")
    parser.add_argument("--cluster", default=None, metavar="ADDRESS",
                        help="run the cells on a Dask distributed scheduler (tcp://host:8786) or "
                        "'local' (a Dask cluster of --workers processes here); default: a "
                        "process pool here")
    parser.add_argument("--turn-share", type=float, default=None,
                        help="share of cells whose goal also turns the grippers (default 1/3; 0: "
                        "translations only, as before turns were drawn)")
    parser.add_argument("--cells", choices=CELLS, default="mixed",
                        help="mixed: every object, 1-3 grasps (default); roll: sheets held "
                        "across their free end, turned 10-30 degrees about their long axis and "
                        "moved")
    parser.add_argument("--json")
    parser.add_argument("--png")


def run(args) -> int:
    from .support.console import Progress, servo_overrides

    if args.runs is not None and args.runs < 1:
        raise ValueError("--runs must be at least 1")
    runs = args.runs or (6 if args.quick else 60)
    duration = args.duration or (12.0 if args.quick else 20.0)
    values = shipped_values()
    values.update(servo_overrides(args))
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
