"""The condensed, scaled QP of one PNMPC sample, built in a few dense products.

The controller's QP (pnmpc_core.controller, steps 3-5) in the scaled variables s, du_b = T s_b
with T = Lambda0^1/2, over the error x = [e; edot] (2n) predicted by x_{j+1} = Ad x_j + Bd du_b(j).
Three restructurings make it cheap, none changes the QP beyond rounding:

- Z_j = [xf_j | S_j T_full] (2n x (1 + nu)) holds the free response and the sensitivity to s
  together, and one product per node propagates both: Z_{j+1} = [Ad, Bd T] [Z_j; E_j], where
  the constant E_j picks the block that acts at node j. Columns of blocks that have not acted
  yet stay exactly zero.
- The stage cost Ts sum_j x_j^T K x_j is sum_j |Y_j|^2 with Y_j = (Ts K)^1/2 x_j, and the
  terminal V(x_Np) = 1/2 x^T blockdiag(R, Lambda) x is |P_h x_Np|^2 / 2 with P_h =
  blockdiag(R^1/2, L^T), Lambda = L L^T.
  So G = sum_j Z_j^T Kh^2 Z_j is one Gram matrix; its [1:, 1:] is the Hessian, its [1:, 0] the
  gradient. Nodes are summed in groups by how many blocks have acted (the rest are zeros).
- The scaling by T is folded into Bd, into the limit rows and into the constant input weight,
  instead of three products with the 54 x 54 T_full per sample.
"""

from __future__ import annotations

import numpy as np

from .errors import PnmpcError
from .qp import INF


def sqrtm_psd(A: np.ndarray) -> np.ndarray:
    """The symmetric square root of a symmetric positive semi-definite matrix."""
    w, V = np.linalg.eigh(0.5 * (A + A.T))
    if w[0] < -1e-9 * max(abs(w[-1]), 1e-300):
        raise PnmpcError(f"matrix is not positive semi-definite (smallest eigenvalue {w[0]:.3g})")
    return (V * np.sqrt(np.maximum(w, 0.0))) @ V.T


class CondensedQp:
    """Constants and preallocated buffers of one controller's QP; ``build`` once per sample.

    Arrays returned by ``build`` are fresh, except where said.
    """

    def __init__(
        self,
        n: int,
        n_v: int,
        Ts: float,
        blocks: tuple[int, ...],
        limit_nodes: np.ndarray,
        n_cut_rows: int,
        T_blk: np.ndarray,
        torque_limits: np.ndarray,
        uses_terminal: bool,
    ) -> None:
        self.n, self.n_v, self.Ts = n, n_v, Ts
        self.blocks = blocks
        self.Np = int(sum(blocks))
        nb = len(blocks)
        self.nu = nu = n * nb
        self.node_block = np.repeat(np.arange(nb), blocks)
        self.limit_nodes = np.asarray(limit_nodes)
        self.n_cut_rows = n_cut_rows
        self.n_limit_rows = len(self.limit_nodes) * n_v
        self.T_blk = T_blk
        self.lim = torque_limits
        self.uses_terminal = uses_terminal
        h = Ts
        # [Ad, Bd T] = C0 + (h^2 / 2) [X, Y, Li T] on top, C1 + h [X, Y, Li T] + (h^2 / 2) Y [X, Y, Li T]
        # below (+ (h^2 / 2) X in the middle block), with X = -Li R, Y = -Li (K_d + Gamma).
        self._XYL = np.zeros((n, 3 * n))
        self._YW = np.zeros((n, 3 * n))
        self._AB = np.zeros((2 * n, 3 * n))
        I = np.eye(n)
        self._C0 = np.concatenate([I, h * I, np.zeros((n, n))], axis=1)
        self._C1 = np.concatenate([np.zeros((n, n)), I, np.zeros((n, n))], axis=1)
        # Z_j stacked on E_j: the rows 2n..3n of slab j select block b(j) (column 0 is xf).
        self._Z = np.zeros((self.Np + 1, 3 * n, 1 + nu))
        for j in range(self.Np):
            b = self.node_block[j]
            self._Z[j, 2 * n :, 1 + b * n : 1 + (b + 1) * n] = I
        # Gram groups: nodes 1..Np by the number of acted blocks (columns 0..c of Z are non-zero).
        acted = self.node_block + 1  # at node j + 1, blocks 0..node_block[j] have acted
        self._groups: list[tuple[int, int, int]] = []  # (first, last + 1) into nodes 1..Np, columns
        j = 0
        while j < self.Np:
            k = j
            while k < self.Np and acted[k] == acted[j]:
                k += 1
            self._groups.append((j, k, 1 + int(acted[j]) * n))
            j = k
        self._Y = np.zeros((self.Np + 1, 2 * n, 1 + nu))  # the last slab: the terminal's P_h Z_Np
        # Limit rows: J^T ([F_ff_j | E_j T_full] - [R K_d] Z_j) at the limit nodes.
        self._Eaug = np.zeros((len(self.limit_nodes), n, 1 + nu))
        for r, j in enumerate(self.limit_nodes):
            b = self.node_block[j]
            self._Eaug[r, :, 1 + b * n : 1 + (b + 1) * n] = T_blk
        self._V = np.zeros_like(self._Eaug)
        self.Kfb = np.zeros((n, 2 * n))
        self.R = np.zeros((n, n))
        self.R_h = np.zeros((n, n))
        self.Kd = np.zeros((n, n))
        self.K_h = np.zeros((2 * n, 2 * n))
        self.W_s = np.zeros((nu, nu))

    def set_gains(self, R: np.ndarray, K_d: np.ndarray) -> None:
        n = self.n
        self.R, self.Kd = R, K_d
        self.Kfb = np.concatenate([R, K_d], axis=1)
        self.R_h = sqrtm_psd(R)

    def set_weights(self, K_e: np.ndarray, K_v: np.ndarray, W_blocks: np.ndarray) -> None:
        """Stage weights K = blockdiag(K_e, K_v) and the (physical) input weight, blockdiag."""
        n = self.n
        self.K_h = np.zeros((2 * n, 2 * n))
        self.K_h[:n, :n] = sqrtm_psd(self.Ts * K_e)
        self.K_h[n:, n:] = sqrtm_psd(self.Ts * K_v)
        T_full = np.kron(np.eye(len(self.blocks)), self.T_blk)
        self.W_s = T_full @ W_blocks @ T_full

    def build(
        self,
        Li: np.ndarray,
        Gamma: np.ndarray,
        Lambda_chol: np.ndarray,
        J: np.ndarray,
        NT_tau0: np.ndarray,
        x0: np.ndarray,
        F_ff: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
        """(Hs, gs, As, lo, hi, scale): the scaled QP, objective times ``scale`` = 1 / max|Hs|.

        Li = Lambda^-1 (as the task dynamics gave it), Lambda_chol = L with Lambda = L L^T, J the
        task Jacobian, NT_tau0 = N^T tau_0, F_ff the feed-forward of F_s at nodes 0..Np-1.
        The passivity rows (0..n_cut_rows-1) are left free (-INF, INF) for the caller.
        """
        n, h = self.n, self.Ts
        XYL, YW, AB = self._XYL, self._YW, self._AB
        np.matmul(Li, self.R, out=XYL[:, :n])
        np.matmul(Li, self.Kd + Gamma, out=XYL[:, n : 2 * n])
        np.negative(XYL[:, : 2 * n], out=XYL[:, : 2 * n])
        np.matmul(Li, self.T_blk, out=XYL[:, 2 * n :])
        np.matmul(XYL[:, n : 2 * n], XYL, out=YW)
        hh = 0.5 * h * h
        np.multiply(XYL, hh, out=AB[:n])
        AB[:n] += self._C0
        np.multiply(XYL, h, out=AB[n:])
        AB[n:] += self._C1
        YW *= hh
        AB[n:] += YW
        AB[n:, n : 2 * n] += hh * XYL[:, :n]
        # Prediction: one product per node.
        Z = self._Z
        Z[0, : 2 * n, 0] = x0
        for j in range(self.Np):
            np.matmul(AB, Z[j], out=Z[j + 1, : 2 * n])
        # Weighted: Y_j = Kh Z_j (nodes 1..Np), and P_h Z_Np.
        Y = self._Y
        Np = self.Np
        np.matmul(self.K_h, Z[1:, : 2 * n], out=Y[:Np])
        if self.uses_terminal:  # V(x_Np) = 1/2 |P_h x_Np|^2: its Hessian P_h^T P_h enters whole
            ZN, PN = Z[Np], Y[Np]
            np.matmul(self.R_h, ZN[:n], out=PN[:n])
            np.matmul(Lambda_chol.T, ZN[n : 2 * n], out=PN[n:])
        nu = self.nu
        G = np.zeros((1 + nu, 1 + nu))
        for j0, j1, c in self._groups:
            last = j1 + (1 if (self.uses_terminal and j1 == Np) else 0)
            Yg = Y[j0:last, :, :c].reshape(-1, c)
            G[:c, :c] += Yg.T @ Yg
        H = G[1:, 1:] + self.W_s
        H = 0.5 * (H + H.T)
        g = G[1:, 0].copy()
        # Limits: tau_j = J^T (F_ff_j - [R K_d] x_j + du_b(j)) + N^T tau0.
        V = self._V
        Eaug = self._Eaug
        nodes = self.limit_nodes
        Eaug[:, :, 0] = F_ff[nodes]
        np.subtract(Eaug, self.Kfb @ Z[nodes, : 2 * n], out=V)
        JTV = J.T @ V  # (nodes, n_v, 1 + nu)
        m = self.n_cut_rows + self.n_limit_rows
        A = np.zeros((m, nu))
        A[self.n_cut_rows :] = JTV[:, :, 1:].reshape(self.n_limit_rows, nu)
        c = JTV[:, :, 0] + NT_tau0
        lo = np.empty(m)
        hi = np.empty(m)
        lo[: self.n_cut_rows] = -INF
        hi[: self.n_cut_rows] = INF
        np.subtract(-self.lim, c, out=lo[self.n_cut_rows :].reshape(c.shape))
        np.subtract(self.lim, c, out=hi[self.n_cut_rows :].reshape(c.shape))
        scale = 1.0 / max(float(np.abs(H).max()), 1e-300)
        H *= scale
        g *= scale
        return H, g, A, lo, hi, scale
