"""`modal-servo bench` runs every stage on the shipped defaults (speed is its output)."""

import numpy as np

from modal_servo.core.runtime.config import ServoConfig
from modal_servo.core.model.graph import GraphSpec, build_graph
from modal_servo.tools.bench import bench_size


def test_every_stage_runs_on_the_shipped_defaults():
    graph = build_graph(GraphSpec(node_count=210))
    row = bench_size(graph, ServoConfig.from_values({}), 300, 3, np.random.default_rng(0))
    for stage in ("decode", "features", "position_features", "controller", "whole_step"):
        assert row[stage]["p50"] > 0, stage
    assert row["points_used"] > 0 and row["speedup_vs_dense_p50"] > 0


def test_the_dds_probe_times_clouds_to_twists_through_servo_node():
    """`bench --dds`: servo_node in its own process answers the probe's clouds over DDS."""
    import pytest

    pytest.importorskip("rclpy")
    from modal_servo.ros.harness.latency_probe import measure_in_subprocess

    result = measure_in_subprocess(300, 3.0)
    assert result["samples"] > 0 and result["samples"] + result["unanswered"] >= 40  # 3 s, 15 Hz
    assert result["samples"] >= result["unanswered"]  # most clouds get their twist
    assert np.isfinite(result["p50"]) and result["p50"] <= result["p99"] <= result["max"]
