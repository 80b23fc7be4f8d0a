"""Reference integration of continuous IMU signals (RK4), to check the simulator."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..geometry import make_pose, matrix_from_quat_wxyz, quat_wxyz_from_matrix
from .motion import GRAVITY_W

# (t) -> (gyro (3,) rad/s body, specific force (3,) m/s^2 body)
ImuSignal = Callable[[float], tuple[np.ndarray, np.ndarray]]


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, v1, w2, v2 = a[0], a[1:], b[0], b[1:]
    return np.concatenate([[w1 * w2 - v1 @ v2], w1 * v2 + w2 * v1 + np.cross(v1, v2)])


def integrate_rk4(
    signal: ImuSignal,
    t0: float,
    t1: float,
    world_from_body0: np.ndarray,
    velocity0: np.ndarray,
    step_s: float = 1e-3,
    gravity_w: np.ndarray = GRAVITY_W,
) -> tuple[np.ndarray, np.ndarray]:
    """Strapdown integration from t0 to t1: returns (world_from_body (4, 4), velocity
    (3,))."""
    q = quat_wxyz_from_matrix(world_from_body0[None, :3, :3])[0]
    x = np.concatenate([q, velocity0, world_from_body0[:3, 3]])

    def deriv(t: float, x: np.ndarray) -> np.ndarray:
        gyro, force = signal(t)
        qn = x[:4] / np.linalg.norm(x[:4])
        R = matrix_from_quat_wxyz(qn[None])[0]
        dq = 0.5 * _quat_mul(qn, np.concatenate([[0.0], gyro]))
        return np.concatenate([dq, R @ force + gravity_w, x[4:7]])

    num = max(1, int(np.ceil((t1 - t0) / step_s)))
    h = (t1 - t0) / num
    t = t0
    for _ in range(num):
        k1 = deriv(t, x)
        k2 = deriv(t + h / 2, x + h / 2 * k1)
        k3 = deriv(t + h / 2, x + h / 2 * k2)
        k4 = deriv(t + h, x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        x[:4] /= np.linalg.norm(x[:4])
        t += h
    R = matrix_from_quat_wxyz(x[None, :4])[0]
    return make_pose(R, x[7:10]), x[4:7]
