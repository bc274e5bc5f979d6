"""
Superquadric primitive (paper Eq. global_elip, docs/method.md 1-2).

gamma(zeta, sigma) = [a_x C(zeta)^a1 C(sigma)^a2, a_y C(zeta)^a1 S(sigma)^a2, a_z S(zeta)^a1]
with signed powers. Latitude zeta in [-pi/2, pi/2], longitude sigma in [-pi, pi).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..params import DEFAULTS


def spow(x, p):
    """Signed power sign(x) |x|^p, elementwise."""
    x = np.asarray(x, dtype=float)
    if p == 1.0:  # ellipsoids (squareness 1, 1): the features' hot path
        return x
    return np.sign(x) * np.abs(x) ** p


@dataclass(frozen=True)
class Superquadric:
    """Size (m) and squareness of a superquadric centred at its own origin."""

    size: tuple  # (a_x, a_y, a_z), metres
    squareness: tuple = tuple(DEFAULTS["graph.squareness"])  # (a1 latitude, a2 longitude)

    def __post_init__(self):
        size = tuple(float(v) for v in self.size)
        sq = tuple(float(v) for v in self.squareness)
        if len(size) != 3 or not all(np.isfinite(size)) or min(size) <= 0.0:
            raise ValueError(
                f"graph.size must be three positive finite semi-axes in metres, got {self.size}"
            )
        if len(sq) != 2 or not all(np.isfinite(sq)) or min(sq) <= 0.0 or max(sq) > 2.0:
            raise ValueError(
                "graph.squareness must be two values in (0, 2] (convex superquadric), got "
                f"{self.squareness}"
            )
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "squareness", sq)

    @property
    def a(self) -> np.ndarray:
        return np.asarray(self.size)

    def surface(self, zeta, sigma) -> np.ndarray:
        """Points gamma(zeta, sigma): (...) angles -> (..., 3) m."""
        a1, a2 = self.squareness
        zeta = np.asarray(zeta, dtype=float)
        sigma = np.asarray(sigma, dtype=float)
        cz = spow(np.cos(zeta), a1)
        return np.stack(
            [
                self.size[0] * cz * spow(np.cos(sigma), a2),
                self.size[1] * cz * spow(np.sin(sigma), a2),
                self.size[2] * spow(np.sin(zeta), a1) * np.ones_like(sigma),
            ],
            axis=-1,
        )

    def parametric_coords(self, local_points, camera_facing: bool = False) -> np.ndarray:
        """
        Inverse parametrisation (docs/method.md 2).

        (l, 3) m in the object frame -> (l, 2) (zeta, sigma).

        With camera_facing, every point maps to the +z (camera-facing) hemisphere.
        """
        a1, a2 = self.squareness
        p = np.asarray(local_points, dtype=float) / self.a
        sigma = np.arctan2(spow(p[:, 1], 1.0 / a2), spow(p[:, 0], 1.0 / a2))
        rho = (
            np.hypot(p[:, 0], p[:, 1])
            if a2 == 1.0
            else (np.abs(p[:, 0]) ** (2.0 / a2) + np.abs(p[:, 1]) ** (2.0 / a2)) ** (a2 / 2.0)
        )
        zeta = np.arctan2(spow(p[:, 2], 1.0 / a1), rho if a1 == 1.0 else rho ** (1.0 / a1))
        if camera_facing:
            zeta = np.abs(zeta)
        sigma = np.where(sigma >= np.pi, sigma - 2 * np.pi, sigma)
        return np.stack([zeta, sigma], axis=-1)

    def coords_and_surface(self, local_points, camera_facing: bool = False):
        """
        -> ((l, 2) parametric_coords, (l, 3) surface points gamma at them).

        For an ellipsoid (squareness 1, 1) gamma is the radial projection a q / |q| of q = p / a (z
        mirrored to the camera-facing side), computed with the coordinates: no trigonometry back.
        """
        if self.squareness != (1.0, 1.0):
            coords = self.parametric_coords(local_points, camera_facing)
            return coords, self.surface(coords[:, 0], coords[:, 1])
        q = np.asarray(local_points, dtype=float) / self.a
        if camera_facing:
            np.abs(q[:, 2], out=q[:, 2])
        coords = np.empty((len(q), 2))
        rho = np.hypot(q[:, 0], q[:, 1])
        np.arctan2(q[:, 2], rho, out=coords[:, 0])
        np.arctan2(q[:, 1], q[:, 0], out=coords[:, 1])
        coords[coords[:, 1] >= np.pi, 1] -= 2 * np.pi
        norm = np.hypot(rho, q[:, 2])
        degenerate = norm == 0.0  # the centre itself: gamma(0, 0), as its coordinates say
        if degenerate.any():
            q[degenerate], norm[degenerate] = (1.0, 0.0, 0.0), 1.0
        q *= self.a / norm[:, None]
        return coords, q


def wrapped_parametric_sqdist(coords_a, coords_b) -> np.ndarray:
    """
    Squared parametric distance with the longitude difference wrapped to [-pi, pi).

    coords_a: (l, 2), coords_b: (n, 2), longitudes in [-pi, pi) -> (l, n). One (l, n) buffer,
    updated in place (this is the hot loop of the feature extraction).
    """
    ds = np.subtract.outer(coords_a[:, 1], coords_b[:, 1])  # in (-2 pi, 2 pi)
    np.abs(ds, out=ds)
    np.subtract(ds, np.pi, out=ds)
    np.abs(ds, out=ds)
    np.subtract(np.pi, ds, out=ds)  # min(|d|, 2 pi - |d|)
    np.square(ds, out=ds)
    dz = np.subtract.outer(coords_a[:, 0], coords_b[:, 0])
    np.square(dz, out=dz)
    ds += dz
    return ds
