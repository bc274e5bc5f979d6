"""
The modal graph (paper Section 4.1, docs/method.md 1): nodes, boundary coordinates, modes.

Modes are M-orthonormal solutions of K phi = lambda M phi for a linear-elastic P1 FEM model of a
superquadric solid with arbitrary material. The six rigid modes are replaced by an explicit
M-orthonormal basis (translations x, y, z, then rotations about the graph centre) so that the first
six features read as rigid motion and every build gives the same graph.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import eigsh

from .superquadric import Superquadric
from .tetmesh import TetMesh, shape_function_gradients, superquadric_tetmesh, tet_volumes
from ..params import DEFAULTS, PARAMETER_TABLE
from ..params.schema import STIFFNESS_SCALES

CACHE_VERSION = 3


@dataclass(frozen=True)
class GraphSpec:
    """
    Everything that determines a graph; the cache key.

    Defaults: the paper's experiment graph.
    """

    size: tuple = tuple(DEFAULTS["graph.size"])  # m
    squareness: tuple = tuple(DEFAULTS["graph.squareness"])
    node_count: int = DEFAULTS["graph.node_count"]
    young_modulus: float = DEFAULTS["graph.young_modulus"]
    poisson_ratio: float = DEFAULTS["graph.poisson_ratio"]
    mass: float = DEFAULTS["graph.mass"]
    num_modes: int = DEFAULTS["graph.num_modes"]
    mode_indices: tuple | None = None  # 1-based mode numbers, e.g. (1, 2, 3, 5, 6)

    def __post_init__(self):
        Superquadric(self.size, self.squareness)  # validates size and squareness
        for name in ("young_modulus", "mass"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"graph.{name} must be positive and finite, got {value}")
        poisson = PARAMETER_TABLE["graph.poisson_ratio"]
        low, high = poisson.low, poisson.high
        if not low <= self.poisson_ratio <= high:
            raise ValueError(
                f"graph.poisson_ratio must be in [{low}, {high}], got {self.poisson_ratio}"
            )
        if self.mode_indices is not None:
            idx = tuple(int(i) for i in self.mode_indices)
            if not idx or min(idx) < 1 or len(set(idx)) != len(idx):
                raise ValueError(
                    "graph.mode_indices must be distinct 1-based mode numbers, got "
                    f"{self.mode_indices}"
                )
            object.__setattr__(self, "mode_indices", idx)
        elif int(self.num_modes) < 1:
            raise ValueError(f"graph.num_modes must be >= 1, got {self.num_modes}")
        object.__setattr__(self, "size", tuple(float(v) for v in self.size))
        object.__setattr__(self, "squareness", tuple(float(v) for v in self.squareness))

    @property
    def mode_numbers(self) -> tuple:
        """1-based numbers of the modes the features use."""
        return (
            self.mode_indices
            if self.mode_indices is not None
            else tuple(range(1, int(self.num_modes) + 1))
        )

    def solve_key(self) -> str:
        """Hash of what the eigensolve depends on (mode selection only sets how many to solve)."""
        d = asdict(self)
        d.pop("mode_indices")
        d["num_modes"] = max(self.mode_numbers)
        d["version"] = CACHE_VERSION
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:20]


@dataclass
class ModalGraph:
    spec: GraphSpec
    shape: Superquadric
    mesh: TetMesh
    eigenvalues: np.ndarray  # (m,) raw lambda of the selected modes, 1/s^2
    modes: np.ndarray  # (N, 3, m) M-orthonormal mode shapes of the selected modes
    rotation_modes: np.ndarray  # (N, 3, m) per-node infinitesimal rotation of each mode, rad
    first_elastic_eigenvalue: float  # lambda_7, 1/s^2
    mean_edge_sqdist: float  # dbar: mean squared parametric length of boundary grid edges, rad^2
    build_seconds: float = 0.0
    from_cache: bool = False
    mode_numbers: tuple = field(default=())

    @property
    def num_nodes(self) -> int:
        return len(self.mesh.nodes)

    @property
    def num_modes(self) -> int:
        return self.modes.shape[2]

    def modal_stiffness_plus_rigid(
        self, stiffness_scale: str = DEFAULTS["graph.stiffness_scale"]
    ) -> np.ndarray:
        """Diagonal of A = K~ + I6, (m,). 'paper': raw K~; 'normalized': K~ / lambda_7."""
        if stiffness_scale not in STIFFNESS_SCALES:
            raise ValueError(
                f"graph.stiffness_scale must be one of {STIFFNESS_SCALES}, got {stiffness_scale!r}"
            )
        lam = np.clip(self.eigenvalues, 0.0, None)
        if stiffness_scale == "normalized":
            lam = lam / self.first_elastic_eigenvalue
        rigid = np.asarray(self.mode_numbers) <= 6
        return lam + rigid.astype(float)

    def summary(self) -> dict:
        return {
            "nodes": self.num_nodes,
            "boundary_nodes": int(len(self.mesh.boundary)),
            "tets": int(len(self.mesh.tets)),
            "modes": list(self.mode_numbers),
            "eigenvalues": [float(v) for v in self.eigenvalues],
            "first_elastic_eigenvalue": float(self.first_elastic_eigenvalue),
            "mean_edge_sqdist": float(self.mean_edge_sqdist),
            "build_seconds": float(self.build_seconds),
            "from_cache": bool(self.from_cache),
            "spec": asdict(self.spec),
        }


# ---------------------------------------------------------------------------------------------
# FEM and modal analysis


def preload_solver():
    """
    Import scikit-fem now (servo_node's start worker, at start-up).

    Its first import takes about 0.15 s, which the first start need not wait for.
    """
    import importlib

    for module in ("skfem", "skfem.helpers", "skfem.models.elasticity"):
        importlib.import_module(module)


def assemble_stiffness_mass(
    mesh: TetMesh, young_modulus: float, poisson_ratio: float, mass: float
):
    """
    Linear-elastic P1 stiffness K and consistent mass M.

    (3N, 3N) CSR, dof 3*i+j (scikit-fem).
    """
    from skfem import Basis, BilinearForm, ElementTetP1, ElementVector, MeshTet, asm
    from skfem.helpers import dot
    from skfem.models.elasticity import lame_parameters, linear_elasticity

    skmesh = MeshTet(mesh.nodes.T.copy(), mesh.tets.T.copy(), sort_t=False)
    basis = Basis(skmesh, ElementVector(ElementTetP1()))
    volume = tet_volumes(mesh.nodes, mesh.tets).sum()
    density = mass / volume

    @BilinearForm
    def mass_form(u, v, _):
        return density * dot(u, v)

    K = asm(linear_elasticity(*lame_parameters(young_modulus, poisson_ratio)), basis)
    M = asm(mass_form, basis)
    # reorder scikit-fem's dofs to node-major 3*i+j
    perm = basis.nodal_dofs.T.ravel()  # perm[3i+j] = skfem dof of node i, component j
    P = sp.csr_matrix(
        (np.ones(len(perm)), (np.arange(len(perm)), perm)), shape=(len(perm), len(perm))
    )
    return (P @ K @ P.T).tocsr(), (P @ M @ P.T).tocsr()


def rigid_basis(nodes: np.ndarray, M: sp.spmatrix) -> np.ndarray:
    """(3N, 6) M-orthonormal rigid modes: translations x, y, z, rotations about the centroid."""
    centre = nodes.mean(axis=0)
    r = nodes - centre
    n = len(nodes)
    vecs = np.zeros((n, 3, 6))
    for j in range(3):
        vecs[:, j, j] = 1.0
        axis = np.zeros(3)
        axis[j] = 1.0
        vecs[:, :, 3 + j] = np.cross(axis, r)
    return _m_gram_schmidt(vecs.reshape(3 * n, 6), M)


def _m_gram_schmidt(
    vecs: np.ndarray, M: sp.spmatrix, against: np.ndarray | None = None
) -> np.ndarray:
    """M-orthonormalise the columns of vecs (in order), first removing the span of `against`."""
    out = vecs.copy()
    for j in range(out.shape[1]):
        v = out[:, j]
        for _ in range(2):  # twice is enough (Kahan)
            if against is not None:
                v = v - against @ (against.T @ (M @ v))
            if j:
                v = v - out[:, :j] @ (out[:, :j].T @ (M @ v))
        out[:, j] = v / np.sqrt(v @ (M @ v))
    return out


def solve_modes(K, M, nodes: np.ndarray, count: int, shift_scale: float):
    """
    Lowest `count` M-orthonormal modes (3N, count) and eigenvalues, rigid block explicit.

    shift_scale: an estimate of the first elastic eigenvalue (E / (rho L^2)); the shift-invert
    shift is -1e-2 of it, which resolves the elastic eigenvalues reproducibly (docs/method.md 1).
    """
    n_dof = K.shape[0]
    rigid = rigid_basis(nodes, M)
    n_elastic = max(count - 6, 0)
    if n_elastic == 0:
        phi = rigid[:, :count]
    else:
        if 6 + n_elastic >= n_dof:
            raise ValueError(f"graph has {n_dof} dofs, too few for {count} modes")
        v0 = np.random.default_rng(0).standard_normal(n_dof)
        vals, vecs = eigsh(
            K, k=6 + n_elastic, M=M, sigma=-1e-2 * shift_scale, which="LM", v0=v0, tol=1e-12
        )
        order = np.argsort(vals)
        elastic = _m_gram_schmidt(vecs[:, order[6:]], M, against=rigid)
        phi = np.concatenate([rigid, elastic], axis=1)
    probe = np.random.default_rng(1).standard_normal(n_dof)
    signs = np.sign(probe @ phi)
    signs[:6] = 1.0  # rigid basis is already oriented
    phi = phi * np.where(signs == 0, 1.0, signs)
    lam = np.einsum("ij,ij->j", phi, K @ phi)
    return lam, phi


def rotation_fields(nodes: np.ndarray, tets: np.ndarray, modes: np.ndarray) -> np.ndarray:
    """
    Per-node modal rotations 1/2 curl(phi) (Choi & Ko 2005), volume-weighted over adjacent tets.

    modes: (N, 3, m) -> (N, 3, m) rad per unit modal coordinate.
    """
    grads = shape_function_gradients(nodes, tets)  # (E, 4, 3)
    # displacement gradient G[e, i, j, m] = d u_i / d x_j
    G = np.einsum("eaim,eaj->eijm", modes[tets], grads)
    curl = np.stack(
        [G[:, 2, 1] - G[:, 1, 2], G[:, 0, 2] - G[:, 2, 0], G[:, 1, 0] - G[:, 0, 1]], axis=1
    )
    vol = tet_volumes(nodes, tets)
    acc = np.zeros((len(nodes), 3, modes.shape[2]))
    wsum = np.zeros(len(nodes))
    weighted = 0.5 * curl * vol[:, None, None]
    for a in range(4):
        np.add.at(acc, tets[:, a], weighted)
        np.add.at(wsum, tets[:, a], vol)
    return acc / np.maximum(wsum, 1e-300)[:, None, None]


# ---------------------------------------------------------------------------------------------
# Construction and caching


def default_cache_dir() -> Path:
    return (
        Path(os.environ.get("MODAL_SERVO_CACHE", Path.home() / ".cache" / "modal_servo"))
        / "graphs"
    )


def build_graph(
    spec: GraphSpec, cache_dir: Path | str | None = None, use_cache: bool = True
) -> ModalGraph:
    """Build the ModalGraph of `spec`, from the on-disk cache of solved modes when present."""
    t_start = time.perf_counter()
    shape = Superquadric(spec.size, spec.squareness)
    cache_path = Path(cache_dir or default_cache_dir()) / f"graph_{spec.solve_key()}.npz"
    from_cache = False
    if use_cache and cache_path.exists():
        try:
            with np.load(cache_path) as data:
                arrays = {k: data[k] for k in data.files}
            from_cache = True
        except (OSError, ValueError, KeyError):
            arrays = None
    if not from_cache:
        arrays = _solve(spec, shape)
        if use_cache:
            cache_path.parent.mkdir(parents=True, exist_ok=True)
            tmp = cache_path.with_name(cache_path.stem + f".{os.getpid()}.tmp.npz")
            np.savez(tmp, **arrays)
            os.replace(tmp, cache_path)
    mesh = TetMesh(
        arrays["nodes"],
        arrays["tets"],
        arrays["boundary"],
        arrays["boundary_coords"],
        arrays["boundary_edges"],
    )
    sel = np.asarray(spec.mode_numbers) - 1
    return ModalGraph(
        spec=spec,
        shape=shape,
        mesh=mesh,
        eigenvalues=arrays["eigenvalues"][sel],
        modes=arrays["modes"][:, :, sel],
        rotation_modes=arrays["rotation_modes"][:, :, sel],
        first_elastic_eigenvalue=float(arrays["first_elastic"]),
        mean_edge_sqdist=float(arrays["mean_edge_sqdist"]),
        build_seconds=time.perf_counter() - t_start,
        from_cache=from_cache,
        mode_numbers=tuple(int(i) for i in spec.mode_numbers),
    )


def _solve(spec: GraphSpec, shape: Superquadric) -> dict:
    mesh = superquadric_tetmesh(shape, spec.node_count)
    K, M = assemble_stiffness_mass(mesh, spec.young_modulus, spec.poisson_ratio, spec.mass)
    volume = tet_volumes(mesh.nodes, mesh.tets).sum()
    density = spec.mass / volume
    length = max(spec.size)
    count = max(max(spec.mode_numbers), 7)  # always solve lambda_7 for the stiffness scaling
    lam, phi = solve_modes(K, M, mesh.nodes, count, spec.young_modulus / (density * length**2))
    modes = phi.reshape(len(mesh.nodes), 3, count)
    rot = rotation_fields(mesh.nodes, mesh.tets, modes)
    c = mesh.boundary_coords[mesh.boundary_edges]
    dz = c[:, 0, 0] - c[:, 1, 0]
    ds = (c[:, 0, 1] - c[:, 1, 1] + np.pi) % (2 * np.pi) - np.pi
    return {
        "nodes": mesh.nodes,
        "tets": mesh.tets,
        "boundary": mesh.boundary,
        "boundary_coords": mesh.boundary_coords,
        "boundary_edges": mesh.boundary_edges,
        "eigenvalues": lam,
        "modes": modes,
        "rotation_modes": rot,
        "first_elastic": lam[6],
        "mean_edge_sqdist": float(np.mean(dz * dz + ds * ds)),
    }
