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
