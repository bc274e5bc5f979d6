"""ShapeServo (the whole servo step without ROS): thinning of large clouds, holds."""

import numpy as np
import pytest

from modal_servo.core.runtime.config import ServoConfig
from modal_servo.core.model.frames import transform_points
from modal_servo.core.runtime.servo import ShapeServo


def organized_sheet(rng, bump=0.0, holes=0.2, rows=480, cols=640):
    """Make a 640 x 480 depth image of a 0.06 x 0.09 m sheet (base frame, NaN holes removed)."""
    x, y = np.meshgrid(np.linspace(-0.03, 0.03, cols), np.linspace(-0.045, 0.045, rows))
    z = 0.0025 + bump * (x + 0.03) ** 2 / 0.0036 + rng.normal(0, 0.0005, x.shape)
    pts = np.stack([x, y, z], -1).reshape(-1, 3)
    return pts[rng.random(len(pts)) >= holes]


def started(max_points, rest, goal):
    servo = ShapeServo(
        ServoConfig.from_values(
            {
                "features.max_points": max_points,
                "graph.fit": False,
                "frames.camera_to_base": [0, 0, 0.3, 1, 0, 0, 0],
                "gate.enabled": False,
            }
        )
    )
    servo.set_goal(goal)
    servo.start(rest, np.eye(4)[None], np.array([0.0, 0.0, 0.3]))
    return servo


def test_thinning_a_640x480_cloud_keeps_its_features():
    rng = np.random.default_rng(3)
    rest, goal, bent = (
        organized_sheet(rng),
        organized_sheet(rng, 0.01),
        organized_sheet(rng, 0.005),
    )
    full = started(10_000_000, rest, goal)
    thin = started(3000, rest, goal)
    assert full.stride == 1 and thin.stride == int(np.ceil(len(rest) / 3000)) > 50
    assert len(thin.goal_points) <= 3000
    s_full = full.features(bent)
    change = np.linalg.norm(s_full - full.features(rest))  # what a 5 mm bend does to the features
    # the same graph pose and support set: the stride alone (measured: 0.8 % of the bend)
    strided = full.extractor.features(transform_points(full.base_to_graph, bent[:: thin.stride])).s
    assert np.linalg.norm(strided - s_full) < 0.03 * change
    # end to end: thinned from the start on (the support set N0 then comes from ~3000 points, as
    # with the paper's 100-300; measured: 10 % in size, cosine 0.995)
    m = full.graph.num_modes  # s_star: the modal features, then the region means
    e_full, e_thin = (
        s_full - full.controller.s_star[:m],
        thin.features(bent) - thin.controller.s_star[:m],
    )
    assert np.linalg.norm(e_thin - e_full) < 0.2 * np.linalg.norm(e_full)
    assert e_thin @ e_full > 0.98 * np.linalg.norm(e_thin) * np.linalg.norm(e_full)


def test_the_stride_is_fixed_at_start_so_lost_points_still_show():
    rng = np.random.default_rng(4)
    rest = organized_sheet(rng)
    servo = started(3000, rest, organized_sheet(rng, 0.01))
    used = servo.step(rest, np.eye(4)[None]).points_used
    covered = rest[rest[:, 0] > -0.012]  # a card over the 30 % of the sheet at x < -0.012
    used_covered = servo.step(covered, np.eye(4)[None]).points_used
    assert used_covered == pytest.approx(
        0.7 * used, rel=0.05
    )  # the gate's point-count test sees the card


def test_a_prepared_start_changes_nothing_until_committed_and_follows_a_new_goal():
    rng = np.random.default_rng(5)
    rest, goal, other = (
        organized_sheet(rng, rows=40, cols=60),
        organized_sheet(rng, 0.01, rows=40, cols=60),
        organized_sheet(rng, -0.01, rows=40, cols=60),
    )
    servo = started(3000, rest, goal)
    servo.stop()
    plan = servo.plan_start(rest, np.eye(4)[None], np.array([0.0, 0.0, 0.3]))
    assert not servo.started  # preparing (on the node's worker thread) leaves the servo alone
    servo.set_goal(other)  # a goal that arrives while the start is being prepared
    servo.apply_start(plan)
    assert servo.started
    m = servo.graph.num_modes  # s_star: modal features, then the new goal's position features
    np.testing.assert_allclose(servo.controller.s_star[:m], servo.features(other), atol=1e-12)
    assert np.linalg.norm(servo.features(other) - servo.features(goal)) > 0
    other_g = transform_points(servo.base_to_graph, servo.goal_points)
    np.testing.assert_allclose(
        servo.controller.s_star[m:], servo.positions.values(other_g), atol=1e-12
    )


@pytest.mark.parametrize("stall_travel", [0.0, 0.01])
def test_moving_without_progress_stalls_and_a_push_servos_again(stall_travel):
    """The cloud never follows the arm: it stops stall_travel on and says why, until disturbed."""
    from clouds import sheet

    rng = np.random.default_rng(6)
    servo = ShapeServo(
        ServoConfig.from_values(
            {"graph.fit": False, "gate.enabled": False, "controller.stall_travel": stall_travel,
             "safety.max_travel": 0.0}
        )
    )
    servo.set_goal(sheet(rng, bump=0.01))
    ee = np.eye(4)[None].copy()
    servo.start(sheet(rng), ee, np.array([0.0, 0.0, 0.3]))
    holds, moved = [], []
    for tick in range(150):
        out = servo.step(sheet(rng), ee)
        holds.append(out.holding)
        ee[0, :3, 3] += out.twists[0, :3] / 15.0
        moved.append(float(np.linalg.norm(ee[0, :3, 3])))
    stalled = [h.startswith("stalled") for h in holds]
    if not stall_travel:
        assert not any(stalled) and moved[-1] > 0.05  # it runs on at the speed cap
        return
    first = stalled.index(True)
    assert "controller.stall_travel" in holds[first]
    assert all(stalled[first:])  # and holds from then on
    assert 0.01 < moved[first] < 0.01 + 2 * 2.5 * 0.02  # 2 s at most past the plateau
    assert moved[-1] == moved[first]
    for _ in range(30):  # the object is lifted 3 cm: a new error, far beyond the plateau's
        out = servo.step(sheet(rng) + [0.0, 0.0, 0.03], ee)
    assert not out.holding.startswith("stalled") and np.abs(out.twists).max() > 0


def test_an_end_effector_turned_past_max_turn_holds_still():
    from scipy.spatial.transform import Rotation

    from modal_servo.core.runtime.status import HoldReason

    rng = np.random.default_rng(6)
    rest = organized_sheet(rng, rows=40, cols=60)
    goal = organized_sheet(rng, 0.01, rows=40, cols=60)
    servo = ShapeServo(ServoConfig.from_values({
        "graph.fit": False, "gate.enabled": False, "controller.rotation": True,
        "safety.max_turn": 0.3, "frames.camera_to_base": [0, 0, 0.3, 1, 0, 0, 0]}))
    servo.set_goal(goal)
    servo.start(rest, np.eye(4)[None], np.array([0.0, 0.0, 0.3]))
    pose = np.eye(4)
    assert servo.step(rest, pose[None]).holding.reason is not HoldReason.TURN
    for angle, held in ((0.25, False), (0.35, True)):
        pose[:3, :3] = Rotation.from_rotvec([angle, 0.0, 0.0]).as_matrix()
        out = servo.step(rest, pose[None])
        assert (out.holding.reason is HoldReason.TURN) is held, out.holding
        assert servo.limits.turn == pytest.approx(angle)
    assert not out.twists.any()


def test_the_workspace_box_is_cut_to_the_start_plus_max_travel():
    from modal_servo.core.runtime.status import HoldReason

    rng = np.random.default_rng(6)
    rest = organized_sheet(rng, rows=40, cols=60)
    servo = ShapeServo(ServoConfig.from_values({
        "graph.fit": False, "gate.enabled": False,
        "frames.camera_to_base": [0, 0, 0.3, 1, 0, 0, 0], "safety.workspace_max": [0.05, 10, 10]}))
    servo.set_goal(organized_sheet(rng, 0.01, rows=40, cols=60))
    servo.start(rest, np.eye(4)[None], np.array([0.0, 0.0, 0.3]))
    assert servo.limits.workspace()[2] == "safety.workspace_min/max"  # before the first tick
    pose = np.eye(4)
    servo.step(rest, pose[None])
    lo, hi, bound = servo.limits.workspace()
    np.testing.assert_allclose(lo, [-0.1, -0.1, -0.1])  # start (the origin) -+ max_travel
    np.testing.assert_allclose(hi, [0.05, 0.1, 0.1])  # the user's x bound is tighter
    assert bound == "start +- safety.max_travel and safety.workspace_min/max"
    pose[:3, 3] = [0.06, 0.0, 0.0]  # inside max_travel, outside the user's box
    out = servo.step(rest, pose[None])
    assert out.holding.reason is HoldReason.WORKSPACE and bound in out.holding
    assert not out.twists.any()


def test_ticks_on_a_reused_cloud_are_counted_and_slowed_with_its_age():
    from clouds import sheet

    from modal_servo.core.runtime.session import ServoSession

    rng = np.random.default_rng(7)
    s = ServoSession(ServoConfig.from_values({"gate.enabled": False, "graph.fit": False}))
    period, t0 = 66_000_000, 10**12
    far = sheet(rng, bump=0.03)

    def pose(stamp):
        assert s.on_pose([0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], "base_link", stamp,
                         stamp * 1e-9) == ""

    def feed(stamp):
        assert s.on_cloud(far + rng.normal(0, 2e-4, far.shape), "", stamp, stamp * 1e-9) == ""
        pose(stamp)

    assert s.on_goal(sheet(rng), "", t0) == ""
    feed(t0)
    assert s.plan_start(t0, t0 * 1e-9) == "" and s.apply_start() == ""
    for k in range(1, 15):
        feed(t0 + k * period)
        twist = s.tick(t0 + k * period, (t0 + k * period) * 1e-9)[0]
        assert s.open_loop_ticks == 0
    cap = 0.02  # safety.max_linear_speed: this far from the goal the law runs at it
    assert np.linalg.norm(twist[:3]) > 0.9 * cap
    last = t0 + 14 * period
    for reused in (1, 2, 3):  # no new cloud (the poses keep coming): open loop
        now = last + reused * period
        pose(now)
        twist, out, _ = s.tick(now, now * 1e-9)
        assert s.open_loop_ticks == reused
        scale = 1.0 - reused * period * 1e-9 / 0.5  # the cap falls to 0 at safety.cloud_timeout
        assert np.linalg.norm(twist[:3]) <= scale * cap + 1e-12
        assert s.status(out, [last, last], twist).law["speed_scale"] == pytest.approx(scale)
    assert s.status(out, [last, last], twist).law["open_loop_ticks"] == 3


def test_a_halted_robot_driver_holds_the_servo_until_it_moves_again():
    from clouds import sheet

    from modal_servo.core.runtime.session import ServoSession
    from modal_servo.core.runtime.status import HoldReason

    rng = np.random.default_rng(8)
    s = ServoSession(ServoConfig.from_values({"gate.enabled": False, "graph.fit": False}))
    period, t0 = 66_000_000, 10**12
    far = sheet(rng, bump=0.03)

    def tick(k):
        stamp = t0 + k * period
        assert s.on_cloud(far + rng.normal(0, 2e-4, far.shape), "", stamp, stamp * 1e-9) == ""
        assert s.on_pose([0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], "base_link", stamp,
                         stamp * 1e-9) == ""
        return s.tick(stamp, stamp * 1e-9)[0]

    assert s.on_goal(sheet(rng), "", t0) == ""
    tick(0)
    assert s.plan_start(t0, t0 * 1e-9) == "" and s.apply_start() == ""
    for k in range(1, 14):
        twist = tick(k)
    assert np.abs(twist).max() > 0
    s.on_driver_status("HALT_FOR_COLLISION: Collision detected, emergency stop")
    twist = tick(14)
    assert not twist.any() and s.holding.reason is HoldReason.DRIVER and "COLLISION" in s.holding
    s.on_driver_status("")
    assert np.abs(tick(15)).max() > 0


def test_a_clock_that_jumps_back_holds_for_one_cloud_then_servoes_on_the_new_stamps():
    """A bag looping with --clock: the old cloud is ahead of the new clock, never commanded on."""
    from clouds import sheet

    from modal_servo.core.runtime.session import ServoSession
    from modal_servo.core.runtime.status import HoldReason

    rng = np.random.default_rng(9)
    s = ServoSession(ServoConfig.from_values({"gate.enabled": False, "graph.fit": False}))
    period, t0 = 66_000_000, 10**12
    far = sheet(rng, bump=0.03)

    def tick(stamp, clock=None, cloud=True):
        if cloud:
            assert s.on_cloud(far + rng.normal(0, 2e-4, far.shape), "", stamp, 0.0) == ""
        assert s.on_pose([0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], "base_link", stamp, 0.0) == ""
        clock = stamp if clock is None else clock
        return s.tick(clock, 0.0)[0]

    assert s.on_goal(sheet(rng), "", t0) == ""
    tick(t0)
    assert s.plan_start(t0, 0.0) == "" and s.apply_start() == ""
    for k in range(1, 14):
        twist = tick(t0 + k * period)
    assert np.abs(twist).max() > 0
    back = t0 - 10**10  # the clock jumps 10 s back; the last cloud is now 10 s ahead of it
    assert s.on_pose([0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], "base_link", back, 0.0) == ""
    assert not s.tick(back, 0.0)[0].any() and s.holding.reason is HoldReason.CLOCK
    assert np.abs(tick(back + period)).max() > 0  # the next cloud, on the new stamps: moves


def test_a_goal_is_stored_at_once_and_a_restart_resumes_it(tmp_path):
    from clouds import sheet

    from modal_servo.core.runtime.goal_store import read_goal, write_goal
    from modal_servo.core.runtime.session import ServoSession

    rng = np.random.default_rng(10)
    values = {"gate.enabled": False, "graph.fit": False, "goal.store": str(tmp_path)}
    first = ServoSession(ServoConfig.from_values(values))
    assert first.on_goal(sheet(rng, bump=0.01), "", 123) == ""
    points, frame, stamp = read_goal(tmp_path)
    np.testing.assert_allclose(points, first.servo.goal_points, atol=1e-7)  # float32 on disk
    assert (frame, stamp) == ("base_link", 123)
    # a crash while writing the next goal leaves a temporary file; the stored goal is whole
    (tmp_path / ".goal.ply.999.tmp").write_bytes(b"ply\nformat binary_lit")
    np.testing.assert_array_equal(read_goal(tmp_path)[0], points)
    restarted = ServoSession(ServoConfig.from_values({**values, "goal.resume": True}))
    np.testing.assert_allclose(restarted.servo.goal_points, first.servo.goal_points, atol=1e-7)
    assert ServoSession(ServoConfig.from_values(values)).servo.goal_points is None  # no resume
    write_goal(tmp_path, np.zeros((5, 3)), "", 0)  # overwritten whole
    assert read_goal(tmp_path)[0].shape == (5, 3)


def test_with_require_enable_nothing_starts_or_moves_unless_the_deadman_is_held():
    from clouds import sheet

    from modal_servo.core.runtime.session import ServoSession
    from modal_servo.core.runtime.status import HoldReason

    rng = np.random.default_rng(11)
    s = ServoSession(ServoConfig.from_values(
        {"gate.enabled": False, "graph.fit": False, "safety.require_enable": True}))
    period, t0 = 66_000_000, 10**12
    far = sheet(rng, bump=0.03)

    def feed(k):
        stamp = t0 + k * period
        assert s.on_cloud(far + rng.normal(0, 2e-4, far.shape), "", stamp, stamp * 1e-9) == ""
        assert s.on_pose([0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], "base_link", stamp,
                         stamp * 1e-9) == ""
        return stamp

    assert s.on_goal(sheet(rng), "", t0) == ""
    stamp = feed(0)
    assert s.plan_start(stamp, stamp * 1e-9).reason is HoldReason.DISABLED  # refused: not held
    s.on_enable(True, stamp * 1e-9)
    assert s.plan_start(stamp, stamp * 1e-9) == "" and s.apply_start() == ""
    for k in range(1, 14):
        stamp = feed(k)
        s.on_enable(True, stamp * 1e-9)
        twist = s.tick(stamp, stamp * 1e-9)[0]
    assert np.abs(twist).max() > 0
    s.on_enable(False, stamp * 1e-9)  # released: the very next tick is still
    stamp = feed(14)
    assert not s.tick(stamp, stamp * 1e-9)[0].any() and s.holding.reason is HoldReason.DISABLED
    s.on_enable(True, stamp * 1e-9)
    stamp = feed(18)  # held, but its last message is 0.26 s old: a dead publisher
    assert not s.tick(stamp, stamp * 1e-9)[0].any() and "enable_timeout" in s.holding


def test_a_goal_file_under_the_store_sets_the_goal_and_the_seen_error_is_its_chamfer(tmp_path):
    from clouds import sheet

    from modal_servo.core.runtime.config import ServoConfig
    from modal_servo.core.model.metrics import chamfer_distance
    from modal_servo.core.runtime.session import ServoSession

    rng = np.random.default_rng(10)
    s = ServoSession(ServoConfig.from_values({"goal.store": str(tmp_path), "graph.fit": False}))
    goal, seen = sheet(rng, bump=0.02), sheet(rng)
    np.save(tmp_path / "bent.npy", goal)
    assert np.isnan(s.seen_error())  # neither a cloud nor a goal yet
    assert s.goal_from_file("bent.npy") == ""  # relative: under goal.store
    np.testing.assert_allclose(s.servo.goal_points, goal)
    assert s.on_cloud(seen, "", 1, 0.0) == ""
    assert s.seen_error() == pytest.approx(chamfer_distance(seen, goal))
    problem = s.goal_from_file(str(tmp_path / "missing.npy"))
    assert "missing.npy" in problem
    np.testing.assert_allclose(s.servo.goal_points, goal)  # the goal stays
