"""The conditioning measurement: the demo's goal is seen and the paper's law converges to it."""

import numpy as np
import pytest

from modal_servo.sim.cells.jacobian import measure_conditioning
from modal_servo.sim.cells.scenario import load_scenario


def test_one_point_sheet_goal_is_seen_and_every_loop_rate_is_positive():
    result = measure_conditioning(load_scenario("sheet_pull_right"))
    assert result.jacobian.shape == (20, 3)
    assert np.all(np.diff(result.snr_per_cm) <= 0)
    # the scenario converges in the closed-loop tests: its goal must be visible above noise and
    # every direction of the paper's law must contract
    assert result.snr_per_cm[-1] > 1.0
    assert np.all(result.loop_eigenvalues.real > 0)
    assert np.isclose(np.linalg.norm(result.weakest_motion), 1.0)


def test_rotation_is_refused_naming_the_parameter():
    with pytest.raises(ValueError, match="controller.rotation"):
        measure_conditioning(load_scenario("sheet_pull_right"), {"controller.rotation": True})


def test_too_few_noise_frames_are_refused():
    with pytest.raises(ValueError, match="noise_frames"):
        measure_conditioning(load_scenario("sheet_pull_right"), noise_frames=20)
