"""
`modal-servo soak`: the closed-loop demo stack for many minutes, the scenario looping.

Reports missed control ticks, RSS growth of each process and messages the recorder dropped. A
benchmark, not a test.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from ..bag.io import BagError, TYPESTORE, read_messages
from ..core.params import NODE_NAME
from ..core.runtime.status import Status


def recorded_ticks(bag: Path) -> tuple[list, str]:
    """servo_node's tick counters as recorded in ~/status, and any damage found."""
    ticks, problem = [], ""
    try:
        for topic, msgtype, _, raw in read_messages(bag, topics=[f"/{NODE_NAME}/status"]):
            ticks.append(Status.from_json(TYPESTORE.deserialize_cdr(raw, msgtype).data).tick)
    except BagError as exc:
        problem = str(exc)
    return sorted({t for t in ticks if t is not None}), problem  # zero-twist beats repeat a tick


def rss_trend(series: dict, warmup_s: float) -> dict:
    """
    Per process.

    Growth (%) of the median RSS over the last fifth of the cycles against the first fifth after
    warm-up; single samples swing by a few % with the allocator and the GC.
    """
    rows = np.array([r for r in series["rows"] if r[0] >= warmup_s], dtype=float)
    if len(rows) < 5:
        return {}
    fifth = max(1, len(rows) // 5)
    first, last = np.median(rows[:fifth, 1:], axis=0), np.median(rows[-fifth:, 1:], axis=0)
    return {
        name: float((b / a - 1.0) * 100)
        for name, a, b in zip(series["columns"][1:], first, last)
        if a
    }


def run_soak(*, scenario_name: str, minutes: float, bag: str | None = None,
             json_path: str | None = None, domain_id: int | None = None,
             overrides: dict | None = None) -> int:
    """Loop the demo stack for `minutes`: missed ticks, RSS growth, recorder drops."""
    from .support.console import Progress, write_json as _write_json
    from .demo import start_stack
    from ..ros.harness.demo_driver import soak
    from ..sim.cells.scenario import load_scenario

    scenario = load_scenario(scenario_name)
    bag = Path(bag or f"soak_{scenario.name}_bag").resolve()
    if bag.exists():
        shutil.rmtree(bag)
    print(f"soak: {scenario.name} looping for {minutes:g} min")
    warmup_s = min(60.0, 12.0 * minutes)  # RSS is compared from then on
    procs, _ = start_stack(scenario, scenario_name, overrides or {}, bag, domain_id)
    try:
        result = soak(scenario, procs, minutes, Progress, warmup_s=warmup_s)
    finally:
        procs.stop()
    result.update(_recording_figures(result.pop("gaps"), bag, result, warmup_s))
    _print_soak(result)
    _write_json(json_path, result)
    return 0


def _recording_figures(gaps: np.ndarray, bag: Path, result: dict, warmup_s: float) -> dict:
    """Missed ticks, the bag's status counts and the RSS growth and trend of a soak's result."""
    period = 1.0 / 15.0
    ticks, problem = recorded_ticks(bag)
    steps = np.diff(ticks) if len(ticks) > 1 else np.zeros(0, int)
    start = result["rss_kb"].get("start", {})
    return {
        "missed_ticks_over_2_periods": int((gaps > 2 * period).sum()),
        "recorded_statuses": len(ticks),
        "recorded_tick_span": int(ticks[-1] - ticks[0] + 1) if ticks else 0,
        "dropped_recorded_statuses": int((steps - 1).clip(0).sum()),
        "bag_problem": problem,
        "bag": str(bag),
        "rss_growth_percent": {
            n: (result["rss_kb"]["end"][n] / start[n] - 1.0) * 100 for n in start if start[n]
        },
        "rss_trend_percent": rss_trend(result["rss_series"], warmup_s),
    }


def _print_soak(result: dict):
    """Print a soak's twists, gaps, RSS and recorder figures."""
    growth, trend, problem = (result["rss_growth_percent"], result["rss_trend_percent"],
                              result["bag_problem"])
    print(
        f"{result['cycles']} cycles ({result['converged_cycles']} converged), "
        f"{result['twists_received']} twists; "
        f"largest gap {result['max_gap_s'] * 1e3:.0f} ms, {result['missed_ticks_over_2_periods']} "
        "gaps over two periods "
        f"as received; servo_node's own count: {result['servo_node_late_twists']} late twists, "
        "largest gap "
        f"{result['servo_node_max_twist_gap_ms']} ms"
    )
    print(
        "RSS after warm-up -> end: "
        + ", ".join(
            f"{n} {result['rss_kb']['start'][n] / 1e3:.0f} -> "
            f"{result['rss_kb']['end'][n] / 1e3:.0f} MB ({g:+.1f} %)"
            for n, g in growth.items()
        )
    )
    print(
        "RSS trend (median of the last fifth of cycles vs the first fifth after warm-up): "
        + ", ".join(f"{n} {g:+.1f} %" for n, g in trend.items())
    )
    print(
        f"recorder: {result['recorded_statuses']} of {result['recorded_tick_span']} status "
        "messages "
        f"({result['dropped_recorded_statuses']} dropped){'; ' + problem if problem else ''}"
    )


def add_arguments(parser):
    from .run import DEFAULT_SCENARIO

    parser.add_argument("--scenario", default=DEFAULT_SCENARIO)
    parser.add_argument("--minutes", type=float, default=20.0)
    parser.add_argument("--bag", default=None, help="bag folder (default: ./soak_<scenario>_bag)")
    parser.add_argument("--json")
    parser.add_argument("--domain-id", type=int, default=None)


def run(args) -> int:
    from .support.console import servo_overrides

    return run_soak(scenario_name=args.scenario, minutes=args.minutes, bag=args.bag,
                    json_path=args.json, domain_id=args.domain_id,
                    overrides=servo_overrides(args))
