"""
The typed interfaces of modal_servo_interfaces, where that package is built.

It is optional (`modal_servo_interfaces/build.sh` into a venv, or colcon on a ROS install):
without it servo_node keeps the JSON `~/status` and the Trigger services only, and task_runner
does not start. `TYPED` says which; `ServoStatus`, `ServoToShape` and `RunTask` are None without
it.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.runtime.status import Status
from .messages import twist_message

try:
    from modal_servo_interfaces.action import RunTask, ServoToShape
    from modal_servo_interfaces.msg import ServoStatus
except ImportError:  # not built: the String status and Trigger services only
    ServoStatus = ServoToShape = RunTask = None
TYPED = ServoStatus is not None


def float_or_nan(value) -> float:
    """Return a message's float64 of an optional number: NaN for None (not known yet)."""
    return math.nan if value is None else float(value)


def servo_status_message(status: Status, arms: list, frame_id: str, stamp=None):
    """Return the ServoStatus of one tick's Status; arms: the manipulators' names, in order."""
    law = status.law
    msg = ServoStatus()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    msg.mode = status.mode.value
    msg.phase = law.get("law_phase", "")
    msg.hold, msg.hold_detail = status.hold.name, status.holding
    msg.has_goal, msg.tick = bool(status.goal), int(status.tick)
    msg.feature_error = float(law.get("e_s_norm", math.nan))
    msg.noise_ratio = float_or_nan(law.get("noise_ratio"))
    msg.manipulators = [str(a) for a in arms]
    twists = np.reshape(status.twist if status.twist else np.zeros(6 * len(arms)), (-1, 6))
    msg.command = [twist_message(v) for v in twists]
    msg.travel = [float(a) for a in law.get("travel_per_arm_m", [])]
    msg.turn = [float(a) for a in law.get("turn_per_arm_rad", [])]
    return msg
