"""
Closed loop in the core (no DDS) on the shipped scenarios: behaviour, not speed.

Every scenario the selected tests use is run once, in two processes, at the module's first test.
"""

import multiprocessing
import os
import re
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from modal_servo.sim.cells.loop import run_scenario
from modal_servo.sim.cells.scenario import load_scenario, scenario_names

# simulated seconds per scenario: long enough to converge, short enough for CI
DURATIONS = {
    "sheet_pull_right": 14,
    "tube_push_left": 10,
    "liver_1point": 12,
    "liver_2point": 14,
    "liver_3point": 30,
    "block_push_down_right": 10,
    "wire_lift_forward": 14,
    "sheet_unreachable": 20,
    "sheet_push_midrun": 20,
    "sheet_occluding_card": 14,
    "sheet_translate_rotate": 14,
    "sheet_roll": 10,
    "sheet_push_to_clamp": 8,
    "sheet_two_stage": 28,  # 14 s a stage
    "sheet_released_end": 20,
    "sheet_background_leak": 12,
    **{f"sheet_card_{f}_{side}": 14 for f in (30, 50, 70) for side in ("far", "grasp")},
}
FIGURES = {  # mm, noise-free surface CD over the last second at DURATIONS (docs/results.md)
    "block_push_down_right": 0.28,
    "liver_1point": 0.08,
    "liver_2point": 0.50,
    "liver_3point": 0.74,
    "sheet_background_leak": 0.38,
    "sheet_card_30_far": 0.39,
    "sheet_card_30_grasp": 0.37,
    "sheet_card_50_far": 0.40,
    "sheet_card_50_grasp": 0.39,
    "sheet_card_70_far": 0.36,
    "sheet_card_70_grasp": 0.35,
    "sheet_occluding_card": 0.38,
    "sheet_pull_right": 0.29,
    "sheet_push_midrun": 0.29,
    "sheet_push_to_clamp": 0.41,
    "sheet_released_end": 3.21,
    "sheet_roll": 0.28,
    "sheet_translate_rotate": 0.21,
    "sheet_two_stage": 0.05,
    "tube_push_left": 0.04,
    "wire_lift_forward": 0.64,
}
KNOWN_FAILING = {}  # scenario -> why it is expected to fail (strict xfail)
# the paper's exact law on sharper features: the graph's propagation c and mode count m are the
# paper's own parameters (6.3); at c = 2, m = 20 its turn stops 13 degrees short on sheet_roll's
# seed 0 (it reaches 0.8-2.1 degrees on seeds 1-4)
PAPER_SHARP = {"controller.law": "paper", "propagation.c": 0.5, "graph.num_modes": 40}
GATE_WINDOWS = {"sheet_occluding_card": (4.0, 8.0), "sheet_background_leak": (5.0, 8.0)}  # s
_runs = {}


def run_job(job):
    """
    Run one job in a worker process.

    A shipped scenario's name (for its test duration), or (name, variant): "gate_off" to the end
    of its gate window, "paper_sharp" (the paper's law on sharper features, PAPER_SHARP) or
    "modal"/"cartesian" resampled at l = 20 (paper 6.2.2).
    """
    if isinstance(job, str):
        sc = load_scenario(job)
        later = sum(float(stage.get("duration", sc.duration)) for stage in sc.stages)
        sc.duration = DURATIONS[job] - later  # a staged task: its later stages as written
        return run_scenario(sc)
    name, variant = job
    sc = load_scenario(name)
    if variant == "gate_off":
        sc.duration = GATE_WINDOWS[name][1] + 0.5
        return run_scenario(sc, {"gate.enabled": False})
    if variant == "paper_sharp":
        sc.duration = 30
        return run_scenario(sc, PAPER_SHARP)
    from modal_servo.tools.study import SAMPLING_CAMERA, SIM_GRAPH

    sc.camera = {**sc.camera, **SAMPLING_CAMERA, "sample_count": 20}
    sc.duration = 8  # measured at 8 s: modal 1.07 mm, cartesian 2.45 mm (12 s: 0.40, 2.59)
    return run_scenario(sc, dict(SIM_GRAPH), controller=variant)


def job_seconds(job) -> float:
    """Return the simulated seconds of a job, to start the longest first."""
    return DURATIONS[job] if isinstance(job, str) else 30.0 if job[1] == "paper_sharp" else 8.0


@pytest.fixture(scope="module", autouse=True)
def scenario_runs(request):
    """Run every job the module's selected tests name (`runs` marks), two at a time."""
    wanted = set()
    for item in request.session.items:
        if item.module is request.module:
            params = getattr(item, "callspec", None)
            if params is not None and "name" in params.params:
                wanted.add(params.params["name"])
            mark = item.get_closest_marker("runs")
            wanted.update(mark.args if mark else ())
    order = sorted(wanted, key=job_seconds, reverse=True)
    workers = min(2, os.cpu_count() or 1, max(1, len(order)))
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        _runs.update(zip(order, pool.map(run_job, order)))
    for name in sorted(n for n in _runs if isinstance(n, str)):  # the figures, for pytest -s
        s = _runs[name].summary()
        print(f"\n{name:26s} {DURATIONS[name]:3d} s  surface CD {s['initial_true_cd_mm']:6.2f} "
              f"-> {s['final_true_cd_mm']:5.2f} mm  turn {s['final_turn_error_deg']:5.1f} deg",
              end="")
    yield
    _runs.clear()


def run(name):
    return _runs[name]


def test_every_scenario_has_a_duration():
    assert set(scenario_names()) == set(DURATIONS)


def test_the_results_table_gives_the_figures_asserted_here():
    from pathlib import Path

    readme = (Path(__file__).parent.parent / "docs" / "results.md").read_text()
    table = {
        m[1]: float(m[2])
        for m in re.finditer(r"^\| `(\w+)` \| \d+ s \| [\d.]+ \| ([\d.]+) \|", readme, re.M)
    }
    assert table == FIGURES


REACHABLE = [n for n in sorted(DURATIONS) if load_scenario(n).reachable]


CARDS = [f"sheet_card_{f}_{side}" for f in (30, 50, 70) for side in ("far", "grasp")]
DISTURBED = {"sheet_push_midrun", "sheet_occluding_card", "sheet_background_leak", *CARDS}


@pytest.mark.parametrize(
    "name",
    [
        (
            pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=KNOWN_FAILING[n]))
            if n in KNOWN_FAILING
            else n
        )
        for n in REACHABLE
    ],
)
def test_reachable_scenarios_converge_and_stay_bounded(name):
    """
    The noise-free surface CD ends at the figure of docs/results.md, and the run stays bounded.

    The last second's mean within 1.5x the figure + 0.2 mm (FIGURES: what the run measured when
    the figure was set; the runs are seeded, so the margin only absorbs a platform's rounding
    and small changes of the law). The feature error falls below half its start.
    """
    r = run(name)
    h = r.history
    cd = np.asarray(h["true_cd_mm"])
    e = np.asarray(h["e_s"])
    final = r.summary()["final_true_cd_mm"]
    figure = FIGURES.get(name, 0.5 * cd[0])  # a known failure has no figure: half its start
    assert final <= 1.5 * figure + 0.2, f"{name}: {final:.2f} mm, docs/results.md says {figure} mm"
    assert np.nanmean(e[-10:]) < 0.5 * e[0]
    if name != "sheet_push_midrun":  # a push really deforms the object for 3 s
        half = len(cd) // 2
        assert cd[half:].max() < cd[0]


@pytest.mark.runs("sheet_roll")
def test_a_turned_and_lifted_sheet_end_is_reached_in_shape_and_in_turn():
    """
    sheet_roll: the gripper turned 25 degrees about the long axis and lifted 2 cm.

    The default law turns the gripper back to within 3 degrees and the shape to within 2.5 mm
    (measured at 10 s: 0.43 mm, 1.8 degrees).
    """
    h = run("sheet_roll").history
    turn = np.asarray(h["turn_error_deg"])
    assert turn[0] == pytest.approx(25.0, abs=0.1)
    assert np.max(h["angular_speed"]) > 0.1  # rad/s: the turn is commanded, not left to the shape
    assert np.mean(h["true_cd_mm"][-15:]) < 2.5
    assert turn[-15:].mean() < 3.0
    assert turn[-len(turn) // 2:].max() < 5.0


@pytest.mark.runs(("sheet_roll", "paper_sharp"))
def test_the_papers_law_turns_and_lifts_the_sheet_end_on_sharper_features():
    """
    sheet_roll with the paper's law (7.3.7 rotation rows), c = 0.5 and 40 modes, 30 s.

    Within 2.5 mm and 3 degrees (measured over scenario seeds 0-4: 0.30-0.80 mm and 0.5-2.6
    degrees); with the shipped c = 2 and 20 modes, seed 0 (this one) stops at 3.3 mm and 13
    degrees.
    """
    r = run(("sheet_roll", "paper_sharp"))
    turn = np.asarray(r.history["turn_error_deg"])
    assert np.max(r.history["angular_speed"]) > 0.1
    assert np.mean(r.history["true_cd_mm"][-15:]) < 2.5
    assert turn[-15:].mean() < 3.0


@pytest.mark.runs("sheet_pull_right")
@pytest.mark.parametrize("name", sorted(DISTURBED))
def test_back_after_push_or_occlusion(name):
    """Final CD within 1.2x of the undisturbed run (+0.3 mm for the noise of single runs)."""
    assert run(name).final_mean_cd_mm <= 1.2 * run("sheet_pull_right").final_mean_cd_mm + 0.3


@pytest.mark.runs("sheet_pull_right")
def test_sheet_reaches_the_goal_within_2mm_with_1mm_depth_noise():
    r = run("sheet_pull_right")
    assert r.final_mean_cd_mm < 2.0
    assert r.summary()["final_true_cd_mm"] < 2.5


@pytest.mark.runs("liver_3point")
def test_three_grasp_points_reach_the_goal_with_the_local_jacobian_law():
    """
    The paper's law stalls at 4.2 mm here (docs/DECISIONS.md).

    The scenario's local_jacobian law converges under 2 mm. Measured: at 30 s (the run here) a
    surface CD of 0.74 mm with the grasps 4.8 mm off; over 60 s, 0.41 mm and 3.6 mm, converged
    after 49 s (the mean-cloud CD asserted: 1.01 mm).
    """
    r = run("liver_3point")
    assert load_scenario("liver_3point").servo["controller.law"] == "local_jacobian"
    assert r.final_mean_cd_mm < 2.5
    assert r.summary()["final_grasp_error_mm"] < 8.0  # the paper's law: 15.7 mm


@pytest.mark.runs("sheet_two_stage")
def test_a_two_stage_task_reaches_each_stage_goal_with_a_new_grasp_and_hold():
    """
    Paper 7.3.5: the pulled edge fixed, the middle grasped, the servo started again.

    Each stage ends within 2.5 mm of its own goal (the paper: 3.52 and 2.69 mm; measured 0.29
    and 0.20 mm), and the second starts far from its goal, so that it has work to do.
    """
    r = run("sheet_two_stage")
    s = r.summary()
    assert sorted(set(r.history["stage"])) == [0, 1]
    assert s["stage_initial_true_cd_mm"][1] > 5.0
    assert max(s["stage_final_true_cd_mm"]) < 2.5
    assert r.converged  # both stages


@pytest.mark.runs("sheet_released_end")
def test_a_sheet_whose_vise_lets_go_ends_near_its_goal_without_running_away():
    """
    Paper 7.3.4: the clamped edge released 4 s in; the sheet hangs flat from the gripper.

    The bent goal is out of reach, so the run ends at the figure of docs/results.md (3.21 mm, with
    the gripper tilted; the paper's ribbon: 7.73 mm), far below the CD just after the release, and
    the grasp never gets 10 mm further from its goal than it started (the sweep's runaway).
    """
    r = run("sheet_released_end")
    h = r.history
    cd, t = np.asarray(h["true_cd_mm"]), np.asarray(h["t"])
    released = cd[(t > 4.0) & (t < 4.5)].max()
    final = r.summary()["final_true_cd_mm"]
    assert released > 10.0 and final < 0.5 * released
    assert final <= 1.5 * FIGURES["sheet_released_end"] + 0.2
    away = np.linalg.norm(np.asarray(h["grasp"]) - r.goal_grasp.ravel(), axis=1)
    assert away.max() <= away[0] + 0.01


@pytest.mark.runs("sheet_unreachable")
def test_unreachable_goal_stays_bounded_and_comes_to_rest():
    h = run("sheet_unreachable").history
    grasp = np.asarray(h["grasp"])
    half = len(grasp) // 2
    tail = grasp[half:]
    assert (
        np.linalg.norm(tail - tail[0], axis=1).max() < 0.01
    )  # bounded: within 1 cm over the last 10 s
    net_speed = np.linalg.norm(tail[-1] - tail[0]) / (len(tail) / 15.0)
    assert net_speed < 1e-3  # mean velocity goes to zero (m/s)
    assert np.isfinite(h["cd_mm"]).all()


@pytest.mark.parametrize("name", sorted(DURATIONS))
def test_commands_are_finite_and_within_the_speed_limit(name):
    h = run(name).history
    speed = np.asarray(h["speed"])
    assert np.isfinite(speed).all() and speed.max() <= 0.02 + 1e-12
    angular = np.asarray(h["angular_speed"])
    assert np.isfinite(angular).all() and angular.max() <= 0.2 + 1e-12


@pytest.mark.runs(("liver_1point", "modal"), ("liver_1point", "cartesian"))
def test_modal_beats_cartesian_under_random_resampling():
    """Paper 6.2.2 on the liver with l = 20 of about 30 points re-sampled every frame."""
    finals = {
        c: run(("liver_1point", c)).summary()["final_true_cd_mm"] for c in ("modal", "cartesian")
    }
    assert finals["modal"] < finals["cartesian"]


@pytest.mark.runs(*((name, "gate_off") for name in GATE_WINDOWS))
@pytest.mark.parametrize("name", sorted(GATE_WINDOWS))
def test_gate_holds_still_through_artifacts(name):
    """
    Hold still through occluding cards and background leaks with the gate (the default).

    The grasp moves at most 3 mm while the card covers half of the sheet or background points
    leak in; the paper's loop (gate off) follows the artifact.
    """
    start, end = GATE_WINDOWS[name]
    h = run(name).history
    t = np.asarray(h["t"])
    grasp = np.asarray(h["grasp"])
    during = (t >= start) & (t <= end)
    i0 = np.flatnonzero(during)[0]
    assert np.linalg.norm(grasp[during] - grasp[i0], axis=1).max() <= 0.003
    assert any(why.startswith("gated") for why in np.asarray(h["holding"])[during])
    off = run((name, "gate_off")).history
    g_off = np.asarray(off["grasp"])
    moved_off = np.linalg.norm(g_off[during[: len(g_off)]] - g_off[i0], axis=1).max()
    assert moved_off > 0.003  # the artifact does drive the ungated loop


@pytest.mark.runs("sheet_pull_right")
@pytest.mark.parametrize("name", CARDS)
def test_cards_over_30_to_70_percent_hold_still_and_end_where_undisturbed(name):
    """
    Issue 8: grasp within 3 mm of where it was when the card came (4 s to 8 s).

    Final CD within 1.1x of the undisturbed run (+0.3 mm for single-run noise).
    """
    h = run(name).history
    t = np.asarray(h["t"])
    grasp = np.asarray(h["grasp"])
    during = (t >= 4.0) & (t <= 8.0)
    i0 = np.flatnonzero(during)[0]
    assert np.linalg.norm(grasp[during] - grasp[i0], axis=1).max() <= 0.003
    assert run(name).final_mean_cd_mm <= 1.1 * run("sheet_pull_right").final_mean_cd_mm + 0.3
