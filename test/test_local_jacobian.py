"""
controller.law = local_jacobian on a synthetic plant.

Where the paper's law is slow in one direction, probing and Gauss-Newton reach the goal; the probe
design, the Jacobian fit and the safety fall-back.
"""

import numpy as np
import pytest

from modal_servo.core.control.controller import (
    AdaptiveRobustController,
    ControllerGains,
    ConvergenceRule,
)
from modal_servo.core.control.local_jacobian import (
    LocalJacobianController,
    LocalJacobianParams,
    probe_design,
)

RATE = 15.0
K = 2  # manipulation points: 6 axes


def plant(seed=0, m=10, weak=0.01):
    """
    Return features s(x) = J0 x + 0.005 sin(B x) / 20 of grasp positions x (6,), per metre.

    And a paper-law H = J0^T: its closed-loop rates are J0's squared singular values (1 ...
    weak^2).
    """
    rng = np.random.default_rng(seed)
    U = np.linalg.qr(rng.normal(size=(m, 6)))[0]
    V = np.linalg.qr(rng.normal(size=(6, 6)))[0]
    J0 = 3.0 * U @ np.diag([1.0, 0.9, 0.8, 0.7, 0.6, weak]) @ V.T
    B = rng.normal(scale=20.0, size=(m, 6))

    def features(x):
        return J0 @ x + 0.005 * np.sin(B @ x) / 20.0

    return features, J0


def run(controller, features, x0, seconds, noise=0.0, seed=1, trace=None):
    """
    Integrate the applied commands like a velocity-controlled arm; returns the final x (6,).

    trace: a list that gets (phase, x, base_cost) each tick.
    """
    rng = np.random.default_rng(seed)
    x = x0.copy()
    for _ in range(int(seconds * RATE)):
        s = features(x) + rng.normal(scale=noise, size=len(features(x)))
        state = controller.step(s, grasp=x)
        assert np.isfinite(state.v).all()
        assert np.linalg.norm(state.v.reshape(-1, 3), axis=1).max() <= 0.02 + 1e-12
        x = x + state.v / RATE
        if trace is not None:
            trace.append((controller.phase, x.copy(), getattr(controller, "base_cost", None)))
    return x


def make(law, features, x_goal, J0, **params):
    args = (
        J0.T,
        np.ones(J0.shape[0]),
        features(x_goal),
        ControllerGains(k_s=4.0, k_d=0.4),
        RATE,
        0.02,
        0.2,
        ConvergenceRule(rel_tol=0.01),
    )
    if law == "paper":
        return AdaptiveRobustController(*args)
    return LocalJacobianController(*args, params=LocalJacobianParams(**params))


def test_probe_design_is_orthogonal_balanced_and_moves_every_axis():
    for n in (3, 6, 9, 12):
        d = probe_design(n)
        N = len(d)
        assert N > n and N & (N - 1) == 0
        assert np.allclose(d.T @ d, N * np.eye(n))  # orthogonal columns: one LS fit per column
        assert np.allclose(d.sum(axis=0), 0.0)  # the mean pose is where probing started
        assert np.all(np.abs(d) == 1.0)


def test_probing_measures_the_jacobian_where_the_points_are():
    features, J0 = plant()
    x = np.full(6, 0.01)
    ctl = make("local", features, np.zeros(6), J0)
    while ctl.phase in ("paper", "probe"):
        x = run(ctl, features, x, 1.0 / RATE)
    h = 1e-6
    J_true = np.array(
        [(features(ctl.base + h * e) - features(ctl.base - h * e)) / (2 * h) for e in np.eye(6)]
    ).T
    # two-level design at +-2 mm: the curvature of sin(B x) leaves a small bias
    assert ctl.phase == "step" and np.linalg.norm(ctl.J - J_true) < 0.01 * np.linalg.norm(J_true)


def test_where_the_paper_law_is_slow_the_local_jacobian_reaches_the_goal():
    features, J0 = plant()
    x_goal = np.zeros(6)
    V = np.linalg.svd(J0)[2]
    x0 = x_goal + 0.02 * V[-1] + 0.01 * V[0]  # 2 cm along the weakly seen direction
    paper = run(make("paper", features, x_goal, J0), features, x0, 60.0, noise=1e-5)
    local_ctl = make("local", features, x_goal, J0)
    trace = []
    local = run(local_ctl, features, x0, 60.0, noise=1e-5, trace=trace)
    assert np.linalg.norm(paper - x_goal) > 0.01  # measured: 2 cm left along the weak direction
    assert np.linalg.norm(local - x_goal) < 1e-3
    assert local_ctl.probe_rounds >= 1 and local_ctl.state.converged
    costs = [c for phase, _, c in trace if np.isfinite(c)]
    assert np.all(np.diff(costs) <= 0)  # only steps that lower the error are kept


def test_no_point_goes_beyond_max_travel_and_it_still_converges():
    features, J0 = plant()
    V = np.linalg.svd(J0)[2]
    ctl = make("local", features, np.zeros(6), J0, max_travel=0.005)
    trace = []
    run(ctl, features, 0.02 * V[-1], 60.0, trace=trace)
    travel = [
        np.linalg.norm((x - ctl.origin).reshape(-1, 3), axis=1).max()
        for phase, x, _ in trace
        if phase != "paper"
    ]
    assert (
        ctl.phase == "done"
        and np.linalg.norm((ctl.base - ctl.origin).reshape(-1, 3), axis=1).max() <= 0.005
    )
    assert (
        max(travel) <= 0.005 + np.sqrt(3) * ctl.params.probe_step + 1e-4
    )  # probe poses around a base


def test_a_disturbance_after_convergence_starts_over_with_the_paper_law():
    features, J0 = plant()
    ctl = make("local", features, np.zeros(6), J0)
    run(ctl, features, np.full(6, 0.005), 60.0, noise=1e-5)
    assert ctl.phase == "done" and ctl.resume_threshold() >= 0.01 * ctl.e0_norm
    dof = ctl._noise_dof
    ctl.resume()
    assert ctl.phase == "paper" and ctl.probe_rounds == 0 and ctl.J is None
    assert ctl._noise_dof == dof  # the sensor's noise is still known


def test_an_arm_that_does_not_move_gets_finite_commands_and_ends_holding():
    features, J0 = plant()
    ctl = make("local", features, np.zeros(6), J0)
    x = np.full(6, 0.01)
    for _ in range(int(75 * RATE)):  # every probe pose times out (3 s each), J fits to zero
        v = ctl.step(features(x), grasp=x).v
        assert (
            np.isfinite(v).all() and np.linalg.norm(v.reshape(-1, 3), axis=1).max() <= 0.02 + 1e-12
        )
    assert ctl.phase == "done" and ctl.state.converged


def test_rotation_is_refused_with_the_parameter_named():
    with pytest.raises(ValueError, match="controller.rotation"):
        LocalJacobianController(
            np.zeros((6, 4)), np.ones(4), np.zeros(4), ControllerGains(), RATE, rotation=True
        )


def test_it_needs_the_manipulation_points():
    features, J0 = plant()
    with pytest.raises(ValueError, match="manipulation-point positions"):
        make("local", features, np.zeros(6), J0).step(features(np.zeros(6)))
