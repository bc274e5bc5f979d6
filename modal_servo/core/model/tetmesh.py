"""
Tetrahedral discretisation of a superquadric solid (docs/method.md 1).

Boundary nodes sit on a latitude/longitude grid (so each carries its parametric coordinates);
interior nodes fill nested inner shells on golden-spiral directions so that the node count hits
the requested target exactly. Tetrahedra come from a Delaunay triangulation in the normalised
(unit) space of the superquadric, which an affine scaling maps to a valid mesh of the solid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import Delaunay

from .superquadric import Superquadric

BOUNDARY_FRACTION = 0.6  # share of the target node count placed on the surface grid


@dataclass(frozen=True)
class TetMesh:
    nodes: np.ndarray  # (N, 3) m
    tets: np.ndarray  # (E, 4) int, positively oriented
    boundary: np.ndarray  # (nb,) int, indices of surface nodes
    boundary_coords: np.ndarray  # (nb, 2) (zeta, sigma) rad
    boundary_edges: np.ndarray  # (ne, 2) int, indices into `boundary`, pole edges excluded


def _grid_shape(n_surface: int) -> tuple[int, int]:
    """(n_lat, n_lon) with n_lon ~ 2 n_lat and n_lat * n_lon + 2 ~ n_surface."""
    n_lat = max(2, int(round(np.sqrt(max(n_surface - 2, 8) / 2.0))))
    n_lon = max(4, int(round((n_surface - 2) / n_lat)))
    return n_lat, n_lon


def _fibonacci_directions(count: int) -> tuple[np.ndarray, np.ndarray]:
    """(zeta, sigma) of `count` near-uniform directions on the sphere (golden spiral)."""
    i = np.arange(count) + 0.5
    zeta = np.arcsin(1.0 - 2.0 * i / count)
    sigma = (np.pi * (1.0 + 5**0.5) * i) % (2 * np.pi) - np.pi
    return zeta, sigma


def superquadric_tetmesh(shape: Superquadric, node_count: int) -> TetMesh:
    """Tet mesh of the solid superquadric with exactly `node_count` nodes (>= 30)."""
    if int(node_count) != node_count or node_count < 30:
        raise ValueError(f"graph.node_count must be an integer >= 30, got {node_count}")
    node_count = int(node_count)
    n_lat, n_lon = _grid_shape(int(round(BOUNDARY_FRACTION * node_count)))
    zeta = -np.pi / 2 + np.pi * np.arange(1, n_lat + 1) / (n_lat + 1)
    sigma = -np.pi + 2 * np.pi * np.arange(n_lon) / n_lon
    zz, ss = np.meshgrid(zeta, sigma, indexing="ij")
    coords = np.concatenate(
        [
            np.array([[-np.pi / 2, 0.0]]),
            np.stack([zz.ravel(), ss.ravel()], 1),
            np.array([[np.pi / 2, 0.0]]),
        ]
    )
    surface = shape.surface(coords[:, 0], coords[:, 1])
    n_interior = node_count - len(coords)
    if n_interior < 1:
        raise ValueError(
            f"graph.node_count {node_count} too small for a surface grid of {len(coords)} nodes"
        )

    # interior: centre plus shells at radii 1/(S+1) .. S/(S+1), counts ~ radius^2
    n_shells = max(1, int(round((n_interior / max(n_lat * n_lon, 1)) ** 0.5 * 1.5)))
    radii = np.arange(1, n_shells + 1) / (n_shells + 1)
    counts = np.floor((n_interior - 1) * radii**2 / np.sum(radii**2)).astype(int)
    counts[-1] += n_interior - 1 - counts.sum()
    interior = [np.zeros((1, 3))]
    for radius, count in zip(radii, counts):
        if count > 0:
            iz, isg = _fibonacci_directions(count)
            interior.append(radius * shape.surface(iz, isg))
    nodes = np.concatenate([surface] + interior)

    unit = nodes / shape.a
    tri = Delaunay(unit, qhull_options="Qbb Qc Qz Q12 QJ")
    tets = tri.simplices.astype(np.int64)
    tets = tets[np.isin(tets, np.arange(len(nodes))).all(1)]
    vol = _signed_volumes(nodes, tets)
    keep = np.abs(vol) > 1e-9 * np.abs(vol).mean()
    tets, vol = tets[keep], vol[keep]
    neg = vol < 0
    tets[neg] = tets[neg][:, [0, 2, 1, 3]]

    boundary = np.arange(len(coords))
    edges = _surface_grid_edges(n_lat, n_lon)
    return TetMesh(nodes, tets, boundary, coords, edges)


def _surface_grid_edges(n_lat: int, n_lon: int) -> np.ndarray:
    """Latitude and longitude neighbour edges of the grid, indices into the boundary list."""
    idx = 1 + np.arange(n_lat * n_lon).reshape(n_lat, n_lon)
    lon_edges = np.stack([idx.ravel(), np.roll(idx, -1, axis=1).ravel()], 1)
    lat_edges = np.stack([idx[:-1].ravel(), idx[1:].ravel()], 1)
    return np.concatenate([lon_edges, lat_edges])


def _signed_volumes(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """(E,) signed tet volumes, m^3."""
    x = nodes[tets]
    return (
        np.einsum("ij,ij->i", np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]), x[:, 3] - x[:, 0])
        / 6.0
    )


def tet_volumes(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """(E,) unsigned tet volumes, m^3."""
    return np.abs(_signed_volumes(nodes, tets))


def shape_function_gradients(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """(E, 4, 3) gradients of the four P1 shape functions of each tet, 1/m."""
    x = nodes[tets]
    jac = np.stack(
        [x[:, 1] - x[:, 0], x[:, 2] - x[:, 0], x[:, 3] - x[:, 0]], axis=1
    )  # (E,3,3) rows
    inv = np.linalg.inv(jac)  # columns: gradients of N1..N3
    g123 = np.transpose(inv, (0, 2, 1))
    g0 = -g123.sum(axis=1, keepdims=True)
    return np.concatenate([g0, g123], axis=1)


def boundary_faces(tets: np.ndarray) -> np.ndarray:
    """(F, 3) triangles that belong to exactly one tet, outward oriented for positive tets."""
    faces = np.concatenate(
        [tets[:, [1, 2, 3]], tets[:, [0, 3, 2]], tets[:, [0, 1, 3]], tets[:, [0, 2, 1]]]
    )
    key = np.sort(faces, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return faces[counts[inverse.ravel()] == 1]
