import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from modal_servo.core.model.fit import fit_superquadric, graph_spec_from_cloud
from modal_servo.core.model.graph import build_graph
from modal_servo.core.model.superquadric import Superquadric


def sample(shape, n, rng, noise):
    zeta = np.arcsin(rng.uniform(-1, 1, n))
    sigma = rng.uniform(-np.pi, np.pi, n)
    R = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
    t = np.array([0.1, 0.2, 0.3])
    return shape.surface(zeta, sigma) @ R.T + t + rng.normal(0, noise, (n, 3)), R, t


@pytest.mark.parametrize(
    "size, squareness",
    [
        ((0.06, 0.04, 0.01), (0.3, 0.3)),
        ((0.04, 0.04, 0.08), (0.2, 1.0)),
        ((0.05, 0.03, 0.02), (1.0, 0.6)),
    ],
)
def test_fit_recovers_known_parameters_from_a_noisy_cloud(size, squareness):
    """
    0.5 mm noise on 800 points.

    Size within 1.5 mm, squareness within 0.1, centre within 1 mm (measured: 0.1-0.8 mm, <= 0.05,
    <= 0.25 mm).
    """
    rng = np.random.default_rng(0)
    pts, R, t = sample(Superquadric(size, squareness), 800, rng, 0.0005)
    fit = fit_superquadric(pts)
    np.testing.assert_allclose(fit.shape.squareness, squareness, atol=0.1)
    assert np.linalg.norm(fit.pose[:3, 3] - t) < 0.001
    if squareness[0] == squareness[1]:  # equal exponents: any axis may be z, the shape is the same
        np.testing.assert_allclose(sorted(fit.shape.size), sorted(size), atol=0.0015)
    else:
        np.testing.assert_allclose(fit.shape.size, size, atol=0.0015)
        assert abs(abs(fit.pose[:3, 2] @ R[:, 2]) - 1) < 0.01  # the fitted z axis is the true one


def test_graph_from_rest_cloud(tmp_path):
    rng = np.random.default_rng(1)
    pts, _, _ = sample(Superquadric((0.05, 0.03, 0.015), (0.5, 0.8)), 600, rng, 0.0003)
    spec, pose, fit = graph_spec_from_cloud(pts, node_count=150, num_modes=10)
    graph = build_graph(spec, cache_dir=tmp_path)
    assert graph.num_nodes == 150 and np.isfinite(graph.modes).all()
    assert np.allclose(sorted(spec.size), sorted((0.05, 0.03, 0.015)), atol=0.0015)


def test_fit_refuses_too_few_points():
    with pytest.raises(ValueError, match="at least 12"):
        fit_superquadric(np.random.default_rng(0).normal(size=(5, 3)))
