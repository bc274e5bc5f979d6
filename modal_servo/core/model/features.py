"""
Correspondence-free modal features (paper Sections 4.2-4.4, docs/method.md 2-5).

All points are (l, 3) metres in the graph frame {g}. The point-cloud frame {p}(t) has the axes of
{g} and its origin at the cloud centroid offset by a_z along -z (the measured, camera-facing
surface lies on the graph's upper surface; graph +z points toward the camera).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .graph import ModalGraph
from .superquadric import wrapped_parametric_sqdist
from ..params import DEFAULTS
from ..params.schema import NORMALIZATIONS


class FeatureError(ValueError):
    """A cloud from which no valid features can be computed; the message says why."""


@dataclass(frozen=True)
class PropagationParams:
    c: float = DEFAULTS["propagation.c"]
    r_s_initial: float = DEFAULTS["propagation.r_s_initial"]
    r_s_running: float = DEFAULTS["propagation.r_s_running"]
    normalize: str = DEFAULTS["features.normalize"]
    camera_facing: bool = DEFAULTS["features.camera_facing"]
    outlier_radius: float = DEFAULTS["features.outlier_radius"]
    factored: bool = DEFAULTS["features.factored"]

    def __post_init__(self):
        if not (np.isfinite(self.c) and self.c > 0):
            raise ValueError(f"propagation.c must be positive and finite, got {self.c}")
        for name in ("r_s_initial", "r_s_running"):
            value = getattr(self, name)
            if np.isnan(value) or value <= 0:
                raise ValueError(f"propagation.{name} must be > 0 (.inf allowed), got {value}")
        if not np.isfinite(self.r_s_initial):
            raise ValueError(
                "propagation.r_s_initial must be finite: it defines the t0 support set"
            )
        if self.normalize not in NORMALIZATIONS:
            raise ValueError(
                f"features.normalize must be one of {NORMALIZATIONS}, got {self.normalize!r}"
            )
        if not (self.outlier_radius > 0):
            raise ValueError(f"features.outlier_radius must be > 0, got {self.outlier_radius}")


def propagation_weights(
    sqdist: np.ndarray, support_sqdist: float, c: float, overwrite: bool = False
) -> np.ndarray:
    """
    Eq. (weight): (l, n) squared parametric distances -> (l, n) weights in [0, 1], w(0) = 1.

    overwrite: compute in sqdist's buffer (no (l, n) temporaries).
    """
    w = sqdist if overwrite else sqdist.copy()
    outside = None if np.isinf(support_sqdist) else sqdist > support_sqdist
    w *= -1.0 / c**2
    np.exp(w, out=w)
    if outside is not None:
        floor = np.exp(-support_sqdist / c**2)
        w -= floor
        w *= 1.0 / (1.0 - floor)
        w[outside] = 0.0
    return w


def shepard(weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    Rows normalised to sum 1.

    Returns (weights (l', n), kept-row mask (l,)); empty rows dropped.
    """
    total = weights.sum(axis=1)
    keep = total > 0
    return weights[keep] / total[keep, None], keep


@dataclass(frozen=True)
class SupportLattice:
    """
    N0 on the mesh's (zeta, sigma) lattice.

    With r_s = inf the weight exp(-(dz^2 + ds^2) / c^2) factors into exp(-dz^2 / c^2) exp(-ds^2 /
    c^2), so the (l, n0) weights are never formed (the 418-node graph's 255 boundary nodes sit on
    13 latitudes x 24 longitudes).
    """

    zeta: np.ndarray  # (nz,) distinct latitudes of N0, rad
    sigma: np.ndarray  # (ns,) distinct longitudes of N0, rad
    zeta_index: np.ndarray  # (n0,) into zeta
    sigma_index: np.ndarray  # (n0,) into sigma
    occupancy: np.ndarray  # (nz, ns) 1.0 where a node of N0 sits
    column: np.ndarray  # (nz + ns,) 0 for the latitude rows, 1 for the longitude rows
    angle: np.ndarray  # (nz + ns, 1) [zeta; sigma]
    c: float  # weight-function shape constant, rad
    positive: (
        bool  # every weight > 0: |dz|, |ds| <= pi, so w >= exp(-2 pi^2 / c^2) does not underflow
    )

    @classmethod
    def of(cls, coords: np.ndarray, c: float, decimals: int = 12) -> "SupportLattice | None":
        """coords: (n0, 2) of N0; None unless the factored form is cheaper (nz + ns <= n0 / 2)."""
        zeta, zi = np.unique(coords[:, 0].round(decimals), return_inverse=True)
        sigma, si = np.unique(coords[:, 1].round(decimals), return_inverse=True)
        if len(zeta) + len(sigma) > len(coords) / 2:
            return None
        occupancy = np.zeros((len(zeta), len(sigma)))
        occupancy[zi, si] = 1.0
        return cls(
            zeta,
            sigma,
            zi.ravel(),
            si.ravel(),
            occupancy,
            np.repeat([0, 1], [len(zeta), len(sigma)]),
            np.concatenate([zeta, sigma])[:, None],
            c,
            2 * np.pi**2 / c**2 < 700.0,
        )

    def factors(self, coords: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """
        (nz, l) exp(-dz^2 / c^2) and (ns, l) exp(-ds^2 / c^2), ds wrapped to [-pi, pi).

        One (nz + ns, l) buffer, point index last (contiguous for the sums).
        """
        nz = len(self.zeta)
        d = coords.T[self.column]  # (nz + ns, l)
        d -= self.angle
        ds = d[nz:]
        np.abs(ds, out=ds)
        ds -= np.pi
        np.abs(ds, out=ds)
        np.subtract(np.pi, ds, out=ds)  # min(|d|, 2 pi - |d|)
        np.square(d, out=d)
        d *= -1.0 / self.c**2
        np.exp(d, out=d)
        return d[:nz], ds

    def weighted_sums(self, ez: np.ndarray, es: np.ndarray, u: np.ndarray):
        """
        -> (row sums of W (l,), W^T u (n0, 3), nodes of N0 with a non-zero weight (n0,) bool).

        W_ij = ez[zeta_index[j], i] es[sigma_index[j], i] and u: (l, 3).
        """
        total = np.einsum("bi,bi->i", self.occupancy.T @ ez, es)
        if self.positive:
            inv_total, reached = 1.0 / total, np.ones(len(self.zeta_index), bool)
        else:  # a tiny c: weights may underflow to 0
            inv_total = np.divide(1.0, total, out=np.zeros_like(total), where=total > 0)
            reached = (((ez > 0).astype(float) @ (es > 0).T) > 0)[
                self.zeta_index, self.sigma_index
            ]
        v = np.multiply(u.T, inv_total, order="C")  # (3, l)
        nz, n_points = ez.shape
        t = (v[:, None, :] * ez[None]).reshape(3 * nz, n_points) @ es.T  # (3 nz, ns)
        return total, t.reshape(3, nz, -1)[:, self.zeta_index, self.sigma_index].T, reached


@dataclass
class FeatureResult:
    s: np.ndarray  # (m,) features
    points_used: int  # l(t) after drops
    dropped_nonfinite: int
    dropped_outliers: int
    dropped_no_support: int
    supports: np.ndarray  # (n,) node indices with non-zero weight


class FeatureExtractor:
    """s(t) = A^-1 Phi(n_p)^T Psi^T u_gamma(p) for raw clouds; H for manipulation points."""

    def __init__(
        self,
        graph: ModalGraph,
        params: PropagationParams = PropagationParams(),
        stiffness_scale: str = DEFAULTS["graph.stiffness_scale"],
    ):
        self.graph = graph
        self.params = params
        self.stiffness_scale = stiffness_scale
        self.A = graph.modal_stiffness_plus_rigid(stiffness_scale)  # (m,)
        mesh = graph.mesh
        self._b_nodes = mesh.boundary  # (nb,) node indices
        self._b_coords = mesh.boundary_coords  # (nb, 2)
        self._b_modes = graph.modes[mesh.boundary]  # (nb, 3, m)
        self._b_rot = graph.rotation_modes[mesh.boundary]  # (nb, 3, m)
        self._offset = np.array([0.0, 0.0, graph.shape.size[2]])
        self._max_axis = max(graph.shape.size)
        self.support_set: np.ndarray | None = None  # N0, indices into the boundary list
        self._support_modes: np.ndarray | None = None  # (3 n0, m) Phi(N0), rows node-major
        self._lattice: SupportLattice | None = None  # N0 on a lattice: the factored r_s = inf path

    # ---- geometry -------------------------------------------------------------------------
    def local_frame_origin(self, points: np.ndarray) -> np.ndarray:
        """Origin of {p}(t) in {g}: centroid minus a_z along z, (3,)."""
        return points.mean(axis=0) - self._offset

    def _clean(self, points) -> tuple[np.ndarray, np.ndarray, int, int]:
        """
        Drop non-finite points and outliers.

        Returns (finite inliers (l', 3), their {p} origin (3,), non-finite dropped, outliers
        dropped).
        """
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise FeatureError(f"cloud must have shape (l, 3), got {pts.shape}")
        finite = np.isfinite(pts).all(axis=1)
        n_nonfinite = len(pts) - int(np.count_nonzero(finite))
        if n_nonfinite:
            pts = pts[finite]
        if len(pts) == 0:
            raise FeatureError(
                "cloud is empty" if n_nonfinite == 0 else "cloud has no finite points"
            )
        origin = self.local_frame_origin(pts)
        d = pts - origin
        inlier = np.einsum("ij,ij->i", d, d) <= (self.params.outlier_radius * self._max_axis) ** 2
        n_outliers = len(pts) - int(np.count_nonzero(inlier))
        if n_outliers == len(pts):
            raise FeatureError(
                f"all {len(pts)} points lie beyond features.outlier_radius "
                f"({self.params.outlier_radius} x {self._max_axis:.3f} m) of their centroid"
            )
        if n_outliers:
            pts = pts[inlier]
            origin = self.local_frame_origin(pts)
        return pts, origin, n_nonfinite, n_outliers

    def _coords_and_projection(self, points: np.ndarray, origin: np.ndarray):
        coords, gamma = self.graph.shape.coords_and_surface(
            points - origin, camera_facing=self.params.camera_facing
        )
        return coords, np.subtract(points, gamma, out=gamma)  # (l, 2), u_gamma (l, 3), graph frame

    def _weights(self, coords: np.ndarray, r_s: float, columns: np.ndarray | None):
        cols = np.arange(len(self._b_nodes)) if columns is None else columns
        d = wrapped_parametric_sqdist(coords, self._b_coords[cols])
        w = propagation_weights(
            d, r_s * self.graph.mean_edge_sqdist, self.params.c, overwrite=True
        )
        return w, cols

    # ---- t0 ------------------------------------------------------------------------------
    def initialize(self, points0) -> np.ndarray:
        """Fix the support set N0 = S(p(t0)) with r_s_initial; returns N0 as graph node indices."""
        pts, origin, _, _ = self._clean(points0)
        coords, _ = self._coords_and_projection(pts, origin)
        w, _ = self._weights(coords, self.params.r_s_initial, None)
        support = np.flatnonzero(w.max(axis=0) > 0)
        if len(support) == 0:
            raise FeatureError("no graph node supports the initial cloud")
        self.support_set = support
        self._support_modes = self._b_modes[support].reshape(-1, self.graph.num_modes)  # (3 n0, m)
        self._lattice = (
            SupportLattice.of(self._b_coords[support], self.params.c)
            if self.params.factored
            else None
        )
        return self._b_nodes[support]

    def factored(self, r_s: float) -> bool:
        """Tell whether features at support size r_s take the factored lattice path."""
        return self._lattice is not None and r_s == np.inf

    # ---- features ------------------------------------------------------------------------
    def features(self, points, r_s: float | None = None) -> FeatureResult:
        """Features of a raw cloud (any size and order). r_s defaults to r_s_running over N0."""
        if self.support_set is None:
            self.initialize(points)
        pts, origin, n_nonfinite, n_outliers = self._clean(points)
        r_s = self.params.r_s_running if r_s is None else r_s
        coords, u_gamma = self._coords_and_projection(pts, origin)
        cols = self.support_set
        if self.factored(r_s):
            # Shepard normalisation folded into the point side: W^T (u / total)
            total, nodal_force, reached = self._lattice.weighted_sums(
                *self._lattice.factors(coords), u_gamma
            )
        else:
            w, _ = self._weights(coords, r_s, cols)
            total = w.sum(axis=1)
            inv_total = np.divide(1.0, total, out=np.zeros_like(total), where=total > 0)
            nodal_force = w.T @ (
                u_gamma * inv_total[:, None]
            )  # (n0, 3) = Psi^T u with Shepard rows
            reached = w.max(axis=0) > 0
        # l: weights are >= 0, so a zero sum means no support
        supported = int(np.count_nonzero(total))
        m = self.graph.num_modes
        used_nodes = cols if reached.all() else cols[reached] if supported else cols[:0]
        if supported == 0:
            raise FeatureError(f"none of {len(pts)} points has a supporting node (r_s={r_s})")
        if m > 3 * supported or m > 3 * len(used_nodes):
            raise FeatureError(
                f"rank condition m <= min(3l, 3n) fails: m={m}, l={supported} points, "
                f"n={len(used_nodes)} nodes; "
                f"need at least {int(np.ceil(m / 3))} points"
            )
        s = (nodal_force.ravel() @ self._support_modes) / self.A
        if self.params.normalize == "points":
            s = s / supported
        unsupported = len(total) - supported
        return FeatureResult(
            s, supported, n_nonfinite, n_outliers, unsupported, self._b_nodes[used_nodes]
        )

    # ---- inversion -----------------------------------------------------------------------
    def inversion(
        self, grasp_points0, points0, rotation: bool = DEFAULTS["controller.rotation"]
    ) -> np.ndarray:
        """
        H = Psi(r, n_r) Phi(n_r): (3k, m), or Hbar = [Psi Phi; Psi Phi_w] (6k, m) with rotation.

        grasp_points0: (k, 3) manipulation points at t0 (graph frame); points0: the cloud at t0.
        Rows are ordered point by point: [x1 y1 z1 (wx1 wy1 wz1) x2 ...].
        """
        _, origin, _, _ = self._clean(points0)
        r = np.atleast_2d(np.asarray(grasp_points0, dtype=float))
        coords = self.graph.shape.parametric_coords(
            r - origin, camera_facing=self.params.camera_facing
        )
        w, cols = self._weights(coords, self.params.r_s_initial, None)
        if (
            w.sum(axis=1) <= 0
        ).any():  # a grasp point beyond every support: fall back to r_s = inf
            w, cols = self._weights(coords, float("inf"), None)
        wn, _ = shepard(w)
        H = np.einsum("kn,njm->kjm", wn, self._b_modes[cols])  # (k, 3, m)
        if rotation:
            Hw = np.einsum("kn,njm->kjm", wn, self._b_rot[cols])
            H = np.concatenate([H, Hw], axis=1)  # (k, 6, m)
        return H.reshape(-1, H.shape[2])

    def grasp_offsets(self, grasp_points0, points0) -> np.ndarray:
        """
        u_gamma(r, t0): (k, 3) m, each manipulation point minus its projection on the graph.

        grasp_points0: (k, 3) at t0 (graph frame); points0: the cloud at t0 (its {p} origin).
        """
        _, origin, _, _ = self._clean(points0)
        r = np.atleast_2d(np.asarray(grasp_points0, dtype=float))
        _, u_gamma = self._coords_and_projection(r, origin)
        return u_gamma
