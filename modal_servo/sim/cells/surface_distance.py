"""
Noise-free surface Chamfer distance between two poses of one triangle mesh (simulation truth).

Each surface is sampled at three fixed barycentric points per triangle, weighted by the triangle's
area, and each sample's exact distance to the other surface (an Open3D ray-casting scene) is
averaged: d = mean_a dist(a, S_b) + mean_b dist(b, S_a), in metres. Like the camera, it is blind
to material sliding along the surface inside its own outline (a rod pushed along its axis): that
changes it only where the outline changes. The nearest-vertex distance between the two node sets
(`core.metrics.chamfer_distance` on the nodes) also counts such a slide, up to the node spacing.
"""

from __future__ import annotations

import numpy as np

# barycentric coordinates of the samples in each triangle: Strang and Fix's three-point rule
# (exact to degree 2, equal positive weights)
SAMPLES = np.array([[2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6], [1 / 6, 1 / 6, 2 / 3]])
SAMPLE_WEIGHTS = np.full(3, 1 / 3)


def _scene(nodes: np.ndarray, faces: np.ndarray):
    import open3d as o3d  # imported where used, as camera.py does (0.6 s to import)

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(nodes, np.float32)), o3d.core.Tensor(faces.astype(np.uint32))
    )
    return scene


class SurfaceDistance:
    """Distances of a mesh's poses (N, 3) to one goal pose, same boundary faces (F, 3)."""

    def __init__(self, faces: np.ndarray, goal_nodes: np.ndarray):
        self.faces = np.asarray(faces)
        goal_nodes = np.asarray(goal_nodes, float)
        self.goal_scene = _scene(goal_nodes, self.faces)
        self.goal_samples, self.goal_weights = self._samples(goal_nodes)

    def _samples(self, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(3F, 3) sample points and (3F,) weights summing to 1 (area x quadrature weight)."""
        tri = nodes[self.faces]  # (F, 3, 3)
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        points = np.einsum("sk,fkd->fsd", SAMPLES, tri).reshape(-1, 3)
        weights = (area[:, None] * SAMPLE_WEIGHTS[None]).ravel()
        return points, weights / max(area.sum(), 1e-300)

    def chamfer(self, nodes: np.ndarray) -> float:
        """Surface Chamfer distance (m) of the pose `nodes` (N, 3) to the goal pose."""
        import open3d as o3d

        nodes = np.asarray(nodes, float)
        points, weights = self._samples(nodes)
        to_goal = self.goal_scene.compute_distance(o3d.core.Tensor(points.astype(np.float32)))
        to_here = _scene(nodes, self.faces).compute_distance(
            o3d.core.Tensor(self.goal_samples.astype(np.float32))
        )
        return float(weights @ to_goal.numpy() + self.goal_weights @ to_here.numpy())
