"""Noise-free surface Chamfer distance: exact, correspondence-free, blind to in-surface slides."""

import numpy as np

from modal_servo.core.model.metrics import chamfer_distance
from modal_servo.sim.cells.surface_distance import SurfaceDistance


def sheet(nx=11, ny=7, spacing=0.01):
    """Flat triangulated sheet in z = 0: nodes (nx ny, 3) m and faces (2 (nx-1)(ny-1), 3)."""
    x, y = np.meshgrid(np.arange(nx) * spacing, np.arange(ny) * spacing, indexing="ij")
    nodes = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    i = np.arange(nx - 1)[:, None] * ny + np.arange(ny - 1)[None, :]
    i = i.ravel()
    faces = np.r_[np.c_[i, i + ny, i + 1], np.c_[i + 1, i + ny, i + ny + 1]]
    return nodes, faces


def test_same_pose_is_zero_and_a_normal_offset_counts_twice():
    nodes, faces = sheet()
    d = SurfaceDistance(faces, nodes)
    assert d.chamfer(nodes) < 1e-9
    lifted = nodes + [0.0, 0.0, 0.002]
    assert abs(d.chamfer(lifted) - 0.004) < 1e-6  # 2 mm each way
    assert abs(chamfer_distance(lifted, nodes) - 0.004) < 1e-9


def test_a_slide_inside_the_surface_counts_only_where_the_outline_moves():
    """3 mm along a 10 cm sheet with 1 cm node spacing: the node CD sees 6 mm, the surface ~0."""
    nodes, faces = sheet()
    d = SurfaceDistance(faces, nodes)
    slid = nodes + [0.003, 0.0, 0.0]
    surface, node = d.chamfer(slid), chamfer_distance(slid, nodes)
    assert abs(node - 0.006) < 1e-9
    # only the 3 mm strips beyond each end are off the other surface: 2 x 0.03 x 1.5 mm
    assert 0.5 * 0.09e-3 < surface < 1.5 * 0.09e-3


def test_distance_is_symmetric_in_the_two_poses():
    nodes, faces = sheet()
    rng = np.random.default_rng(0)
    bent = nodes + np.c_[np.zeros((len(nodes), 2)), 0.01 * np.sin(nodes[:, 0] * 30)]
    bent += rng.normal(0, 1e-4, bent.shape)
    a = SurfaceDistance(faces, nodes).chamfer(bent)
    b = SurfaceDistance(faces, bent).chamfer(nodes)
    assert a > 1e-3 and abs(a - b) < 1e-6
