"""
Offline replay: a bag's clouds and poses through the servo node's own ServoSession (no DDS).

Messages are deserialised with rosbags (pure Python) and handed to a `ServoSession`, so frames,
goal placement, freshness and starts are decided as servo_node decides them. Two ways to tick:
- the bag has servo_node's `~/status` with `inputs` (our nodes record it): one tick per status, on
  exactly the cloud and pose (by header stamp) servo_node stepped on, from the inputs it started
  from, so the computed twists reproduce servo_node's run;
- otherwise (any other bag): one tick per cloud, at most controller.rate_hz, on the latest poses;
  the first such cloud once goal and pose are there starts the servo and the next one steps it
  (servo_node's tick_on_cloud + autostart, when the graph is in the cache: a start that has to
  build the graph makes servo_node hold still for the clouds that arrive meanwhile).
Each tick is paired with the recorded twist_cmd nearest in time (within half a period), if any.
With `manipulators` (the bag's servo_params.yaml) every arm's `<name>/ee_pose` is read, and a
tick's twists are all arms' in order, (6 k,).
"""

from __future__ import annotations

import json
from collections import OrderedDict, deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.params import LEGACY_NODE_NAME, NODE_NAME, load_yaml
from ..core.runtime.config import ServoConfig
from ..core.runtime.servo import cloud_tick_due
from ..core.runtime.session import ServoSession
from ..msgs.messages import arm_topic, stamp_ns, twist_vector
from ..msgs.pointcloud import decode_xyz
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
    inputs: list = field(default_factory=list)  # [cloud, pose per arm] header stamps (ns)
    features: list = field(default_factory=list)  # (m,) per tick
    e_s: list = field(default_factory=list)
    twists: list = field(default_factory=list)  # (6 k,) computed, every arm's in order
    recorded: list = field(default_factory=list)  # (6 k,) recorded at the same tick, or None
    holding: list = field(default_factory=list)
    clouds: int = 0
    start_inputs: list | None = None  # [cloud, pose per arm] stamps (ns) it (last) started from
    mode: str = ""  # 'status' or 'cloud'
    problem: str = ""  # damage found in the bag (what was read before it is still replayed)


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
    replayer = _Replayer(ServoConfig.from_values(values), messages, out, statuses)
    for stamp, topic, msgtype, raw in messages:
        replayer.on_message(stamp, topic, msgtype, raw)
    if statuses is not None:  # the last ones may wait for inputs that came after their cloud
        replayer.tick_pending(messages[-1][0] + 10**9)
    return out


class _Replayer:
    """A bag's messages through a ServoSession, ticking as servo_node did (replay_bag)."""

    def __init__(self, config: ServoConfig, messages: list, out: Replay, statuses):
        self.config, self.out, self.statuses = config, out, statuses
        self.period_ns = 1e9 / config.rate_hz
        self.session = ServoSession(config)  # the node's decisions, starts inline
        arms = self.session.arms
        self.twists = []  # per arm: (stamps (n,) ns, [(raw, msgtype)]) of its twist_cmd
        for arm in range(len(arms)):
            mine = [(stamp, raw, msgtype) for stamp, topic, msgtype, raw in messages
                    if arm_of(topic, "twist_cmd", arms) == arm]
            self.twists.append(
                (np.array([m[0] for m in mine], dtype=np.int64), [m[1:] for m in mine])
            )
        self.t0 = messages[0][0]
        self.clouds = _Recent()  # the session's Stamped inputs by header stamp
        self.poses = [_Recent() for _ in arms]
        self.started_from = None
        self.pending = deque()  # (stamp, status) not yet ticked
        self.outside = {}  # cloud stamp -> the given statuses that ticked on it
        for status in statuses or []:
            if "inputs" in status:
                self.outside.setdefault(status["inputs"][0], []).append(status)
        self.last_tick = None  # header stamp (ns) of the last cloud that ticked

    def use(self, inputs):
        self.session.cloud = self.clouds[inputs[0]]
        self.session.poses[:] = [recent[s] for recent, s in zip(self.poses, inputs[1:])]

    def have(self, inputs) -> bool:
        return inputs[0] in self.clouds and all(s in r for r, s in zip(self.poses, inputs[1:]))

    def tick(self, stamp, inputs, clock=None, sent=None):
        """
        Step on these inputs ([cloud, pose per arm] stamps) at `clock` (ns).

        clock: default, when the newest of them was taken. sent: the twists servo_node
        published on that tick (its status says), else each arm's twist_cmd nearest in time.
        """
        out, session = self.out, self.session
        self.use(inputs)
        clock = max(inputs) if clock is None else clock
        twist, res, _ = session.tick(clock, clock * 1e-9)
        out.t.append((stamp - self.t0) * 1e-9)
        out.inputs.append(list(inputs))
        out.twists.append(np.ravel(twist))
        out.recorded.append(
            np.asarray(sent, float) if sent is not None
            else _nearest_twists(self.twists, stamp, self.period_ns / 2)
        )
        out.holding.append(session.holding)
        st = res.state if res is not None else None
        m = session.servo.graph.num_modes
        out.features.append(st.s if st is not None else np.full(m, np.nan))
        out.e_s.append(float(np.linalg.norm(st.e_s)) if st is not None else float("nan"))

    def start(self, inputs) -> bool:
        """Start as the node did, when the start's cloud came (inline, so it is done at once)."""
        self.use(inputs)
        clock = max(inputs)
        if self.session.plan_start(clock, clock * 1e-9) or self.session.apply_start() != "":
            return False
        self.out.start_inputs = list(inputs)
        return True

    def tick_pending(self, stamp):
        """
        Tick the pending statuses in order.

        Each once its inputs have been read (topics may arrive out of order; after 1 s a status
        whose inputs never came is dropped).
        """
        while self.pending:
            when, status = self.pending[0]
            needed = [status["inputs"]] + (
                [status["start_inputs"]] if status["start_inputs"] != self.started_from else []
            )
            if not all(self.have(inputs) for inputs in needed):
                if stamp - when < 1e9:
                    break  # wait for the inputs
            elif status["start_inputs"] == self.started_from or self.start(
                status["start_inputs"]
            ):
                self.started_from = status["start_inputs"]  # servo_node (re)started from these
                self.tick(when, status["inputs"], clock=status.get("clock_ns"),
                          sent=status.get("twist"))
            self.pending.popleft()

    def on_message(self, stamp, topic, msgtype, raw):
        """Hand one bag message to the session as servo_node would have had it, then tick."""
        if not (
            topic == "points"
            or topic.endswith(("/points", "goal_points", "ee_pose") + STATUS_TOPICS)
        ):
            return
        msg = TYPESTORE.deserialize_cdr(raw, msgtype)
        if topic.endswith("goal_points"):
            pts, problem = decode_xyz(msg)
            if not problem:
                self.session.on_goal(pts, msg.header.frame_id, stamp_ns(msg.header))
        elif topic.endswith("/points") or topic == "points":
            if not self.on_cloud(stamp, msg):
                return
        elif topic.endswith("ee_pose"):
            arm = arm_of(topic, "ee_pose", self.session.arms)
            p, q = msg.pose.position, msg.pose.orientation
            if arm is not None and not self.session.on_pose(
                    [p.x, p.y, p.z], [q.x, q.y, q.z, q.w], msg.header.frame_id,
                    stamp_ns(msg.header), stamp * 1e-9, arm):
                self.poses[arm].put(stamp_ns(msg.header), self.session.poses[arm])
        elif self.out.mode == "status" and self.statuses is None:
            status = json.loads(msg.data)
            if "inputs" in status:
                self.pending.append((stamp, status))
        self.tick_pending(stamp)

    def on_cloud(self, stamp, msg) -> bool:
        """Take a cloud (and, ticking on clouds, tick or start on it); False if refused."""
        session, out = self.session, self.out
        pts, problem = decode_xyz(msg)
        key = stamp_ns(msg.header) or stamp  # unstamped clouds: receive time
        if problem or session.on_cloud(pts, msg.header.frame_id, key, stamp * 1e-9):
            return False
        out.clouds += 1
        self.clouds.put(key, session.cloud)  # camera frame, as servo_node keeps them
        self.pending.extend((stamp, status) for status in self.outside.pop(key, []))
        if (
            out.mode == "cloud"
            and all(self.poses)
            and session.servo.goal_points is not None
            and cloud_tick_due(key, self.last_tick, self.config.rate_hz)
        ):
            inputs = [key] + [next(reversed(recent)) for recent in self.poses]  # the newest
            if session.servo.started:
                self.tick(stamp, inputs, clock=stamp)  # as tick_on_cloud, on arrival
                self.last_tick = key
            elif self.start(inputs):
                self.last_tick = key
        return True


def arm_of(topic: str, name: str, arms: list) -> int | None:
    """
    Return which arm a bag topic (`/left/ee_pose`, `/ee_pose`) is, None if no arm's.

    name: ee_pose or twist_cmd. One unnamed arm takes any `.../name`.
    """
    if arms == [""]:
        return 0 if topic.endswith(name) else None
    wanted = "/" + topic.strip("/")
    return next((i for i, a in enumerate(arms) if wanted.endswith("/" + arm_topic(a, name))),
                None)


def _nearest_twists(twists: list, stamp, window_ns):
    """Return every arm's recorded twist_cmd nearest to stamp (ns), (6 k,), or None."""
    found = [_nearest_twist(arm, stamp, window_ns) for arm in twists]
    return None if any(t is None for t in found) else np.concatenate(found)


def _nearest_twist(twists, stamp, window_ns):
    """
    Return one arm's recorded twist_cmd nearest to stamp (ns) within window_ns, or None.

    twists: (stamps (n,) ns, [(raw, msgtype)]) of its twist_cmd messages, in time order.
    """
    times, messages = twists
    i = int(np.searchsorted(times, stamp))
    near = [n for n in (i - 1, i) if 0 <= n < len(times)]
    if not near:
        return None
    j = min(near, key=lambda n: abs(times[n] - stamp))
    if abs(times[j] - stamp) > window_ns:
        return None
    raw, msgtype = messages[j]
    return twist_vector(TYPESTORE.deserialize_cdr(raw, msgtype))
