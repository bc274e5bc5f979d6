"""`modal-servo replay BAG`: the servo core offline over a bag's clouds and poses (no DDS).

Messages are deserialised with rosbags (pure Python). The servo ticks at the recorded twist_cmd
times when the bag has them (so `--compare` is like for like with what servo_node did), else at
every cloud; it starts at the first `/servo_node/status` that says running (else the first tick).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import ServoConfig, load_yaml
from ..features import FeatureError
from ..frames import pose_from_xyzquat, pose_matrix, transform_points
from ..pointcloud import decode_xyz
from ..servo import ShapeServo
from .io import TYPESTORE, BagError, read_messages

PARAMS_FILE = "servo_params.yaml"  # written next to metadata.yaml by `modal-servo demo`


@dataclass
class Replay:
    t: list = field(default_factory=list)  # s since the first message
    features: list = field(default_factory=list)  # (m,) per tick
    e_s: list = field(default_factory=list)
    twists: list = field(default_factory=list)  # (6,) computed
    recorded: list = field(default_factory=list)  # (6,) recorded twist at the same tick, or None
    holding: list = field(default_factory=list)
    clouds: int = 0
    problem: str = ""  # damage found in the bag (what was read before it is still replayed)


def _twist_vector(msg) -> np.ndarray:
    t = getattr(msg, "twist", msg)
    return np.array([t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z])


def replay_bag(bag, values: dict | None = None) -> Replay:
    bag = Path(bag)
    if values is None:
        values = load_yaml(bag / PARAMS_FILE) if (bag / PARAMS_FILE).exists() else {}
    config = ServoConfig.from_values(values)
    camera_to_base = pose_from_xyzquat(config.values["frames.camera_to_base"])
    servo = ShapeServo(config)
    messages = []
    out = Replay()
    try:
        for topic, msgtype, stamp, raw in read_messages(bag):
            messages.append((stamp, topic, msgtype, raw))
    except BagError as exc:
        out.problem = str(exc)
    if not messages:
        raise BagError(f"{bag}: no readable messages" + (f" ({out.problem})" if out.problem else ""))
    has_twists = any(m[1].endswith("twist_cmd") for m in messages)
    t0 = messages[0][0]
    cloud = pose = None
    running = not any(m[1].endswith("servo_node/status") for m in messages)
    for stamp, topic, msgtype, raw in messages:
        msg = TYPESTORE.deserialize_cdr(raw, msgtype)
        if topic.endswith("goal_points"):
            pts, problem = decode_xyz(msg)
            if not problem:
                frame = msg.header.frame_id
                servo.set_goal(pts if frame in ("", config.values["frames.base_frame"])
                               else transform_points(camera_to_base, pts))
        elif topic.endswith("/points") or topic == "points":
            pts, problem = decode_xyz(msg)
            if not problem:
                cloud = transform_points(camera_to_base, pts)
                out.clouds += 1
                if not has_twists:
                    _tick(servo, cloud, pose, stamp, t0, None, out, running)
        elif topic.endswith("ee_pose"):
            p, q = msg.pose.position, msg.pose.orientation
            pose = pose_matrix([p.x, p.y, p.z], [q.x, q.y, q.z, q.w])[None]
        elif topic.endswith("servo_node/status"):
            running = running or json.loads(msg.data).get("mode") in ("running", "converged")
        elif topic.endswith("twist_cmd") and has_twists:
            _tick(servo, cloud, pose, stamp, t0, _twist_vector(msg), out, running)
    return out


def _tick(servo, cloud, pose, stamp, t0, recorded, out: Replay, running: bool):
    if cloud is None or pose is None or not running or servo.goal_points is None:
        return
    if not servo.started:
        try:
            servo.start(cloud, pose, servo_camera_position(servo))
        except FeatureError:
            return
    res = servo.step(cloud, pose)
    out.t.append((stamp - t0) * 1e-9)
    out.twists.append(res.twists[0])
    out.recorded.append(recorded)
    out.holding.append(res.holding)
    st = res.state
    out.features.append(st.s if st is not None else np.full(servo.graph.num_modes, np.nan))
    out.e_s.append(float(np.linalg.norm(st.e_s)) if st is not None else float("nan"))


def servo_camera_position(servo) -> np.ndarray:
    return np.asarray(servo.config.values["frames.camera_to_base"][:3], dtype=float)


def run_replay(args) -> int:
    from ..cli import _servo_overrides, _write_json

    values = None
    overrides = _servo_overrides(args)
    bag = Path(args.bag)
    if overrides:
        values = load_yaml(bag / PARAMS_FILE) if (bag / PARAMS_FILE).exists() else {}
        values.update(overrides)
    try:
        rep = replay_bag(bag, values)
    except BagError as exc:
        print(f"modal-servo replay: {exc}")
        return 2
    if rep.problem:
        print(f"warning: {rep.problem}; replayed what was readable")
    computed = np.array(rep.twists) if rep.twists else np.zeros((0, 6))
    print(f"{bag}: {rep.clouds} clouds, {len(rep.t)} servo ticks")
    result = {"bag": str(bag), "ticks": len(rep.t), "clouds": rep.clouds, "t": rep.t,
              "e_s": rep.e_s, "twists": computed.tolist(), "features": [list(map(float, f)) for f in rep.features],
              "problem": rep.problem}
    if args.compare:
        pairs = [(c, r) for c, r in zip(rep.twists, rep.recorded) if r is not None]
        if not pairs:
            print("no recorded twists to compare with")
        else:
            diff = np.array([np.linalg.norm(c - r) for c, r in pairs])
            scale = max(np.abs(np.array([r for _, r in pairs])).max(), 1e-12)
            print(f"compare with {len(pairs)} recorded twists: max |difference| {diff.max():.3e} m/s, "
                  f"median {np.median(diff):.3e} m/s (largest recorded component {scale:.3e})")
            result["compare"] = {"pairs": len(pairs), "max_abs_diff": float(diff.max()),
                                 "median_abs_diff": float(np.median(diff))}
    _write_json(args.json, result)
    return 0
