"""
task_runner: staged tasks as the RunTask action, one ServoToShape run a stage.

The task files are read by core/runtime/task.py.

`~/run_task` (modal_servo_interfaces/RunTask) takes a task file. For every stage it stops the
servo, captures the goal if the stage shows it, has the stage regrasped (calls the cell's Trigger,
or waits for `~/regrasped` from the operator), sets the stage's servo_node parameters, takes the
stage's goal (the next cloud on goal_points, or a file), and sends servo_node's
`~/servo_to_shape`, which starts the servo anew from the shape the object has then: a new graph
and new grasps. The task ends at the first stage that does not converge. Needs
modal_servo_interfaces.
"""

from __future__ import annotations

import math
import sys
import time

from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from sensor_msgs.msg import PointCloud2
from std_srvs.srv import Trigger

from ..core.params import NODE_NAME, ConfigError
from ..core.runtime.task import Task, load_task
from ..msgs.messages import stamp_ns
from ..msgs.typed import TYPED, RunTask, ServoToShape
from .run import run_node
from .servo_node import GOAL_VOLATILE, LATCHED


class TaskAborted(Exception):
    """A stage cannot go on: a service failed, a goal did not come, or a cancel."""


class TaskRunner(Node):
    def __init__(self, **node_options):
        super().__init__("task_runner", **node_options)
        if not TYPED:
            raise ConfigError("task_runner needs modal_servo_interfaces (RunTask, ServoToShape): "
                              "build it (modal_servo_interfaces/build.sh, or colcon)")
        self.servo = self.declare_parameter("servo_node", f"/{NODE_NAME}").value.rstrip("/")
        waits = {name: float(self.declare_parameter(name, default).value)
                 for name, default in (("service_timeout", 60.0), ("goal_timeout", 30.0))}
        for name, seconds in waits.items():
            if not seconds > 0:
                raise ConfigError(f"parameter '{name}' must be > 0 (s), got {seconds}")
        self.wait_s, self.goal_wait_s = waits["service_timeout"], waits["goal_timeout"]
        self.group = ReentrantCallbackGroup()
        self.newest_goal: PointCloud2 | None = None  # the last goal cloud seen on goal_points
        self.goal_count = 0  # goal clouds seen so far
        self.used = 0  # goal_count when a stage last took a goal (earlier ones are its)
        self._last_goal_key = None
        for qos in (LATCHED, GOAL_VOLATILE):  # as servo_node: latched and plain publishers
            self.create_subscription(PointCloud2, "goal_points", self._on_goal, qos,
                                     callback_group=self.group)
        self.servo_client = ActionClient(self, ServoToShape, f"{self.servo}/servo_to_shape",
                                         callback_group=self.group)
        self.regrasp_waiting = ""  # the stage waiting for ~/regrasped, '' when none is
        self.regrasped = False
        self.create_service(Trigger, "~/regrasped", self._srv_regrasped,
                            callback_group=self.group)
        self.busy = False
        self.server = ActionServer(
            self, RunTask, "~/run_task", execute_callback=self._execute,
            goal_callback=lambda _: GoalResponse.REJECT if self.busy else GoalResponse.ACCEPT,
            cancel_callback=lambda _: CancelResponse.ACCEPT, callback_group=self.group)
        self.get_logger().info(f"serving ~/run_task for {self.servo}")

    def _on_goal(self, msg: PointCloud2):
        key = (stamp_ns(msg.header), msg.header.frame_id, msg.width * msg.height,
               bytes(msg.data[:64]))
        if key != self._last_goal_key:  # not the same goal through the other subscription
            self._last_goal_key, self.newest_goal = key, msg
            self.goal_count += 1

    def _srv_regrasped(self, request, response):
        response.success = bool(self.regrasp_waiting)
        response.message = (f"{self.regrasp_waiting}: regrasped" if self.regrasp_waiting
                            else "no stage is waiting for a regrasp")
        self.regrasped = response.success
        return response

    async def _sleep(self, seconds: float):
        done = Future(executor=self.executor)
        timer = self.create_timer(seconds, lambda: done.set_result(None),
                                  callback_group=self.group)
        await done
        self.destroy_timer(timer)

    async def _until(self, ready, handle, seconds: float, what: str):
        """Wait until ready() (polled at 10 Hz); raise TaskAborted on a cancel or the timeout."""
        end = time.monotonic() + seconds
        while not ready():
            if handle.is_cancel_requested:
                raise TaskAborted("canceled")
            if time.monotonic() > end:
                raise TaskAborted(f"{what}: nothing within {seconds:.0f} s")
            await self._sleep(0.1)

    async def _call(self, service: str, handle, request=None, kind=Trigger):
        """Call a service (a Trigger by default); raise TaskAborted if it is missing or fails."""
        client = self.create_client(kind, service, callback_group=self.group)
        try:
            await self._until(client.service_is_ready, handle, self.wait_s, f"service {service}")
            response = await client.call_async(request or kind.Request())
        finally:
            self.destroy_client(client)
        if kind is Trigger and not response.success:
            raise TaskAborted(f"{service} failed: {response.message}")
        return response

    async def _set_parameters(self, values: dict, handle):
        from rcl_interfaces.srv import SetParametersAtomically

        request = SetParametersAtomically.Request()
        request.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        response = await self._call(f"{self.servo}/set_parameters_atomically", handle, request,
                                    SetParametersAtomically)
        if not response.result.successful:
            raise TaskAborted(f"{self.servo} refused the stage's parameters: "
                              f"{response.result.reason}")

    async def _execute(self, handle):
        self.busy = True
        try:
            return await self._run(handle)
        finally:
            self.busy, self.regrasp_waiting = False, ""

    async def _run(self, handle):
        t0 = time.monotonic()
        result = RunTask.Result()

        def end(outcome: str, detail: str):
            result.outcome, result.detail = outcome, detail
            result.elapsed = time.monotonic() - t0
            if outcome == "succeeded":
                handle.succeed()
            elif handle.is_cancel_requested:
                handle.canceled()
            else:
                handle.abort()
            self.get_logger().info(f"task: {outcome}: {detail}")
            return result

        try:
            task = load_task(handle.request.task)
        except ConfigError as exc:
            return end("rejected", str(exc))
        self.get_logger().info(f"task {task.name}: {len(task.stages)} stages")
        try:
            for index, stage in enumerate(task.stages):
                outcome, error, detail = await self._stage(task, index, handle)
                result.stage_names.append(stage.name)
                result.stage_outcomes.append(outcome)
                result.stage_errors.append(error)
                self.get_logger().info(f"stage {index + 1} ({stage.name}): {outcome} ({detail}), "
                                       f"seen CD {1e3 * error:.2f} mm")
                if outcome != "converged":
                    return end("aborted", f"stage {index + 1} ({stage.name}): {outcome}: {detail}")
        except TaskAborted as exc:
            await self._call_quietly(f"{self.servo}/stop")
            return end("aborted", f"stage {len(result.stage_names) + 1}: {exc}")
        return end("succeeded", f"{len(task.stages)} stages converged")

    async def _call_quietly(self, service: str):
        client = self.create_client(Trigger, service, callback_group=self.group)
        if client.service_is_ready():
            await client.call_async(Trigger.Request())
        self.destroy_client(client)

    async def _stage(self, task: Task, index: int, handle) -> tuple[str, float, str]:
        """Run one stage: stop, capture, regrasp, parameters, goal, servo (ServoToShape's end)."""
        stage = task.stages[index]
        label = f"stage {index + 1} ({stage.name})"

        def feedback(step: str, detail: str, error=math.nan, noise=math.nan):
            msg = RunTask.Feedback()
            msg.stage, msg.stages, msg.stage_name = index + 1, len(task.stages), stage.name
            msg.step, msg.detail, msg.error, msg.noise_ratio = step, detail, error, noise
            handle.publish_feedback(msg)

        await self._call(f"{self.servo}/stop", handle)
        if stage.goal == "capture":  # the shape shown now, before the regrasp
            feedback("goal", "capturing the shape shown now")
            await self._call(f"{self.servo}/capture_goal", handle)
        if stage.regrasp == "service":
            feedback("regrasp", f"calling {stage.regrasp_service}")
            await self._call(stage.regrasp_service, handle)
        elif stage.regrasp == "operator":
            text = f"{label}: regrasp ({stage.description or 'see the task file'}), then call " \
                   f"{self.get_fully_qualified_name()}/regrasped"
            self.get_logger().info(text)
            feedback("regrasp", text)
            self.regrasped, self.regrasp_waiting = False, label
            await self._until(lambda: self.regrasped, handle, math.inf, "regrasp")
            self.regrasp_waiting = ""
        if stage.parameters:
            await self._set_parameters(stage.parameters, handle)
        goal = ServoToShape.Goal(tolerance=stage.tolerance, timeout=stage.timeout)
        if stage.goal == "topic":
            if stage.goal_request:  # the goal it makes, not one that came before
                feedback("goal", f"calling {stage.goal_request}")
                self.used = self.goal_count
                await self._call(stage.goal_request, handle)
            feedback("goal", "waiting for a goal cloud on goal_points")
            await self._until(lambda: self.goal_count > self.used, handle, self.goal_wait_s,
                              "goal_points")
            goal.target, self.used = self.newest_goal, self.goal_count
        elif stage.goal == "file":
            goal.goal_file = stage.goal_file
        return await self._servo(goal, handle, feedback)

    async def _servo(self, goal, handle, feedback) -> tuple[str, float, str]:
        """Send a ServoToShape goal and follow it; return its outcome, final error (m), detail."""
        feedback("servo", "sending the goal to servo_to_shape")
        await self._until(self.servo_client.server_is_ready, handle, self.wait_s,
                          f"action {self.servo}/servo_to_shape")
        sent = await self.servo_client.send_goal_async(goal, feedback_callback=lambda f: feedback(
            "servo", f"{f.feedback.phase} {f.feedback.hold}".strip(), f.feedback.error,
            f.feedback.noise_ratio))
        if not sent.accepted:
            raise TaskAborted(f"{self.servo}/servo_to_shape refused the goal (a run is active)")
        done = sent.get_result_async()
        while not done.done():
            if handle.is_cancel_requested:
                await sent.cancel_goal_async()
                await done
                raise TaskAborted("canceled")
            await self._sleep(0.1)
        result = done.result().result
        return result.outcome, float(result.final_error), result.detail


def main(args=None):
    return run_node(TaskRunner, "task_runner", args)


if __name__ == "__main__":
    sys.exit(main())
