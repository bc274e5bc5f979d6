"""
Baseline of the paper's 6.2.1.

The authors' previous modal controller revised for raw clouds by recomputing its deformation basis
online. It uses the object's own rest mesh (which the modal graph does not need): every frame each
measured point is projected onto the nearest rest-surface triangle, the basis row is the
barycentric mix of the object's modes at that triangle, and the features are the least-squares
modal coordinates of the points' displacements.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from ...control.controller import AdaptiveRobustController, ControllerGains
from ...model.graph import assemble_stiffness_mass, solve_modes
from ...params import DEFAULTS
from ..safety import clamp_twists


class OnlineBasisModal:
    def __init__(
        self, obj, faces, goal_points, values: dict, num_modes: int = DEFAULTS["graph.num_modes"]
    ):
        import open3d as o3d

        K, M = assemble_stiffness_mass(
            SimpleNamespace(nodes=obj.nodes, tets=obj.tets),
            obj.young_modulus,
            obj.poisson_ratio,
            1.0,
        )
        _, phi = solve_modes(K, M, obj.nodes, num_modes, shift_scale=obj.young_modulus / 0.01)
        self.modes = phi.reshape(len(obj.nodes), 3, num_modes)  # (N, 3, m)
        self.faces = np.asarray(faces)
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(
            o3d.core.Tensor(obj.nodes.astype(np.float32)),
            o3d.core.Tensor(self.faces.astype(np.uint32)),
        )
        H = np.concatenate([self.modes[g].mean(axis=0) for g in obj.grasp_groups])  # (3k, m)
        self.values = values
        s_star = self.features(goal_points)
        gains = ControllerGains(
            k_s=values["controller.k_s"],
            k=values["controller.k"],
            k_d=values["controller.k_d"],
            gamma=values["controller.gamma"],
        )
        self.controller = AdaptiveRobustController(
            H,
            np.ones(num_modes),
            s_star,
            gains,
            values["controller.rate_hz"],
            values["safety.max_linear_speed"],
        )

    def features(self, points: np.ndarray) -> np.ndarray:
        """Least-squares modal coordinates with the basis re-projected for these points, (m,)."""
        import open3d as o3d

        ans = self.scene.compute_closest_points(o3d.core.Tensor(points.astype(np.float32)))
        tri = self.faces[ans["primitive_ids"].numpy()]  # (l, 3) vertex ids
        uv = ans["primitive_uvs"].numpy().astype(float)
        bary = np.stack([1.0 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], axis=1)  # (l, 3)
        basis = np.einsum("lv,lvjm->ljm", bary, self.modes[tri])  # (l, 3, m)
        rest = ans["points"].numpy().astype(float)
        s, *_ = np.linalg.lstsq(
            basis.reshape(-1, basis.shape[2]), (points - rest).ravel(), rcond=None
        )
        return s

    def step(self, points: np.ndarray, pixels, ee_poses: np.ndarray):
        """-> (twists (k, 6), ||e_s||, ||z||, holding reason)."""
        k = len(ee_poses)
        if len(points) < 3:
            return np.zeros((k, 6)), float("nan"), float("nan"), "too few points"
        st = self.controller.step(self.features(points))
        twists = np.concatenate([st.v.reshape(k, 3), np.zeros((k, 3))], axis=1)
        return (
            clamp_twists(
                twists,
                self.values["safety.max_linear_speed"],
                self.values["safety.max_angular_speed"],
            ),
            float(np.linalg.norm(st.e_s)),
            float(np.linalg.norm(st.z)),
            "",
        )
