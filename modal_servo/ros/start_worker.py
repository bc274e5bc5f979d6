"""
The process servo_node plans its starts in.

ShapeServo.plan_start: graph fit and build, support set, H.

A start takes 0.1-1 s of numpy, scipy and scikit-fem work. On a worker thread it would share the
GIL with the control loop and hold it for up to 0.1 s at a time on a busy machine (late twists,
DECISIONS.md "DDS and the node's threads"); in its own process, at a lower CPU priority, it shares
nothing with the ticks. No rclpy here: the child imports only the numpy core.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from concurrent.futures import Future
from concurrent.futures.process import BrokenProcessPool, ProcessPoolExecutor

from ..core.model.graph import preload_solver
from ..core.runtime.servo import ShapeServo, StartPlan


def plan_start(servo: ShapeServo, *args) -> StartPlan:
    """Prepare a start in the worker process, on a pickled copy of the servo (the plan returns)."""
    return servo.plan_start(*args)


def _exit_with_parent(parent: int, period: float = 0.5):
    """End the pool worker with its node (a node killed with SIGKILL would leave it waiting)."""
    while os.getppid() == parent:
        time.sleep(period)
    os._exit(0)


def _initialize(parent: int, niceness: int, preload: bool):
    """
    Set the worker up: no SIGINT, gone with `parent` (the node's pid, from the node), niceness.

    The pid comes from the node, not from os.getppid() here: a node that exits while its worker
    still imports has already handed the worker to another parent, and the worker would wait
    for that one forever, holding the node's output open.
    """
    signal.signal(
        signal.SIGINT, signal.SIG_IGN
    )  # Ctrl-C is the node's to handle, not the worker's
    threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True).start()
    if niceness:
        os.nice(niceness)
    if preload:
        preload_solver()


def _ready() -> int:
    return os.getpid()


class StartWorker:
    """
    One spawned process running `plan` (default `plan_start`).

    It runs at `niceness` (added to the node's); replaced if it dies, so a crashed start
    fails that start only.
    """

    def __init__(self, niceness: int = 10, preload: bool = False, plan=plan_start):
        self.plan = plan  # a module-level function (it is pickled by name)
        self._initargs = (os.getpid(), niceness, preload)
        self._pool = self._spawn()

    def _spawn(self) -> ProcessPoolExecutor:
        pool = ProcessPoolExecutor(
            max_workers=1,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_initialize,
            initargs=self._initargs,
        )
        self._ready = pool.submit(
            _ready
        )  # start the process and its imports now, not at the first start
        return pool

    def pid(self, timeout: float = 30.0) -> int:
        """Return the worker process id, once it is up."""
        return self._ready.result(timeout)

    def submit(self, servo: ShapeServo, *args) -> Future:
        """Future of the StartPlan for servo.plan_start(*args)."""
        try:
            return self._pool.submit(self.plan, servo, *args)
        except (
            BrokenProcessPool
        ):  # the process died (killed, out of memory): a new one for this start
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = self._spawn()
            return self._pool.submit(self.plan, servo, *args)

    def shutdown(self):
        self._pool.shutdown(wait=False, cancel_futures=True)
