"""Rotation between two times from gyroscope samples (frontend-side, no GTSAM)."""

from __future__ import annotations

import numpy as np

from ..geometry import exp_so3
from ..types import ImuSamples


def body_rotation(
    imu: ImuSamples, t0: float, t1: float, gyro_bias: np.ndarray | None = None
) -> np.ndarray:
    """(3, 3) body_t0_from_body_t1, integrating linearly interpolated gyro over [t0,
    t1]."""
    if t1 <= t0 or len(imu) < 2:
        return np.eye(3)
    t = imu.timestamps  # sorted: the samples strictly inside (t0, t1) by bisection,
    # and the interpolation on the samples around them (cost independent of length)
    i0 = int(np.searchsorted(t, t0, side="right"))
    i1 = int(np.searchsorted(t, t1, side="left"))
    knots = np.concatenate([[t0], t[i0:i1], [t1]])
    lo, hi = max(i0 - 1, 0), min(i1 + 1, len(t))
    ts, gyro = t[lo:hi], imu.gyro[lo:hi]
    w = np.column_stack([np.interp(knots, ts, gyro[:, i]) for i in range(3)])
    if gyro_bias is not None:
        w = w - gyro_bias
    steps = exp_so3(
        0.5 * (w[:-1] + w[1:]) * np.diff(knots)[:, None]
    )  # one batched call
    R = np.eye(3)
    for step in steps:
        R = R @ step
    return R


def camera_rotation(body_rot: np.ndarray, body_from_cam: np.ndarray) -> np.ndarray:
    """cam_t0_from_cam_t1 for a camera rigidly mounted at `body_from_cam`."""
    R_bc = body_from_cam[:3, :3]
    return R_bc.T @ body_rot @ R_bc
