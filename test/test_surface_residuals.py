"""
Surface residuals (surface_residuals.py) and the position features that hold them.

Zero at the goal, the surface's normal offset where it moved, blind to a slide along it.
"""

import numpy as np
import pytest

from clouds import sheet
from modal_servo.core.control.position_features import PositionFeatures
from modal_servo.core.control.surface_residuals import SurfaceResiduals

GRASPS = np.array([[0.03, 0.0, 0.0025], [-0.03, 0.04, 0.0025]])


@pytest.fixture
def goal():
    return sheet(np.random.default_rng(0), n=2000)


def test_the_goal_cloud_itself_has_no_residual_in_any_order(goal):
    residuals = SurfaceResiduals(goal, GRASPS)
    np.testing.assert_allclose(residuals.residuals(goal), 0.0, atol=1e-15)
    shuffled = goal[np.random.default_rng(1).permutation(len(goal))]
    np.testing.assert_allclose(residuals.residuals(shuffled), 0.0, atol=1e-15)


def test_a_lift_along_the_normal_shows_whole_and_a_slide_along_the_surface_barely(goal):
    residuals = SurfaceResiduals(goal, GRASPS)
    other = sheet(np.random.default_rng(2), n=2000)  # the same surface, other samples and noise
    assert np.abs(residuals.residuals(other)).max() < 5e-4
    lifted = residuals.residuals(other + [0.0, 0.0, 0.004])
    # the normal is z; nearest pairs between two noisy samples see 80-90 % of the lift
    assert ((lifted[:, 2] > 0.003) & (lifted[:, 2] < 0.0045)).all()
    assert np.abs(lifted[:, :2]).max() < 5e-4
    slid = residuals.residuals(other + [0.008, 0.0, 0.0])  # only the strips past the edges count
    assert np.linalg.norm(slid, axis=1).max() < 0.25 * 0.008


def test_each_grasp_sees_the_surface_near_it(goal):
    residuals = SurfaceResiduals(goal, GRASPS)
    bent = sheet(np.random.default_rng(3), n=2000, bump=0.006)  # the +x edge lifted 6 mm
    r = residuals.residuals(bent)
    assert r[0, 2] > 0.002  # the grasp at the +x edge sees the lift
    assert r[1, 2] < 0.5 * r[0, 2]  # the one at the -x edge far less


def test_stray_points_move_nothing_and_no_pairs_is_no_data(goal):
    residuals = SurfaceResiduals(goal, GRASPS)
    far = np.full((50, 3), 1.0)  # background a metre away: no pair is within the goal's radius
    np.testing.assert_allclose(residuals.residuals(np.r_[goal, far]), 0.0, atol=1e-15)
    assert np.isnan(residuals.residuals(far)).all()
    assert np.isnan(residuals.residuals(np.empty((0, 3)))).all()
    assert np.isnan(residuals.turns(far, GRASPS)).all()


@pytest.mark.parametrize("share", [0.0, 0.5, 1.0])
def test_position_features_split_each_grasp_between_regions_and_its_residual(goal, share):
    positions = PositionFeatures(goal, GRASPS, 8, share)
    k = len(GRASPS)
    np.testing.assert_allclose(positions.weights.sum(axis=1), 1.0)
    assert positions.weights.shape == (k, 8 + (k if share > 0 else 0))
    values = positions.values(goal + [0.0, 0.0, 0.003])
    assert values.shape == (3 * positions.weights.shape[1],)
    if share > 0:
        np.testing.assert_allclose(positions.weights[:, 8:], share * np.eye(k))
        lift = values[24:].reshape(k, 3)[:, 2]
        assert ((lift > 0.7 * 0.003) & (lift <= 0.003)).all()


def test_a_goal_of_one_point_still_gives_residuals():
    residuals = SurfaceResiduals(np.zeros((1, 3)), GRASPS)
    assert residuals.residuals(np.array([[0.0, 0.0, 0.001]])).shape == (2, 3)


def tilted(points, rotvec, centre):
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(rotvec).apply(points - centre) + centre


def test_a_tilt_about_a_grasp_shows_as_its_surface_turn_and_a_turn_in_plane_does_not(goal):
    """
    The point-to-plane fit reads a 3 degree tilt about x or y; about the normal it sees none.

    One linearised step on noisy normals reads a tilt short, never reversed or about another
    axis; in closed loop that is gain, not where the loop settles. The other grasp, 7 cm away
    near the sheet's edge, is slid 3.6 mm in the plane by the in-plane turn, and its near-weighted
    fit reads the edge's move as a small tilt (measured: 18 % of the turn).
    """
    turns = SurfaceResiduals(goal, GRASPS)
    np.testing.assert_allclose(turns.turns(goal, GRASPS), 0.0, atol=1e-12)
    angle = np.radians(3.0)
    for axis in ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]):
        seen = turns.turns(tilted(goal, angle * np.array(axis), GRASPS[0]), GRASPS)[0]
        assert 0.7 * angle < seen @ axis < 1.05 * angle
        assert np.linalg.norm(np.cross(seen, axis)) < 0.05 * angle
    in_plane = turns.turns(tilted(goal, [0.0, 0.0, angle], GRASPS[0]), GRASPS)
    assert np.abs(in_plane[0]).max() < 0.05 * angle  # a flat sheet turned in its plane: unseen
    assert np.abs(in_plane[1]).max() < 0.25 * angle


def test_the_turn_weights_leave_out_a_flat_patchs_normal_and_a_rods_axis(goal):
    """
    A turn that moves no goal surface along its normal is not commanded; the others are, whole.

    Flat sheet: the normal (z) is left out, x and y kept. A rod of 5 mm radius along x: its axis.
    """
    weights = PositionFeatures(goal, GRASPS, region_count=8, share=0.5, turns=True,
                               turn_visibility=0.3).turn_weights(GRASPS)
    assert weights.shape == (2, 3, 3)
    for w in weights:
        assert np.linalg.norm(w @ [0.0, 0.0, 1.0]) < 0.1
        np.testing.assert_allclose(w @ [1.0, 0.0, 0.0], [1.0, 0.0, 0.0], atol=0.05)
        np.testing.assert_allclose(w @ [0.0, 1.0, 0.0], [0.0, 1.0, 0.0], atol=0.05)
    rng = np.random.default_rng(1)
    angle, x = rng.uniform(0, 2 * np.pi, 3000), rng.uniform(-0.1, 0.1, 3000)
    rod = np.c_[x, 0.005 * np.cos(angle), 0.005 * np.sin(angle)]
    grasp = np.array([[0.02, 0.0, 0.0]])  # on the axis
    w = SurfaceResiduals(rod, grasp).turn_weights(grasp, 0.3)[0]
    assert np.linalg.norm(w @ [1.0, 0.0, 0.0]) < 0.1
    assert np.linalg.norm(w @ [0.0, 0.0, 1.0]) > 0.9  # a bend of the rod is seen
    # controller.turn_visibility 0: every direction whole, no weights
    assert PositionFeatures(goal, GRASPS, region_count=8, share=0.5, turns=True,
                            turn_visibility=0.0).turn_weights(GRASPS) is None


def test_a_grasp_on_a_wire_is_on_a_strip_and_one_on_a_sheet_is_not(goal):
    """
    controller.strip_ratio: the turn fit's goal patch on a wire is a strip, on a sheet it is not.

    A wire 24 cm long and 8 mm thick seen from above (a strip of points), grasped at its tip:
    its patch's second principal spread is about a tenth of its first (normals of a strip a few
    points wide can be noise), so the region means back that grasp's turn; not the sheet's
    grasps (one by an edge); strip_ratio 0: no grasp.
    """
    rng = np.random.default_rng(4)
    wire = np.c_[rng.uniform(0.0, 0.24, 600), rng.uniform(-0.004, 0.004, 600), np.zeros(600)]
    tip = np.array([[0.235, 0.0, 0.0]])
    assert SurfaceResiduals(wire, tip).patch_aspect(tip)[0] < 0.2
    assert (SurfaceResiduals(goal, GRASPS).patch_aspect(GRASPS) > 0.5).all()
    on_wire = PositionFeatures(wire, tip, region_count=8, share=0.5, turns=True)
    on_sheet = PositionFeatures(goal, GRASPS, region_count=8, share=0.5, turns=True)
    np.testing.assert_array_equal(on_wire.turn_strips, [True])
    np.testing.assert_array_equal(on_sheet.turn_strips, [False, False])
    never = PositionFeatures(wire, tip, region_count=8, share=0.5, turns=True, strip_ratio=0.0)
    np.testing.assert_array_equal(never.turn_strips, [False])


def test_the_surface_turn_is_read_where_the_grasp_is_now_not_where_it_started(goal):
    """
    A grasp that moved to a tilted patch reads the tilt; centred where it started, barely.

    The sheet within 3 cm of a point 5 cm from the grasp is tilted 5 degrees, the rest is the
    goal's: the fit about that point reads a part of the tilt (the flat rest weighs too), about
    the start a tenth of that (measured: 2.2 and 0.3 degrees).
    """
    now = np.array([-0.02, 0.0, 0.0025])
    near = np.linalg.norm(goal[:, :2] - now[:2], axis=1) < 0.03
    seen = goal.copy()
    seen[near] = tilted(goal[near], [np.radians(5.0), 0.0, 0.0], now)
    features = PositionFeatures(goal, GRASPS[:1], region_count=8, share=0.5, turns=True)
    moved = features.values(seen, now[None])[-3:]  # rad
    started = features.values(seen)[-3:]
    assert 0.3 * np.radians(5.0) < moved[0] < 1.05 * np.radians(5.0), moved
    assert abs(started[0]) < 0.2 * moved[0], (started, moved)


def test_the_surface_turns_follow_the_region_means_and_residuals_with_rotation(goal):
    features = PositionFeatures(goal, GRASPS, region_count=8, share=0.5, turns=True)
    assert features.residual_points == 2 and features.turn_points == 2
    values = features.values(tilted(goal, [0.05, 0.0, 0.0], GRASPS[0]))
    assert values.shape == (3 * (8 + 2 + 2),)
    assert 0.7 * 0.05 < values[-6] < 1.05 * 0.05  # grasp 0's turn about x, rad


def test_a_shorter_residual_length_follows_the_surface_nearer_the_grasp(goal):
    """The strip by the first grasp moved down, the rest of the sheet up: near it, down wins."""
    other = sheet(np.random.default_rng(2), n=2000)
    near = np.linalg.norm(other[:, :2] - GRASPS[0, :2], axis=1) < 0.02
    other[:, 2] += np.where(near, -0.004, 0.002)
    wide = SurfaceResiduals(goal, GRASPS).residuals(other)[0, 2]
    narrow = SurfaceResiduals(goal, GRASPS, length=0.1).residuals(other)[0, 2]
    assert narrow < 0 < wide, (narrow, wide)


def test_a_point_budget_pairs_cube_means_and_keeps_the_features(goal):
    """controller.position_points: past the budget, cube means of a cloud give the same errors."""
    other = sheet(np.random.default_rng(2), n=2000) + [0.0, 0.0, 0.003]
    every = PositionFeatures(goal, GRASPS, region_count=8, share=0.5, turns=True, budget=0)
    budget = PositionFeatures(goal, GRASPS, region_count=8, share=0.5, turns=True, budget=400)
    assert 360 <= len(budget.residuals.goal) <= 440 and budget.residuals.goal_counts.sum() == 2000
    small = other[:300]
    assert budget.paired(small)[0] is small  # under the budget: every point
    errors = [(f.values(other) - f.values(goal)).reshape(-1, 3) for f in (budget, every)]
    for e in errors:  # the lift in every region's and every residual's z, no turn (rad)
        assert np.abs(e[:-2, 2] - 0.003).max() < 1e-3 and np.abs(e[-2:]).max() < 0.02, e
    np.testing.assert_allclose(errors[0][:-4], errors[1][:-4], atol=1e-15)  # region means: all
    # a cube's mean pairs with less noise than its points, which pair to goal points aside
    assert np.abs(errors[0][-4:-2] - [0, 0, 0.003]).max() < 3e-4
    np.testing.assert_array_equal(budget.residuals.normals, every.residuals.normals[
        every.residuals.tree.query(budget.residuals.goal)[1]])  # the goal's normals: every point


def test_cube_means_average_the_noise_where_a_stride_would_drop_it(goal):
    """The residuals' noise with a budget of a fifth of the points stays near every point's."""
    every = PositionFeatures(goal, GRASPS, region_count=8, share=0.5, budget=0)
    budget = PositionFeatures(goal, GRASPS, region_count=8, share=0.5, budget=400)
    clouds = [sheet(np.random.default_rng(10 + i), n=2000) for i in range(30)]
    spread = [np.std([f.values(c)[-6:] for c in clouds], axis=0).mean() for f in (every, budget)]
    assert spread[1] < 1.5 * spread[0], spread  # 1.2 x here; a stride of 5 gives 2.4 x


@pytest.mark.parametrize("spread", [0.05, 50.0])  # a table of the cubes, and a sort
def test_cube_means_weigh_the_points_each_cube_holds(spread):
    """Counts add up to the cloud and the count-weighted means to its centroid."""
    from modal_servo.core.control.position_features import cube_means

    points = np.random.default_rng(4).normal(0.0, spread, (500, 3))
    means, counts = cube_means(points, 0.02)
    assert counts.sum() == 500 and len(means) == len(counts)
    np.testing.assert_allclose((means * counts[:, None]).sum(axis=0) / 500, points.mean(axis=0))
    assert (np.floor(means / 0.02) == np.floor(points[:1] / 0.02)).all(axis=1).any()
