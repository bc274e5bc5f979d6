import numpy as np

from modal_servo.core.control.gate import GateParams, MeasurementGate


def clouds(rng, n=150):
    xy = rng.uniform([-0.06, -0.05], [0.06, 0.05], (n, 2))
    return np.c_[xy, np.zeros(n)]


def warmed_gate(rng, **kw):
    gate = MeasurementGate(GateParams(**kw), 15.0)
    s = np.zeros(6)
    for _ in range(20):  # clean ticks with small noise to learn the innovation scale
        assert gate.check(clouds(rng), s + rng.normal(0, 1e-3, 6), np.zeros(6)) == ""
    return gate


def test_clean_noisy_measurements_never_gate():
    rng = np.random.default_rng(0)
    gate = warmed_gate(rng)
    for _ in range(300):
        assert (
            gate.check(clouds(rng, rng.integers(130, 170)), rng.normal(0, 1e-3, 6), np.zeros(6))
            == ""
        )


def test_point_loss_gates_and_resumes_after_settling():
    rng = np.random.default_rng(1)
    gate = warmed_gate(rng)
    why = gate.check(clouds(rng, 60), rng.normal(0, 1e-3, 6), np.zeros(6))
    assert "point count" in why
    assert gate.check(clouds(rng, 62), rng.normal(0, 1e-3, 6), np.zeros(6))  # still occluded
    answers = [gate.check(clouds(rng), rng.normal(0, 1e-3, 6), np.zeros(6)) for _ in range(6)]
    assert all("settling" in a for a in answers[:4]) and answers[-1] == ""


def test_unexplained_feature_jump_gates_but_commanded_change_does_not():
    rng = np.random.default_rng(2)
    gate = warmed_gate(rng)
    jump = np.array([0.05, 0, 0, 0, 0, 0])
    assert gate.check(clouds(rng), jump, np.zeros(6)) != ""  # nothing commanded explains it
    gate = warmed_gate(rng)
    assert gate.check(clouds(rng), jump, jump) == ""  # the commanded motion predicted it


def test_far_points_gate():
    rng = np.random.default_rng(3)
    gate = warmed_gate(rng)
    leak = np.vstack([clouds(rng, 140), rng.normal([0.0, 0.15, 0.0], 0.01, (20, 3))])
    assert "outside" in gate.check(leak, rng.normal(0, 1e-3, 6), np.zeros(6))


def test_lasting_change_is_accepted_after_max_hold():
    rng = np.random.default_rng(4)
    gate = warmed_gate(rng, max_hold=1.0)
    shifted = np.array([0.05, 0, 0, 0, 0, 0])
    answers = [
        gate.check(clouds(rng), shifted + rng.normal(0, 1e-4, 6), np.zeros(6)) for _ in range(40)
    ]
    assert answers[0] != "" and answers[-1] == ""
    assert sum(a != "" for a in answers) >= 15  # held at least max_hold = 1 s at 15 Hz


def test_disabled_gate_never_holds():
    rng = np.random.default_rng(5)
    gate = warmed_gate(rng, enabled=False)
    assert gate.check(clouds(rng, 10), np.ones(6), np.zeros(6)) == ""


def test_a_count_that_flickers_by_nature_is_learnt_not_gated():
    """
    A random 50-100 % subset every frame (a flickering mask).

    The count test learns the spread.
    """
    rng = np.random.default_rng(3)
    gate = MeasurementGate(GateParams(), 15.0)
    answers = [
        gate.check(
            clouds(rng, int(300 * rng.uniform(0.5, 1.0))), rng.normal(0, 1e-3, 6), np.zeros(6)
        )
        for _ in range(300)
    ]
    assert not any("point count" in a for a in answers)


def test_a_stable_count_still_gates_a_loss_of_a_third():
    rng = np.random.default_rng(4)
    gate = MeasurementGate(GateParams(), 15.0)
    for _ in range(30):
        assert (
            gate.check(clouds(rng, rng.integers(290, 310)), rng.normal(0, 1e-3, 6), np.zeros(6))
            == ""
        )
    assert "point count" in gate.check(clouds(rng, 200), rng.normal(0, 1e-3, 6), np.zeros(6))


def test_a_frame_ticked_again_does_not_shrink_the_learnt_count_spread():
    """
    A latency or a slow camera repeats the first frame: the spread is learnt from distinct frames.

    Measured on the quick sweep's run 1 before: the first cloud ticked 3 times, the spread of the
    counts read 7 points on a 50-100 % subset stream, and the gate held 3 s.
    """
    rng = np.random.default_rng(6)
    gate = MeasurementGate(GateParams(), 15.0)
    first = clouds(rng, 146)
    answers = [gate.check(first, np.zeros(6), np.zeros(6)) for _ in range(8)]
    answers += [
        gate.check(
            clouds(rng, int(190 * rng.uniform(0.5, 1.0))), rng.normal(0, 1e-3, 6), np.zeros(6)
        )
        for _ in range(200)
    ]
    assert not any("point count" in a for a in answers)


def test_a_cloud_ticked_again_gets_its_first_answer_and_teaches_nothing():
    """A tick faster than the camera: the same cloud, with motion commanded since."""
    rng = np.random.default_rng(6)
    gate = warmed_gate(rng)
    cloud, s, step = clouds(rng), rng.normal(0, 1e-3, 6), np.full(6, 0.01)
    assert gate.check(cloud, s, np.zeros(6)) == ""
    scale = gate.innovation_scale
    for _ in range(3):  # the command moved the object, but this cloud cannot show it
        assert gate.check(cloud, s, step) == ""
    assert gate.innovation_scale == scale
    occluded = clouds(rng, 60)
    assert "point count" in gate.check(occluded, s, np.zeros(6))
    assert "point count" in gate.check(occluded, s, np.zeros(6))  # gated while it lasts
