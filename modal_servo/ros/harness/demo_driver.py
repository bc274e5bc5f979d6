"""The demo's own ROS node: makes the goal, starts servo_node, follows status and metrics."""

from __future__ import annotations

import json
import time

import numpy as np

from .processes import rss_kb, spawned_children
from ...core.params import NODE_NAME
from ...core.runtime.status import Status
from ...sim.cells.history import RunHistory


def call_trigger(node, name: str, procs, ready_timeout: float = 60.0):
    """Call a std_srvs/Trigger service, spinning node meanwhile; raises if a stack process died."""
    import rclpy
    from std_srvs.srv import Trigger

    client = node.create_client(Trigger, name)
    t_end = time.monotonic() + ready_timeout
    while not client.wait_for_service(timeout_sec=0.5):
        procs.check()
        if time.monotonic() > t_end:
            raise RuntimeError(f"service {name} did not appear within {ready_timeout:.0f} s")
    future = client.call_async(Trigger.Request())
    while not future.done():
        rclpy.spin_once(node, timeout_sec=0.1)
        procs.check()
    node.destroy_client(client)
    return future.result()


def drive(scenario, procs, timeout: float, Progress, stop_when_converged: bool = True,
          task: str | None = None):
    """
    Drive the demo from its own node.

    Make the goal, start the servo, watch status and metrics until the stage's duration has
    passed (or 1 s after convergence when stop_when_converged). A staged scenario then stops the
    servo, has sim_cell change the hold and make the next goal (~/next_stage), and starts the
    servo again, which re-initialises its graph and grasps, for every later stage. task: a task
    file sent to task_runner's ~/run_task instead, which sequences the stages (run_task).
    """
    import rclpy
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import String

    from ..sim_cell_node import LATCHED

    rclpy.init()
    node = rclpy.create_node("modal_servo_demo")
    metrics, stage_metrics = [], []  # this stage's; every finished stage's
    newest = [Status.from_json('{"mode": "idle"}')]  # the newest ~/status
    goals = []  # stamps of the goals sim_cell published

    def on_status(msg):
        newest[0] = Status.from_json(msg.data)

    def on_metrics(msg):  # with the law's errors of the newest status
        m = json.loads(msg.data)
        m["e_s"] = newest[0].law.get("e_s_norm", float("nan"))
        m["z"] = newest[0].law.get("z_norm", float("nan"))
        metrics.append(m)

    node.create_subscription(String, f"/{NODE_NAME}/status", on_status, 10)
    node.create_subscription(String, "/sim_cell/metrics", on_metrics, 50)
    node.create_subscription(PointCloud2, "goal_points",
                             lambda m: goals.append(m.header.stamp), LATCHED)
    deadline = time.monotonic() + timeout
    try:
        if task is not None:
            stopped = run_task(node, procs, task, metrics, stage_metrics, deadline, Progress)
            converged = stopped.startswith("task succeeded")
        else:
            stopped, converged = _run_stages(
                node, procs, scenario, goals, newest, metrics, stage_metrics, deadline, Progress,
                stop_when_converged,
            )
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    if not stage_metrics or not stage_metrics[0]:
        raise RuntimeError("no metrics received from sim_cell")
    return (_demo_result(scenario, stage_metrics, newest[0], converged, stopped),
            stage_history(stage_metrics))


def _run_stages(node, procs, scenario, goals: list, newest: list, metrics: list,
                stage_metrics: list, deadline: float, Progress,
                stop_when_converged: bool) -> tuple[str, bool]:
    """
    Servo every stage of the scenario in turn; return (what stopped the last one, converged).

    Each stage: sim_cell makes its goal (~/make_goal, later ~/next_stage), servo_node receives it
    and starts, the stage is watched, then ~/stop; its metrics go to stage_metrics.
    """
    stopped, converged = "wall-clock limit (--timeout)", False
    plan = scenario.stage_plan()
    for index, (stage, _) in enumerate(plan):
        res = call_trigger(node, "/sim_cell/make_goal" if index == 0 else "/sim_cell/next_stage",
                           procs)
        print(f"  sim_cell: {res.message}")
        if not res.success:
            raise RuntimeError(f"sim_cell: {res.message}")
        _spin_until(node, procs, lambda: len(goals) > index and newest[0].goal, 30.0,
                    "servo_node did not receive the goal within 30 s")
        _start_servo(node, procs)
        print("  servo_node: servoing" + (f" (stage {index + 1} of {len(plan)})"
                                          if len(plan) > 1 else ""))
        metrics.clear()
        stopped = watch(node, procs, stage, metrics, newest, deadline, Progress,
                        stop_when_converged)
        converged = newest[0].converged  # before ~/stop makes the servo idle
        call_trigger(node, f"/{NODE_NAME}/stop", procs)
        if not metrics:
            raise RuntimeError("no metrics received from sim_cell")
        stage_metrics.append(list(metrics))
        if stopped.startswith("wall-clock"):
            break
    return stopped, converged


def _spin_until(node, procs, done, seconds: float, what: str):
    """Spin node until done() holds; RuntimeError(what) after `seconds`, or if a process died."""
    import rclpy

    t_end = time.monotonic() + seconds
    while not done():
        rclpy.spin_once(node, timeout_sec=0.1)
        procs.check()
        if time.monotonic() > t_end:
            raise RuntimeError(what)


def _start_servo(node, procs, seconds: float = 30.0):
    """Call servo_node's ~/start until it accepts (it refuses while its inputs are not fresh)."""
    t_end = time.monotonic() + seconds
    while True:
        res = call_trigger(node, f"/{NODE_NAME}/start", procs)
        if res.success:
            return
        if time.monotonic() > t_end:
            raise RuntimeError(f"servo_node refused to start: {res.message}")
        time.sleep(0.2)


def _demo_result(scenario, stage_metrics: list, status, converged: bool, stopped: str) -> dict:
    """Return the demo's result from every stage's metrics and the last status (mm)."""
    first, last = stage_metrics[0], stage_metrics[-1]
    tail = [x["cd_mm"] for x in last[-15:]]
    return {  # the noise-free surface Chamfer distance first: the shape error that counts
        "final_true_cd_mm": float(last[-1]["true_cd_mm"]),
        "initial_true_cd_mm": float(first[0]["true_cd_mm"]),
        "stage_final_true_cd_mm": [float(m[-1]["true_cd_mm"]) for m in stage_metrics],
        "stage_initial_true_cd_mm": [float(m[0]["true_cd_mm"]) for m in stage_metrics],
        "final_node_cd_mm": float(last[-1].get("node_cd_mm", float("nan"))),
        "scenario": scenario.name,
        "converged": converged,
        "final_cd_mm": float(last[-1]["mean_cd_mm"]),
        "final_frame_cd_mm": float(np.mean(tail)),
        "initial_cd_mm": float(first[0]["cd_mm"]),
        "final_grasp_error_mm": float(last[-1]["e_d_mm"]),
        "final_feature_error": float(status.law.get("e_s_norm", float("nan"))),
        "sim_time_s": float(sum(m[-1]["t"] - m[0]["t"] for m in stage_metrics)),
        "steps": sum(len(m) for m in stage_metrics),
        "stopped_by": stopped,
    }


def run_task(node, procs, task: str, metrics: list, stage_metrics: list, deadline: float,
             Progress) -> str:
    """
    Send `task` to task_runner's ~/run_task and follow it; return how it ended.

    sim_cell's metrics of each stage's servoing (feedback step `servo`) go to stage_metrics, a
    list a stage.
    """
    import rclpy
    from rclpy.action import ActionClient

    from ...msgs.typed import RunTask

    client = ActionClient(node, RunTask, "/task_runner/run_task")
    _spin_until(node, procs, client.server_is_ready, 60.0,
                "task_runner's ~/run_task did not appear within 60 s")
    bar, at = [None], [(0, "")]  # the progress bar of the stage servoing; (stage, step) now
    spans = []  # [first, end) of each stage's servoing in metrics

    def on_feedback(message):
        f = message.feedback
        if (f.stage, f.step) != at[0]:
            if at[0][1] == "servo":
                spans[-1][1] = len(metrics)
                bar[0].done()
            at[0] = (f.stage, f.step)
            print(f"  task_runner: stage {f.stage} of {f.stages} ({f.stage_name}): {f.step}"
                  + (f" - {f.detail}" if f.step != "servo" else ""))
            if f.step == "servo":
                spans.append([len(metrics), None])
                bar[0] = Progress("  servo", 30)
        if f.step == "servo" and len(metrics) > spans[-1][0] and np.isfinite(f.error):
            m = metrics[spans[-1][0]:]
            bar[0](min(1.0, len(m) / 300), f"t={m[-1]['t'] - m[0]['t']:5.1f}s "
                   f"seen CD={1e3 * f.error:5.2f}mm true CD={m[-1]['true_cd_mm']:5.2f}mm")

    sent = client.send_goal_async(RunTask.Goal(task=task), feedback_callback=on_feedback)
    _spin_until(node, procs, sent.done, 60.0, "task_runner did not answer the task in 60 s")
    if not sent.result().accepted:
        raise RuntimeError("task_runner refused the task (a task is running)")
    done = sent.result().get_result_async()
    while not done.done():
        rclpy.spin_once(node, timeout_sec=0.05)
        procs.check()
        if time.monotonic() > deadline:
            sent.result().cancel_goal_async()
            return "wall-clock limit (--timeout)"
    if at[0][1] == "servo":
        spans[-1][1] = len(metrics)
        bar[0].done()
    result = done.result().result
    for name, outcome, error in zip(result.stage_names, result.stage_outcomes,
                                    result.stage_errors):
        print(f"  task_runner: {name}: {outcome}, seen CD {1e3 * error:.2f} mm")
    stage_metrics[:] = [metrics[a:b] for a, b in spans if b > a]
    return f"task {result.outcome}: {result.detail}"


def stage_history(stage_metrics: list) -> RunHistory:
    """
    Return the curves of the stages' servoing ticks, on one time axis.

    The first stage keeps sim_cell's time; sim_cell's time starts again at each later stage, whose
    ticks are put after the last one's.
    """
    history = RunHistory()
    for index, metrics in enumerate(stage_metrics):
        start = history["t"][-1] - metrics[0]["t"] if index else 0.0
        for m in metrics:
            for key in ("cd_mm", "true_cd_mm", "mesh_rms_mm", "e_d_mm", "speed", "points",
                        "e_s", "z"):
                history[key].append(m[key])
            history["t"].append(m["t"] + start)
            history["stage"].append(index)
    return history


def watch(node, procs, stage, metrics, newest, deadline: float, Progress,
          stop_when_converged: bool) -> str:
    """Follow one stage's metrics until it ends; return what ended it."""
    import rclpy

    t_start = None
    bar = Progress("  servo", 30)
    converged_since = None
    stopped = "wall-clock limit (--timeout)"
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
        procs.check()
        if not metrics:
            continue
        m = metrics[-1]
        t_start = metrics[0]["t"] if t_start is None else t_start
        elapsed = m["t"] - t_start
        bar(
            min(1.0, elapsed / stage.duration),
            f"t={elapsed:5.1f}s CD={m['cd_mm']:5.2f}mm e_d={m['e_d_mm']:5.1f}mm "
            f"{newest[0].mode.value} {newest[0].holding[:40]}",
        )
        if newest[0].converged:
            converged_since = converged_since or time.monotonic()
            if stop_when_converged and time.monotonic() - converged_since > 1.0:
                stopped = "converged"
                break
        else:
            converged_since = None
        if elapsed >= stage.duration:
            stopped = "scenario duration"
            break
    bar.done()
    return stopped


def soak(scenario, procs, minutes: float, Progress, warmup_s: float = 60.0) -> dict:
    """
    Run the scenario over and over for `minutes`.

    Servo to convergence (or the scenario's duration), stop, reset the cell, start again. Watches
    every twist_cmd for gaps and the stack's RSS.
    """
    import rclpy
    from geometry_msgs.msg import Twist
    from std_msgs.msg import String

    rclpy.init()
    node = rclpy.create_node("modal_servo_soak")
    twist_times, status = [], [Status.from_json('{"mode": "idle"}')]
    node.create_subscription(
        Twist, "/twist_cmd", lambda _: twist_times.append(time.monotonic()), 50
    )

    def on_status(msg):
        status[0] = Status.from_json(msg.data)

    node.create_subscription(String, f"/{NODE_NAME}/status", on_status, 10)
    pids = {name: proc.pid for name, proc, _ in procs.procs}
    rss = {}
    series = []  # per cycle: [s since start, RSS kB of each process in pids order]
    cycles = converged = 0
    bar = Progress("  soak", 30)
    try:
        print(f"  sim_cell: {call_trigger(node, '/sim_cell/make_goal', procs).message}")
        t0 = time.monotonic()
        end = t0 + 60.0 * minutes
        while time.monotonic() < end:
            if not call_trigger(node, f"/{NODE_NAME}/start", procs).success:
                rclpy.spin_once(node, timeout_sec=0.2)
                continue
            if not series:  # the nodes are up: add their start workers (servo_node's) to the watch
                for name, proc, _ in procs.procs:
                    pids.update({f"{name} worker": child for child in spawned_children(proc.pid)})
            converged += _soak_cycle(node, procs, status, min(end, time.monotonic()
                                                              + scenario.duration),
                                     lambda: _rss_after_warmup(rss, pids, t0, warmup_s))
            cycles += 1
            series.append([round(time.monotonic() - t0, 1)] + [rss_kb(p) for p in pids.values()])
            bar(
                (time.monotonic() - t0) / (end - t0),
                f"cycle {cycles}, {converged} converged, " f"{len(twist_times)} twists",
            )
            call_trigger(node, f"/{NODE_NAME}/stop", procs)
            call_trigger(node, "/sim_cell/reset", procs)
        rss["end"] = {n: rss_kb(p) for n, p in pids.items()}
        bar.done()
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return _soak_result(minutes, cycles, converged, twist_times, rss, pids, series, status[0])


def _soak_cycle(node, procs, status: list, until: float, each_spin) -> bool:
    """Return whether a soak cycle converged: spin until `until` (monotonic s) or 1 s after."""
    import rclpy

    since = None
    while time.monotonic() < until:
        rclpy.spin_once(node, timeout_sec=0.05)
        procs.check()
        each_spin()
        if status[0].converged:
            since = since or time.monotonic()
            if time.monotonic() - since > 1.0:
                return True
        else:
            since = None
    return False


def _rss_after_warmup(rss: dict, pids: dict, t0: float, warmup_s: float):
    """Record every process's RSS once, the first time warmup_s has passed since t0."""
    if "start" not in rss and time.monotonic() - t0 > warmup_s:
        rss["start"] = {n: rss_kb(p) for n, p in pids.items()}


def _soak_result(minutes: float, cycles: int, converged: int, twist_times: list, rss: dict,
                 pids: dict, series: list, status) -> dict:
    """Return a soak's figures: cycles, twists, their gaps (s), RSS (kB), servo_node's counts."""
    gaps = np.diff(twist_times) if len(twist_times) > 1 else np.zeros(0)
    return {
        "minutes": minutes,
        "cycles": cycles,
        "converged_cycles": converged,
        "twists_received": len(twist_times),
        "max_gap_s": float(gaps.max()) if len(gaps) else float("nan"),
        "gaps": gaps,
        "rss_kb": rss,
        "rss_series": {"columns": ["s"] + list(pids), "rows": series},
        "servo_node_late_twists": status.late_twists,
        "servo_node_max_twist_gap_ms": status.max_twist_gap_ms,
    }
