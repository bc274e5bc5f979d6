"""
Shared fixtures: graphs built once per session into a temporary cache, and the DDS test node.

DDS stays on this host with a domain id of this test process (dds.py).
"""

import os
import signal
import sys
import tempfile

import numpy as np
import pytest

os.environ.setdefault("MODAL_SERVO_CACHE", tempfile.mkdtemp(prefix="modal_servo_test_cache_"))
# goals the tests set are stored (goal.store) here, not in the user's ~/.ros
os.environ["ROS_HOME"] = tempfile.mkdtemp(prefix="modal_servo_test_ros_home_")
sys.path.insert(0, os.path.dirname(__file__))
from dds import dds_env  # noqa: E402  (the tests' own helper module)

os.environ.update({k: v for k, v in dds_env().items() if k.startswith("ROS_")})


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "runs(*jobs): closed-loop runs a test reads (test_closed_loop.run_job)"
    )


_exit_status = []  # the session's, once it has finished


def pytest_sessionfinish(session, exitstatus):
    _exit_status.append(int(exitstatus))


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    """
    End the test process once pytest has reported, with the suite's exit status.

    Children still alive (a start worker, multiprocessing's resource tracker) are named and
    killed first. Nothing the tests left behind (a worker, a DDS participant's threads) can then
    keep the process, or the output it shares with CI, open after the summary.
    """
    if not _exit_status:
        return
    from modal_servo.ros.harness.processes import child_processes

    for pid, command in child_processes(os.getpid()):
        if "resource_tracker" not in command:  # multiprocessing's own, there after any pool
            print(f"conftest: stopping pid {pid} left running by the tests: {command[:160]}",
                  file=sys.stderr)
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(_exit_status[-1])


@pytest.fixture(scope="session")
def paper_graph():
    from modal_servo.core.model.graph import GraphSpec, build_graph

    return build_graph(GraphSpec())


@pytest.fixture(scope="session")
def small_graph():
    from modal_servo.core.model.graph import GraphSpec, build_graph

    return build_graph(GraphSpec(node_count=210, size=(0.04, 0.05, 0.02), num_modes=12))


def top_surface_cloud(graph, n, rng, bump=0.0):
    """Sample n points on the camera-facing half of the graph's surface (graph frame), bumped."""
    zeta = np.arcsin(rng.uniform(0.05, 1.0, n))
    sigma = rng.uniform(-np.pi, np.pi, n)
    pts = graph.shape.surface(zeta, sigma)
    pts[:, 2] += bump * np.cos(pts[:, 0] / graph.shape.size[0] * np.pi / 2)
    return pts


@pytest.fixture(scope="module")
def ros():
    """(node, executor) of an rclpy test node in its own context, for one test module."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("modal_servo_test", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    yield node, executor
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=context)
