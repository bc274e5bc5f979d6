"""
Typed servo state: why a tick holds still, the servo's mode, and its status.

`Status` is what servo_node publishes on `~/status` (JSON) and, in part, on `/diagnostics`; its
readers (the demo driver, soak, replay, tests) parse it back with `Status.from_json`.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from enum import Enum


class HoldReason(str, Enum):
    """Why a tick's command is zero; each value is the start of the message shown."""

    NONE = ""  # moving
    WAITING = "waiting for goal, cloud and pose"
    NO_GOAL = "no goal"
    NO_CLOUD = "no cloud received"
    NO_POSE = "no end-effector pose received"
    STALE_CLOUD = "cloud stale"
    STALE_POSE = "pose stale"
    CLOCK = "stamped ahead of the node clock"
    TRANSFORM = "no transform"
    NOT_STARTED = "not started"
    STARTING = "starting"
    NO_CLOUD_TICK = "no cloud for"
    POSE_COUNT = "end-effector poses do not match the manipulation points"
    CLOUD_REJECTED = "cloud rejected"
    GATED = "gated"
    WORKSPACE = "manipulation point outside safety.workspace bounds"
    TRAVEL = "travel limit"
    TURN = "turn limit"
    CONVERGED = "converged"
    STALLED = "stalled"
    NON_FINITE = "non-finite command suppressed"
    FAULT = "fault"  # the law found its own state broken and reset itself
    DISABLED = "not enabled"  # safety.require_enable: the deadman is released
    DRIVER = "robot driver halted"  # MoveIt Servo reports a singularity or collision halt
    OTHER = "held"  # a text of no known kind (read from an older bag)


class Holding(str):
    """
    The text of a hold (a str, as it is shown and stored) that also knows its kind.

    Holding(HoldReason.GATED, "point count jumped ...") reads "gated: point count jumped ...";
    `reason` is HoldReason.GATED and `detail` the rest. Holding.parse gives the kind back from the
    text.
    """

    reason: HoldReason
    detail: str

    def __new__(cls, reason: HoldReason, detail: str = ""):
        obj = super().__new__(cls, f"{reason.value}: {detail}" if detail else reason.value)
        obj.reason, obj.detail = reason, detail
        return obj

    def __reduce__(self):
        return Holding, (self.reason, self.detail)

    @classmethod
    def parse(cls, text: str) -> "Holding":
        """Read a hold back from its text (a status from a bag); OTHER for a text of no kind."""
        if isinstance(text, Holding):
            return text
        for reason in sorted(HoldReason, key=lambda h: -len(h.value)):
            if text == reason.value:
                return cls(reason)
            if reason.value and text.startswith(reason.value + ": "):
                return cls(reason, text.removeprefix(reason.value + ": "))
        held = str.__new__(cls, text)
        held.reason, held.detail = HoldReason.OTHER, text
        return held


MOVING = Holding(HoldReason.NONE)


class Mode(str, Enum):
    IDLE = "idle"
    RUNNING = "running"
    CONVERGED = "converged"
    STALLED = "stalled"


@dataclass
class Status:
    """One tick's status: `~/status` as JSON, `/diagnostics` from the same values."""

    mode: Mode
    holding: str  # '' when moving, else why the twist is zero
    hold: HoldReason
    goal: bool
    tick: int
    late_twists: int  # twists published more than two periods after the previous one
    max_twist_gap_ms: float
    inputs: list | None = None  # [cloud, pose per arm] header stamps (ns) this tick stepped on
    start_inputs: list | None = None  # the same the servo started from
    twist: list | None = None  # (6 k,) the commands published, arm after arm
    clock_ns: int | None = None  # the node clock at the tick that stepped (replay ticks on it)
    law: dict = field(default_factory=dict)  # e_s_norm, z_norm, theta, phase, noise_ratio, s ...

    def to_json(self) -> str:
        out = {k: v for k, v in asdict(self).items() if k != "law" and v is not None}
        out.update(mode=self.mode.value, hold=self.hold.name)
        out.update(self.law)
        return json.dumps(out)

    @classmethod
    def from_json(cls, text: str) -> "Status":
        d = json.loads(text)
        known = {
            "mode",
            "holding",
            "hold",
            "goal",
            "tick",
            "late_twists",
            "max_twist_gap_ms",
            "inputs",
            "start_inputs",
            "twist",
            "clock_ns",
        }
        holding = d.get("holding", "")
        hold = (
            HoldReason[d["hold"]]
            if d.get("hold") in HoldReason.__members__
            else Holding.parse(holding).reason
        )
        return cls(
            Mode(d.get("mode", "idle")),
            holding,
            hold,
            bool(d.get("goal")),
            int(d.get("tick", 0)),
            int(d.get("late_twists", 0)),
            float(d.get("max_twist_gap_ms", 0.0)),
            d.get("inputs"),
            d.get("start_inputs"),
            d.get("twist"),
            d.get("clock_ns"),
            {k: v for k, v in d.items() if k not in known},
        )

    @property
    def converged(self) -> bool:
        return self.mode is Mode.CONVERGED

    def diagnostics(self) -> tuple[bool, str, dict]:
        """(ok, message, key -> text) for a diagnostic_msgs/DiagnosticStatus."""
        ok = not self.holding or self.mode is Mode.CONVERGED
        values = {k: v for k, v in json.loads(self.to_json()).items() if not isinstance(v, list)}
        return ok, self.holding or self.mode.value, {k: str(v) for k, v in values.items()}
