"""The paper's 1-3-2 Euler angles of the spacecraft attitude.

R = Rx(a1) Rz(a2) Ry(a3) maps body to world (orbital) axes. The body rate is
omega = B(a) adot with

    B(a) = [[c2 c3, -s3, 0],
            [-s2,    0,  1],
            [c2 s3,  c3, 0]],   det B = -cos a2,

singular at a2 = +-90 deg (gimbal lock). End-effector orientations do not use Euler
angles: their errors use the rotation log map.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import PnmpcError

#: |cos a2| below this is treated as gimbal lock.
GIMBAL_LOCK_COS = 1e-6


def rotation_from_euler132(a: np.ndarray) -> np.ndarray:
    """R = Rx(a1) Rz(a2) Ry(a3)."""
    s1, s2, s3 = math.sin(a[0]), math.sin(a[1]), math.sin(a[2])
    c1, c2, c3 = math.cos(a[0]), math.cos(a[1]), math.cos(a[2])
    return np.array(
        [
            [c2 * c3, -s2, c2 * s3],
            [c1 * s2 * c3 + s1 * s3, c1 * c2, c1 * s2 * s3 - s1 * c3],
            [s1 * s2 * c3 - c1 * s3, s1 * c2, s1 * s2 * s3 + c1 * c3],
        ]
    )


def _angles(r: list[list[float]]) -> list[float]:
    a2 = math.asin(min(1.0, max(-1.0, -r[0][1])))
    return [math.atan2(r[2][1], r[1][1]), a2, math.atan2(r[0][2], r[0][0])]


def euler132_from_rotation(R: np.ndarray) -> np.ndarray:
    """The angles a with a2 in [-pi/2, pi/2] and a1, a3 in (-pi, pi]."""
    return np.array(_angles(R.tolist()))


def rate_matrix(a: np.ndarray) -> np.ndarray:
    """B(a): body angular velocity = B(a) @ adot."""
    s2, s3 = math.sin(a[1]), math.sin(a[2])
    c2, c3 = math.cos(a[1]), math.cos(a[2])
    return np.array([[c2 * c3, -s3, 0.0], [-s2, 0.0, 1.0], [c2 * s3, c3, 0.0]])


def _check_gimbal(a2: float, c2: float) -> None:
    if abs(c2) < GIMBAL_LOCK_COS:
        raise PnmpcError(f"1-3-2 Euler angles at gimbal lock: a2 = {math.degrees(a2):.6f} deg")


def _trig(a2: float, a3: float) -> tuple[float, float, float, float]:
    """(s2, c2, s3, c3); raises at gimbal lock."""
    s2, s3 = math.sin(a2), math.sin(a3)
    c2, c3 = math.cos(a2), math.cos(a3)
    _check_gimbal(a2, c2)
    return s2, c2, s3, c3


def _inverse_rate(s2: float, c2: float, s3: float, c3: float) -> list[list[float]]:
    return [[c3 / c2, 0.0, s3 / c2], [-s3, 0.0, c3], [s2 * c3 / c2, 1.0, s2 * s3 / c2]]


def _inverse_rate_dot(s2: float, c2: float, s3: float, c3: float, d2: float, d3: float) -> list[list[float]]:
    t2 = s2 / c2
    sec2 = 1.0 / (c2 * c2)
    # Entries of B^-1 as functions of (a2, a3), differentiated by the chain rule.
    return [
        [c3 * t2 / c2 * d2 - s3 / c2 * d3, 0.0, s3 * t2 / c2 * d2 + c3 / c2 * d3],
        [-c3 * d3, 0.0, -s3 * d3],
        [c3 * sec2 * d2 - t2 * s3 * d3, 0.0, s3 * sec2 * d2 + t2 * c3 * d3],
    ]


def inverse_rate_matrix(a: np.ndarray) -> np.ndarray:
    """B(a)^-1: adot = B^-1 @ omega. Raises at gimbal lock."""
    return np.array(_inverse_rate(*_trig(float(a[1]), float(a[2]))))


def inverse_rate_matrix_dot(a: np.ndarray, adot: np.ndarray) -> np.ndarray:
    """d/dt B(a)^-1 for the Euler rates adot (the attitude rows of Jdot)."""
    return np.array(_inverse_rate_dot(*_trig(float(a[1]), float(a[2])), float(adot[1]), float(adot[2])))


def base_rows(r: list[list[float]], omega: list[float]) -> tuple[list[float], list[list[float]], list[list[float]]]:
    """(a, B(a)^-1, d/dt B(a)^-1) from R (nested lists) and the body rate omega, in plain Python.

    The task kinematics needs all three at every sample; on 3 x 3 values, Python floats cost a
    fraction of the numpy calls of the three functions above (test_model_dynamics compares them).
    """
    a = _angles(r)
    trig = _trig(a[1], a[2])
    Binv = _inverse_rate(*trig)
    w0, w1, w2 = omega
    d2 = Binv[1][0] * w0 + Binv[1][1] * w1 + Binv[1][2] * w2
    d3 = Binv[2][0] * w0 + Binv[2][1] * w1 + Binv[2][2] * w2
    return a, Binv, _inverse_rate_dot(*trig, d2, d3)
