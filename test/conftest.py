"""Shared fixtures: graphs are built once per session into a temporary cache."""
import os
import tempfile

import numpy as np
import pytest

os.environ.setdefault("MODAL_SERVO_CACHE", tempfile.mkdtemp(prefix="modal_servo_test_cache_"))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


@pytest.fixture(scope="session")
def paper_graph():
    from modal_servo.graph import GraphSpec, build_graph

    return build_graph(GraphSpec())


@pytest.fixture(scope="session")
def small_graph():
    from modal_servo.graph import GraphSpec, build_graph

    return build_graph(GraphSpec(node_count=210, size=(0.04, 0.05, 0.02), num_modes=12))


def top_surface_cloud(graph, n, rng, bump=0.0):
    """n points on the camera-facing half of the graph's surface (graph frame), with an optional bump."""
    zeta = np.arcsin(rng.uniform(0.05, 1.0, n))
    sigma = rng.uniform(-np.pi, np.pi, n)
    pts = graph.shape.surface(zeta, sigma)
    pts[:, 2] += bump * np.cos(pts[:, 0] / graph.shape.size[0] * np.pi / 2)
    return pts
