"""
Virtual depth camera: ray casting of the deformed surface (Open3D RaycastingScene).

Like the paper's structured-light system, only selected pixels of the segmented object are
reconstructed: a fixed pixel lattice (stride in pixels) intersected with the object mask, so a
shape that matches the goal reproduces the goal's points; depth noise, random drop-outs and
occluders (cards) that hide what lies behind them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...core.model.frames import look_at


@dataclass(frozen=True)
class CameraSpec:
    width: int = 640
    height: int = 480
    fx: float = 600.0
    fy: float = 600.0
    position: tuple = (0.0, -0.05, 0.45)  # m, base frame
    target: tuple = (0.0, 0.0, 0.0)  # m, point the optical axis passes through
    up: tuple = (0.0, 1.0, 0.0)
    stride: int = 14  # pixel lattice spacing
    depth_noise: float = 0.001  # m, std of the depth error along the ray
    dropout: float = 0.1  # probability that a selected pixel gives no point
    sample_count: int = (
        0  # > 0: keep a random subset of this many points per frame (paper Section 6)
    )
    min_range: float = 0.05
    max_range: float = 3.0


class DepthCamera:
    """
    Ray casts triangle surfaces.

    Returns points in the camera frame (z forward, REP-103 optical).
    """

    def __init__(self, spec: CameraSpec = CameraSpec(), seed: int = 0):
        self.spec = spec
        self.rng = np.random.default_rng(seed)
        self.camera_to_base = look_at(
            np.asarray(spec.position), np.asarray(spec.target), np.asarray(spec.up)
        )
        u, v = np.meshgrid(
            np.arange(spec.stride // 2, spec.width, spec.stride),
            np.arange(spec.stride // 2, spec.height, spec.stride),
        )
        self.pixels = np.stack([u.ravel(), v.ravel()], 1)  # (P, 2)
        dirs = np.stack(
            [
                (u.ravel() - spec.width / 2) / spec.fx,
                (v.ravel() - spec.height / 2) / spec.fy,
                np.ones(u.size),
            ],
            1,
        )
        self.ray_dirs_cam = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)  # (P, 3) unit

    def capture(
        self,
        object_vertices,
        object_faces,
        occluders=(),
        noise: bool = True,
        pixels: np.ndarray | None = None,
        scenery=(),
    ):
        """
        Segmented object points (l, 3) in the camera frame, and the pixel index of each point.

        object_vertices: (N, 3) m base frame; object_faces: (F, 3); occluders: list of
        (vertices, faces) that block rays but are not part of the segmented object. scenery: more
        (vertices, faces) that are seen too (a raw, unsegmented scene); then a third array gives
        each point's label: 0 the object, i + 1 scenery[i].
        """
        import open3d as o3d

        scene, label_of = _scene(object_vertices, object_faces, occluders, scenery)
        R, t = self.camera_to_base[:3, :3], self.camera_to_base[:3, 3]
        dirs = self.ray_dirs_cam if pixels is None else self.ray_dirs_cam[pixels]
        rays = np.concatenate([np.broadcast_to(t, dirs.shape), dirs @ R.T], axis=1).astype(
            np.float32
        )
        hit = scene.cast_rays(o3d.core.Tensor(rays))
        depth = hit["t_hit"].numpy().astype(float)
        geom = hit["geometry_ids"].numpy()
        ok = (
            np.isin(geom, list(label_of))
            & np.isfinite(depth)
            & (depth > self.spec.min_range)
            & (depth < self.spec.max_range)
        )
        index = np.flatnonzero(ok)
        rng_depth = depth[index]
        if noise:
            keep = self.rng.random(len(index)) >= self.spec.dropout
            index, rng_depth = index[keep], rng_depth[keep]
            rng_depth = rng_depth + self.rng.normal(0.0, self.spec.depth_noise, len(index))
            if 0 < self.spec.sample_count < len(index):
                pick = np.sort(self.rng.choice(len(index), self.spec.sample_count, replace=False))
                index, rng_depth = index[pick], rng_depth[pick]
        points_cam = dirs[index] * rng_depth[:, None]
        if scenery:
            labels = np.vectorize(label_of.get, otypes=[int])(geom[index]) if len(index) else \
                np.zeros(0, int)
            return points_cam, index, labels
        return points_cam, index


def _scene(object_vertices, object_faces, occluders, scenery):
    """Return an Open3D ray-casting scene of them, and its geometry id -> label (object 0)."""
    import open3d as o3d

    def add(verts, faces):
        return scene.add_triangles(o3d.core.Tensor(np.asarray(verts, np.float32)),
                                   o3d.core.Tensor(np.asarray(faces, np.uint32)))

    scene = o3d.t.geometry.RaycastingScene()
    label_of = {add(object_vertices, object_faces): 0}
    for verts, faces in occluders:
        add(verts, faces)
    for i, (verts, faces) in enumerate(scenery):
        label_of[add(verts, faces)] = i + 1
    return scene, label_of


def card(center, normal, size=(0.1, 0.1)):
    """Make a thin rectangular occluder (vertices (4, 3), faces (2, 3)) facing along `normal`."""
    n = np.asarray(normal, float)
    n /= np.linalg.norm(n)
    a = np.cross(n, [0.0, 0.0, 1.0] if abs(n[2]) < 0.9 else [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    c = np.asarray(center, float)
    hx, hy = size[0] / 2, size[1] / 2
    verts = np.array(
        [c - hx * a - hy * b, c + hx * a - hy * b, c + hx * a + hy * b, c - hx * a + hy * b]
    )
    return verts, np.array([[0, 1, 2], [0, 2, 3]])


def box(center, size):
    """Make an axis-aligned box: (vertices (8, 3), faces (12, 3)), base frame (m)."""
    c, h = np.asarray(center, float), 0.5 * np.asarray(size, float)
    corners = c + h * np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return corners, faces
