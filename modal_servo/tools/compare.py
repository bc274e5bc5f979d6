"""
`modal-servo compare`: sweep results side by side as a Markdown table (an ablation).

Each column is one `modal-servo sweep --json` file, labelled `label=path` (or by the file's
name); each row one figure of its summary, the noise-free surface CD first: an ablation
table for docs/results.md straight from the sweeps' JSON.
"""

from __future__ import annotations

import json
from pathlib import Path

SERVO_PARAMETERS = False  # reads sweep results; no servo runs

ROWS = (  # (row label, how to show a summary's figures)
    ("median / p90 tail surface CD (mm)",
     lambda s: f"{_num(s.get('median_tail_cd_mm'))} / {_num(s.get('p90_tail_cd_mm'))}"),
    ("success (tail CD <= 2 mm)", lambda s: _pct(s.get("success_rate"))),
    ("1 / 2 / 3 grasp points", lambda s: " / ".join(
        _pct((s.get("success_rate_by_points") or {}).get(k)) for k in ("1", "2", "3"))),
    ("runaways", lambda s: str(s.get("runaways", "-"))),
    ("goals with a turn: success", lambda s: _of(s.get("success_rate_turn"), s.get("turn_runs"))),
    ("same: orientation error of the successes, median (deg)",
     lambda s: _num(s.get("median_tail_turn_error_success_deg"))),
    ("turns that change the shape > 2 mm: success", lambda s: _of(
        s.get("success_rate_turn_that_matters"), s.get("turn_runs_that_matter"))),
    ("same: orientation error of the successes, median (deg)",
     lambda s: _num(s.get("median_tail_turn_error_that_matters_deg"))),
    ("ticks gated", lambda s: _pct(s.get("gated_fraction_clean"), 1)),
    ("tail speed of the successes (mm/s)",
     lambda s: _num(s.get("median_tail_speed_success_mm_s"))),
    ("cells (errors)", lambda s: f"{s.get('runs', '-')} ({s.get('errors', 0)})"),
)


def _num(x) -> str:
    return "-" if x is None else f"{x:.2f}"


def _pct(x, digits: int = 0) -> str:
    return "-" if x is None else f"{100 * x:.{digits}f} %"


def _of(rate, runs) -> str:
    return "-" if not runs else f"{_pct(rate)} of {runs}"


def read_summary(path: str) -> dict:
    """Return the summary of a `sweep --json` file; ValueError naming the file if it has none."""
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not a readable sweep JSON ({exc})") from exc
    if not isinstance(doc, dict) or not isinstance(doc.get("summary"), dict):
        raise ValueError(f"{path}: no 'summary' (write one with modal-servo sweep --json)")
    return doc["summary"]


def comparison_table(columns: list[tuple[str, dict]]) -> str:
    """Return the Markdown table of (label, summary) columns, one row per figure of ROWS."""
    lines = ["| | " + " | ".join(label for label, _ in columns) + " |",
             "| --- |" + " --- |" * len(columns)]
    for name, show in ROWS:
        lines.append(f"| {name} | " + " | ".join(show(s) for _, s in columns) + " |")
    return "\n".join(lines)


def add_arguments(parser):
    parser.add_argument("results", nargs="+", metavar="[LABEL=]SWEEP_JSON",
                        help="sweep --json files, one column each (label: the file's name)")


def run(args) -> int:
    columns = []
    for item in args.results:
        label, _, path = item.rpartition("=") if "=" in item else ("", "", item)
        columns.append((label or Path(path).stem, read_summary(path)))
    print(comparison_table(columns))
    return 0
