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


@pytest.fixture(scope="module")
def quick():
    return run_sweep(4, 0, 12.0, shipped_values(), workers=2)


def test_quick_sweep_on_the_shipped_defaults_does_not_regress(quick):
    """Seed 0, four cells: no runaway, and at least the successes measured when it was written."""
    summary, records = quick
    assert summary["runs"] == 4 and summary["errors"] == 0
    assert summary["runaways"] == 0
    assert summary["success_rate"] >= 0.75
    assert summary["gated_fraction_clean"] < 0.05
    assert summary["median_tail_cd_mm"] < 2.5  # measured 1.46 mm (region means; 1.66 mm modal)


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
