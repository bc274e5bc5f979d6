"""
The control laws on a synthetic linear plant.

The paper's law and controller.law = noise_floor.
"""

import numpy as np
import pytest

from modal_servo.core.control.controller import (
    AdaptiveRobustController,
    ControllerGains,
    LoopCalibration,
)

M, K = 9, 1  # features, grasp points


def plant(rng):
    """
    (H (3k, m), A (m,), J (m, 3k)).

    The model's inversion and a true Jacobian 0.3x the model's.
    """
    H = rng.normal(0, 1, (3 * K, M))
    A = np.r_[np.ones(6), 1.0 + rng.uniform(0, 3, M - 6)]
    J = 0.3 * (H / A).T
    return H, A, J


def law(H, A, s_star, calibrated=True, **kw):
    return AdaptiveRobustController(
        H,
        A,
        s_star,
        ControllerGains(k_s=0.1, k_d=0.1),
        15.0,
        0.02,
        calibration=LoopCalibration(**kw) if calibrated else None,
    )


def test_the_noise_floor_laws_gain_does_not_depend_on_the_graphs_mass():
    """
    A graph of other mass scales the modes, hence H and the features, by one factor c.

    The noise-floor law's command is the same, the paper's changes by c^2.
    """
    rng = np.random.default_rng(0)
    H, A, _ = plant(rng)
    e = rng.normal(0, 1e-3, M)
    for calibrated, expect in ((True, 1.0), (False, 9.0)):
        v1 = law(H, A, np.zeros(M), calibrated).step(e, adapt=False).v
        v3 = law(3 * H, A, np.zeros(M), calibrated).step(3 * e, adapt=False).v
        np.testing.assert_allclose(v3, expect * v1, rtol=1e-9)


def closed_loop(rng, ticks=600, sigma=2e-4, **kw):
    H, A, J = plant(rng)
    r_goal = rng.normal(0, 0.01, 3 * K)
    s_star = J @ r_goal
    ctl = law(H, A, s_star, **kw)
    r = np.zeros(3 * K)
    speeds, errors, converged = [], [], []
    for _ in range(ticks):
        st = ctl.step(J @ r + rng.normal(0, sigma, M))
        r = r + st.v / 15.0
        speeds.append(np.linalg.norm(st.v))
        errors.append(np.linalg.norm(r - r_goal))
        converged.append(st.converged)
    return np.array(speeds), np.array(errors), np.array(converged)


def test_the_noise_floor_law_reaches_the_goal_then_holds_still_there():
    rng = np.random.default_rng(1)
    speeds, errors, converged = closed_loop(rng)
    assert errors[-150:].max() < 1.5e-3  # m: within the noise's reach of the goal
    assert np.median(speeds[-150:]) < 1e-5  # m/s: the noise no longer drives the arm
    # converged well before the end (ShapeServo holds from the first convergence; the law alone,
    # run on, sees rho averaged about the noise floor cross converge_noise now and then)
    assert converged[:-150].any() and converged[-100:].mean() > 0.75
    rng = np.random.default_rng(1)  # the same loop without the noise factor: driven by the noise
    speeds, _, _ = closed_loop(rng, noise_threshold=0.0)
    assert np.median(speeds[-150:]) > 1e-4


def adapting_loop(scale=0.3, adaptive=True, latency=0, adaptation="estimate", ticks=75):
    """
    Run the noise-floor modal law on a plant `scale` x the model, commands `latency` ticks late.

    Returns (position errors (ticks,) m, the law).
    """
    rng = np.random.default_rng(3)
    H, A, J = plant(rng)
    J = J * scale / 0.3
    r_goal = rng.normal(0, 0.01, 3 * K)
    ctl = AdaptiveRobustController(
        H,
        A,
        J @ r_goal,
        ControllerGains(k_s=0.1, k_d=0.1, adaptive=adaptive),
        15.0,
        0.02,
        calibration=LoopCalibration(adaptation=adaptation),
    )
    r, pending, errors = np.zeros(3 * K), [np.zeros(3 * K)] * latency, []
    for _ in range(ticks):
        pending.append(ctl.step(J @ r + rng.normal(0, 2e-5, M)).v)
        r = r + pending.pop(0) / 15.0
        errors.append(np.linalg.norm(r - r_goal))
    return np.array(errors), ctl


def test_adaptation_learns_a_cell_slower_than_the_model_and_gets_there_sooner():
    errors, ctl = adapting_loop()
    assert 0.2 < ctl.theta.mean() < 0.45  # the true Jacobian is 0.3x the model's
    fixed, _ = adapting_loop(adaptive=False)
    assert errors[-1] < 0.5 * fixed[-1]
    paper, ctl = adapting_loop(adaptation="paper")  # the paper's update: inert at this scale
    assert abs(ctl.theta.mean() - 1.0) < 1e-3
    np.testing.assert_allclose(paper, fixed, rtol=1e-6)


def test_adaptation_keeps_theta_where_the_model_is_right():
    errors, ctl = adapting_loop(scale=1.0)
    assert abs(ctl.theta.mean() - 1.0) < 0.1
    fixed, _ = adapting_loop(scale=1.0, adaptive=False)
    assert errors[-1] < 1.5 * fixed[-1]


def test_adaptation_reads_a_late_cell_as_latency_not_as_a_slow_object():
    """Commands 4 ticks late: the delay is measured and the loop slows instead of ringing."""
    errors, ctl = adapting_loop(latency=4, ticks=150)
    assert 2 <= ctl.estimate.delay_ticks <= 5
    assert 0.2 < ctl.theta.mean() < 0.45
    assert errors[-50:].max() < 0.2 * errors[0]


def test_motion_that_does_not_lower_the_error_is_a_stall_and_a_new_error_resumes():
    """
    The features are blind to x, the model is not: the law pushes along x and nothing moves.

    theta stays at the model (adaptation = paper), so that the stall rule alone holds: the
    estimate learns the blind features (theta -> theta_min) and runs away 3x less on its own.
    """
    rng = np.random.default_rng(2)
    H, A, J = plant(rng)
    J[:, 0] = 0.0
    u = (H / A)[0]  # the features the model says x moves
    seen = np.linalg.svd(J)[0][:, :2]  # what y and z do move
    unreachable = u - seen @ (seen.T @ u)
    s_star = J @ rng.normal(0, 0.01, 3 * K) - 2e-3 * unreachable / np.linalg.norm(unreachable)
    runaway = {}
    for stall_travel in (0.0, 0.01):
        ctl = law(H, A, s_star, stall_travel=stall_travel, adaptation="paper")
        r, held = np.zeros(3 * K), False
        for _ in range(450):
            st = ctl.step(J @ r + rng.normal(0, 2e-4, M), adapt=not held, grasp=r)
            held = held or st.stalled  # ShapeServo holds from the first stall
            r = r + (0.0 if held else st.v / 15.0)
        assert not st.converged
        assert held == (stall_travel > 0)
        runaway[stall_travel] = abs(r[0])
    assert runaway[0.0] > 0.05  # without the rule the blind axis runs away
    assert runaway[0.01] < 0.5 * runaway[0.0]
    # held one tick (at most 20 mm/s) after going stall_travel without a 10 % fall
    assert np.linalg.norm(r - ctl.plateau_grasp) < 0.01 + 0.02 / 15
    assert not ctl.disturbed(2.0, stalled=True)
    said = []
    for _ in range(30):  # the object is pushed: the error grows far beyond the plateau
        ctl.step(J @ (r + 0.03) + rng.normal(0, 2e-4, M), adapt=False, grasp=r)
        said.append(ctl.disturbed(2.0, stalled=True))
    first = said.index(True)
    assert all(said[first:])  # and stays beyond: the servo resumes once it has lasted 0.5 s
    ctl.resume()
    assert not ctl.step(J @ r, adapt=False, grasp=r).stalled


def test_one_odd_cloud_does_not_resume_a_stalled_or_converged_law():
    rng = np.random.default_rng(1)
    H, A, J = plant(rng)
    ctl = law(H, A, np.zeros(M))
    for _ in range(60):
        ctl.step(rng.normal(0, 2e-4, M))
    assert not ctl.disturbed(2.0)
    ctl.step(np.full(M, 0.05))  # one cloud 250 sigma off (a glitch the gate let through)
    said = [ctl.disturbed(2.0)]
    for _ in range(30):
        ctl.step(rng.normal(0, 2e-4, M))
        said.append(ctl.disturbed(2.0))
    assert not any(said)
    for _ in range(15):  # an error that lasts does
        ctl.step(np.full(M, 0.01) + rng.normal(0, 2e-4, M))
        said.append(ctl.disturbed(2.0))
    assert said[-1]


def test_a_feature_with_no_data_counts_neither_as_error_nor_in_the_noise_ratio():
    """A region left empty for 4 s, then seen 3 sigma off: rho does not jump (it did, 1e21)."""
    rng = np.random.default_rng(4)
    H, A, _ = plant(rng)
    ctl = AdaptiveRobustController(
        H, A, np.zeros(M + 6), ControllerGains(), 15.0, 0.02, calibration=LoopCalibration(),
        region_weights=np.array([[0.5, 0.5]]),
    )
    noise = 2e-4
    for tick in range(120):
        s = rng.normal(0, noise, M + 6)
        if 30 <= tick < 90:
            s[M:][: 3] = np.nan  # the first region is empty
        st = ctl.step(s)
        if tick == 89:
            assert np.all(st.e_s[M:][: 3] == 0.0)  # no data: no error
            assert np.isfinite(ctl.noise_ratio)
    assert ctl.noise.sigma[M] > 0.5 * noise  # the region's own noise, from its fresh clouds
    assert ctl.noise_ratio < 10.0


@pytest.mark.parametrize("calibrated", [True, False])
def test_a_non_finite_state_resets_the_law_and_says_so(calibrated):
    rng = np.random.default_rng(1)
    H, A, J = plant(rng)
    ctl = law(H, A, np.zeros(M), calibrated)
    for _ in range(20):
        ctl.step(0.01 + rng.normal(0, 2e-4, M))
    ctl.theta[0] = np.nan  # a corrupted state
    st = ctl.step(0.01 + rng.normal(0, 2e-4, M))
    assert st.fault and "reset" in st.fault and not st.v.any()
    assert np.isfinite(ctl.theta).all() and not st.converged
    st = ctl.step(0.01 + rng.normal(0, 2e-4, M))
    assert st.fault is None and np.isfinite(st.v).all()


def test_a_lasting_error_at_one_grasp_is_not_converged():
    """
    Two grasps, each with its own 3 position features, beside 100 modal ones, all at the noise.

    One grasp's features 1.5 sigma off for good: rho, averaged over all 106, stays under the
    bound, that grasp's share does not (5-9 against 2 x 1.5).
    """
    m, noise = 100, 1e-3
    converged = {}
    for offset in (0.0, 1.5):
        rng = np.random.default_rng(5)
        ctl = AdaptiveRobustController(
            np.zeros((6, m)), np.ones(m), np.zeros(m + 6), ControllerGains(), 15.0, 0.02,
            calibration=LoopCalibration(), region_weights=np.eye(2),
        )
        ticks = []
        for _ in range(90):
            s = rng.normal(0, noise, m + 6)
            s[m:][: 3] += offset * noise
            ticks.append(ctl.step(s).converged)
        converged[offset] = any(ticks)
        assert ctl.average_ratio < 1.5
    assert converged == {0.0: True, 1.5: False}


def test_region_means_may_slow_a_residual_pull_but_not_reverse_it():
    """
    One point 5 mm below its goal: its residual reads that, its region mean twice the opposite.

    (The region: a face the camera sees more of as the point moves.) Summed at share 0.5 the
    point runs away; with controller.residual_guard it does not.
    """
    H, A = np.zeros((3, 3)), np.ones(3)  # the modal features do not drive (modal_term never)
    goal = np.array([0.0, 0.0, 0.005])
    end = {}
    for guard in (False, True):
        rng = np.random.default_rng(8)
        ctl = AdaptiveRobustController(
            H,
            A,
            np.zeros(9),
            ControllerGains(k_s=0.1, k_d=0.1),
            15.0,
            0.02,
            calibration=LoopCalibration(residual_guard=guard),
            region_weights=np.array([[0.5, 0.5]]),
            residual_points=1,
        )
        r = np.zeros(3)
        for _ in range(150):
            offset = (r - goal) * [0.0, 0.0, 1.0]  # what the residual sees: the normal offset
            seen = np.r_[np.zeros(3), -2.0 * offset, offset] + rng.normal(0, 2e-5, 9)
            r = r + ctl.step(seen, adapt=False, grasp=r).v / 15.0
        end[guard] = abs(r[2] - goal[2])
    assert end[False] > 0.02  # m: reversed, it runs away
    assert end[True] <= 0.005 + 1e-4  # never further than it started


def rigid_turn_loop(rotation: bool, ticks=450, seed=9):
    """
    Servo the region means of an object rigidly held by one gripper, turned 25 degrees.

    The gripper starts 1 cm and 25 degrees off its goal; the noise-floor law, region means only
    (modal term never).

    Returns the final turn (rad) and offset (m) from the goal.
    """
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    goal = rng.uniform(-0.05, 0.05, (8, 3)) * [1.0, 1.0, 0.2] + [0.06, 0.0, 0.0]  # (K, 3) m
    rows = 6 if rotation else 3
    ctl = AdaptiveRobustController(
        np.zeros((rows, 3)),
        np.ones(3),
        np.r_[np.zeros(3), goal.ravel()],
        ControllerGains(k_s=0.1, k_d=0.1),
        15.0,
        0.02,
        0.2,
        calibration=LoopCalibration(),
        region_weights=np.full((1, 8), 1 / 8),
        rotation=rotation,
    )
    turn = Rotation.from_rotvec(np.radians(25.0) * np.array([0.6, 0.8, 0.0]))
    grasp = np.array([0.01, 0.0, 0.0])
    for _ in range(ticks):
        seen = turn.apply(goal) + grasp + rng.normal(0, 2e-4, goal.shape)
        v = ctl.step(
            np.r_[np.zeros(3), seen.ravel()], adapt=False, grasp=grasp,
            orientations=turn.as_matrix()[None],
        ).v
        grasp = grasp + v[:3] / 15.0
        if rotation:
            turn = Rotation.from_rotvec(v[3:] / 15.0) * turn
    return turn.magnitude(), float(np.linalg.norm(grasp))


def test_the_region_rotation_turns_a_held_object_back_to_its_goal():
    angle, offset = rigid_turn_loop(rotation=True)
    assert np.degrees(angle) < 1.0 and offset < 0.001
    # translation alone cannot undo the turn: the grasp settles off its goal instead
    angle, offset = rigid_turn_loop(rotation=False)
    assert np.degrees(angle) > 24.9


def test_a_turn_about_the_axis_the_regions_lie_on_is_not_commanded():
    """Regions on a line (a rod) show no turn about it: that component is left out, not guessed."""
    goal = np.stack([np.linspace(0.01, 0.2, 8), np.zeros(8), np.zeros(8)], axis=1)
    ctl = AdaptiveRobustController(
        np.zeros((6, 3)), np.ones(3), np.r_[np.zeros(3), goal.ravel()],
        ControllerGains(k_s=0.1, k_d=0.1), 15.0, 0.02, 0.2,
        calibration=LoopCalibration(), region_weights=np.full((1, 8), 1 / 8), rotation=True,
    )
    rng = np.random.default_rng(2)
    errors = rng.normal(0, 1e-3, goal.shape)  # noise, and a bend about z
    errors[:, 1] += 0.05 * goal[:, 0]
    pull = ctl._rotation_pull(errors)
    assert abs(pull[0, 0]) < 1e-12  # about the rod's own axis: nothing
    assert pull[0, 2] > 0.04  # the bend about z is seen (0.05 rad)


def test_the_paper_conversion_moves_the_grasp_with_the_graph_points_turn():
    """7.3.7: x_dot = u_gamma_dot + w x u_gamma(r, t0), w the commanded angular velocity."""
    rng = np.random.default_rng(4)
    H, A = rng.normal(0, 1, (6, 9)), np.r_[np.ones(6), 2.0 + rng.uniform(0, 1, 3)]
    u = np.array([0.0, 0.0, 0.004])  # the grasp 4 mm above its projection on the graph
    s_star, s = np.zeros(9), rng.normal(0, 0.01, 9)
    fast = dict(max_linear_speed=10.0, max_angular_speed=10.0)
    kw = dict(gains=ControllerGains(k_s=0.1, k_d=0.1), rate_hz=15.0, rotation=True, **fast)
    plain = AdaptiveRobustController(H, A, s_star, **kw).step(s, adapt=False).v
    moved = AdaptiveRobustController(H, A, s_star, grasp_offsets=u, **kw).step(s, adapt=False).v
    np.testing.assert_allclose(moved[3:], plain[3:])
    np.testing.assert_allclose(moved[:3] - plain[:3], np.cross(plain[3:], u), atol=1e-15)
    assert np.linalg.norm(np.cross(plain[3:], u)) > 0


def turning_controller(goal: np.ndarray, turn_strips=None) -> AdaptiveRobustController:
    """One turning point: the goal's 8 region means (8, 3), then its residual and surface turn."""
    return AdaptiveRobustController(
        np.zeros((6, 3)), np.ones(3), np.r_[np.zeros(3), goal.ravel(), np.zeros(6)],
        ControllerGains(k_s=0.1, k_d=0.1), 15.0, 0.02, 1.0,
        calibration=LoopCalibration(residual_guard=False),
        region_weights=np.array([[1.0] * 8 + [0.0]]),
        residual_points=1, rotation=True, turn_points=1, turn_strips=turn_strips,
    )


def test_a_point_on_a_strip_turns_by_its_region_means_where_its_surface_turn_does_not_follow():
    """
    turn_strips (controller.strip_ratio): where the surface turn has not followed the gripper.

    The regions are turned 3 degrees about z around the grasp and the surface turn reads
    nothing (a wire's normals). With the learnt turn gain at I (the surface turn followed every
    turn so far) no point turns; with the gain learnt at 0 about z (turning about z moved
    nothing the fit reads) the point on a strip turns back about z, by the region means, and a
    point on a sheet still does not.
    """
    from scipy.spatial.transform import Rotation

    goal = np.random.default_rng(3).uniform(-0.05, 0.05, (8, 3))
    regions = Rotation.from_rotvec([0.0, 0.0, np.radians(3.0)]).apply(goal)
    seen = np.r_[np.zeros(3), regions.ravel(), np.zeros(6)]
    turn = {}
    for strip in (False, True):
        for learnt in (np.eye(3), np.diag([1.0, 1.0, 0.0])):
            ctl = turning_controller(goal, turn_strips=[strip])
            ctl.turn_gains = learnt[None].copy()
            turn[strip, learnt[2, 2]] = ctl.step(seen, adapt=False).v[3:]
    for key in ((False, 1.0), (False, 0.0), (True, 1.0)):
        np.testing.assert_allclose(turn[key], 0.0, atol=1e-12)
    back = turn[True, 0.0]
    assert back[2] < 0 and np.linalg.norm(back[:2]) < 0.1 * abs(back[2])  # against the turn


def test_a_turn_that_changes_nothing_seen_is_not_pushed_on():
    """
    Stop turning where a surface turn reads 3 degrees whatever the gripper does.

    (A tilt its own translation made.) The learnt turn gain falls along it.

    Measured over 30 s: 8 degrees; with the gain held at 1, past 180 degrees.
    """
    from scipy.spatial.transform import Rotation

    goal = np.random.default_rng(3).uniform(-0.05, 0.05, (8, 3))
    ctl = turning_controller(goal)
    rng = np.random.default_rng(5)
    turned = Rotation.identity()
    bias = np.radians([3.0, 0.0, 0.0])
    for _ in range(450):
        seen = np.r_[np.zeros(3), goal.ravel(), np.zeros(3), bias] + rng.normal(0, 2e-4, 33)
        pose = turned.as_matrix()[None]
        v = ctl.step(seen, adapt=False, grasp=np.zeros(3), orientations=pose).v
        turned = Rotation.from_rotvec(v[3:] / 15.0) * turned
    assert np.degrees(turned.magnitude()) < 15.0
    assert ctl.turn_gains[0, 0, 0] < 0.2  # learnt: turning about x changes nothing seen
    gain = ctl.turn_gains[0]
    assert (np.linalg.eigvalsh(gain + gain.T) > -1e-12).all()  # never along the error
    assert np.linalg.norm(gain, 2) <= 1.0 + 1e-12  # and never amplified


def test_no_turn_is_commanded_about_an_axis_the_turn_weights_leave_out():
    """
    A turn about the axis the turn weights leave out is never commanded.

    A learnt gain whose skew part turns a tilt reading about x into a turn about z (a sheet's
    normal there) turns about z; with the turn weights of that sheet (z left out) it does not.
    """
    goal = np.random.default_rng(3).uniform(-0.05, 0.05, (8, 3))

    def turn(weights):
        ctl = turning_controller(goal)
        ctl.turn_gains = np.array([[[0.2, 0.0, -0.8], [0.0, 1.0, 0.0], [0.8, 0.0, 0.2]]])
        seen = np.r_[np.zeros(3), goal.ravel(), np.zeros(3), np.radians([6.0, 0.0, 0.0])]
        for _ in range(3):
            v = ctl.step(seen, adapt=False, grasp=np.zeros(3), turn_weights=weights).v
        return v[3:]

    whole = turn(None)
    assert abs(whole[2]) > 0.5 * np.linalg.norm(whole)
    weighted = turn(np.diag([1.0, 1.0, 0.0])[None])
    assert abs(weighted[2]) < 1e-12
    np.testing.assert_allclose(weighted[:2], whole[:2])


def test_the_gripper_never_turns_along_its_turn_error():
    """
    A surface turn that falls as the gripper turns with it (a drift, not the grasp) is not chased.

    The material at a grasp turns with the gripper, never against it: the learnt gain's
    symmetric part keeps its eigenvalues in [0, 1], so each command turns against the error, across
    it or not at all. A gain free to turn negative learnt -0.92 here and turned 3 degrees along
    the error.
    """
    from scipy.spatial.transform import Rotation

    goal = np.random.default_rng(3).uniform(-0.05, 0.05, (8, 3))
    ctl = turning_controller(goal)
    rng = np.random.default_rng(5)
    turned = Rotation.identity()
    along = []
    for _ in range(450):
        reading = np.radians([6.0, 0.0, 0.0]) - 2.0 * turned.as_rotvec()  # falls as it turns
        seen = np.r_[np.zeros(3), goal.ravel(), np.zeros(3), reading] + rng.normal(0, 2e-4, 33)
        v = ctl.step(seen, adapt=False, grasp=np.zeros(3),
                     orientations=turned.as_matrix()[None]).v
        along.append(float(v[3:] @ ctl.z[-3:]))  # > 0: turning along the filtered error
        turned = Rotation.from_rotvec(v[3:] / 15.0) * turned
    assert max(along) <= 1e-12
