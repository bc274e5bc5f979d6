import numpy as np
import pytest
from scipy.sparse.linalg import eigsh

from modal_servo.core.model.graph import GraphSpec, assemble_stiffness_mass, build_graph


def test_modes_are_m_orthonormal(paper_graph):
    g = paper_graph
    K, M = assemble_stiffness_mass(g.mesh, g.spec.young_modulus, g.spec.poisson_ratio, g.spec.mass)
    phi = g.modes.reshape(-1, g.num_modes)
    assert np.allclose(phi.T @ (M @ phi), np.eye(g.num_modes), atol=1e-9)
    # modal stiffness is diagonal: K~ = Phi^T K Phi = diag(lambda)
    Kt = phi.T @ (K @ phi)
    off = Kt - np.diag(np.diag(Kt))
    assert np.abs(off).max() < 1e-6 * g.first_elastic_eigenvalue
    assert np.allclose(
        np.diag(Kt), g.eigenvalues, rtol=1e-8, atol=1e-6 * g.first_elastic_eigenvalue
    )


def test_exactly_six_near_zero_eigenvalues(paper_graph):
    g = paper_graph
    K, M = assemble_stiffness_mass(g.mesh, g.spec.young_modulus, g.spec.poisson_ratio, g.spec.mass)
    vals = eigsh(
        K, k=10, M=M, sigma=-1e-2 * g.first_elastic_eigenvalue, which="LM", v0=np.ones(K.shape[0])
    )[0]
    near_zero = np.sum(np.abs(vals) < 1e-6 * g.first_elastic_eigenvalue)
    assert near_zero == 6
    assert np.all(g.eigenvalues[:6] < 1e-6 * g.first_elastic_eigenvalue)
    assert np.all(np.diff(g.eigenvalues[6:]) >= -1e-6 * g.first_elastic_eigenvalue)


def test_rigid_modes_read_as_translations_and_rotations(paper_graph):
    g = paper_graph
    # translation modes are uniform; rotation modes have curl/2 equal to a uniform axis
    for j in range(3):
        t = g.modes[:, :, j]
        assert np.allclose(t, t[0]) and abs(t[0, j]) > 0 and np.allclose(np.delete(t[0], j), 0)
        w = g.rotation_modes[:, :, 3 + j]
        assert np.allclose(w, w[0], rtol=1e-6, atol=1e-9 * abs(w[0, j]))
        assert np.allclose(g.rotation_modes[:, :, j], 0, atol=1e-9)


def test_cache_gives_identical_graph(tmp_path):
    spec = GraphSpec(node_count=120, num_modes=10)
    cold = build_graph(spec, cache_dir=tmp_path)
    warm = build_graph(spec, cache_dir=tmp_path)
    again = build_graph(spec, use_cache=False)
    assert not cold.from_cache and warm.from_cache
    np.testing.assert_array_equal(cold.modes, warm.modes)
    # a fresh solve reproduces the cached one (fixed start vector, scaled shift, sign convention)
    np.testing.assert_allclose(again.modes, cold.modes, atol=1e-8 * np.abs(cold.modes).max())
    np.testing.assert_allclose(again.eigenvalues[6:], cold.eigenvalues[6:], rtol=1e-8)


def test_mode_subset_selects_one_based_modes(tmp_path):
    full = build_graph(GraphSpec(node_count=120, num_modes=12), cache_dir=tmp_path)
    sub = build_graph(
        GraphSpec(node_count=120, mode_indices=(1, 2, 3, 10, 12)), cache_dir=tmp_path
    )
    assert sub.mode_numbers == (1, 2, 3, 10, 12)
    np.testing.assert_allclose(sub.modes, full.modes[:, :, [0, 1, 2, 9, 11]])


@pytest.mark.parametrize("squareness", [(1.0, 1.0), (0.2, 1.0), (0.2, 0.2)])
def test_any_superquadric_builds(squareness, tmp_path):
    g = build_graph(
        GraphSpec(size=(0.05, 0.03, 0.01), squareness=squareness, node_count=160, num_modes=8),
        cache_dir=tmp_path,
    )
    assert g.num_nodes == 160 and g.mesh.tets.shape[1] == 4
    assert g.first_elastic_eigenvalue > 0 and np.isfinite(g.modes).all()


def test_node_count_is_exact():
    from modal_servo.core.model.superquadric import Superquadric
    from modal_servo.core.model.tetmesh import superquadric_tetmesh, tet_volumes

    for n in (210, 418, 2000):
        mesh = superquadric_tetmesh(Superquadric((0.03, 0.045, 0.0025)), n)
        assert len(mesh.nodes) == n
        # the tets fill the solid: volume close to the ellipsoid's (polyhedral approximation from
        # inside)
        vol = tet_volumes(mesh.nodes, mesh.tets).sum()
        assert 0.85 < vol / (4 / 3 * np.pi * 0.03 * 0.045 * 0.0025) <= 1.0 + 1e-9


@pytest.mark.parametrize(
    "bad, match",
    [
        (dict(size=(0.0, 0.1, 0.1)), "graph.size"),
        (dict(size=(0.1, -0.1, 0.1)), "graph.size"),
        (dict(squareness=(0.0, 1.0)), "graph.squareness"),
        (dict(squareness=(1.0, -0.5)), "graph.squareness"),
        (dict(young_modulus=-1.0), "graph.young_modulus"),
        (dict(poisson_ratio=0.5), "graph.poisson_ratio"),
        (dict(mode_indices=(0, 1)), "graph.mode_indices"),
        (dict(node_count=5), "graph.node_count"),
    ],
)
def test_degenerate_parameters_are_refused(bad, match, tmp_path):
    with pytest.raises(ValueError, match=match):
        build_graph(GraphSpec(**bad), cache_dir=tmp_path)
