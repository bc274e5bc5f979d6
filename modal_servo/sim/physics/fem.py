"""
Quasi-static FEM of the simulated object: compressible neo-Hookean (default) or linear elasticity.

Equilibrium with Dirichlet nodes (vise, gripper, probe) and no body force, found by projected
Newton (element Hessians clamped to positive semi-definite) with a backtracking line search that
keeps every tet un-inverted. The neo-Hookean energy is rotation invariant, so large rotations do
not inflate the object; 'linear' is the small-strain model (one factorisation, fast, inflates
under rotation). A warped-stiffness corotational fixed point was tried first and measured to
drift uphill in energy on a lifted sheet, so it is not offered.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from ...core.model.tetmesh import shape_function_gradients, tet_volumes

FORMULATIONS = ("neohookean", "linear")


def lame(young_modulus, poisson_ratio):
    lam = young_modulus * poisson_ratio / ((1 + poisson_ratio) * (1 - 2 * poisson_ratio))
    return lam, young_modulus / (2 * (1 + poisson_ratio))


def element_stiffness(nodes, tets, young_modulus, poisson_ratio) -> np.ndarray:
    """(E, 12, 12) linear-elastic P1 element stiffness, dof order (node a, component i) -> 3a+i."""
    grads = shape_function_gradients(nodes, tets)  # (E, 4, 3)
    vol = tet_volumes(nodes, tets)
    lam, mu = lame(young_modulus, poisson_ratio)
    gg = np.einsum("eai,ebj->eaibj", grads, grads)
    dot = np.einsum("eak,ebk->eab", grads, grads)
    K = (
        lam * gg
        + mu * gg.transpose(0, 1, 4, 3, 2)
        + mu * np.einsum("eab,ij->eaibj", dot, np.eye(3))
    )
    return (K * vol[:, None, None, None, None]).reshape(len(tets), 12, 12)


class InversionError(RuntimeError):
    """The prescribed motion cannot be reached without inverting a tet (the object would tear)."""


class QuasiStaticSolver:
    """x = argmin elastic energy subject to x[constrained] = prescribed. Positions in metres."""

    def __init__(
        self,
        nodes,
        tets,
        young_modulus,
        poisson_ratio,
        formulation="neohookean",
        iterations=8,
        tolerance=5e-5,
    ):
        if formulation not in FORMULATIONS:
            raise ValueError(f"sim.formulation must be one of {FORMULATIONS}, got {formulation!r}")
        self.rest = np.asarray(nodes, dtype=float)
        self.tets = np.asarray(tets)
        self.formulation = formulation
        self.iterations = iterations  # at most this many Newton iterations per solve
        self.tolerance = (
            tolerance  # m: converged when the Newton step moves no node more than this
        )
        self.lam, self.mu = lame(young_modulus, poisson_ratio)
        self._grads = shape_function_gradients(self.rest, self.tets)  # (E, 4, 3)
        self._vol = tet_volumes(self.rest, self.tets)
        self.n_dof = 3 * len(self.rest)
        dofs = (3 * self.tets[:, :, None] + np.arange(3)).reshape(len(self.tets), 12)
        self._dofs = dofs
        rows = np.repeat(dofs, 12, axis=1).ravel()
        cols = np.tile(dofs, (1, 12)).ravel()
        # sparsity pattern fixed once: each assembly scatters element data into the same CSC slots
        key = cols * self.n_dof + rows
        uniq, slot = np.unique(key, return_inverse=True)
        self._slot = slot.ravel()
        self._csc_indices = (uniq % self.n_dof).astype(np.int32)
        self._csc_indptr = np.searchsorted(uniq // self.n_dof, np.arange(self.n_dof + 1)).astype(
            np.int32
        )
        self._linear = None  # (constrained mask bytes, LU, K)
        if formulation == "linear":
            self._K_linear = self._assemble(
                element_stiffness(self.rest, self.tets, young_modulus, poisson_ratio)
            )

    def _assemble(self, element_matrices) -> sp.csc_matrix:
        data = np.bincount(
            self._slot, weights=element_matrices.ravel(), minlength=len(self._csc_indices)
        )
        return sp.csc_matrix(
            (data, self._csc_indices, self._csc_indptr), shape=(self.n_dof, self.n_dof)
        )

    # ---- neo-Hookean energy, gradient, Hessian ------------------------------------------------
    def deformation_gradients(self, x) -> np.ndarray:
        return np.einsum("eai,eaj->eij", x[self.tets], self._grads)

    def energy(self, x) -> float:
        """Return the total elastic energy in J, inf when any tet is inverted."""
        F = self.deformation_gradients(x)
        J = np.linalg.det(F)
        if (J <= 0).any():
            return np.inf
        logJ = np.log(J)
        psi = (
            0.5 * self.mu * (np.einsum("eij,eij->e", F, F) - 3)
            - self.mu * logJ
            + 0.5 * self.lam * logJ**2
        )
        return float(np.dot(self._vol, psi))

    def _gradient_hessian(self, x):
        """
        Element gradients (E, 12) and PSD-projected element Hessians (E, 12, 12).

        With B_a = F^-T grad N_a and c = mu - lam log J:
        H[(b,j),(a,i)] = V (mu d_ij G_b.G_a + c B_bi B_aj + lam B_bj B_ai).
        """
        F = self.deformation_gradients(x)
        FinvT = np.linalg.inv(F).transpose(0, 2, 1)
        logJ = np.log(np.linalg.det(F))
        P = self.mu * (F - FinvT) + (self.lam * logJ)[:, None, None] * FinvT
        G, V = self._grads, self._vol
        g_e = (V[:, None, None] * np.einsum("eik,eak->eai", P, G)).reshape(-1, 12)
        B = np.einsum("eik,eak->eai", FinvT, G)  # (E, 4, 3)
        GG = np.einsum("ebk,eak->eba", G, G)
        c = self.mu - self.lam * logJ
        H = (
            self.mu * np.einsum("eba,ij->ebjai", GG, np.eye(3))
            + c[:, None, None, None, None] * np.einsum("ebi,eaj->ebjai", B, B)
            + self.lam * np.einsum("ebj,eai->ebjai", B, B)
        )
        H = (V[:, None, None, None, None] * H).reshape(-1, 12, 12)
        w, Q = np.linalg.eigh(0.5 * (H + H.transpose(0, 2, 1)))
        return g_e, np.einsum("eij,ej,ekj->eik", Q, np.clip(w, 0.0, None), Q)

    def solve(
        self, x_guess: np.ndarray, constrained: np.ndarray, prescribed: np.ndarray, _depth: int = 0
    ):
        """
        Equilibrium positions (N, 3).

        constrained: (N,) bool; prescribed: (N, 3) used where constrained.

        Raises InversionError when the constrained nodes cannot get there without inverting a tet.
        """
        c = np.repeat(constrained, 3)
        free = ~c
        x = np.array(x_guess, dtype=float)
        if self.formulation == "linear":
            return self._solve_linear(x, c, constrained, prescribed)
        # move the constrained nodes in increments that keep every tet un-inverted
        x = self._apply_constraints(x, constrained, prescribed, _depth)
        for _ in range(self.iterations):
            g_e, H_e = self._gradient_hessian(x)
            g = np.bincount(self._dofs.ravel(), weights=g_e.ravel(), minlength=self.n_dof)
            H = self._assemble(H_e)
            Hff = H[free][:, free] + sp.identity(int(free.sum()), format="csc") * (1e-9 * self.mu)
            d = np.zeros(self.n_dof)
            d[free] = -splu(Hff.tocsc(), permc_spec="MMD_AT_PLUS_A").solve(g[free])
            step = self._line_search(x, d.reshape(-1, 3), g @ d)
            x = x + step * d.reshape(-1, 3)
            if step * np.abs(d).max(initial=0.0) < self.tolerance:
                break
        return x

    def _apply_constraints(self, x, constrained, prescribed, depth):
        """
        Return x with the constrained nodes at `prescribed`.

        A move that would invert a tet is split in halves (at most 4 levels), each half followed by
        an equilibrium solve.
        """
        target = x.copy()
        target[constrained] = prescribed[constrained]
        if np.isfinite(self.energy(target)):
            return target
        if depth >= 4:
            raise InversionError("prescribed motion inverts the mesh")
        half = x.copy()
        half[constrained] = 0.5 * (x[constrained] + prescribed[constrained])
        x_half = self.solve(x, constrained, half, depth + 1)
        return self._apply_constraints(x_half, constrained, prescribed, depth + 1)

    def _line_search(self, x, d, slope) -> float:
        e0 = self.energy(x)
        step = 1.0
        for _ in range(30):
            e1 = self.energy(x + step * d)
            if e1 <= e0 + 1e-4 * step * slope or (
                np.isfinite(e1) and abs(e1 - e0) <= 1e-14 * max(abs(e0), 1e-30)
            ):
                return step
            step *= 0.5
        return 0.0

    def _solve_linear(self, x, c, constrained, prescribed):
        key = c.tobytes()
        if self._linear is None or self._linear[0] != key:
            free = ~c
            self._linear = (
                key,
                splu(self._K_linear[free][:, free].tocsc(), permc_spec="MMD_AT_PLUS_A"),
            )
        free = ~c
        u = np.zeros(self.n_dof)
        u[c] = (prescribed - self.rest).ravel()[c]
        u[free] = self._linear[1].solve(-(self._K_linear[free][:, c] @ u[c]))
        return self.rest + u.reshape(-1, 3)
