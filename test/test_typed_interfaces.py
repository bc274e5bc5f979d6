"""
modal_servo_interfaces: the typed status and the ServoToShape action, over real DDS.

setup.sh builds the interface package into .venv (modal_servo_interfaces/build.sh); these tests
need it and fail, naming the fix, where it is missing.
"""

import time

import numpy as np
import pytest

from dds import spin_until, start_node, stop
from test_nodes_dds import RATE, FollowingArm, sheet_points, write_params

rclpy = pytest.importorskip("rclpy")
from rclpy.action import ActionClient  # noqa: E402

from modal_servo.core.params import NODE_NAME  # noqa: E402
from modal_servo.core.model.metrics import chamfer_distance  # noqa: E402
from modal_servo.msgs.pointcloud import encode_xyz  # noqa: E402
from modal_servo.msgs.typed import TYPED, ServoStatus, ServoToShape  # noqa: E402

TRAVEL = 0.004  # m, safety.max_travel of these runs
CAMERA_TO_BASE = [0.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0]  # the camera 0.5 m up, looking down


def test_the_interface_package_is_built():
    assert TYPED, ("modal_servo_interfaces is not importable: run ./setup.sh (it builds it) or "
                   "modal_servo_interfaces/build.sh")


def test_servo_status_message_carries_each_arms_command_travel_and_turn():
    from rclpy.serialization import deserialize_message, serialize_message

    from modal_servo.core.runtime.status import HoldReason, Mode, Status
    from modal_servo.msgs.typed import servo_status_message

    status = Status(Mode.RUNNING, "travel limit: 0.101 m", HoldReason.TRAVEL, True, 7, 0, 66.7,
                    twist=[0.01, 0, 0, 0, 0, 0.1, 0, -0.02, 0, 0, 0, 0],
                    law={"e_s_norm": 0.5, "noise_ratio": 3.0, "law_phase": "paper",
                         "travel_per_arm_m": [0.101, 0.02], "turn_per_arm_rad": [0.0, 0.3]})
    msg = deserialize_message(serialize_message(
        servo_status_message(status, ["left", "right"], "base_link")), ServoStatus)
    assert (msg.mode, msg.hold, msg.phase, msg.tick) == ("running", "TRAVEL", "paper", 7)
    assert msg.hold_detail == "travel limit: 0.101 m" and msg.has_goal
    assert list(msg.manipulators) == ["left", "right"]
    assert msg.command[0].linear.x == 0.01 and msg.command[0].angular.z == 0.1
    assert msg.command[1].linear.y == -0.02
    np.testing.assert_allclose(msg.travel, [0.101, 0.02])
    np.testing.assert_allclose(msg.turn, [0.0, 0.3])
    assert (msg.feature_error, msg.noise_ratio) == (0.5, 3.0)
    idle = servo_status_message(Status(Mode.IDLE, "no goal", HoldReason.NO_GOAL, False, 0, 0, 0.0),
                                [""], "base_link")
    assert np.isnan(idle.noise_ratio) and [c.linear.x for c in idle.command] == [0.0]


def serve(node, executor, goal, tmp_path, seconds=40.0, travel=TRAVEL, cancel_after=0,
          inputs_after=0.0):
    """
    Send one ServoToShape goal to a servo_node whose arm follows its twists, the cloud fixed.

    The cloud never changes, so a run toward another shape can only end by a rule: the travel
    limit (safety.max_travel = travel) or the request's tolerance, or by a cancel after
    `cancel_after` feedback messages. With inputs_after > 0 the arm and the camera publish
    nothing until that many seconds after the goal is sent. Returns (result, feedback list,
    ServoStatus list, the arm's travel in m, the goal's final status code).
    """
    assert TYPED, "modal_servo_interfaces is not built"
    params = write_params(tmp_path, **{"safety.max_travel": travel,
                                       "frames.camera_to_base": CAMERA_TO_BASE})
    proc = start_node("modal_servo.ros.servo_node", "--ros-args", "--params-file", str(params))
    arm = FollowingArm(node)
    statuses, feedback = [], []
    sub = node.create_subscription(ServoStatus, f"/{NODE_NAME}/servo_status", statuses.append,
                                   50)
    client = ActionClient(node, ServoToShape, f"/{NODE_NAME}/servo_to_shape")
    try:
        end = time.monotonic() + 30
        while not client.server_is_ready() or len(statuses) < 3:  # node up, inputs seen
            assert time.monotonic() < end and proc.poll() is None, "servo_node did not come up"
            if not inputs_after:
                arm.publish()
            spin_until(executor, lambda: False, 1 / RATE)
        sent = client.send_goal_async(goal, feedback_callback=lambda f: feedback.append(
            f.feedback))
        spin_until(executor, lambda: False, inputs_after)
        assert spin_until(executor, sent.done, 10), "the goal was not answered"
        handle = sent.result()
        assert handle.accepted
        done = handle.get_result_async()
        end = time.monotonic() + seconds
        canceled = False
        while not done.done():
            assert time.monotonic() < end, "no result"
            arm.publish()
            spin_until(executor, done.done, 1 / RATE)
            if cancel_after and len(feedback) >= cancel_after and not canceled:
                handle.cancel_goal_async()
                canceled = True
        for _ in range(5):  # the last statuses and twists
            arm.publish()
            spin_until(executor, lambda: False, 1 / RATE)
        return done.result().result, feedback, statuses, arm.travelled(), done.result().status
    finally:
        stop(proc)
        client.destroy()
        node.destroy_subscription(sub)
        arm.destroy()


def test_servo_to_shape_aborts_at_the_travel_limit_with_feedback_and_typed_status(ros, tmp_path):
    node, executor = ros
    goal = ServoToShape.Goal()
    goal.target = encode_xyz(sheet_points(shift=0.03), "base_link")
    seen = chamfer_distance(sheet_points(), sheet_points(shift=0.03))
    goal.tolerance = 0.5 * seen  # never reached: the cloud does not move
    result, feedback, statuses, travelled, _ = serve(node, executor, goal, tmp_path)
    assert result.outcome == "aborted" and "travel limit" in result.detail, result
    assert result.final_error == pytest.approx(seen, rel=0.05)
    assert TRAVEL <= travelled <= TRAVEL + 0.02 / RATE * 4, travelled
    assert len(feedback) >= 3 and all(f.error == pytest.approx(seen, rel=0.05) for f in feedback)
    assert {f.phase for f in feedback} == {"paper"}
    last = statuses[-1]
    assert last.hold == "TRAVEL" and list(last.manipulators) == [""]
    assert last.travel[0] >= TRAVEL and len(last.command) == 1
    assert all(c.linear.x == 0.0 for c in last.command)  # held still
    assert any(abs(s.command[0].linear.x) > 0 for s in statuses)  # it did move before


def test_servo_to_shape_ends_converged_within_its_tolerance(ros, tmp_path):
    node, executor = ros
    goal = ServoToShape.Goal()
    goal.target = encode_xyz(sheet_points(shift=0.03), "base_link")
    seen = chamfer_distance(sheet_points(), sheet_points(shift=0.03))
    goal.tolerance = 1.5 * seen  # already within it
    result, feedback, statuses, travelled, _ = serve(node, executor, goal, tmp_path)
    assert result.outcome == "converged" and "already within" in result.detail, result
    assert result.final_error <= goal.tolerance
    assert statuses[-1].mode == "idle" and travelled == 0.0  # nothing moved


def test_servo_to_shape_rejects_a_goal_file_that_is_not_there(ros, tmp_path):
    node, executor = ros
    goal = ServoToShape.Goal()
    goal.goal_file = str(tmp_path / "missing.ply")
    result, feedback, statuses, travelled, _ = serve(node, executor, goal, tmp_path, seconds=10)
    assert result.outcome == "rejected" and "missing.ply" in result.detail, result
    assert feedback == [] and travelled == 0.0


def test_a_canceled_servo_to_shape_holds_the_arm_still(ros, tmp_path):
    from action_msgs.msg import GoalStatus

    node, executor = ros
    goal = ServoToShape.Goal()
    goal.target = encode_xyz(sheet_points(shift=0.03), "base_link")
    result, feedback, statuses, travelled, code = serve(node, executor, goal, tmp_path,
                                                        travel=0.05, cancel_after=3)
    assert code == GoalStatus.STATUS_CANCELED
    assert result.outcome == "aborted" and result.detail == "canceled", result
    assert 0 < travelled < 0.05  # it moved, and stopped before any limit
    last = statuses[-1]
    assert last.mode == "idle" and all(c.linear.x == 0.0 for c in last.command)


def test_a_servo_to_shape_past_its_timeout_aborts_and_holds_the_arm_still(ros, tmp_path):
    node, executor = ros
    goal = ServoToShape.Goal()
    goal.target = encode_xyz(sheet_points(shift=0.03), "base_link")
    goal.timeout = 0.5  # s; the travel limit, 5 cm, is further than the arm gets by then
    result, feedback, statuses, travelled, _ = serve(node, executor, goal, tmp_path, travel=0.05)
    assert result.outcome == "aborted" and result.detail.startswith("timeout"), result
    assert result.elapsed >= 0.5 and 0 < travelled < 0.05
    assert statuses[-1].mode == "idle" and all(c.linear.x == 0.0 for c in statuses[-1].command)


def test_a_servo_to_shape_sent_before_any_input_waits_for_them(ros, tmp_path):
    """A task started as the camera and the arm come up: the run starts once they publish."""
    node, executor = ros
    goal = ServoToShape.Goal()
    goal.target = encode_xyz(sheet_points(shift=0.03), "base_link")
    goal.tolerance = 0.5 * chamfer_distance(sheet_points(), sheet_points(shift=0.03))
    result, feedback, statuses, travelled, _ = serve(node, executor, goal, tmp_path,
                                                     inputs_after=1.0)
    assert result.outcome == "aborted" and "travel limit" in result.detail, result  # it ran
    assert len(feedback) >= 3 and TRAVEL <= travelled
