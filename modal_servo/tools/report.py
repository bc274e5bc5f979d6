"""
`modal-servo report BAG --png PATH`: the paper's figures for a recorded run.

Curves come from `/sim_cell/metrics` when the bag has them (simulation ground truth); otherwise
the Chamfer distance of every cloud to the goal cloud and the feature error of an offline replay.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..core.params import ConfigError, load_yaml
from ..core.runtime.config import ServoConfig
from ..core.model.frames import pose_from_xyzquat, transform_points
from ..core.model.metrics import chamfer_distance
from ..msgs.pointcloud import decode_xyz
from ..bag.io import TYPESTORE, BagError, read_messages
from ..bag.replay import PARAMS_FILE, replay_bag
from ..sim.cells.history import RunHistory


def bag_history(bag) -> tuple[RunHistory, np.ndarray | None, np.ndarray | None]:
    """(history of curves, goal cloud, last cloud) in the base frame."""
    bag = Path(bag)
    values = load_yaml(bag / PARAMS_FILE) if (bag / PARAMS_FILE).exists() else {}
    camera_to_base = pose_from_xyzquat(
        ServoConfig.from_values(values).values["frames.camera_to_base"]
    )
    h = RunHistory()
    goal = last = None
    t0 = None
    metrics_seen = False
    try:
        for topic, msgtype, stamp, raw in read_messages(bag):
            t0 = stamp if t0 is None else t0
            if topic.endswith("sim_cell/metrics"):
                metrics_seen = True
                m = json.loads(TYPESTORE.deserialize_cdr(raw, msgtype).data)
                keys = ("cd_mm", "true_cd_mm", "mesh_rms_mm", "e_d_mm", "speed", "points")
                h.append(t=(stamp - t0) * 1e-9, **{k: m[k] for k in keys})
            elif topic.endswith("goal_points"):
                goal, _ = decode_xyz(TYPESTORE.deserialize_cdr(raw, msgtype))
            elif topic.endswith("/points") or topic == "points":
                pts, problem = decode_xyz(TYPESTORE.deserialize_cdr(raw, msgtype))
                if problem:
                    continue
                last = transform_points(camera_to_base, pts)
                if not metrics_seen and goal is not None:
                    h.append(t=(stamp - t0) * 1e-9, cd_mm=1e3 * chamfer_distance(last, goal),
                             points=len(pts))
    except BagError as exc:
        print(f"warning: {exc}; the report shows what was readable")
    try:
        rep = replay_bag(bag)
    except ConfigError as exc:  # a bag the replay cannot drive: the curves without e_s
        print(f"note: no feature-error curve ({exc})")
        rep = None
    # feature error on the report's time axis (nearest replay tick)
    if rep is not None and rep.t and h["t"]:
        idx = np.clip(np.searchsorted(rep.t, h["t"]), 0, len(rep.t) - 1)
        h["e_s"] = [rep.e_s[i] for i in idx]
        h["z"] = [float("nan")] * len(idx)
    else:
        h["e_s"] = h["z"] = [float("nan")] * len(h["t"])
    for key in ("true_cd_mm", "mesh_rms_mm", "e_d_mm", "speed"):
        if len(h[key]) != len(h["t"]):
            h[key] = [float("nan")] * len(h["t"])
    return h, goal, last


def run_report(*, bag: str, png_path: str) -> int:
    """Plot the paper's figures for a bag."""
    from .support.plots import plot_run

    bag = Path(bag)
    try:
        history, goal, last = bag_history(bag)
    except BagError as exc:
        print(f"modal-servo report: {exc}")
        return 2
    if not history["t"]:
        print(f"modal-servo report: {bag} has no clouds with a goal to plot")
        return 2
    plot_run(history, png_path, f"{bag.name}", goal, last)
    print(f"report: {png_path} ({len(history['t'])} samples)")
    return 0


SERVO_PARAMETERS = False  # reads a bag's messages; no servo runs


def add_arguments(parser):
    parser.add_argument("bag")
    parser.add_argument("--png", required=True)


def run(args) -> int:
    return run_report(bag=args.bag, png_path=args.png)
