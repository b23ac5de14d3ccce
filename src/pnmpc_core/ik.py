"""Inverse kinematics for an arm's initial configuration (``initial_ee_pose`` in the robot config).

Damped least squares on Pinocchio's frame Jacobian (the CLIK of Pinocchio's examples), the base
held at its initial pose, the joints clamped to their limits each iteration. Deterministic:
it starts at the given angles (or the middle of the joints' ranges), then from seeded random
points in them.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .errors import PnmpcError

TOLERANCE = 1e-18  # squared norm of the 6-D pose error (m, rad): 1e-9 m and rad
ITERATIONS = 400
RESTARTS = 30
DAMPING = 1e-6


def solve_arm_ik(
    pin_model: pin.Model,
    q: np.ndarray,
    frame_id: int,
    q_slice: slice,
    v_slice: slice,
    target: pin.SE3,
    limits: list[tuple[float, float]],
    *,
    start_given: bool = False,
    what: str,
) -> np.ndarray:
    """q with the joints of ``q_slice`` moved so that frame ``frame_id`` is at ``target`` (world).

    The first start is q's own joints with ``start_given``, else the middle of their ranges.

    PnmpcError naming ``what`` (the config key) when no start reaches it within the limits.
    """
    data = pin_model.createData()
    lo = np.array([a for a, _ in limits])
    hi = np.array([b for _, b in limits])
    rng = np.random.default_rng(0)
    best = (np.inf, q)
    for attempt in range(RESTARTS):
        qk = q.copy()
        if attempt > 0:
            qk[q_slice] = rng.uniform(lo, hi)
        elif not start_given:
            qk[q_slice] = 0.5 * (lo + hi)
        for _ in range(ITERATIONS):
            pin.framesForwardKinematics(pin_model, data, qk)
            iMd = data.oMf[frame_id].actInv(target)
            err = pin.log6(iMd).vector  # in the frame's axes
            e2 = float(err @ err)
            if e2 < best[0]:
                best = (e2, qk.copy())
            if e2 < TOLERANCE:
                return qk
            J = pin.computeFrameJacobian(pin_model, data, qk, frame_id, pin.ReferenceFrame.LOCAL)[:, v_slice]
            Je = -pin.Jlog6(iMd.inverse()) @ J
            dq = -Je.T @ np.linalg.solve(Je @ Je.T + DAMPING * np.eye(6), err)
            qk[q_slice] = np.clip(qk[q_slice] + dq, lo, hi)
    raise PnmpcError(
        f"{what}: no joint configuration within the limits reaches the pose (best error {np.sqrt(best[0]):.3g} "
        f"m/rad after {RESTARTS} starts): move it within the arm's reach"
    )
