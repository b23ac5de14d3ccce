"""The paper scenario's figures of merit, from a run's arrays (whatever produced them: the
offline loop, the start script's recording or a bag)."""

from __future__ import annotations

from typing import Any

import numpy as np

#: Metrics are taken over t >= this (the paper's transient is the first ~0.5 s).
STEADY_FROM_S = 2.0
SETTLED_BELOW_M = 1e-3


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


def _stats_ms(x: np.ndarray) -> dict[str, float]:
    x = np.asarray(x) * 1e3
    return {"median": float(np.median(x)), "p99": float(np.percentile(x, 99)), "max": float(x.max())}


def scenario_metrics(arrays: dict[str, np.ndarray], *, controller: str) -> dict[str, Any]:
    t = arrays["t"]
    err = np.linalg.norm(arrays["ee_position"] - arrays["ee_reference"], axis=1)
    steady = t >= STEADY_FROM_S - 1e-9
    m: dict[str, Any] = {
        "controller": controller,
        "duration_s": float(t[-1]),
        "samples": int(len(t)),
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
    if "solve_time_s" in arrays:
        m["solve_time_ms"] = _stats_ms(arrays["solve_time_s"])
        m["step_time_ms"] = _stats_ms(arrays["step_time_s"])
    return m
