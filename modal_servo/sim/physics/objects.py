"""
Deformable objects of the simulated cell: each its own tet mesh, size and material.

Objects are never the controller's graph. Each object is built in the base frame at rest, with the
vise (fixed nodes) and the gripper (grasped nodes) as node masks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...core.model.tetmesh import _signed_volumes


@dataclass
class DeformableObject:
    name: str
    nodes: np.ndarray  # (N, 3) rest positions, m, base frame
    tets: np.ndarray  # (E, 4)
    young_modulus: float  # Pa
    poisson_ratio: float
    fixed: np.ndarray  # (N,) bool, nodes held by the vise
    grasp_groups: list  # k arrays of node indices, one per manipulation point
    grasp_points: np.ndarray  # (k, 3) manipulation points at rest, m

    def __post_init__(self):
        vol = _signed_volumes(self.nodes, self.tets)
        neg = vol < 0
        self.tets = self.tets.copy()
        self.tets[neg] = self.tets[neg][:, [0, 2, 1, 3]]
        self.tets = self.tets[np.abs(vol) > 1e-12 * np.abs(vol).max()]


def _box_mesh(size, divisions, center=(0.0, 0.0, 0.0)):
    from skfem import MeshTet

    axes = [np.linspace(-s / 2, s / 2, d + 1) + c for s, d, c in zip(size, divisions, center)]
    m = MeshTet.init_tensor(*axes)
    return m.p.T.copy(), m.t.T.copy().astype(np.int64)


def _merge_duplicates(nodes, tets, tol=1e-9):
    key = np.round(nodes / tol).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return nodes[first], inverse.ravel()[tets]


def _near(nodes, point, radius):
    return np.flatnonzero(np.linalg.norm(nodes - point, axis=1) <= radius)


def sheet(
    center=(0.0, 0.0, 0.0),
    size=(0.16, 0.12, 0.01),
    young_modulus=2e5,
    poisson_ratio=0.45,
    grasp_width=0.03,
    grasp_depth=0.011,
):
    """
    Silicone sheet: vise on the -x edge, gripper on the middle of the +x edge.

    The gripper holds the nodes within grasp_width (m, along y) and grasp_depth (m, along x) of
    the edge's middle: the default a short line, a wide patch so that a turn twists the sheet.
    """
    nodes, tets = _box_mesh(size, (12, 9, 2), center)
    c = np.asarray(center)
    fixed = nodes[:, 0] <= c[0] - size[0] / 2 + 1e-6
    grasp_point = c + [size[0] / 2, 0.0, 0.0]
    grasp = np.flatnonzero(
        (nodes[:, 0] >= c[0] + size[0] / 2 - grasp_depth)
        & (np.abs(nodes[:, 1] - c[1]) <= grasp_width / 2 + 1e-4)
    )
    return DeformableObject(
        "sheet", nodes, tets, young_modulus, poisson_ratio, fixed, [grasp], grasp_point[None]
    )


def wire(
    center=(0.0, 0.0, 0.0), length=0.24, thickness=0.008, young_modulus=1e6, poisson_ratio=0.4
):
    """Thin rod along x: vise at -x end, gripper at +x end."""
    nodes, tets = _box_mesh((length, thickness, thickness), (24, 2, 2), center)
    c = np.asarray(center)
    fixed = nodes[:, 0] <= c[0] - length / 2 + 0.0101
    grasp = np.flatnonzero(nodes[:, 0] >= c[0] + length / 2 - 0.0101)
    grasp_point = c + [length / 2, 0.0, 0.0]
    return DeformableObject(
        "wire", nodes, tets, young_modulus, poisson_ratio, fixed, [grasp], grasp_point[None]
    )


def tube(
    center=(0.0, 0.0, 0.0),
    length=0.16,
    outer_radius=0.015,
    wall=0.004,
    young_modulus=3e5,
    poisson_ratio=0.45,
):
    """Hollow tube along x: vise at -x end, gripper around the +x end."""
    nodes, tets = _box_mesh((length, wall, 2 * np.pi), (16, 1, 16), (0.0, 0.0, 0.0))
    r = outer_radius - wall / 2 + nodes[:, 1]
    theta = nodes[:, 2] + np.pi
    pts = np.stack([nodes[:, 0], r * np.cos(theta), r * np.sin(theta)], 1) + center
    pts, tets = _merge_duplicates(pts, tets)
    c = np.asarray(center)
    fixed = pts[:, 0] <= c[0] - length / 2 + 1e-6
    grasp = np.flatnonzero(pts[:, 0] >= c[0] + length / 2 - 0.0101)
    grasp_point = c + [length / 2, 0.0, 0.0]
    return DeformableObject(
        "tube", pts, tets, young_modulus, poisson_ratio, fixed, [grasp], grasp_point[None]
    )


def block(center=(0.0, 0.0, 0.0), size=(0.08, 0.06, 0.04), young_modulus=1e4, poisson_ratio=0.45):
    """Tissue block resting on its bottom face (fixed), gripper on the top face near +x."""
    nodes, tets = _box_mesh(size, (8, 6, 4), center)
    c = np.asarray(center)
    fixed = nodes[:, 2] <= c[2] - size[2] / 2 + 1e-6
    grasp_point = c + [size[0] / 2 - 0.015, 0.0, size[2] / 2]
    grasp = _near(nodes, grasp_point, 0.0125)
    grasp = grasp[nodes[grasp, 2] >= c[2] + size[2] / 2 - 1e-6]
    return DeformableObject(
        "block", nodes, tets, young_modulus, poisson_ratio, fixed, [grasp], grasp_point[None]
    )


def liver(
    center=(0.0, 0.0, 0.0),
    size=(0.14, 0.09, 0.05),
    grasp_count=1,
    young_modulus=5e3,
    poisson_ratio=0.47,
):
    """
    Liver-like blob (the paper's simulation object).

    A warped ellipsoid, fixed on its back/bottom, with up to three grasp points on the front-top
    surface (the paper's nodes 84, 97, 115).
    """
    if grasp_count not in (1, 2, 3):
        raise ValueError(f"liver grasp_count must be 1, 2 or 3, got {grasp_count}")
    nodes, tets = _box_mesh((2.0, 2.0, 2.0), (8, 8, 6))
    x, y, z = nodes.T
    ball = np.stack(
        [
            x * np.sqrt(1 - y**2 / 2 - z**2 / 2 + y**2 * z**2 / 3),
            y * np.sqrt(1 - z**2 / 2 - x**2 / 2 + z**2 * x**2 / 3),
            z * np.sqrt(1 - x**2 / 2 - y**2 / 2 + x**2 * y**2 / 3),
        ],
        1,
    )
    # liver-like asymmetry: thick right lobe, thin left lobe, flattened underside
    thickness = 1.0 - 0.35 * ball[:, 0]
    ball[:, 2] = np.where(ball[:, 2] < 0, 0.6 * ball[:, 2], ball[:, 2]) * thickness
    ball[:, 1] += 0.15 * ball[:, 0] ** 2
    pts = ball * np.asarray(size) / 2 + center
    c = np.asarray(center)
    fixed = (pts[:, 2] <= c[2] - 0.2 * size[2] / 2) & (pts[:, 1] >= c[1] - 0.1 * size[1])

    def top_node(du, dv):
        """Return the highest node within 12 mm (horizontally) of (du, dv) from the centre."""
        horizontal = np.linalg.norm(pts[:, :2] - (c[:2] + [du, dv]), axis=1)
        near = np.flatnonzero(
            horizontal <= max(0.012, horizontal.min() + 1e-9)
        )  # a small liver: its edge
        return pts[near[np.argmax(pts[near, 2])]]

    candidates = [top_node(0.045, -0.02), top_node(-0.045, -0.015), top_node(0.0, -0.035)]
    grasp_points = np.array(candidates[:grasp_count])
    groups = [_near(pts, p, 0.012) for p in grasp_points]
    return DeformableObject(
        f"liver{grasp_count}",
        pts,
        tets,
        young_modulus,
        poisson_ratio,
        fixed & ~np.isin(np.arange(len(pts)), np.concatenate(groups)),
        groups,
        grasp_points,
    )


OBJECTS = {"sheet": sheet, "wire": wire, "tube": tube, "block": block, "liver": liver}


def grasp_nodes(nodes: np.ndarray, free: np.ndarray, grasp_at) -> tuple[list, np.ndarray]:
    """
    Return the grasped node groups and the node index of each grasp point.

    nodes (N, 3): rest positions; free (N,) bool: nodes a gripper may take. grasp_at (k, 3) are
    fractions of the bounding box from its centre (-0.5..0.5 per axis); each grasp is the nearest
    free node and the free nodes within 10 % of the box's largest side (6-15 mm) around it, less
    where two grasps would overlap.
    """
    frac = np.asarray(grasp_at, float).reshape(-1, 3)
    lo, hi = nodes.min(axis=0), nodes.max(axis=0)
    targets = 0.5 * (lo + hi) + frac * (hi - lo)
    candidates = np.flatnonzero(free)
    centres = np.array(
        [candidates[np.argmin(np.linalg.norm(nodes[candidates] - t, axis=1))] for t in targets]
    )
    points = nodes[centres]
    radius = float(np.clip(0.1 * (hi - lo).max(), 0.006, 0.015))
    if len(points) > 1:  # grasps never overlap: at most 45 % of the distance between two of them
        gaps = np.linalg.norm(points[:, None] - points[None], axis=2)[
            np.triu_indices(len(points), 1)
        ]
        radius = min(radius, 0.45 * float(gaps.min()))
    groups = [
        candidates[np.linalg.norm(nodes[candidates] - centre, axis=1) <= radius]
        for centre in points
    ]
    taken = np.concatenate(groups)
    if len(np.unique(taken)) < len(taken):
        raise ValueError("object.grasp_at: two grasps share nodes; place them further apart")
    return groups, centres


def regrasp(obj: DeformableObject, grasp_at) -> DeformableObject:
    """Return the object grasped at other points (grasp_at: see `grasp_nodes`)."""
    groups, centres = grasp_nodes(obj.nodes, ~obj.fixed, grasp_at)
    return DeformableObject(
        obj.name,
        obj.nodes,
        obj.tets,
        obj.young_modulus,
        obj.poisson_ratio,
        obj.fixed,
        groups,
        obj.nodes[centres],
    )


def make_object(kind: str, grasp_at=None, **kwargs) -> DeformableObject:
    """Make an object of `kind` (OBJECTS) with its keyword arguments; grasp_at: see `regrasp`."""
    if kind not in OBJECTS:
        raise ValueError(f"object.kind must be one of {sorted(OBJECTS)}, got {kind!r}")
    obj = OBJECTS[kind](**kwargs)
    return obj if grasp_at is None else regrasp(obj, grasp_at)
