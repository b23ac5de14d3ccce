"""The condensed, scaled QP of one PNMPC sample, built with few flops in few dense products.

The controller's QP (pnmpc_core.controller, steps 3-5) in the scaled variables s, du_b = T s_b
with T = Lambda0^1/2, over the error x = [e; edot] (2n) predicted under F_s + du by

    x_{j+1} = Ad x_j + Bd du_b(j),   Ad = I + Ts Ac + Ts^2/2 Ac^2,   Bd = Ts Bc + Ts^2/2 Ac Bc,
    Ac = [[0, I], [X, Y]],  X = -Lambda^-1 R,  Y = -Lambda^-1 (K_d + Gamma),  Bc = [0; Lambda^-1].

The build is compute-bound (dense products of 36 x 55 blocks, ~45 GFlop/s on one core here), so
the restructurings cut flops and calls; none changes the QP beyond rounding (test_condensing
checks it against the stacked matrices):

- Hat coordinates xh = (I2 x T) x. The controller's weights are multiples of Lambda0
  (K_e = position omega^2 Lambda0, K_v = velocity Lambda0), so there the stage weight is
  diagonal and weighting the nodes is a row scaling, not a batch of 36 x 36 products (a weight
  that is not diagonal there is applied as a product).
- Z_j = [xh_free_j | dxh_j/ds] (2n x (1 + nu)) holds the free response and the sensitivities
  together; one product per node propagates both, Z_{j+1} = [Ah, Bh] [Z_j; E_j], where the
  constant E_j picks the block acting at node j and Bh = (I2 x T) Bd T.
- The stage cost Ts sum_j x_j^T K x_j is sum_j |Y_j|^2 with Y_j = (Ts K)^1/2 x_j, and the
  terminal V(x_Np) = 1/2 x^T blockdiag(R, Lambda) x is 1/2 |P_h x_Np|^2 with
  P_h = blockdiag(R^1/2, W^T), Lambda = W W^T (pnmpc_core.task_space computes Lambda so).
  So G = sum_j Y_j^T Y_j is one Gram matrix (one product): its [1:, 1:] is the Hessian and
  its [1:, 0] the gradient.
- The scaling by T is folded into Bh, into the limit rows and into the constant input weight,
  instead of three products with the 54 x 54 blockdiag(T) per sample.
"""

from __future__ import annotations

import numpy as np

from .errors import PnmpcError
from .qp import INF

#: Off-diagonal entries of the stage weight below this fraction of its diagonal count as zero.
DIAGONAL_TOL = 1e-12


def sqrtm_psd(A: np.ndarray) -> np.ndarray:
    """The symmetric square root of a symmetric positive semi-definite matrix."""
    w, V = np.linalg.eigh(0.5 * (A + A.T))
    if w[0] < -1e-9 * max(abs(w[-1]), 1e-300):
        raise PnmpcError(f"matrix is not positive semi-definite (smallest eigenvalue {w[0]:.3g})")
    return (V * np.sqrt(np.maximum(w, 0.0))) @ V.T


class CondensedQp:
    """Constants and preallocated buffers of one controller's QP; ``build`` once per sample.

    ``set_gains`` and ``set_weights`` before the first ``build``. The arrays ``build`` returns
    are fresh.
    """

    def __init__(
        self,
        n: int,
        Ts: float,
        blocks: tuple[int, ...],
        limit_nodes: np.ndarray,
        n_cut_rows: int,
        T_blk: np.ndarray,
        torque_limits: np.ndarray,
        uses_terminal: bool,
    ) -> None:
        self.n, self.Ts = n, Ts
        self.blocks = blocks
        self.Np = Np = int(sum(blocks))
        nb = len(blocks)
        self.nu = nu = n * nb
        self.node_block = np.repeat(np.arange(nb), blocks)
        self.limit_nodes = np.asarray(limit_nodes)
        self.n_v = len(torque_limits)
        self.n_cut_rows = n_cut_rows
        self.n_limit_rows = len(self.limit_nodes) * self.n_v
        self.T = T_blk
        self.Ti = np.linalg.inv(T_blk)
        self.lim = torque_limits
        self.uses_terminal = uses_terminal
        h = Ts
        eye = np.eye(n)
        # [Ah, Bh] = C0 + (h^2/2) [X, Y, L] on top, C1 + h [X, Y, L] + (h^2/2) Y [X, Y, L] below
        # (+ (h^2/2) X in its middle block): X, Y, L = Lambda^-1 in the hat coordinates.
        self._C0 = np.concatenate([eye, h * eye, np.zeros((n, n))], axis=1)
        self._C1 = np.concatenate([np.zeros((n, n)), eye, np.zeros((n, n))], axis=1)
        self._RK = np.zeros((n, 2 * n))  # [Rh, Kdh + Gammah]
        self._XYL = np.zeros((n, 3 * n))
        self._YW = np.zeros((n, 3 * n))
        self._AB = np.zeros((2 * n, 3 * n))
        # Z_j on top of E_j, the constant selection of the block that acts at node j.
        self._Z = np.zeros((Np + 1, 3 * n, 1 + nu))
        for j in range(Np):
            b = self.node_block[j]
            self._Z[j, 2 * n :, 1 + b * n : 1 + (b + 1) * n] = eye
        self._Y = np.zeros((Np + 1, 2 * n, 1 + nu))  # weighted Z_j; the last slab: P_h Z_Np (or 0)
        # Limit rows: J^T ([F_ff_j | E_j T_full] - Kfb Z_j) at the limit nodes.
        self._Eaug = np.zeros((len(self.limit_nodes), n, 1 + nu))
        for r, jn in enumerate(self.limit_nodes):
            b = self.node_block[jn]
            self._Eaug[r, :, 1 + b * n : 1 + (b + 1) * n] = T_blk
        self.Rh = np.zeros((n, n))
        self.Kdh = np.zeros((n, n))
        self.Kfbh = np.zeros((n, 2 * n))
        self.Rh_terminal = np.zeros((n, n))
        self.K_h: np.ndarray = np.zeros((2 * n, 2 * n))
        self.K_h_diag: np.ndarray | None = None
        self.W_s = np.zeros((nu, nu))

    def set_gains(self, R: np.ndarray, K_d: np.ndarray) -> None:
        """The terminal law's R and K_d (physical coordinates)."""
        Ti = self.Ti
        self.Rh = Ti @ R @ Ti
        self.Kdh = Ti @ K_d @ Ti
        self.Kfbh = np.concatenate([R @ Ti, K_d @ Ti], axis=1)  # [R K_d] x = Kfbh xh
        self.Rh_terminal = sqrtm_psd(R) @ Ti  # |R^1/2 e| = |Rh_terminal eh|
        self._RK[:, : self.n] = self.Rh

    def set_weights(self, K_e: np.ndarray, K_v: np.ndarray, W_blocks: np.ndarray) -> None:
        """Stage weights K = blockdiag(K_e, K_v) and the input weight (physical, blockdiag)."""
        n, Ti = self.n, self.Ti
        K_h = np.zeros((2 * n, 2 * n))
        K_h[:n, :n] = sqrtm_psd(self.Ts * (Ti @ K_e @ Ti))
        K_h[n:, n:] = sqrtm_psd(self.Ts * (Ti @ K_v @ Ti))
        d = np.diag(K_h).copy()
        off = K_h - np.diag(d)
        self.K_h = K_h
        self.K_h_diag = (
            np.repeat(d[:, None], 1 + self.nu, axis=1)
            if np.abs(off).max() <= DIAGONAL_TOL * max(np.abs(d).max(), 1e-300)
            else None
        )
        T_full = np.kron(np.eye(len(self.blocks)), self.T)
        W_s = T_full @ W_blocks @ T_full
        # Exactly symmetric, as the Gram matrix is (numpy forms Y^T Y by a symmetric rank-k
        # update): so is the Hessian, with no symmetrisation per sample.
        self.W_s = 0.5 * (W_s + W_s.T)

    def build(
        self,
        Li: np.ndarray,
        Gamma: np.ndarray,
        Lambda_factor: np.ndarray,
        J: np.ndarray,
        NT_tau0: np.ndarray,
        x0: np.ndarray,
        F_ff: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
        """(Hs, gs, As, lo, hi, scale): the scaled QP, objective times ``scale`` = 1 / max|Hs|.

        Li = Lambda^-1 (as the task dynamics gave it), Lambda_factor = W with Lambda = W W^T, J the
        task Jacobian, NT_tau0 = N^T tau_0, F_ff the feed-forward of F_s at nodes 0..Np-1.
        The passivity rows (0..n_cut_rows-1) are left free (-INF, INF) for the caller.
        """
        n, h, Np, nu = self.n, self.Ts, self.Np, self.nu
        T, Ti = self.T, self.Ti
        XYL, YW, AB, RK = self._XYL, self._YW, self._AB, self._RK
        # The prediction in hat coordinates: X = -Lh Rh, Y = -Lh (Kdh + Gammah), Lh = T Li T.
        Lh = XYL[:, 2 * n :]
        np.matmul(T @ Li, T, out=Lh)
        np.add(self.Kdh, Ti @ Gamma @ Ti, out=RK[:, n:])
        np.matmul(Lh, RK, out=XYL[:, : 2 * n])
        np.negative(XYL[:, : 2 * n], out=XYL[:, : 2 * n])
        np.matmul(XYL[:, n : 2 * n], XYL, out=YW)
        hh = 0.5 * h * h
        np.multiply(XYL, hh, out=AB[:n])
        AB[:n] += self._C0
        np.multiply(XYL, h, out=AB[n:])
        AB[n:] += self._C1
        YW *= hh
        AB[n:] += YW
        AB[n:, n : 2 * n] += hh * XYL[:, :n]
        # Free response and sensitivities: Z_{j+1} = [Ah, Bh] [Z_j; E_j], one product per node.
        Z = self._Z
        Z[0, :n, 0] = T @ x0[:n]
        Z[0, n : 2 * n, 0] = T @ x0[n:]
        for j in range(Np):
            np.matmul(AB, Z[j], out=Z[j + 1, : 2 * n])
        # Weighted nodes (a row scaling where the weight is diagonal), the terminal's P_h Z_Np.
        Y = self._Y
        if self.K_h_diag is not None:
            np.multiply(Z[1:, : 2 * n], self.K_h_diag, out=Y[:Np])
        else:
            np.matmul(self.K_h, Z[1:, : 2 * n], out=Y[:Np])
        if self.uses_terminal:
            ZN = Z[Np]
            np.matmul(self.Rh_terminal, ZN[:n], out=Y[Np, :n])
            np.matmul(Lambda_factor.T @ Ti, ZN[n : 2 * n], out=Y[Np, n:])
        Yr = Y.reshape(-1, 1 + nu)  # one product over all nodes: zero columns cost less than a split
        G = Yr.T @ Yr
        H = G[1:, 1:] + self.W_s
        g = G[1:, 0].copy()
        # Limits: tau_j = J^T (F_ff_j - [R K_d] x_j + du_b(j)) + N^T tau0.
        Eaug, nodes = self._Eaug, self.limit_nodes
        Eaug[:, :, 0] = F_ff[nodes]
        JTV = J.T @ (Eaug - self.Kfbh @ Z[nodes, : 2 * n])  # (nodes, n_v, 1 + nu): [c - N^T tau0 | D]
        m = self.n_cut_rows + self.n_limit_rows
        A = np.zeros((m, nu))
        A[self.n_cut_rows :] = JTV[:, :, 1:].reshape(self.n_limit_rows, nu)
        c_lim = JTV[:, :, 0] + NT_tau0
        lo = np.empty(m)
        hi = np.empty(m)
        lo[: self.n_cut_rows] = -INF
        hi[: self.n_cut_rows] = INF
        np.subtract(-self.lim, c_lim, out=lo[self.n_cut_rows :].reshape(c_lim.shape))
        np.subtract(self.lim, c_lim, out=hi[self.n_cut_rows :].reshape(c_lim.shape))
        # H is positive semi-definite, so its largest entry in magnitude is on its diagonal.
        scale = 1.0 / max(float(H.diagonal().max()), 1e-300)
        H *= scale
        g *= scale
        return H, g, A, lo, hi, scale
