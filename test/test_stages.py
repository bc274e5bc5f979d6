"""Staged tasks and a vise that lets go, in the simulated cell (paper 7.3.5 and 7.3.4)."""

import numpy as np
import pytest

from modal_servo.sim.physics.cell import Event, SimulatedCell
from modal_servo.sim.physics.objects import make_object
from modal_servo.sim.cells.scenario import Scenario, load_scenario


def lifted_sheet() -> SimulatedCell:
    """Return a sheet cell with its free edge lifted 2 cm and pulled 3 cm (the first stage)."""
    cell = SimulatedCell(make_object("sheet"))
    cell.move_grippers_to(cell.grippers[0].position + [0.0, -0.03, 0.02])
    return cell


def test_a_new_stage_holds_the_old_grasp_where_it_is_and_starts_from_there():
    cell = lifted_sheet()
    old = cell.fixture.groups[0]
    held = cell.x[old].copy()
    cell.begin_stage([[0.0, 0.0, 0.5]])
    assert cell.fixture.fixed[old].all() and not cell.fixture.fixed[cell.fixture.groups[0]].any()
    start = cell.x.copy()
    np.testing.assert_allclose(cell.grippers[0].position, start[cell.fixture.groups[0]].mean(0),
                               atol=0.01)
    for _ in range(15):  # 1 s at 2 cm/s: the middle rises, the old grasp stays put
        cell.command([[0.0, 0.0, 0.02, 0.0, 0.0, 0.0]])
        cell.step(1 / 15)
    np.testing.assert_allclose(cell.x[old], held, atol=1e-9)
    grasped = cell.fixture.groups[0]
    assert cell.x[grasped, 2].mean() - start[grasped, 2].mean() > 0.015
    cell.reset()  # back to the stage's start, not to rest
    np.testing.assert_allclose(cell.x, start)
    assert np.abs(start - cell.object.nodes).max() > 0.02


def test_a_released_vise_lets_the_sheet_hang_from_the_gripper():
    cell = SimulatedCell(make_object("sheet"), events=[
        Event("release", 1.0, np.inf, center=(-0.08, 0.0, 0.0), radius=0.08)])
    vise = cell.object.fixed
    for _ in range(30):  # 2 s of lifting, released after 1 s
        cell.command([[0.0, 0.0, 0.01, 0.0, 0.0, 0.0]])
        cell.step(1 / 15)
        if cell.time < 1.0:
            np.testing.assert_allclose(cell.x[vise], cell.object.nodes[vise])
    assert cell.x[vise, 2].min() > cell.object.nodes[vise, 2].max() + 0.005


def test_stage_plan_gives_each_stage_its_goal_duration_and_hold():
    sc = load_scenario("sheet_two_stage")
    plan = sc.stage_plan()
    assert len(plan) == 2 and plan[0][1] is None and not plan[0][0].stages
    stage, hold = plan[1]
    assert stage.goal_translation == [[0.0, 0.0, 0.015]] and stage.duration == 14.0
    assert hold["grasp_at"] == [[0.0, 0.0, 0.5]] and hold["fix_grasped"] is True


@pytest.mark.parametrize("stage", [{"goal": {}}, {"grasp_at": [[0, 0, 0.5]], "grasp": 1}])
def test_a_stage_without_grasp_at_or_with_unknown_keys_is_refused_by_name(stage):
    with pytest.raises(ValueError, match=r"stages\[0\] needs grasp_at"):
        Scenario.from_dict({"name": "x", "stages": [stage]})
