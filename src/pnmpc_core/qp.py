"""Dense-structured QPs of fixed shape, solved every sample:

    minimise 1/2 x^T H x + g^T x   subject to   l <= A x <= u.

Two backends behind one interface. DAQP (the default: ``SolverSettings.backend`` and
``config/controller.yaml``), a dual active-set solver, solves the dense QP exactly and is the
faster of the two here (docs/performance.md). OSQP may be selected instead: it is set up once
with a fixed sparsity pattern (``H_mask``, ``A_mask``); each sample only its values, bounds and
warm start change.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
import scipy.sparse as sp

from .errors import PnmpcError
from .settings import check_range

INF = 1e30  # OSQP's and DAQP's "no bound"
EPS_MIN, EPS_MAX = 1e-12, 0.1  # solver tolerances
ITERATIONS_MAX = 1_000_000


@dataclass(frozen=True)
class SolverSettings:
    """QP solver choice and tolerances (chosen by measurement: docs/performance.md).

    eps_abs and eps_rel in [1e-12, 0.1]; max_iter 1-1e6; check_termination 1-1e6.
    """

    backend: Literal["daqp", "osqp"] = "daqp"
    eps_abs: float = 1e-6
    eps_rel: float = 1e-6
    max_iter: int = 4000
    polish: bool = False  # OSQP 1.x prints to stdout on every polish that finds no active set, verbose or not
    check_termination: int = 5

    def __post_init__(self) -> None:
        check_range("eps_abs", self.eps_abs, EPS_MIN, EPS_MAX)
        check_range("eps_rel", self.eps_rel, EPS_MIN, EPS_MAX)
        check_range("max_iter", self.max_iter, 1, ITERATIONS_MAX)
        check_range("check_termination", self.check_termination, 1, ITERATIONS_MAX)


@dataclass
class QpResult:
    x: np.ndarray | None  # None unless solved
    status: str
    solved: bool
    iterations: int
    solve_time_s: float


class QpSolver(Protocol):
    def solve(
        self, H: np.ndarray, g: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray, *, time_limit_s: float
    ) -> QpResult: ...


class OsqpSolver:
    """OSQP with a fixed pattern: H's upper triangle where ``H_mask``, A where ``A_mask``."""

    def __init__(self, H_mask: np.ndarray, A_mask: np.ndarray, settings: SolverSettings) -> None:
        import osqp

        self._osqp = osqp
        n = H_mask.shape[0]
        if H_mask.shape != (n, n) or A_mask.shape[1] != n:
            raise PnmpcError(f"QP masks do not fit: H {H_mask.shape}, A {A_mask.shape}")
        Hu = sp.csc_matrix(np.triu(H_mask | H_mask.T).astype(float))
        Hu.sort_indices()
        Am = sp.csc_matrix(A_mask.astype(float))
        Am.sort_indices()
        # (row, col) of every stored entry, in CSC order: values are gathered with these.
        self._h_idx = (Hu.indices, np.repeat(np.arange(n), np.diff(Hu.indptr)))
        self._a_idx = (Am.indices, np.repeat(np.arange(n), np.diff(Am.indptr)))
        self.n = n
        self.m = A_mask.shape[0]
        self.solver = osqp.OSQP()
        self.solver.setup(
            P=Hu,
            q=np.zeros(n),
            A=Am,
            l=-INF * np.ones(self.m),
            u=INF * np.ones(self.m),
            eps_abs=settings.eps_abs,
            eps_rel=settings.eps_rel,
            max_iter=settings.max_iter,
            polishing=settings.polish,
            check_termination=settings.check_termination,
            warm_starting=True,
            verbose=False,
        )
        self._x_prev: np.ndarray | None = None
        self._y_prev: np.ndarray | None = None

    def solve(
        self, H: np.ndarray, g: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray, *, time_limit_s: float
    ) -> QpResult:
        t0 = time.perf_counter()
        self.solver.update(Px=H[self._h_idx], q=g, Ax=A[self._a_idx], l=lo, u=hi)
        if time_limit_s > 0:
            self.solver.update_settings(time_limit=time_limit_s, verbose=False)
        if self._x_prev is not None:
            self.solver.warm_start(x=self._x_prev, y=self._y_prev)
        res = self.solver.solve(raise_error=False)
        dt = time.perf_counter() - t0
        status = res.info.status
        solved = res.info.status_val == self._osqp.SolverStatus.OSQP_SOLVED
        x = None
        if solved and np.all(np.isfinite(res.x)):
            x = np.array(res.x)
            self._x_prev, self._y_prev = x, np.array(res.y)
        else:
            solved = False
            self._x_prev = self._y_prev = None
        return QpResult(x=x, status=str(status), solved=solved, iterations=int(res.info.iter), solve_time_s=dt)


class DaqpSolver:
    """DAQP on the dense QP: exact (active-set), no pattern to keep."""

    def __init__(self, settings: SolverSettings) -> None:
        try:
            import daqp
        except ImportError:
            raise PnmpcError("solver.backend: daqp is not installed (pip install daqp)") from None
        self._daqp = daqp
        self._settings = settings
        self._sense = np.zeros(0, dtype=np.int32)  # no constraint marked (active, soft, ...): kept

    def solve(
        self, H: np.ndarray, g: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray, *, time_limit_s: float
    ) -> QpResult:
        # DAQP's Python interface takes no time limit: it solves to the end, and the controller
        # checks its deadline after the solve (a late answer falls back to F_s).
        del time_limit_s
        t0 = time.perf_counter()
        if len(self._sense) != len(lo):
            self._sense = np.zeros(len(lo), dtype=np.int32)
        sense = self._sense
        x, _, flag, info = self._daqp.solve(
            np.ascontiguousarray(H), g, np.ascontiguousarray(A), np.minimum(hi, INF), np.maximum(lo, -INF), sense
        )
        dt = time.perf_counter() - t0
        solved = flag == 1 and bool(np.isfinite(x).all())
        return QpResult(
            x=np.array(x) if solved else None,
            status="solved" if flag == 1 else f"daqp exitflag {flag}",
            solved=bool(solved),
            iterations=int(info.get("iterations", 0)),
            solve_time_s=dt,
        )


def make_solver(H_mask: np.ndarray, A_mask: np.ndarray, settings: SolverSettings) -> QpSolver:
    if settings.backend == "daqp":
        return DaqpSolver(settings)
    return OsqpSolver(H_mask, A_mask, settings)
