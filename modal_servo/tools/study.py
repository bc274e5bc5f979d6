"""
`modal-servo study`.

The paper's simulation studies (Section 6, docs/method.md 8) on the liver-like object, with l
points randomly sampled each frame from about 30 front-surface lattice points.
"""

from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor
from copy import deepcopy

import numpy as np

from ..core.model.metrics import oscillation_amplitude
from ..sim.cells.loop import run_scenario
from ..sim.cells.scenario import load_scenario

# the paper's simulation graph: 210 nodes, E = 50, nu = 0.45, M = 1, moment-based pose
SIM_GRAPH = {
    "graph.fit": False,
    "graph.node_count": 210,
    "graph.young_modulus": 50.0,
    "graph.poisson_ratio": 0.45,
    "graph.mass": 1.0,
    "graph.size": [0.065, 0.045, 0.02],
    "graph.pose_mode": "moments",
    "features.camera_facing": True,
    "gate.enabled": False,  # the paper's loop, without this package's measurement gate
    "controller.law": "paper",
    "propagation.c": 2.0,  # whatever a scenario tunes for itself
    # loop gain scales with 1/M (M-orthonormal modes): 5x the 0.05 kg default graph's gains
    # (the gains measured in docs/DECISIONS.md, the table of the paper's studies)
    "controller.k_s": 0.5,
    "controller.k_d": 0.5,
}
SAMPLING_CAMERA = {
    "stride": 23,
    "dropout": 0.0,
    "depth_noise": 0.0005,
}  # about 30 front-surface points


def _case(study, label, scenario, controller="modal", points=20, servo=None, duration=20.0):
    return {
        "study": study,
        "label": label,
        "scenario": scenario,
        "controller": controller,
        "l": points,
        "servo": {**SIM_GRAPH, **(servo or {})},
        "duration": duration,
    }


def study_cases() -> dict:
    """Map each study id to (title, finding the paper reports, cases)."""
    return {**_method_studies(), **_parameter_studies()}


def _method_studies() -> dict:
    """6.2: the modal graph against the previous method, Cartesian features, no robust terms."""
    return {
        "1": (
            "6.2.1 modal graph vs the previous method with online basis recomputation (1 point, "
            "l=20, m=20)",
            "the previous method fails to minimise e_x; its features change more drastically",
            [
                _case("1", "modal graph", "liver_1point"),
                _case(
                    "1",
                    "previous method, basis re-projected each frame",
                    "liver_1point",
                    controller="online_basis",
                ),
            ],
        ),
        "2": (
            "6.2.2 modal-graph vs Cartesian features (1 grasp point, l=20, m=20)",
            "Cartesian oscillates near the target; modal converges",
            [
                _case("2", "modal graph", "liver_1point"),
                _case(
                    "2", "Cartesian + diminishing rigidity", "liver_1point", controller="cartesian"
                ),
            ],
        ),
        "3": (
            "6.2.3 with vs without the adaptive robust terms (1 point, l=20, m=20)",
            "without them e_x does not reach a small bounded region",
            [
                _case("3", "adaptive robust", "liver_1point"),
                _case(
                    "3",
                    "no adaptation, no robust term, no dynamic extension",
                    "liver_1point",
                    controller="modal_plain",
                ),
            ],
        ),
    }


def _parameter_studies() -> dict:
    """6.3: the support size r_s, the sampled points l and the feature dimension m."""
    return {
        "4": (
            "6.3.1 support size r_s (2 points, l=20, m=30)",
            "larger r_s: smaller oscillation and steady-state error",
            [
                _case(
                    "4",
                    f"r_s={rs}",
                    "liver_2point",
                    servo={"propagation.r_s_running": rs, "graph.num_modes": 30},
                )
                for rs in (1.0, 3.0, math.inf)
            ],
        ),
        "5": (
            "6.3.2 number of sampled points l of 30 (2 points, m=30)",
            "more points: smaller oscillation and steady-state error",
            [
                _case("5", f"l={n}", "liver_2point", points=n, servo={"graph.num_modes": 30})
                for n in (28, 25, 20, 10)
            ],
        ),
        "6": (
            "6.3.3 feature dimension m (3 points, l=20)",
            "m = 3k converges fastest and to the smallest error",
            [
                _case("6", f"m={m}", "liver_3point", servo={"graph.num_modes": m})
                for m in (9, 15, 30, 60)
            ],
        ),
    }


def run_case(case: dict, seed: int = 0) -> dict:
    """One case with the scenario's noise and sampling seed offset by `seed`."""
    scenario = load_scenario(case["scenario"])
    scenario.seed += seed
    scenario.camera = {**scenario.camera, **SAMPLING_CAMERA, "sample_count": case["l"]}
    scenario.duration = case["duration"]
    result = run_scenario(scenario, deepcopy(case["servo"]), controller=case["controller"])
    s = result.summary()
    h = result.history
    tail = max(3, len(h["t"]) // 5)
    e_x = np.asarray(h["mesh_rms_mm"])
    band = 1.2 * float(np.median(e_x[-tail:]))
    outside = np.flatnonzero(e_x > band)
    settle = (
        float(h["t"][outside[-1] + 1])
        if len(outside) and outside[-1] + 1 < len(h["t"])
        else (0.0 if not len(outside) else float("nan"))
    )
    return {
        **{k: case[k] for k in ("study", "label", "scenario", "controller", "l")},
        "final_true_cd_mm": s["final_true_cd_mm"],  # noise-free surface CD: the error that counts
        "final_cd_mm": s["final_cd_mm"],  # the camera cloud's (per-pixel mean), as the paper's
        "final_mesh_error": s["final_mesh_error"],
        "final_mesh_rms_mm": s["final_mesh_rms_mm"],
        "oscillation_mm": oscillation_amplitude(h["mesh_rms_mm"]),
        "time_to_converge_s": settle,
        "wall_seconds": s["wall_seconds"],
        "t": h["t"],
        "mesh_rms_mm": h["mesh_rms_mm"],
    }


SEED_AVERAGED = (
    "final_true_cd_mm",
    "final_cd_mm",
    "final_mesh_error",
    "final_mesh_rms_mm",
    "oscillation_mm",
    "time_to_converge_s",
)


def over_seeds(runs: list) -> dict:
    """
    Return the seed-0 run (its curves) with each metric's statistics over seeds.

    Per metric: the mean, `_range` [min, max] and `_ci95` the Student-t 95 % interval of the
    mean ([mean, mean] for one seed).
    """
    from scipy.stats import t as student

    row = dict(runs[0])
    for key in SEED_AVERAGED:
        values = np.array([r[key] for r in runs], dtype=float)
        mean = float(values.mean())
        half = (
            float(student.ppf(0.975, len(values) - 1) * values.std(ddof=1) / np.sqrt(len(values)))
            if len(values) > 1
            else 0.0
        )
        row[key] = mean
        row[key + "_range"] = [float(values.min()), float(values.max())]
        row[key + "_ci95"] = [mean - half, mean + half]
    row["seeds"] = len(runs)
    return row


def run_studies(*, only=None, quick: bool = False, seeds: int = 1, json_path: str | None = None,
                png_path: str | None = None, overrides: dict | None = None) -> int:
    """Run the studies; overrides: servo parameters on top of every case's (`--set`)."""
    from .support.console import write_json
    from .support.plots import plot_study

    seeds = int(seeds)
    if seeds < 1:
        raise ValueError(f"--seeds must be at least 1, got {seeds}")
    studies = study_cases()
    ids = only or list(studies)
    cases = _selected_cases(studies, ids, quick, overrides or {})
    results = _run_cases(cases, seeds)
    rows, figure = _print_table(studies, ids, results, seeds)
    write_json(
        json_path,
        {
            "studies": {
                sid: {"title": studies[sid][0], "paper_finding": studies[sid][1]} for sid in ids
            },
            "overrides": overrides or {},
            "seeds": seeds,
            "rows": rows,
        },
    )
    if png_path:
        plot_study(figure, png_path)
        print(f"\nfigure: {png_path}")
    return 0


def _selected_cases(studies: dict, ids: list, quick: bool, overrides: dict) -> list:
    """Return the cases of the studies `ids`, shortened (quick) and with the overrides."""
    cases = []
    for sid in ids:
        if sid not in studies:
            raise ValueError(f"unknown study {sid!r}; available: {', '.join(studies)}")
        for case in studies[sid][2]:
            if quick:
                case["duration"] = 12.0
            case["servo"].update(overrides)
            cases.append(case)
    return cases


def _setting(case) -> str:
    """Return what a case's run depends on: studies 1-3 share their modal-graph run."""
    return repr((case["scenario"], case["controller"], case["l"], sorted(case["servo"].items()),
                 case["duration"]))


def _run_cases(cases: list, seeds: int) -> list:
    """Run each distinct setting once a seed (2 processes); return one result a case."""
    from .support.console import Progress

    unique = list({_setting(c): c for c in cases}.values())
    tasks = [(case, seed) for case in unique for seed in range(seeds)]
    bar = Progress("study", 30)
    runs = {}
    with ProcessPoolExecutor(max_workers=2) as pool:
        for i, ((case, _), res) in enumerate(zip(tasks, pool.map(run_case, *zip(*tasks)))):
            runs.setdefault(_setting(case), []).append(res)
            bar((i + 1) / len(tasks), f"{res['study']}: {res['label']}")
    bar.done()
    return [
        {**over_seeds(runs[_setting(c)]), "study": c["study"], "label": c["label"]} for c in cases
    ]


def _print_table(studies: dict, ids: list, results: list, seeds: int) -> tuple[list, list]:
    """Print the findings table; return (JSON rows, the figure's panels)."""
    rows, figure = [], []
    spread = f"{'95 % CI':>12}" if seeds > 1 else ""
    print(
        f"\n{'study':<6}{'case':<44}{'surface CD':>11}{spread}{'cloud CD':>9}{'e_x m^2':>11}"
        f"{'rms mm':>8}{'osc mm':>8}{'t_conv s':>9}"
        + (f"   (mm; means over {seeds} seeds)" if seeds > 1 else "   (mm)")
    )
    for sid in ids:
        title, finding, _ = studies[sid]
        mine = [r for r in results if r["study"] == sid]
        print(f"-- {title}\n   paper: {finding}")
        for r in mine:
            low, high = r["final_true_cd_mm_ci95"]
            cd_range = f"{f'{low:.2f}-{high:.2f}':>12}" if seeds > 1 else ""
            print(
                f"{sid:<6}{r['label'][:43]:<44}{r['final_true_cd_mm']:11.2f}{cd_range}"
                f"{r['final_cd_mm']:9.2f}{r['final_mesh_error']:11.2e}"
                f"{r['final_mesh_rms_mm']:8.2f}"
                f"{r['oscillation_mm']:8.2f}{r['time_to_converge_s']:9.1f}"
            )
        cases = [{"label": r["label"], "t": r["t"], "mesh_rms_mm": r["mesh_rms_mm"]} for r in mine]
        figure.append({"title": title, "cases": cases})
        rows.extend({k: v for k, v in r.items() if k not in ("t", "mesh_rms_mm")} for r in mine)
    return rows, figure


def add_arguments(parser):
    parser.add_argument("--json")
    parser.add_argument("--png", default="study.png")
    parser.add_argument("--quick", action="store_true", help="shorter runs (CI)")
    parser.add_argument("--only", nargs="*", help="study ids to run (1-6)")
    parser.add_argument(
        "--seeds", type=int, default=1,
        help="run every case with this many noise and sampling seeds; the table gives the "
        "mean and its 95 %% interval (Student t; the JSON also has the range; default 1: seed 0)",
    )


def run(args) -> int:
    from .support.console import servo_overrides

    return run_studies(only=args.only, quick=args.quick, seeds=args.seeds, json_path=args.json,
                       png_path=args.png, overrides=servo_overrides(args))
