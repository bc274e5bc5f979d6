"""
Helpers for tests over real DDS.

Localhost only, a domain id per test process (conftest.py puts both in the environment; the `ros`
fixture is there too).
"""

import os
import subprocess
import sys
import time


DOMAIN_ID = str(100 + os.getpid() % 90)


def dds_env():
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = DOMAIN_ID
    env["PYTHONUNBUFFERED"] = "1"
    return env


def start_node(module, *args, log=None):
    return subprocess.Popen(
        [sys.executable, "-m", module, *args],
        env=dds_env(),
        stdout=log or subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )


def stop(proc, timeout=10):
    if proc.poll() is None:
        proc.send_signal(2)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def spin_until(executor, predicate, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.02)
        if predicate():
            return True
    return False


def servo_node(params: dict, **hooks_and_options):
    """
    Initialise rclpy with servo parameters (name: value) and build a ServoNode in this process.

    The node's `published` (every command, (k, 6)) and `warnings` (every warning text, throttled
    in the log or not) fill through its on_twist and on_warning hooks. The caller destroys the
    node and shuts rclpy down.
    """
    import rclpy

    from modal_servo.ros.servo_node import ServoNode

    args = [a for name, value in params.items() for a in ("-p", f"{name}:={value}")]
    rclpy.init(args=["--ros-args", *args])
    published, warnings = [], []
    node = ServoNode(on_twist=published.append, on_warning=warnings.append, **hooks_and_options)
    node.published, node.warnings = published, warnings
    return node
