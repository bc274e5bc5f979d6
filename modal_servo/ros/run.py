"""Run one node as a process: configuration errors end it with status 2 and a message."""

from __future__ import annotations

import sys

import rclpy


def run_node(make_node, name: str, args=None, executor=None, on_exit=None) -> int:
    """
    Init rclpy, make the node, spin it until Ctrl-C or shutdown, and clean up.

    A ValueError (ConfigError is one) from make_node prints `name: configuration error: ...` and
    returns 2. executor: a factory (called after init), default rclpy.spin; on_exit(node) runs
    before the node is destroyed (e.g. a last zero twist).
    """
    rclpy.init(args=args)
    try:
        node = make_node()
    except ValueError as exc:
        print(f"{name}: configuration error: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        if executor is None:
            rclpy.spin(node)
        else:
            spinner = executor()
            spinner.add_node(node)
            spinner.spin()
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        if on_exit is not None:
            try:
                on_exit(node)
            except Exception:  # the context may already be shut down
                pass
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def wrap_future(future, executor):
    """Return an rclpy Future that completes with a concurrent.futures `future` (to await)."""
    from rclpy.task import Future

    finished = Future(executor=executor)
    future.add_done_callback(lambda _: finished.set_result(None))
    return finished
