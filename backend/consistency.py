"""Is the noise model consistent with real data? Preintegration over windows of a
recording with ground truth, against the 3-sigma the model predicts.

`window_errors` preintegrates the IMU from the ground-truth state at each start with
the ground-truth biases and compares the prediction with the ground truth at the end;
`rest_noise_model` measures white noise the reference study's way on a recording's
first seconds at rest (for a vehicle whose vibration the datasheet ignores).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import gtsam
import numpy as np

from frontend.geometry import log_so3
from frontend.imu_noise.allan import overlapping_adev
from frontend.noise import ImuNoiseModel
from frontend.types import Sequence

from .initialization import _interpolate_truth
from .preintegration import preintegrate


@dataclass(frozen=True)
class WindowErrors:
    position_m: np.ndarray  # (W,) error norm at the window's end
    rotation_rad: np.ndarray  # (W,)
    position_sigma_m: np.ndarray  # (W,) sqrt(trace) of the predicted covariance
    rotation_sigma_rad: np.ndarray  # (W,)

    def fraction_inside(self, k: float = 3.0) -> tuple[float, float]:
        """Share of windows whose error is within k sigma: (position, rotation)."""
        return (
            float(np.mean(self.position_m < k * self.position_sigma_m)),
            float(np.mean(self.rotation_rad < k * self.rotation_sigma_rad)),
        )


def window_errors(
    seq: Sequence,
    params: gtsam.PreintegrationCombinedParams,
    length_s: float,
    starts: np.ndarray,
    substeps: int = 4,
) -> WindowErrors:
    """Preintegration error over [t0, t0 + length_s] for each start t0."""
    gt = seq.ground_truth
    if gt is None:
        from frontend.errors import InputError

        raise InputError(f"{seq.root}: no ground truth to check the noise model with")
    dp, dr, sp, sr = [], [], [], []
    for t0 in starts:
        T0, v0, bg, ba = _interpolate_truth(gt, t0)
        T1, _, _, _ = _interpolate_truth(gt, t0 + length_s)
        bias = gtsam.imuBias.ConstantBias(ba, bg)
        pim = preintegrate(params, seq.imu, t0, t0 + length_s, bias, substeps)
        pred = pim.predict(gtsam.NavState(gtsam.Pose3(T0), v0), bias)
        R_err = pred.pose().rotation().matrix().T @ T1[:3, :3]
        dp.append(np.linalg.norm(pred.pose().translation() - T1[:3, 3]))
        dr.append(np.linalg.norm(log_so3(R_err)))
        cov = pim.preintMeasCov()  # (9, 9): rotation, position, velocity
        sr.append(np.sqrt(np.trace(cov[:3, :3])))
        sp.append(np.sqrt(np.trace(cov[3:6, 3:6])))
    return WindowErrors(np.array(dp), np.array(dr), np.array(sp), np.array(sr))


def rest_noise_model(
    seq: Sequence, base: ImuNoiseModel, tau_s: float, max_speed_m_s: float = 0.02
) -> tuple[ImuNoiseModel, float]:
    """White noise while the device rests at the start (ground-truth speed below
    `max_speed_m_s`): density from the Allan deviation at `tau_s`; returns the model
    (other fields from `base`) and the rest duration used, seconds.

    Vibration (rotors) is not white: its Allan deviation falls faster than
    tau^-1/2, so the density is read at the time scale of the windows.
    """
    gt, imu = seq.ground_truth, seq.imu
    if gt is None or gt.velocity is None:
        from frontend.errors import InputError

        raise InputError(f"{seq.root}: ground truth with velocity needed to find rest")
    moving = gt.timestamps[np.linalg.norm(gt.velocity, axis=1) > max_speed_m_s]
    t0 = imu.timestamps[0] + 0.5  # away from start-up
    t1 = (moving[0] if len(moving) else imu.timestamps[-1]) - 0.5  # and take-off
    rest = imu.slice(t0, t1)
    m = np.array([max(1, int(round(tau_s * rest.rate_hz)))])
    dens = []
    for data in (rest.accel, rest.gyro):
        adev = overlapping_adev(data - data.mean(0), 1 / rest.rate_hz, m).adev[0]
        dens.append(adev * np.sqrt(tau_s))  # white noise: adev(tau) = N / sqrt(tau)
    model = dataclasses.replace(
        base,
        name=f"measured at rest ({t1 - t0:.1f} s)",
        accel_sigma=dens[0] * np.sqrt(base.rate_hz),
        gyro_sigma=dens[1] * np.sqrt(base.rate_hz),
    )
    return model, float(t1 - t0)
