"""`modal-servo sweep`: randomized cells on the shipped defaults (a quick sweep, fixed seeds)."""

import subprocess
import sys

import pytest

from modal_servo.tools.sweep import plan_draws, run_sweep, shipped_values, summarize


def test_draws_are_reproducible_and_cover_one_to_three_points():
    a, b = plan_draws(12, 5, 10.0), plan_draws(12, 5, 10.0)
    assert a == b
    assert sorted({d["points"] for d in a}) == [1, 2, 3]
    assert [d["points"] for d in a].count(1) == 6
    assert plan_draws(12, 6, 10.0) != a


def test_roll_cells_hold_the_sheets_free_end_and_turn_it_about_its_long_axis():
    import numpy as np

    from modal_servo.sim.physics.objects import make_object
    from modal_servo.sim.cells.random_cell import cell_from_draw

    draws = plan_draws(8, 3, 10.0, cells="roll")
    assert draws == plan_draws(8, 3, 10.0, cells="roll")
    for d in draws:
        turn = np.asarray(d["goal_turn"][0])
        angle = np.degrees(np.linalg.norm(turn))
        assert d["kind"] == "sheet" and d["points"] == 1 and d["goal_class"] == "roll"
        assert 10.0 <= angle <= 30.0
        assert abs(turn[0]) / np.linalg.norm(turn) >= np.cos(np.radians(20.0))
        obj = cell_from_draw(d)[0].object
        sheet = make_object(**obj)
        held = sheet.nodes[sheet.grasp_groups[0]]
        spacing = d["scale"] * 0.12 / 9  # the sheet mesh's 9 cells across
        assert np.ptp(held[:, 1]) >= d["grasp_span"][0] - 2 * spacing  # across the end
        assert np.ptp(held[:, 1]) >= 3 * spacing - 1e-9  # not a point
        assert len(np.unique(np.round(held[:, 0], 6))) == 2  # two node rows deep: a patch
    with pytest.raises(ValueError, match="cells"):
        plan_draws(2, 3, 10.0, cells="rolls")


@pytest.fixture(scope="module")
def quick():
    # translation goals only: with turns the seed-0 cells have a turn runaway (docs/DECISIONS.md)
    return run_sweep(4, 0, 12.0, shipped_values(), workers=2, turn_share=0.0)


def test_quick_sweep_on_the_shipped_defaults_does_not_regress(quick):
    """Seed 0, four cells: no runaway, and at least the successes measured when it was written."""
    summary, records = quick
    assert summary["runs"] == 4 and summary["errors"] == 0
    assert summary["runaways"] == 0
    assert summary["success_rate"] >= 0.75
    # measured 0.0 % since the count test learns from distinct frames only (6.8 % before: the
    # first cloud of run 1, ticked 3 times by a 2-tick latency, shrank the learnt spread)
    assert summary["gated_fraction_clean"] < 0.05
    # measured 0.48 mm (exact surface distances; 0.53 mm before the count test learnt from
    # distinct frames)
    assert summary["median_tail_cd_mm"] < 1.0


def test_sweep_records_and_summary_have_the_documented_fields(quick):
    summary, records = quick
    assert set(summary) >= {
        "runs",
        "success_rate",
        "success_rate_by_points",
        "runaways",
        "p90_tail_cd_mm",
        "gated_fraction_clean",
    }
    assert set(summary["success_rate_by_points"]) == {"1", "2", "3"}
    for r in records:
        assert set(r) >= {
            "success",
            "tail_cd_mm",
            "time_to_2mm_s",
            "runaway",
            "gated_fraction",
            "tail_median_speed_mm_s",
            "tail_grasp_drift_mm",
            "draw",
        }
        assert r["success"] == (r["tail_cd_mm"] <= 2.0)
    assert summarize(records) == summary


def test_sweep_cli_refuses_zero_runs(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "modal_servo", "sweep", "--runs", "0"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "--runs" in proc.stderr


def test_oracle_moves_the_grasps_to_their_goal_and_reaches_a_reachable_goal():
    """sheet_pull_right: the oracle ends on the goal grasp and the goal's surface (simulation)."""
    from dataclasses import replace

    from modal_servo.sim.cells.loop import run_scenario
    from modal_servo.sim.cells.scenario import load_scenario

    scenario = replace(load_scenario("sheet_pull_right"), duration=4.0)
    result = run_scenario(scenario, {"safety.max_linear_speed": 0.03}, controller="oracle")
    h = result.history
    assert h["e_d_mm"][0] > 10.0 and h["e_d_mm"][-1] < 0.1
    assert max(h["speed"]) <= 0.03 + 1e-12
    assert h["true_cd_mm"][-1] < 0.1 * h["true_cd_mm"][0]


def test_summary_counts_reachable_goals_only_when_the_oracle_ran():
    def record(success, reachable=None):
        r = {
            "success": success,
            "tail_cd_mm": 1.0 if success else 5.0,
            "tail_node_cd_mm": 3.0,
            "runaway": False,
            "gated_fraction": 0.0,
            "tail_median_speed_mm_s": 0.0,
            "draw": {"points": 1},
        }
        if reachable is not None:
            r["reachable"] = reachable
        return r

    plain = summarize([record(True), record(False)])
    assert plain["reachable_runs"] is None and plain["success_rate_reachable"] is None
    s = summarize([record(True, True), record(False, True), record(False, False)])
    assert s["reachable_runs"] == 2
    assert s["success_rate_reachable"] == 0.5
    assert s["success_rate"] == 1 / 3
    assert s["success_rate_node_cd"] == 0.0 and s["median_tail_node_cd_mm"] == 3.0


def test_a_sweep_on_a_local_dask_cluster_gives_the_pools_results():
    pytest.importorskip("distributed")
    values = shipped_values()
    pool = run_sweep(4, 9, 3.0, values, workers=2)[1]
    dask = run_sweep(4, 9, 3.0, values, workers=2, cluster="local")[1]
    assert [r["draw"]["run"] for r in dask] == [0, 1, 2, 3]
    for a, b in zip(pool, dask):
        a, b = dict(a), dict(b)
        a.pop("wall_seconds", None), b.pop("wall_seconds", None)
        assert a == b


def test_a_cell_whose_worker_dies_is_retried_once_then_reported_and_the_rest_run():
    pytest.importorskip("distributed")
    from modal_servo.tools.support.cluster import cluster_map

    def run(job):  # nested, so that the workers get it by value
        import os

        if job == "dies":
            os._exit(1)  # the worker process is gone, as on a machine that fails
        return {"job": job}

    done = []
    results = cluster_map(run, ["a", "dies", "b"], "local", workers=2,
                          progress=lambda fraction, r: done.append(fraction),
                          describe=lambda job, error: {"job": job, "error": error})
    by_job = {r["job"]: r for r in results}
    assert by_job["a"] == {"job": "a"} and by_job["b"] == {"job": "b"}
    assert "error" in by_job["dies"] and "KilledWorker" in by_job["dies"]["error"]
    assert done[-1] == 1.0 and len(done) == 3
