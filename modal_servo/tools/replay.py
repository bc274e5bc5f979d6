"""`modal-servo replay`: the servo core offline over a bag, with an optional comparison."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..bag.io import BagError
from ..bag.replay import PARAMS_FILE, replay_bag
from ..core.params import load_yaml
from .support.console import write_json as _write_json


def run_replay(*, bag: str, tick: str = "auto", compare: bool = False,
               json_path: str | None = None, overrides: dict | None = None) -> int:
    """Replay a bag through the servo core; with compare, against its recorded twists."""
    values = None
    overrides = overrides or {}
    bag = Path(bag)
    if overrides:
        values = load_yaml(bag / PARAMS_FILE) if (bag / PARAMS_FILE).exists() else {}
        values.update(overrides)
    try:
        rep = replay_bag(bag, values, tick)
    except BagError as exc:
        print(f"modal-servo replay: {exc}")
        return 2
    if rep.problem:
        print(f"warning: {rep.problem}; replayed what was readable")
    computed = np.array(rep.twists) if rep.twists else np.zeros((0, 6))
    how = "on servo_node's recorded inputs" if rep.mode == "status" else "one per cloud"
    print(f"{bag}: {rep.clouds} clouds, {len(rep.t)} servo ticks ({how})")
    result = {
        "bag": str(bag),
        "mode": rep.mode,
        "ticks": len(rep.t),
        "clouds": rep.clouds,
        "t": rep.t,
        "inputs": rep.inputs,
        "e_s": rep.e_s,
        "twists": computed.tolist(),
        "features": [list(map(float, f)) for f in rep.features],
        "problem": rep.problem,
    }
    if compare:
        pairs = [(c, r) for c, r in zip(rep.twists, rep.recorded) if r is not None]
        if not pairs:
            print("no recorded twists to compare with")
        else:
            diff = np.array([np.linalg.norm(c - r) for c, r in pairs])
            scale = max(np.abs(np.array([r for _, r in pairs])).max(), 1e-12)
            print(
                f"compare with {len(pairs)} recorded twists: max |difference| {diff.max():.3e} "
                "m/s, "
                f"median {np.median(diff):.3e} m/s (largest recorded component {scale:.3e})"
            )
            result["compare"] = {
                "pairs": len(pairs),
                "max_abs_diff": float(diff.max()),
                "median_abs_diff": float(np.median(diff)),
            }
    _write_json(json_path, result)
    return 0


def add_arguments(parser):
    parser.add_argument("bag")
    parser.add_argument("--json")
    parser.add_argument(
        "--compare", action="store_true", help="compare with the twists recorded in the bag"
    )
    parser.add_argument(
        "--tick", choices=("auto", "status", "cloud"), default="auto",
        help="tick on servo_node's recorded inputs (status), once per cloud (cloud), or status "
        "when the bag has them (auto)",
    )


def run(args) -> int:
    from .support.console import servo_overrides

    return run_replay(bag=args.bag, tick=args.tick, compare=args.compare, json_path=args.json,
                      overrides=servo_overrides(args))
