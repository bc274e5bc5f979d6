"""
Random servo states, property-based (hypothesis), in the core alone: no rclpy needed.

Whatever the gains, limits, laws and clouds, every command stays finite and inside the speed
limits, a workspace bound holds the arm, and a stopped servo sends nothing.
"""

import os

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from modal_servo.core.runtime.config import ServoConfig  # noqa: E402
from modal_servo.core.runtime.servo import ShapeServo  # noqa: E402
from clouds import sheet  # noqa: E402

# examples: CI's budget; MODAL_SERVO_FUZZ_EXAMPLES=10000 for a deep run (about 0.2 s an example
# here; the servo states take a thirtieth of the cloud properties' count, as in test_fuzz.py)
EXAMPLES = max(1, int(os.environ.get("MODAL_SERVO_FUZZ_EXAMPLES", "3000")) // 30)
STATES = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))


@st.composite
def servo_states(draw):
    values = {
        "controller.k_s": draw(st.floats(1e-3, 1e3)),
        "controller.k_d": draw(st.floats(0, 1e3)),
        "controller.gamma": draw(st.floats(1e-3, 1e6)),
        "controller.k": draw(st.floats(0, 10)),
        "controller.rotation": draw(st.booleans()),
        "gate.enabled": draw(st.booleans()),
        "safety.max_linear_speed": draw(st.floats(0, 0.5)),
        "safety.max_angular_speed": draw(st.floats(0, 3)),
        "frames.grasp_offset": draw(st.lists(st.floats(-0.1, 0.1), min_size=3, max_size=3)),
        "controller.region_count": draw(st.sampled_from([0, 1, 8, 24])),
        "controller.modal_term": draw(st.sampled_from(["always", "after_regions", "never"])),
    }
    return values, draw(st.integers(0, 2**16)), draw(st.floats(0, 0.03)), draw(st.integers(1, 8))


@pytest.fixture(scope="module")
def graph():
    from modal_servo.core.model.graph import build_graph

    return build_graph(ServoConfig().graph)


@STATES
@given(state=servo_states())
def test_commands_are_finite_and_within_the_limits_in_any_state(graph, state):
    values, seed, bump, ticks = state
    rng = np.random.default_rng(seed)
    servo = ShapeServo(ServoConfig.from_values(values), graph)
    pose = np.eye(4)[None]
    pose[0, :3, 3] = [0.03, 0.0, 0.003]
    assert not servo.step(sheet(rng), pose).twists.any()  # not started
    servo.set_goal(sheet(rng, bump=bump))
    servo.start(sheet(rng), pose, np.array([0.0, 0.0, 0.3]))
    for _ in range(ticks):
        out = servo.step(sheet(rng, bump=rng.uniform(0, 0.03)), pose)
        assert np.isfinite(out.twists).all()
        # hypot: a plain norm squares 1e-160 limits into subnormals and misjudges them by 1e-6
        assert np.hypot.reduce(out.twists[:, :3], axis=1).max() <= values[
            "safety.max_linear_speed"
        ] * (1 + 1e-9)
        assert np.hypot.reduce(out.twists[:, 3:], axis=1).max() <= values[
            "safety.max_angular_speed"
        ] * (1 + 1e-9)
        assert out.holding or values["controller.rotation"] or not out.twists[:, 3:].any()
    grasp = servo.manipulation_points(pose)[0]
    outside = ServoConfig.from_values(
        {**values, "safety.workspace_max": [grasp[0] - 0.01, 1.0, 1.0]}
    )
    servo.apply_runtime_config(outside)
    out = servo.step(sheet(rng), pose)  # the manipulation point is now outside the box
    assert not out.twists.any() and ("workspace" in out.holding or out.holding.startswith("gated"))
    servo.stop()
    assert not servo.step(sheet(rng), pose).twists.any()
