"""IMU preintegration between two times, split at arbitrary (image) times.

IMU samples (48.53 Hz on the tablet) do not line up with frames (30 Hz): the interval
[t0, t1] is cut at both ends by linear interpolation of the measurements. GTSAM holds
each measurement constant over its step (first order); `substeps` > 1 integrates the
linearly interpolated signal in smaller steps (see scripts/bench_preintegration.py).
"""

from __future__ import annotations

import gtsam
import numpy as np

from frontend.types import ImuSamples


def interval_samples(
    imu: ImuSamples, t0: float, t1: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Knot times (K,) in [t0, t1] with interpolated gyro (K, 3) and accel (K, 3)."""
    t = imu.timestamps
    inner = t[(t > t0) & (t < t1)]
    knots = np.concatenate([[t0], inner, [t1]])
    gyro = np.column_stack([np.interp(knots, t, imu.gyro[:, i]) for i in range(3)])
    accel = np.column_stack([np.interp(knots, t, imu.accel[:, i]) for i in range(3)])
    return knots, gyro, accel


def preintegrate(
    params: gtsam.PreintegrationCombinedParams,
    imu: ImuSamples,
    t0: float,
    t1: float,
    bias: gtsam.imuBias.ConstantBias,
    substeps: int = 1,
    combined: bool = True,
) -> gtsam.PreintegratedCombinedMeasurements | gtsam.PreintegratedImuMeasurements:
    """Preintegrated measurements over [t0, t1] at the given bias estimate.

    `combined`: for a `CombinedImuFactor` (bias random walk inside the factor), else
    for an `ImuFactor` (white noise only; the bias is handled by other factors).
    """
    kind = (
        gtsam.PreintegratedCombinedMeasurements
        if combined
        else gtsam.PreintegratedImuMeasurements
    )
    pim = kind(params, bias)
    integrate(pim, imu, t0, t1, substeps)
    return pim


def integrate(
    pim: gtsam.PreintegratedCombinedMeasurements | gtsam.PreintegratedImuMeasurements,
    imu: ImuSamples,
    t0: float,
    t1: float,
    substeps: int = 1,
) -> None:
    """Add the measurements over [t0, t1] to `pim` (extends a preintegration that
    ends at t0, e.g. a prediction from a keyframe to the next frame)."""
    knots, gyro, accel = interval_samples(imu, t0, t1)
    dt = np.diff(knots)
    step = dt > 0
    if substeps <= 1:  # zero-order hold of the sample at the start of the step
        accs, gyros, dts = accel[:-1][step], gyro[:-1][step], dt[step]
    else:  # the linearly interpolated signal at each substep's midpoint
        w = ((np.arange(substeps) + 0.5) / substeps)[None, :, None]
        accs = ((1 - w) * accel[:-1, None] + w * accel[1:, None])[step].reshape(-1, 3)
        gyros = ((1 - w) * gyro[:-1, None] + w * gyro[1:, None])[step].reshape(-1, 3)
        dts = np.repeat(dt[step] / substeps, substeps)
    for a, g, d in zip(accs, gyros, dts.tolist(), strict=True):
        pim.integrateMeasurement(a, g, d)


def largest_gap_s(imu: ImuSamples, t0: float, t1: float) -> float:
    """Longest time between consecutive raw IMU samples over [t0, t1], seconds.

    The samples just outside the interval count: an interval that lies inside a gap
    has a gap as long as that gap, not as long as itself. Infinite where no sample
    precedes t0 or follows t1 (the IMU does not cover the interval).
    """
    t = imu.timestamps
    i0 = int(np.searchsorted(t, t0, side="right")) - 1  # last sample <= t0
    i1 = int(np.searchsorted(t, t1, side="left"))  # first sample >= t1
    if i0 < 0 or i1 >= len(t):
        return float("inf")
    return float(np.max(np.diff(t[i0 : i1 + 1]))) if i1 > i0 else 0.0
