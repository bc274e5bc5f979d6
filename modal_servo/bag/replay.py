"""
`modal-servo replay BAG`: the servo core offline over a bag's clouds and poses (no DDS).

Messages are deserialised with rosbags (pure Python). Two ways to tick:
- the bag has servo_node's `~/status` with `inputs` (our nodes record it): one tick per status, on
  exactly the cloud and pose (by header stamp) servo_node stepped on, from the inputs it started
  from, so the computed twists reproduce servo_node's run;
- otherwise (any other bag): one tick per cloud, at most controller.rate_hz, on the latest pose;
  the first such cloud once goal and pose are there starts the servo and the next one steps it
  (servo_node's tick_on_cloud + autostart, when the graph is in the cache: a start that has to
  build the graph makes servo_node hold still for the clouds that arrive meanwhile).
Each tick is paired with the recorded twist_cmd nearest in time (within half a period), if any.
"""

from __future__ import annotations

import json
from collections import OrderedDict, deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.config import LEGACY_NODE_NAME, NODE_NAME, ServoConfig, load_yaml
from ..core.features import FeatureError
from ..core.frames import pose_from_xyzquat, pose_matrix, transform_points
from ..msgs.pointcloud import decode_xyz
from ..msgs.messages import stamp_ns
from ..core.servo import ShapeServo, cloud_tick_due
from .io import TYPESTORE, BagError, read_messages

PARAMS_FILE = "servo_params.yaml"  # written next to metadata.yaml by `modal-servo demo`
STATUS_TOPICS = (
    f"{NODE_NAME}/status",
    f"{LEGACY_NODE_NAME}/status",
)  # the servo node's, now and before 0.2
KEEP = 64  # recent clouds and poses kept for status-driven ticks


@dataclass
class Replay:
    t: list = field(default_factory=list)  # s since the first message
    inputs: list = field(default_factory=list)  # [cloud, pose] header stamps (ns) stepped on
    features: list = field(default_factory=list)  # (m,) per tick
    e_s: list = field(default_factory=list)
    twists: list = field(default_factory=list)  # (6,) computed
    recorded: list = field(default_factory=list)  # (6,) recorded twist at the same tick, or None
    holding: list = field(default_factory=list)
    clouds: int = 0
    start_inputs: list | None = (
        None  # [cloud, pose] header stamps (ns) the servo (last) started from
    )
    mode: str = ""  # 'status' or 'cloud'
    problem: str = ""  # damage found in the bag (what was read before it is still replayed)


def _twist_vector(msg) -> np.ndarray:
    t = getattr(msg, "twist", msg)
    return np.array([t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z])


class _Recent(OrderedDict):
    """The last KEEP values by header stamp."""

    def put(self, key, value):
        self[key] = value
        while len(self) > KEEP:
            self.popitem(last=False)


def _read(bag: Path, out: "Replay") -> list:
    messages = []
    try:
        for topic, msgtype, stamp, raw in read_messages(bag):
            messages.append((stamp, topic, msgtype, raw))
    except BagError as exc:
        out.problem = str(exc)
    if not messages:
        raise BagError(
            f"{bag}: no readable messages" + (f" ({out.problem})" if out.problem else "")
        )
    return messages


def replay_bag(
    bag, values: dict | None = None, mode: str = "auto", statuses: list | None = None
) -> Replay:
    """
    mode: 'status', 'cloud' or 'auto' ('status' when the bag has servo_node's inputs).

    statuses: servo_node `~/status` dicts (with `inputs`) seen elsewhere, e.g. live over DDS, to
    tick on instead of the bag's own (mode 'status').
    """
    bag = Path(bag)
    if values is None:
        values = load_yaml(bag / PARAMS_FILE) if (bag / PARAMS_FILE).exists() else {}
    config = ServoConfig.from_values(values)
    camera_to_base = pose_from_xyzquat(config.values["frames.camera_to_base"])
    base_frame = config.values["frames.base_frame"]
    period_ns = 1e9 / config.rate_hz
    servo = ShapeServo(config)
    out = Replay()
    messages = _read(bag, out)
    if statuses is not None:
        mode = "status"
    if mode == "auto":  # reads statuses only up to the first one that carries servo_node's inputs
        mode = (
            "status"
            if any(
                "inputs" in json.loads(TYPESTORE.deserialize_cdr(raw, msgtype).data)
                for _, topic, msgtype, raw in messages
                if topic.endswith(STATUS_TOPICS)
            )
            else "cloud"
        )
    out.mode = mode
    twists = [
        (stamp, raw, msgtype)
        for stamp, topic, msgtype, raw in messages
        if topic.endswith("twist_cmd")
    ]
    twist_times = np.array([t[0] for t in twists], dtype=np.int64)
    t0 = messages[0][0]
    clouds, poses = _Recent(), _Recent()
    started_from = None
    pending = deque()  # (stamp, status) not yet ticked
    outside = {}  # cloud stamp -> the given statuses that ticked on it
    for status in statuses or []:
        if "inputs" in status:
            outside.setdefault(status["inputs"][0], []).append(status)
    last_tick = None  # header stamp (ns) of the last cloud that ticked

    def tick(stamp, cloud_stamp, pose_stamp):
        res = servo.step(clouds[cloud_stamp], poses[pose_stamp], points_to_base=camera_to_base)
        out.t.append((stamp - t0) * 1e-9)
        out.inputs.append([cloud_stamp, pose_stamp])
        out.twists.append(res.twists[0])
        out.recorded.append(_nearest_twist(twists, twist_times, stamp, period_ns / 2))
        out.holding.append(res.holding)
        st = res.state
        out.features.append(st.s if st is not None else np.full(servo.graph.num_modes, np.nan))
        out.e_s.append(float(np.linalg.norm(st.e_s)) if st is not None else float("nan"))

    def start(cloud_stamp, pose_stamp) -> bool:
        try:
            servo.start(
                clouds[cloud_stamp], poses[pose_stamp], camera_to_base[:3, 3], camera_to_base
            )
        except FeatureError:
            return False
        out.start_inputs = [cloud_stamp, pose_stamp]
        return True

    def tick_pending(stamp, started_from):
        """
        Tick the pending statuses in order.

        Each once its inputs have been read (topics may arrive out of order; after 1 s a status
        whose inputs never came is dropped); returns started_from.
        """
        while pending:
            when, status = pending[0]
            needed = [status["inputs"]] + (
                [status["start_inputs"]] if status["start_inputs"] != started_from else []
            )
            if not all(c in clouds and p in poses for c, p in needed):
                if stamp - when < 1e9:
                    break  # wait for the inputs
            elif status["start_inputs"] == started_from or start(*status["start_inputs"]):
                started_from = status["start_inputs"]  # servo_node (re)started from these inputs
                tick(when, *status["inputs"])
            pending.popleft()
        return started_from

    for stamp, topic, msgtype, raw in messages:
        if not (
            topic == "points"
            or topic.endswith(("/points", "goal_points", "ee_pose") + STATUS_TOPICS)
        ):
            continue
        msg = TYPESTORE.deserialize_cdr(raw, msgtype)
        if topic.endswith("goal_points"):
            pts, problem = decode_xyz(msg)
            if not problem:
                servo.set_goal(
                    pts
                    if msg.header.frame_id in ("", base_frame)
                    else transform_points(camera_to_base, pts)
                )
        elif topic.endswith("/points") or topic == "points":
            pts, problem = decode_xyz(msg)
            if problem:
                continue
            out.clouds += 1
            key = stamp_ns(msg.header) or stamp  # unstamped clouds: receive time
            clouds.put(key, pts)  # camera frame, as servo_node keeps them
            pending.extend((stamp, status) for status in outside.pop(key, []))
            if (
                out.mode == "cloud"
                and poses
                and servo.goal_points is not None
                and cloud_tick_due(key, last_tick, config.rate_hz)
            ):
                pose_key = next(reversed(poses))
                if servo.started:
                    tick(stamp, key, pose_key)
                    last_tick = key
                elif start(key, pose_key):
                    last_tick = key
        elif topic.endswith("ee_pose"):
            p, q = msg.pose.position, msg.pose.orientation
            poses.put(
                stamp_ns(msg.header), pose_matrix([p.x, p.y, p.z], [q.x, q.y, q.z, q.w])[None]
            )
        elif out.mode == "status" and statuses is None:
            status = json.loads(msg.data)
            if "inputs" in status:
                pending.append((stamp, status))
        started_from = tick_pending(stamp, started_from)
    if statuses is not None:  # the last ones may wait for inputs that came after their cloud
        tick_pending(messages[-1][0] + 10**9, started_from)
    return out


def _nearest_twist(twists, times, stamp, window_ns):
    """Return the recorded twist_cmd nearest to stamp (ns) within window_ns, or None."""
    i = int(np.searchsorted(times, stamp))
    near = [n for n in (i - 1, i) if 0 <= n < len(times)]
    if not near:
        return None
    j = min(near, key=lambda n: abs(times[n] - stamp))
    if abs(times[j] - stamp) > window_ns:
        return None
    _, raw, msgtype = twists[j]
    return _twist_vector(TYPESTORE.deserialize_cdr(raw, msgtype))
