"""Rotation between two times from gyroscope samples (frontend-side, no GTSAM)."""

from __future__ import annotations

import numpy as np

from ..geometry import exp_one, exp_so3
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


class GyroIntegrator:
    """`body_rotation` (without a bias) between any two times of one gyro stream, in
    constant time: the orientations at the samples are integrated once, P_k = P_{k-1}
    exp(0.5 (w_{k-1} + w_k) dt), and a rotation is P_i0^T P_i1 between the partial
    steps at its two ends (the same trapezoid steps as `body_rotation`). The tracker
    asks ~3 times a frame, spanning up to a second at keyframes; `body_rotation`
    costs 0.1-0.4 ms a call (longer spans cost more), this ~35 us."""

    def __init__(self, imu: ImuSamples):
        self.t, self.gyro = imu.timestamps, imu.gyro
        n = len(self.t)
        cum = np.empty((n, 3, 3))
        cum[:1] = np.eye(3)
        if n > 1:
            cum[1:] = exp_so3(
                0.5 * (self.gyro[:-1] + self.gyro[1:]) * np.diff(self.t)[:, None]
            )
        shift = 1  # inclusive prefix products, log2(n) batched passes
        while shift < n:
            cum[shift:] = cum[:-shift] @ cum[shift:]
            shift *= 2
        self.orientation = cum  # (N, 3, 3) body_t[0]_from_body_t[k]

    def _rate(self, t: float, j: int) -> np.ndarray:
        """The gyro linearly interpolated at t, between samples j and j + 1 (held
        beyond the ends, as np.interp)."""
        if j < 0:
            return self.gyro[0]
        if j >= len(self.t) - 1:
            return self.gyro[-1]
        g0, g1, t0 = self.gyro[j], self.gyro[j + 1], self.t[j]
        return (g1 - g0) / (self.t[j + 1] - t0) * (t - t0) + g0

    def rotation(self, t0: float, t1: float) -> np.ndarray:
        """(3, 3) body_t0_from_body_t1."""
        t = self.t
        if t1 <= t0 or len(t) < 2:
            return np.eye(3)
        i0 = int(np.searchsorted(t, t0, side="right"))
        i1 = int(np.searchsorted(t, t1, side="left"))  # samples i0..i1-1 inside
        w0, w1 = self._rate(t0, i0 - 1), self._rate(t1, i1 - 1)
        if i1 <= i0:
            return exp_one(0.5 * (w0 + w1) * (t1 - t0))
        head = exp_one(0.5 * (w0 + self.gyro[i0]) * (t[i0] - t0))
        tail = exp_one(0.5 * (self.gyro[i1 - 1] + w1) * (t1 - t[i1 - 1]))
        P = self.orientation
        return head @ (P[i0].T @ P[i1 - 1]) @ tail
