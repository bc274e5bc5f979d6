"""
Staged tasks: task files checked field by field, and task_runner's RunTask over real DDS.

The simulated 7.3.5 task end to end (sim_cell, servo_node, task_runner) is
test_nodes_dds.test_a_two_stage_task_runs_over_dds_stage_by_stage.
"""

import time

import numpy as np
import pytest

from dds import spin_until, start_node, stop
from test_nodes_dds import RATE, FollowingArm, sheet_points, write_params

from modal_servo.core.params import ConfigError
from modal_servo.core.runtime.task import load_task, task_from_dict, task_names

TRAVEL = 0.004  # m, the DDS run's first stage sets this safety.max_travel


def test_the_shipped_tasks_load():
    assert {"sheet_two_stage", "two_stage_operator"} <= set(task_names())
    sim = load_task("sheet_two_stage")
    assert [s.regrasp for s in sim.stages] == ["none", "service"]
    assert sim.stages[0].goal_request == "/sim_cell/make_goal"
    operator = load_task("two_stage_operator")
    assert [s.goal for s in operator.stages] == ["capture", "file"]
    assert operator.stages[1].parameters == {"frames.grasp_offset": [0.0, 0.0, 0.1]}


@pytest.mark.parametrize("stage, names", [
    ({"goal": {"topic": True}, "grasp": 1}, ["stage 1", "unknown key", "grasp"]),
    ({"goal": {"file": "a.ply", "topic": True}}, ["stage 1", "'goal'"]),
    ({"goal": {}}, ["stage 1", "'goal'"]),
    ({"goal": {"file": 3}}, ["goal.file"]),
    ({"goal": {"file": "a.ply", "request": "/make"}}, ["goal.request"]),
    ({"goal": {"topic": True}, "regrasp": "robot"}, ["'regrasp'", "robot"]),
    ({"goal": {"topic": True}, "timeout": -1}, ["'timeout'"]),
    ({"goal": {"topic": True}, "parameters": {"grasp_offset": [0, 0, 1]}},
     ["parameters", "grasp_offset"]),
    ({"goal": {"topic": True}, "parameters": {"safety.max_speed": -1.0}},
     ["parameters", "safety.max_speed"]),
])
def test_a_bad_stage_is_refused_naming_the_stage_and_the_field(stage, names):
    with pytest.raises(ConfigError) as err:
        task_from_dict({"stages": [stage]})
    assert all(n in str(err.value) for n in names), str(err.value)


def test_a_task_needs_stages_and_later_stages_wait_for_the_operator():
    with pytest.raises(ConfigError, match="stages"):
        task_from_dict({"name": "x"})
    task = task_from_dict({"stages": [{"goal": {"topic": True}}, {"goal": {"capture": True}}]})
    assert [s.regrasp for s in task.stages] == ["none", "operator"]
    assert [s.name for s in task.stages] == ["stage 1", "stage 2"]
    with pytest.raises(ConfigError, match="unknown task 'nope'"):
        load_task("nope")


def test_task_runner_waits_for_the_operator_and_ends_the_task_at_a_failed_stage(ros, tmp_path):
    """
    A two-stage task whose first stage cannot converge: the cloud never moves.

    The runner waits for ~/regrasped (refused while nothing waits), sets the stage's travel
    limit on servo_node (started with a limit ten times longer), then servo_node runs toward the
    goal file until that limit aborts the stage: the task ends there, aborted, the second stage
    never begun, the arm no further than the stage's limit.
    """
    pytest.importorskip("rclpy")
    from rclpy.action import ActionClient
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from modal_servo.core.params import NODE_NAME

    from modal_servo.msgs.typed import TYPED, RunTask

    assert TYPED, "modal_servo_interfaces is not built (./setup.sh builds it)"
    node, executor = ros
    goal = tmp_path / "goal.npy"
    np.save(goal, sheet_points(shift=0.03))
    task = tmp_path / "task.yaml"
    task.write_text(
        "stages:\n"
        f"  - {{name: first, regrasp: operator, goal: {{file: {goal}}}, timeout: 60,\n"
        f"     parameters: {{safety.max_travel: {TRAVEL}}}}}\n"
        "  - {name: second, goal: {topic: true}}\n")
    camera = [0.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0]  # 0.5 m up, looking down
    params = write_params(tmp_path, **{"safety.max_travel": 10 * TRAVEL,
                                       "frames.camera_to_base": camera})
    servo = start_node("modal_servo.ros.servo_node", "--ros-args", "--params-file", str(params))
    runner = start_node("modal_servo.ros.task_runner")
    arm = FollowingArm(node)
    client = ActionClient(node, RunTask, "/task_runner/run_task")
    regrasped = node.create_client(Trigger, "/task_runner/regrasped")
    feedback, statuses = [], []
    sub = node.create_subscription(String, f"/{NODE_NAME}/status", statuses.append, 50)

    def call_regrasped():
        future = regrasped.call_async(Trigger.Request())
        assert spin_until(executor, future.done, 10), "~/regrasped did not answer"
        return future.result()

    def follow(seconds):  # the arm's inputs go on meanwhile
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            arm.publish()
            spin_until(executor, lambda: False, 1 / RATE)

    def run(goal):
        sent = client.send_goal_async(goal, feedback_callback=lambda f: feedback.append(
            f.feedback))
        assert spin_until(executor, sent.done, 10), "the task was not answered"
        assert sent.result().accepted
        return sent.result().get_result_async()

    try:
        end = time.monotonic() + 30
        while not (client.server_is_ready() and regrasped.service_is_ready()) or \
                len(statuses) < 3:  # both nodes up, servo_node's inputs seen
            assert time.monotonic() < end and runner.poll() is None, "task_runner did not start"
            assert servo.poll() is None, servo.stdout.read()[-2000:]
            arm.publish()
            spin_until(executor, lambda: False, 1 / RATE)
        rejected = run(RunTask.Goal(task=str(tmp_path / "missing.yaml")))
        assert spin_until(executor, rejected.done, 10)
        assert rejected.result().result.outcome == "rejected"
        assert "missing.yaml" in rejected.result().result.detail
        assert not call_regrasped().success  # nothing waits for it yet
        done = run(RunTask.Goal(task=str(task)))
        end = time.monotonic() + 20
        while not any(f.step == "regrasp" for f in feedback):
            assert time.monotonic() < end, "the stage did not ask for a regrasp"
            arm.publish()
            spin_until(executor, lambda: False, 1 / RATE)
        follow(1.0)
        assert not any(f.step == "servo" for f in feedback), "servoing before the regrasp"
        answer = call_regrasped()
        assert answer.success and "first" in answer.message, answer
        end = time.monotonic() + 60
        while not done.done():
            assert time.monotonic() < end, "no result"
            arm.publish()
            spin_until(executor, done.done, 1 / RATE)
        result = done.result().result
        assert result.outcome == "aborted" and "stage 1 (first)" in result.detail, result
        assert list(result.stage_names) == ["first"]
        assert list(result.stage_outcomes) == ["aborted"]
        assert result.stage_errors[0] > 0.01  # m: the cloud never came near the goal
        assert any(f.step == "servo" and np.isfinite(f.error) for f in feedback)
        assert {f.stages for f in feedback} == {2} and {f.stage for f in feedback} == {1}
        assert arm.travelled() <= TRAVEL + 0.02 / RATE * 4, arm.travelled()
    finally:
        stop(runner)
        stop(servo)
        client.destroy()
        node.destroy_subscription(sub)
        arm.destroy()


def test_task_and_scenario_files_fail_naming_the_file(tmp_path):
    """An unknown name lists the known ones; a file that is not YAML says which file."""
    from modal_servo.sim.cells.scenario import load_scenario

    with pytest.raises(ConfigError, match="unknown scenario 'nope'.*sheet_roll"):
        load_scenario("nope")
    broken = tmp_path / "broken.yaml"
    broken.write_text("stages: [a, b\n")
    with pytest.raises(ConfigError, match=f"task {broken}: not valid YAML"):
        load_task(str(broken))
    with pytest.raises(ConfigError, match=f"scenario {broken}: not valid YAML"):
        load_scenario(str(broken))
