import numpy as np
import pytest

from conftest import top_surface_cloud
from modal_servo.core.model.features import (
    FeatureError,
    FeatureExtractor,
    PropagationParams,
    propagation_weights,
)


@pytest.fixture()
def rng():
    return np.random.default_rng(7)


def extractor(graph, cloud, **kw):
    ex = FeatureExtractor(graph, PropagationParams(**kw))
    ex.initialize(cloud)
    return ex


def test_weight_function_properties():
    d = np.linspace(0, 3, 50)[None]
    w = propagation_weights(d, 2.0, 2.0)
    assert w[0, 0] == pytest.approx(1.0)  # w(0) = 1 (the paper's Remark says 0: a typo)
    assert np.all(np.diff(w[0][d[0] <= 2.0]) < 0) and np.all(w[0][d[0] > 2.0] == 0)
    assert np.allclose(propagation_weights(d, np.inf, 2.0), np.exp(-d / 4.0))


def test_features_invariant_to_point_order(paper_graph, rng):
    cloud = top_surface_cloud(paper_graph, 300, rng, bump=0.002)
    ex = extractor(paper_graph, cloud)
    s = ex.features(cloud).s
    for _ in range(3):
        np.testing.assert_allclose(ex.features(cloud[rng.permutation(300)]).s, s, atol=1e-14)


def test_duplicating_points_changes_nothing_with_point_normalisation(paper_graph, rng):
    cloud = top_surface_cloud(paper_graph, 200, rng, bump=0.002)
    ex = extractor(paper_graph, cloud, normalize="points")
    np.testing.assert_allclose(
        ex.features(np.vstack([cloud, cloud])).s, ex.features(cloud).s, atol=1e-14
    )
    raw = extractor(paper_graph, cloud, normalize="none")
    np.testing.assert_allclose(
        raw.features(np.vstack([cloud, cloud])).s, 2 * raw.features(cloud).s, rtol=1e-12
    )


def test_rigid_translation_moves_mainly_translation_features(paper_graph, rng):
    """
    Translating the cloud by t adds exactly t/sqrt(M) to the translation features.

    The other features move by the weighted mean of the other modes' node vectors (the view is
    one-sided). Measured bound on the paper graph: other features change by < 25 % of the
    translation change.
    """
    cloud = top_surface_cloud(paper_graph, 300, rng, bump=0.002)
    ex = extractor(paper_graph, cloud)
    s = ex.features(cloud).s
    scale = 1.0 / np.sqrt(paper_graph.spec.mass)
    for t in ([0.01, 0, 0], [0, -0.008, 0], [0, 0, 0.005]):
        ds = ex.features(cloud + t).s - s
        np.testing.assert_allclose(ds[:3], np.asarray(t) * scale, rtol=1e-9, atol=1e-12)
        assert np.linalg.norm(ds[3:]) < 0.25 * np.linalg.norm(ds[:3])


def test_random_half_of_cloud_is_close(paper_graph, rng):
    """A random half of a 300-point cloud perturbs the features by less than a 3 mm rigid shift."""
    cloud = top_surface_cloud(paper_graph, 300, rng, bump=0.002)
    ex = extractor(paper_graph, cloud)
    s = ex.features(cloud).s
    shift = np.linalg.norm(ex.features(cloud + [0.003, 0, 0]).s - s)
    for _ in range(10):
        half = cloud[rng.permutation(300)[:150]]
        assert np.linalg.norm(ex.features(half).s - s) < shift


def test_rest_shape_features_reproduce_after_resampling(paper_graph, rng):
    """
    Two independent 300-point samplings of the rest surface give nearly the same features.

    Closer to each other than a 5 mm rigid shift of either (measured on this graph: 0.25-0.65 of
    it). The difference is the sampling error of the mean of u_gamma, mostly in the translation
    features.
    """
    ex = extractor(paper_graph, top_surface_cloud(paper_graph, 300, rng))
    for _ in range(5):
        a_cloud = top_surface_cloud(paper_graph, 300, rng)
        a = ex.features(a_cloud).s
        b = ex.features(top_surface_cloud(paper_graph, 300, rng)).s
        assert np.linalg.norm(a - b) < np.linalg.norm(ex.features(a_cloud + [0.005, 0, 0]).s - a)


def test_support_set_and_running_support(paper_graph, rng):
    cloud = top_surface_cloud(paper_graph, 100, rng)
    ex = extractor(paper_graph, cloud, r_s_running=float("inf"))
    n0 = ex.initialize(cloud)
    assert 0 < len(n0) < len(paper_graph.mesh.boundary)
    used = ex.features(cloud).supports
    assert set(used) <= set(n0)  # r_s = inf is restricted to the t0 support set
    finite = extractor(paper_graph, cloud, r_s_running=1.0).features(cloud)
    assert finite.points_used <= 100 and np.isfinite(finite.s).all()


def test_bad_clouds_give_clear_errors_or_documented_drops(paper_graph, rng):
    cloud = top_surface_cloud(paper_graph, 100, rng)
    ex = extractor(paper_graph, cloud)
    with pytest.raises(FeatureError, match="empty"):
        ex.features(np.empty((0, 3)))
    with pytest.raises(FeatureError, match="no finite"):
        ex.features(np.full((10, 3), np.nan))
    with pytest.raises(FeatureError, match="shape"):
        ex.features(np.zeros((10, 2)))
    with pytest.raises(FeatureError, match="rank condition"):
        ex.features(cloud[:6])  # m = 20 > 3 l = 18
    dirty = cloud.copy()
    dirty[::10] = np.nan
    dirty[1] = np.inf
    res = ex.features(dirty)
    assert res.dropped_nonfinite == 11 and np.isfinite(res.s).all()
    np.testing.assert_allclose(res.s, ex.features(dirty[np.isfinite(dirty).all(1)]).s)
    far = np.vstack([cloud, [[5.0, 5.0, 5.0]]])
    res = ex.features(far)
    assert res.dropped_outliers == 1
    np.testing.assert_allclose(res.s, ex.features(cloud).s)


def test_inversion_shapes_and_rotation_rows(paper_graph, rng):
    cloud = top_surface_cloud(paper_graph, 200, rng)
    ex = extractor(paper_graph, cloud)
    grasp = np.array([[0.03, 0.0, 0.001], [-0.02, 0.03, 0.001]])
    H = ex.inversion(grasp, cloud)
    Hbar = ex.inversion(grasp, cloud, rotation=True)
    assert H.shape == (6, 20) and Hbar.shape == (12, 20)
    np.testing.assert_allclose(Hbar.reshape(2, 6, 20)[:, :3], H.reshape(2, 3, 20))
    # translation columns of H are the translation mode values: a rigid shift of r maps to
    # t/sqrt(M)
    np.testing.assert_allclose(H[:3, :3], np.eye(3) / np.sqrt(paper_graph.spec.mass), rtol=1e-9)
    # rotation rows of the rigid rotation modes equal their uniform axis
    w = paper_graph.rotation_modes[0, :, 3:6]
    np.testing.assert_allclose(Hbar[3:6, 3:6], w, atol=1e-3 * np.abs(w).max())


@pytest.mark.parametrize("r_s_running", [np.inf, 3.0])
def test_features_equal_the_dense_kronecker_reference(paper_graph, rng, r_s_running):
    from modal_servo.tools.bench import dense_reference_features

    cloud = top_surface_cloud(paper_graph, 300, rng, bump=0.002)
    ex = extractor(paper_graph, cloud, r_s_running=r_s_running)
    moved = cloud + [0.001, -0.0005, 0.002]
    reference = dense_reference_features(ex, moved)
    np.testing.assert_allclose(
        ex.features(moved).s, reference, rtol=0, atol=1e-12 * np.abs(reference).max()
    )


@pytest.mark.parametrize(
    "spec, c", [({}, 2.0), ({}, 0.05), ({"squareness": (0.5, 0.8), "node_count": 210}, 2.0)]
)
def test_factored_weights_give_the_features_of_the_weight_matrix(rng, spec, c):
    from modal_servo.core.model.graph import GraphSpec, build_graph

    graph = build_graph(GraphSpec(**spec))
    cloud = top_surface_cloud(graph, 300, rng, bump=0.002)
    factored = extractor(graph, cloud, c=c)
    dense = extractor(graph, cloud, c=c, factored=False)
    assert factored._lattice is not None and dense._lattice is None
    for moved in (
        cloud + [0.001, -0.0005, 0.002],
        cloud[:40] * 1.05,
        cloud + rng.normal(0, 0.001, cloud.shape),
    ):
        a, b = factored.features(moved), dense.features(moved)
        np.testing.assert_allclose(a.s, b.s, rtol=0, atol=1e-12 * np.abs(b.s).max())
        assert a.points_used == b.points_used and np.array_equal(a.supports, b.supports)


def test_an_irregular_support_set_uses_the_weight_matrix(rng):
    from modal_servo.core.model.features import SupportLattice

    assert SupportLattice.of(rng.uniform(-1, 1, (100, 2)), 2.0) is None


@pytest.mark.parametrize("camera_facing", [True, False])
def test_ellipsoid_surface_projection_is_gamma_of_the_coordinates(paper_graph, rng, camera_facing):
    shape = paper_graph.shape
    points = np.vstack([rng.normal(0, 0.03, (200, 3)), np.zeros((1, 3)), [[-0.01, 0.0, 0.001]]])
    coords, gamma = shape.coords_and_surface(points, camera_facing)
    np.testing.assert_allclose(coords, shape.parametric_coords(points, camera_facing), atol=1e-15)
    np.testing.assert_allclose(gamma, shape.surface(coords[:, 0], coords[:, 1]), atol=1e-15)
