"""Quasi-static FEM of the simulated object: corotational linear tets (default) or plain linear.

Equilibrium with Dirichlet nodes (vise, gripper, probe) and no body force. The corotational form
extracts each element's rotation by polar decomposition of its deformation gradient and solves the
warped-stiffness system, so large rotations do not inflate the object.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import LinearOperator, cg, splu

from ..tetmesh import shape_function_gradients, tet_volumes

FORMULATIONS = ("corotational", "linear")


def element_stiffness(nodes, tets, young_modulus, poisson_ratio) -> np.ndarray:
    """(E, 12, 12) linear-elastic P1 element stiffness, dof order (node a, component i) -> 3a+i."""
    grads = shape_function_gradients(nodes, tets)  # (E, 4, 3)
    vol = tet_volumes(nodes, tets)
    lam = young_modulus * poisson_ratio / ((1 + poisson_ratio) * (1 - 2 * poisson_ratio))
    mu = young_modulus / (2 * (1 + poisson_ratio))
    # K[a,i,b,j] = V (lam g_a,i g_b,j + mu g_a,j g_b,i + mu delta_ij g_a . g_b)
    gg = np.einsum("eai,ebj->eaibj", grads, grads)
    dot = np.einsum("eak,ebk->eab", grads, grads)
    eye = np.eye(3)
    K = lam * gg + mu * gg.transpose(0, 1, 4, 3, 2) + mu * np.einsum("eab,ij->eaibj", dot, eye)
    return (K * vol[:, None, None, None, None]).reshape(len(tets), 12, 12)


def polar_rotations(F: np.ndarray) -> np.ndarray:
    """(E, 3, 3) rotation factors of deformation gradients F (E, 3, 3)."""
    U, _, Vt = np.linalg.svd(F)
    R = U @ Vt
    flip = np.linalg.det(R) < 0
    if flip.any():
        U[flip, :, 2] *= -1
        R[flip] = U[flip] @ Vt[flip]
    return R


class QuasiStaticSolver:
    """x = argmin elastic energy subject to x[constrained] = prescribed. Positions in metres."""

    def __init__(self, nodes, tets, young_modulus, poisson_ratio, formulation="corotational", iterations=1):
        if formulation not in FORMULATIONS:
            raise ValueError(f"sim.formulation must be one of {FORMULATIONS}, got {formulation!r}")
        self.rest = np.asarray(nodes, dtype=float)
        self.tets = tets
        self.formulation = formulation
        self.iterations = iterations
        self.Ke = element_stiffness(self.rest, tets, young_modulus, poisson_ratio)
        self._grads = shape_function_gradients(self.rest, tets)  # (E, 4, 3)
        dofs = (3 * tets[:, :, None] + np.arange(3)).reshape(len(tets), 12)
        self._rows = np.repeat(dofs, 12, axis=1).ravel()
        self._cols = np.tile(dofs, (1, 12)).ravel()
        self._dofs = dofs
        self.n_dof = 3 * len(self.rest)
        self._KeX = np.einsum("eij,ej->ei", self.Ke, self.rest[tets].reshape(len(tets), 12))
        self._linear_cache = None  # (constrained mask bytes, factorisation, K, f)
        # sparsity pattern fixed once: data of every step lands in the same CSC slots
        pattern = sp.csc_matrix((np.arange(len(self._rows), dtype=float) + 1, (self._rows, self._cols)),
                                shape=(self.n_dof, self.n_dof))
        pattern.sum_duplicates()
        self._pattern = pattern
        coo_to_slot = np.empty(len(self._rows), dtype=np.int64)
        order = np.lexsort((self._rows, self._cols))
        slot_starts = np.flatnonzero(np.r_[True, np.diff(self._cols[order] * self.n_dof + self._rows[order]) != 0])
        slot_of_sorted = np.cumsum(np.r_[False, np.diff(self._cols[order] * self.n_dof + self._rows[order]) != 0])
        coo_to_slot[order] = slot_of_sorted
        assert len(slot_starts) == pattern.nnz
        self._coo_to_slot = coo_to_slot
        self._precond = None  # (constrained mask bytes, LU of a recent warped stiffness, age)
        self.refactor_every = 10

    def _assemble(self, R):
        if R is None:
            Ke, fe = self.Ke, self._KeX
        else:
            Rb = np.zeros((len(R), 12, 12))
            for a in range(4):
                Rb[:, 3 * a:3 * a + 3, 3 * a:3 * a + 3] = R
            Ke = Rb @ self.Ke @ Rb.transpose(0, 2, 1)
            fe = np.einsum("eij,ej->ei", Rb, self._KeX)
        data = np.bincount(self._coo_to_slot, weights=Ke.ravel(), minlength=self._pattern.nnz)
        K = sp.csc_matrix((data, self._pattern.indices, self._pattern.indptr), shape=(self.n_dof, self.n_dof))
        f = np.bincount(self._dofs.ravel(), weights=fe.ravel(), minlength=self.n_dof)
        return K, f

    def rotations(self, x: np.ndarray) -> np.ndarray:
        F = np.einsum("eai,eaj->eij", x[self.tets], self._grads)
        return polar_rotations(F)

    def solve(self, x_guess: np.ndarray, constrained: np.ndarray, prescribed: np.ndarray) -> np.ndarray:
        """Equilibrium positions (N, 3). constrained: (N,) bool; prescribed: (N, 3) used where constrained."""
        c = np.repeat(constrained, 3)
        free = ~c
        x = np.array(x_guess, dtype=float)
        x[constrained] = prescribed[constrained]
        xc = x.ravel()[c]
        iterations = 1 if self.formulation == "linear" else self.iterations
        for _ in range(iterations):
            if self.formulation == "linear":
                lu = self._linear_factor(c)
                K, f = self._linear_cache[2], self._linear_cache[3]
                xf = lu.solve(f[free] - K[free][:, c] @ xc)
            else:
                K, f = self._assemble(self.rotations(x))
                xf = self._solve_warped(K, f, c, xc, x.ravel()[free])
            flat = x.ravel()
            flat[free] = xf
            x = flat.reshape(-1, 3)
        return x

    def _solve_warped(self, K, f, c, xc, x0):
        """K_ff x_f = f_f - K_fc x_c by CG preconditioned with the LU of a recent K_ff."""
        free = ~c
        Kff = K[free][:, free]
        rhs = f[free] - K[free][:, c] @ xc
        key = c.tobytes()
        if self._precond is None or self._precond[0] != key or self._precond[2] >= self.refactor_every:
            lu = splu(Kff.tocsc(), permc_spec="MMD_AT_PLUS_A", options=dict(SymmetricMode=True))
            self._precond = [key, lu, 0]
            return lu.solve(rhs)
        self._precond[2] += 1
        lu = self._precond[1]
        M = LinearOperator(Kff.shape, matvec=lu.solve)
        xf, info = cg(Kff, rhs, x0=x0, rtol=1e-10, atol=0.0, M=M, maxiter=50)
        if info != 0:  # preconditioner too old: refactor now
            lu = splu(Kff.tocsc(), permc_spec="MMD_AT_PLUS_A", options=dict(SymmetricMode=True))
            self._precond = [key, lu, 0]
            xf = lu.solve(rhs)
        return xf

    def _linear_factor(self, c):
        key = c.tobytes()
        if self._linear_cache is None or self._linear_cache[0] != key:
            K, f = self._assemble(None)
            free = ~c
            self._linear_cache = (key, splu(K[free][:, free].tocsc()), K.tocsr(), f)
        return self._linear_cache[1]
