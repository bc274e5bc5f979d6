"""`modal-servo compare`: sweep summaries side by side, from the sweep's own summary keys."""

import json

import pytest

from modal_servo.cli import main
from modal_servo.tools.compare import comparison_table, read_summary
from modal_servo.tools.sweep import summarize


def record(points, cd, success, turn=None, runaway=False):
    """One sweep run's record, with the fields summarize reads."""
    return {
        "draw": {"points": points, "goal_turn": turn}, "success": success, "tail_cd_mm": cd,
        "tail_node_cd_mm": cd, "runaway": runaway, "gated_fraction": 0.0,
        "tail_median_speed_mm_s": 0.5, "tail_turn_error_deg": 2.0 if turn else None,
        "turn_matters": bool(turn),
    }


def sweep_file(path, records):
    path.write_text(json.dumps({"summary": summarize(records), "runs": records}))
    return str(path)


def test_columns_are_the_sweeps_with_their_own_figures(tmp_path, capsys):
    a = sweep_file(tmp_path / "a.json", [record(1, 0.5, True), record(2, 3.0, False)])
    b = sweep_file(tmp_path / "b.json", [record(1, 0.4, True, turn=[[0.1, 0, 0]]),
                                         record(3, 1.0, True, runaway=True)])
    assert main(["compare", f"shipped={a}", b]) == 0
    table = capsys.readouterr().out.splitlines()
    assert table[0] == "| | shipped | b |"
    rows = {line.split(" | ")[0]: line.split(" | ")[1:] for line in table[2:]}
    assert rows["| median / p90 tail surface CD (mm)"] == ["1.75 / 2.75", "0.70 / 0.94 |"]
    assert rows["| success (tail CD <= 2 mm)"] == ["50 %", "100 % |"]
    assert rows["| 1 / 2 / 3 grasp points"] == ["100 % / 0 % / -", "100 % / - / 100 % |"]
    assert rows["| runaways"] == ["0", "1 |"]
    assert rows["| goals with a turn: success"] == ["-", "100 % of 1 |"]
    assert table[2].startswith("| median / p90 tail surface CD")  # the CD first


def test_a_file_that_is_no_sweep_is_named(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"runs": []}))
    with pytest.raises(ValueError, match="bad.json: no 'summary'"):
        read_summary(str(bad))
    with pytest.raises(ValueError, match="missing.json: not a readable sweep JSON"):
        read_summary(str(tmp_path / "missing.json"))
    assert comparison_table([]).startswith("| |")
