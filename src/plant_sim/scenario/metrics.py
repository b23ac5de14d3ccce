"""The paper scenario's figures of merit, from a run's arrays (whatever produced them: the
offline loop, the start script's recording or a bag)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: Metrics are taken over t >= this (the paper's transient is the first ~0.5 s).
STEADY_FROM_S = 2.0
SETTLED_BELOW_M = 1e-3


def describe_settling(settling_time_s: float | None) -> str:
    """A settling time for a one-line report: milliseconds' precision, or that it never settled."""
    return "not settled" if settling_time_s is None else f"settling {settling_time_s:.3f} s"


def settling_time(t: np.ndarray, err: np.ndarray, threshold: float = SETTLED_BELOW_M) -> float | None:
    """The first time after which err stays below threshold (None if it never settles)."""
    above = np.nonzero(err >= threshold)[0]
    if len(above) == 0:
        return float(t[0])
    if above[-1] + 1 >= len(t):
        return None
    return float(t[above[-1] + 1])


def passivity_violations(arrays: dict[str, np.ndarray], rel: float = 1e-9) -> int:
    """Samples where the imposed constraint is violated beyond ``rel`` of its terms' size."""
    if "passivity_margin" not in arrays:
        return 0
    imposed = arrays["constraint_imposed"]
    bad = arrays["passivity_margin"] < -rel * arrays["passivity_scale"]
    return int(np.sum(bad & imposed))


#: Relative tolerance under which the imposed passivity constraint counts as binding (active).
BINDING_REL = 1e-6


def passivity_binding(arrays: dict[str, np.ndarray], rel: float = BINDING_REL) -> np.ndarray | None:
    """Per sample: the passivity constraint is imposed and active on the applied input.

    Active means its margin (-rho z^T z - nu_p w^T w) - w^T z is zero to within ``rel`` of the
    size of its terms, ``|passivity_margin| <= rel * passivity_scale``, with a non-zero scale
    (at z = 0 both are zero and there is no constraint). The margin of the applied input is what
    the arrays carry, of the offline loop and of a recording alike; the solver's active set is
    not. The two agree: with DAQP (exact, active set) the margin of a sample whose constraint row
    has a non-zero dual is below 1e-11 of the scale, and that of every other imposed sample above
    1e-4 of it (the paper's scenario, PNMPC and PNMPC1, velocity weights 1 and 10), so the count
    does not depend on where in between ``rel`` lies. A clipped or fallback input (F_s: margin
    z^T K_d z > 0) is not binding. None if the arrays lack a key or a value on an imposed sample.
    """
    keys = ("passivity_margin", "passivity_scale", "constraint_imposed")
    if any(k not in arrays for k in keys):
        return None
    margin = np.asarray(arrays["passivity_margin"], dtype=float)
    scale = np.asarray(arrays["passivity_scale"], dtype=float)
    imposed = np.asarray(arrays["constraint_imposed"], dtype=bool)
    if not (np.all(np.isfinite(margin[imposed])) and np.all(np.isfinite(scale[imposed]))):
        return None
    return imposed & (scale > 0) & (np.abs(margin) <= rel * scale)


def _stats_ms(x: np.ndarray) -> dict[str, float]:
    x = np.asarray(x) * 1e3
    return {"median": float(np.median(x)), "p99": float(np.percentile(x, 99)), "max": float(x.max())}


def scenario_metrics(arrays: dict[str, np.ndarray], *, controller: str) -> dict[str, Any]:
    """metrics.json. Errors are of the tracked end effector's position; peaks are over the run.

    - ``peak_joint_rate_rad_s``: max |v[:, 6:]|, the fastest arm joint at any sample.
    - ``peak_contact_force_n``: max |f| of the contact force on the payload face.
    - ``passivity_imposed_samples``: samples on which the controller imposes eq 13.
    - ``passivity_violations``: imposed samples with margin < -1e-9 of the scale.
    - ``passivity_binding_samples``: imposed samples on which it is active (:func:`passivity_binding`).

    A metric whose arrays a source does not carry is left out (a recording has no per-sample
    solver state beyond its diagnostics).
    """
    t = arrays["t"]
    err = np.linalg.norm(arrays["ee_position"] - arrays["ee_reference"], axis=1)
    steady = t >= STEADY_FROM_S - 1e-9
    m: dict[str, Any] = {
        "controller": controller,
        "duration_s": float(t[-1]),
        "samples": len(t),
        "rms_position_error_m": float(np.sqrt(np.mean(err[steady] ** 2))) if steady.any() else None,
        "max_position_error_m": float(err[steady].max()) if steady.any() else None,
        "initial_position_error_m": float(err[0]),
        "settling_time_s": settling_time(t, err),
        "passivity_violations": passivity_violations(arrays),
        "fallback_samples": int(np.sum(arrays["fallback"])) if "fallback" in arrays else 0,
        "saturated_samples": int(np.sum(arrays["saturated"])) if "saturated" in arrays else 0,
        "peak_joint_torque_nm": float(np.abs(arrays["tau"][:, 6:]).max()),
        "peak_base_force_n": float(np.abs(arrays["tau"][:, 0:3]).max()),
        "peak_base_torque_nm": float(np.abs(arrays["tau"][:, 3:6]).max()),
        "peak_contact_force_n": float(np.linalg.norm(arrays["contact_force"], axis=1).max()),
    }
    # Joint rates: the generalised velocity past the base's six.
    if "v" in arrays:
        m["peak_joint_rate_rad_s"] = float(np.abs(arrays["v"][:, 6:]).max())
    if "constraint_imposed" in arrays:
        m["passivity_imposed_samples"] = int(np.sum(arrays["constraint_imposed"]))
    binding = passivity_binding(arrays)
    if binding is not None:
        m["passivity_binding_samples"] = int(binding.sum())
    if "solve_time_s" in arrays:
        m["solve_time_ms"] = _stats_ms(arrays["solve_time_s"])
        m["step_time_ms"] = _stats_ms(arrays["step_time_s"])
    return m


class TrackingMeter:
    """The tracking figures of :func:`scenario_metrics` kept as a run goes, one sample at a time:
    the RMS position error over t >= STEADY_FROM_S and the settling time, without the arrays (the
    plant node measures its truth with it in realtime runs, where nothing records every sample)."""

    def __init__(self, threshold: float = SETTLED_BELOW_M, steady_from_s: float = STEADY_FROM_S) -> None:
        self.threshold = threshold
        self.steady_from_s = steady_from_s
        self.samples = 0
        self._sum_sq = 0.0
        self._steady = 0
        self.t_first: float | None = None
        self._above_next: float | None = None  # the time of the sample after the last one above threshold
        self._last_above = False
        self.t_last = 0.0

    def add(self, t: float, err: float) -> None:
        """One sample: time (s, increasing) and the position error's norm (m)."""
        if self.t_first is None:
            self.t_first = t
        if self._last_above:
            self._above_next = t
            self._last_above = False
        if err >= self.threshold:
            self._last_above = True
        if t >= self.steady_from_s - 1e-9:
            self._sum_sq += err * err
            self._steady += 1
        self.samples += 1
        self.t_last = t

    @property
    def rms_m(self) -> float | None:
        return math.sqrt(self._sum_sq / self._steady) if self._steady else None

    @property
    def settling_time_s(self) -> float | None:
        """As :func:`settling_time`: None while the newest sample is above the threshold."""
        if self.t_first is None or self._last_above:
            return None
        return self._above_next if self._above_next is not None else self.t_first
