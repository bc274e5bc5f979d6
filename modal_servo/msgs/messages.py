"""
ROS message helpers without rclpy.

Header stamps, and geometry_msgs/Twist or TwistStamped to and from a (6,) [vx vy vz wx wy wz]
command (message classes are imported lazily so the core stays ROS-free).
"""

from __future__ import annotations

import numpy as np


def arm_topic(arm: str, topic: str) -> str:
    """Return an arm's topic: <arm>/<topic>, or <topic> for the one unnamed arm ('')."""
    return f"{arm}/{topic}" if arm else topic


def twist_message(v: np.ndarray, stamped: bool = False, frame_id: str = "", stamp=None):
    """(6,) m/s and rad/s -> Twist, or TwistStamped with header (frame_id, stamp) when stamped."""
    from geometry_msgs.msg import Twist, TwistStamped

    t = Twist()
    t.linear.x, t.linear.y, t.linear.z = (float(a) for a in v[:3])
    t.angular.x, t.angular.y, t.angular.z = (float(a) for a in v[3:6])
    if not stamped:
        return t
    msg = TwistStamped()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    msg.twist = t
    return msg


def twist_vector(msg) -> np.ndarray:
    """Twist or TwistStamped (either message class, or rosbags' deserialised one) -> (6,)."""
    t = getattr(msg, "twist", msg)
    return np.array([t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z])


def stamp_ns(header) -> int:
    """Return a std_msgs/Header's stamp in integer nanoseconds."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def transform_matrix(transform) -> np.ndarray:
    """geometry_msgs/Transform (of a TransformStamped) -> (4, 4) homogeneous matrix."""
    from ..core.model.frames import pose_matrix

    t, q = transform.translation, transform.rotation
    return pose_matrix([t.x, t.y, t.z], [q.x, q.y, q.z, q.w])


def diagnostic_array(status, stamp):
    """Make a diagnostic_msgs/DiagnosticArray of one servo Status (core/runtime/status.py)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    ok, message, values = status.diagnostics()
    d = DiagnosticStatus(name="modal_servo: servo_node", hardware_id="shape_servo")
    d.message = message
    d.level = DiagnosticStatus.OK if ok else DiagnosticStatus.WARN
    d.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    arr = DiagnosticArray(status=[d])
    arr.header.stamp = stamp
    return arr


# moveit_msgs/msg/ServoStatus codes at which MoveIt Servo does not move the robot (Jazzy's
# moveit_servo StatusCode, utils/datatypes.hpp): -1 INVALID, 2 HALT_FOR_SINGULARITY,
# 5 HALT_FOR_COLLISION, 6 JOINT_BOUND; 1, 3, 4 only decelerate
MOVEIT_SERVO_HALTS = {-1: "INVALID", 2: "HALT_FOR_SINGULARITY", 5: "HALT_FOR_COLLISION",
                      6: "JOINT_BOUND"}


def moveit_servo_halt(code: int, message: str = "") -> str:
    """Return why MoveIt Servo's status (code, message) halts the robot, or '' if it moves."""
    name = MOVEIT_SERVO_HALTS.get(int(code))
    if name is None:
        return ""
    return f"MoveIt Servo {name}" + (f": {message}" if message else "")
