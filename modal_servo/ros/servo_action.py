"""
`~/servo_to_shape` (modal_servo_interfaces/ServoToShape): one servo run as a ROS action.

The goal sets the target (a cloud, a goal file, or the goal already set), the servo starts from
the shape the object has now (once a cloud and every arm's pose have come, INPUT_WAIT_S at most),
feedback follows every tick, and the result says how the run ended: converged (the law's rule,
or the seen cloud within `tolerance` of the goal; already within it, the servo does not start
and nothing moves), stalled, aborted (a safety hold, a failed start, the timeout, a stop or a
cancel) or rejected (a target that cannot be used). One run at a time; `~/start` and `~/stop`
still work beside it.
"""

from __future__ import annotations

import time

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.task import Future

from ..core.runtime.status import Holding, HoldReason, Mode
from ..msgs.typed import ServoToShape, float_or_nan

# holds that end a run: the servo will not move again by itself
ABORTING = {
    HoldReason.TRAVEL, HoldReason.TURN, HoldReason.WORKSPACE, HoldReason.FAULT, HoldReason.DRIVER
}
# a run asked for before the first cloud or pose waits this long (s, steady clock) for them
INPUT_WAIT_S = 5.0
MISSING = {HoldReason.NO_CLOUD, HoldReason.NO_POSE}


class ServoToShapeServer:
    """The action server of one ServoNode; the node calls `on_status` after every tick."""

    def __init__(self, node):
        self.node = node
        self.active = False
        self._waiting: list[Future] = []  # completed by the next status
        self.server = ActionServer(
            node, ServoToShape, "~/servo_to_shape", execute_callback=self.execute,
            goal_callback=lambda _: GoalResponse.REJECT if self.active else GoalResponse.ACCEPT,
            cancel_callback=lambda _: CancelResponse.ACCEPT,
            callback_group=ReentrantCallbackGroup())

    def on_status(self, status):
        """Hand one tick's Status to the run waiting for it."""
        waiting, self._waiting = self._waiting, []
        for future in waiting:
            future.set_result(status)

    async def _inputs_arrived(self):
        """Wait, tick by tick and at most INPUT_WAIT_S, for a first cloud and every arm's pose."""
        end = time.monotonic() + INPUT_WAIT_S
        while time.monotonic() < end:
            if Holding.parse(self.node.session.fresh(*self.node._times())).reason not in MISSING:
                return
            await self._next_status()

    async def _next_status(self):
        future = Future(executor=self.node.executor)
        self._waiting.append(future)
        return await future

    def _set_target(self, request) -> str:
        """Set the goal the request names; return why it cannot be used ('' if it can)."""
        session = self.node.session
        cloud = request.target
        if cloud.width * cloud.height > 0:
            return self.node.set_goal(cloud)
        if request.goal_file:
            return session.goal_from_file(request.goal_file)
        if session.servo.goal_points is None:
            return ("no goal: give a target cloud or a goal file, or set one first "
                    "(~/capture_goal, goal_points)")
        return ""

    async def execute(self, handle):
        self.active = True
        try:
            return await self._run(handle)
        finally:
            self.active = False

    async def _run(self, handle):
        request, node = handle.request, self.node
        session = node.session
        result = ServoToShape.Result()

        def end(outcome: str, detail: str, succeeded: bool = False):
            result.outcome, result.detail = outcome, detail
            result.final_error = session.seen_error()
            controller = session.servo.controller
            result.final_noise_ratio = float_or_nan(
                None if controller is None else controller.noise_ratio)
            result.elapsed = node._clock_s() - t0
            if succeeded:
                handle.succeed()
            elif handle.is_cancel_requested:
                handle.canceled()
            else:
                handle.abort()
            return result

        t0 = node._clock_s()
        problem = self._set_target(request)
        if problem:
            return end("rejected", problem)
        node.stop_servo()  # from the shape the object has now, toward this goal
        await self._inputs_arrived()
        if _within(request.tolerance, session.seen_error()):
            return end("converged", f"the seen cloud is already within {request.tolerance} m of "
                       "the goal", succeeded=True)
        problem = await node._start()
        if problem:
            return end("aborted", f"start failed: {problem}")
        while True:
            status = await self._next_status()
            error = session.seen_error()
            feedback = ServoToShape.Feedback()
            feedback.error = error
            feedback.noise_ratio = float_or_nan(status.law.get("noise_ratio"))
            feedback.phase, feedback.hold = status.law.get("law_phase", ""), status.hold.name
            handle.publish_feedback(feedback)
            if handle.is_cancel_requested:
                node.stop_servo()
                return end("aborted", "canceled")
            if status.mode is Mode.CONVERGED:
                return end("converged", "the law converged", succeeded=True)
            if _within(request.tolerance, error):
                node.stop_servo()
                return end("converged", f"the seen cloud is within {request.tolerance} m of "
                           "the goal", succeeded=True)
            if status.hold is HoldReason.STALLED:
                return end("stalled", status.holding)
            if status.hold in ABORTING:
                return end("aborted", status.holding)
            if not session.servo.started and session.start_job is None:
                return end("aborted", "the servo was stopped")
            if 0 < request.timeout <= node._clock_s() - t0:
                node.stop_servo()
                return end("aborted", f"timeout: {request.timeout} s")


def _within(tolerance: float, error: float) -> bool:
    """Return whether a seen error (m) meets a request's tolerance (m; 0: none; NaN never does)."""
    return tolerance > 0 and error <= tolerance
