"""A PNMPC plan: what one controller sample decided over its horizon, for the servo to apply.

The controller's input is F = F_s(x) + du (eq 22a), with du input-blocked over the horizon. A
plan is the du of every block, stamped with the sample it was solved at, and the acceleration
bias a_b that the sample's F_s used. Given the measured state at any later time within the
horizon, :class:`pnmpc_core.servo.Servo` re-evaluates F_s there and adds the plan's du for
that time (the MPC/MRT split of OCS2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import PnmpcError


@dataclass(frozen=True)
class Plan:
    """du per horizon block (n_blocks x n_task), from sample ``t`` on, blocks of ``blocking`` samples."""

    t: float  # the sample the plan was solved at (s): node j is at t + j sample_time_s
    sample_time_s: float
    blocking: tuple[int, ...]  # samples per block, summing to the horizon
    du: np.ndarray  # (len(blocking), n_task): du of each block (block 0 is the applied first move)
    a_b: np.ndarray  # (n_task,): the acceleration bias of this sample's F_s

    def __post_init__(self) -> None:
        # Checked at every controller sample and every plan taken: scalar checks in plain Python.
        blocking, du, a_b = self.blocking, self.du, self.a_b
        nb = len(blocking)
        if nb == 0 or min(blocking) < 1:
            raise PnmpcError(f"plan: block lengths {list(blocking)} must be >= 1, at least one")
        if not (self.sample_time_s > 0 and math.isfinite(self.sample_time_s)):
            raise PnmpcError(f"plan: sample time {self.sample_time_s} s must be positive")
        if not math.isfinite(self.t):
            raise PnmpcError(f"plan: stamp {self.t} s is not finite")
        if du.ndim != 2 or du.shape[0] != nb:
            raise PnmpcError(f"plan: du must be {nb} blocks x n_task, got shape {du.shape}")
        if a_b.shape != (du.shape[1],):
            raise PnmpcError(f"plan: a_b must have {du.shape[1]} values, got shape {a_b.shape}")
        if not (np.isfinite(du).all() and np.isfinite(a_b).all()):
            raise PnmpcError("plan: du and a_b must be finite")

    @property
    def horizon(self) -> int:
        return int(sum(self.blocking))

    @property
    def horizon_s(self) -> float:
        """How long the plan lasts: Np Ts from its stamp."""
        return self.horizon * self.sample_time_s

    def block_at(self, t: float) -> int | None:
        """The block that holds time ``t`` (node floor((t - stamp) / Ts)), None outside the horizon."""
        j = int(np.floor((t - self.t) / self.sample_time_s + 1e-9))  # a tick on a node is that node
        if j < 0 or j >= self.horizon:
            return None
        return int(np.searchsorted(np.cumsum(self.blocking), j, side="right"))
