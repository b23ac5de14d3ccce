"""Task-space reference trajectories: mu_r, mudot_r, mudd_r at any times.

Every reference holds all task coordinates at a hold pose (normally the initial mu) except
what it moves. Orientation entries of mu are rotation vectors (see pnmpc_core.model);
references here never rotate, so their rates are zero.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from .errors import PnmpcError
from .model import TaskLayout
from .settings import DAY_S, check_each, check_range


class Reference(Protocol):
    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(mu_r, mudot_r, mudd_r), each len(t) x n_task."""
        ...


@dataclass(frozen=True)
class Eq23Parameters:
    """The paper's eq 23: [x0, y0, z0, wn, wp, phi0, a] = [0.4, 0.25, 0.5, 2, 12, 1.6, 0.02].

    Centre within +-100 m, frequencies within +-1e3 rad/s, phase within +-4 pi rad, amplitude
    within +-10 m.
    """

    x0: float = 0.4
    y0: float = 0.25
    z0: float = 0.5
    wn: float = 2.0
    wp: float = 12.0
    phi0: float = 1.6
    a: float = 0.02

    def __post_init__(self) -> None:
        for name in ("x0", "y0", "z0"):
            check_range(name, getattr(self, name), -100.0, 100.0, unit="m")
        for name in ("wn", "wp"):
            check_range(name, getattr(self, name), -1e3, 1e3, unit="rad/s")
        check_range("phi0", self.phi0, -4.0 * np.pi, 4.0 * np.pi, unit="rad (4 pi)")
        check_range("a", self.a, -10.0, 10.0, unit="m")


@dataclass(frozen=True)
class ReferenceSettings:
    """Which reference the tracked arm follows; everything else holds its initial pose.

    The step's offset within +-10 m per axis, its time in [0, 86400] s (a day).
    """

    kind: Literal["eq23", "hold", "step"] = "eq23"
    arm: str = "left"
    eq23: Eq23Parameters = Eq23Parameters()
    step_offset_m: tuple[float, float, float] = (0.0, -0.05, 0.0)
    step_time_s: float = 0.5

    def __post_init__(self) -> None:
        check_each("step_offset_m", self.step_offset_m, 10.0, unit="m")
        check_range("step_time_s", self.step_time_s, 0.0, DAY_S, unit="s")


class _HoldBase:
    def __init__(self, layout: TaskLayout, mu_hold: np.ndarray) -> None:
        if mu_hold.shape != (layout.n_task,):
            raise PnmpcError(f"hold pose has shape {mu_hold.shape}, expected ({layout.n_task},)")
        self.layout = layout
        self.mu_hold = mu_hold.copy()

    def _hold(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = len(t)
        zeros = np.zeros((3, n, self.layout.n_task))
        zeros[0] = self.mu_hold
        return zeros[0], zeros[1], zeros[2]


class HoldReference(_HoldBase):
    """Hold every task coordinate at ``mu_hold``."""

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self._hold(np.atleast_1d(t))


class Eq23Reference(_HoldBase):
    """The paper's concentric circles (eq 23) for one arm's end-effector position."""

    def __init__(self, layout: TaskLayout, mu_hold: np.ndarray, arm: str, p: Eq23Parameters) -> None:
        super().__init__(layout, mu_hold)
        self.pos = layout.ee_position_slice(layout.arm_index(arm))
        self.p = p

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        mu, mud, mudd = self._hold(t)
        p = self.p
        s = self.pos
        for k, (c0, phase) in enumerate(((p.x0, 0.0), (p.y0, p.phi0))):
            an, ap = p.wn * t + phase, p.wp * t + phase
            mu[:, s.start + k] = c0 + p.a * (np.sin(an) + np.sin(ap))
            mud[:, s.start + k] = p.a * (p.wn * np.cos(an) + p.wp * np.cos(ap))
            mudd[:, s.start + k] = -p.a * (p.wn**2 * np.sin(an) + p.wp**2 * np.sin(ap))
        mu[:, s.start + 2] = p.z0
        return mu, mud, mudd


class StepReference(_HoldBase):
    """A position step of one end effector at ``t_step`` (zero rates: a test of transients)."""

    def __init__(self, layout: TaskLayout, mu_hold: np.ndarray, arm: str, offset: np.ndarray, t_step: float) -> None:
        super().__init__(layout, mu_hold)
        self.pos = layout.ee_position_slice(layout.arm_index(arm))
        self.offset = np.asarray(offset, dtype=float)
        self.t_step = t_step

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        mu, mud, mudd = self._hold(t)
        mu[t >= self.t_step, self.pos] += self.offset
        return mu, mud, mudd


def make_reference(settings: ReferenceSettings, layout: TaskLayout, mu_hold: np.ndarray) -> Reference:
    if settings.kind == "hold":
        return HoldReference(layout, mu_hold)
    if settings.kind == "step":
        return StepReference(layout, mu_hold, settings.arm, np.asarray(settings.step_offset_m), settings.step_time_s)
    return Eq23Reference(layout, mu_hold, settings.arm, settings.eq23)
