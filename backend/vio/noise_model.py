"""The one place that turns a device noise model into GTSAM preintegration parameters.

GTSAM's accelerometer/gyroscope covariances are continuous-time (it divides by dt
itself): sigma_c^2 = sigma_d^2 / f, i.e. A / f and Omega / f for the per-sample
covariances A and Omega measured at rate f. Its defaults are identity, so every
covariance is set here, explicitly.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np

from frontend.config_ranges import nonneg, pos, ranged
from frontend.noise import ImuNoiseModel

GRAVITY_M_S2 = 9.81


@dataclass(frozen=True, kw_only=True)
class NoiseConfig:
    device: str = ""
    """Device noise file (name in configs/devices or a path); empty: the sequence's
    imu0/sensor.yaml (Kalibr densities)."""
    inflation: float = ranged(1.0, pos(1e6))
    """Factor on every IMU standard deviation (white noise and random walk)."""
    integration_sigma: float = ranged(1e-4, nonneg())
    """Position integration noise, m/s^2/sqrt(Hz) (GTSAM's integration covariance)."""
    min_random_walk_accel: float = ranged(1e-4, nonneg())
    """Floor on the accelerometer bias random walk, m/s^3/sqrt(Hz) (keeps B(k)
    observable)."""
    min_random_walk_gyro: float = ranged(1e-6, nonneg())
    """Floor on the gyroscope bias random walk, rad/s^2/sqrt(Hz)."""


def continuous_covariances(
    noise: ImuNoiseModel, inflation: float
) -> tuple[np.ndarray, np.ndarray]:
    """(accel, gyro) continuous-time white-noise covariances, (unit^2 / Hz)."""
    scale = inflation**2 / noise.rate_hz
    return noise.A * scale, noise.Omega * scale


def preintegration_params(
    conf: NoiseConfig, noise: ImuNoiseModel
) -> gtsam.PreintegrationCombinedParams:
    """`PreintegrationCombinedParams` from a device model (z-up world, or no
    gravity)."""
    gravity = 0.0 if noise.gravity_removed else GRAVITY_M_S2
    params = gtsam.PreintegrationCombinedParams.MakeSharedU(gravity)
    acc_cov, gyro_cov = continuous_covariances(noise, conf.inflation)
    params.setAccelerometerCovariance(acc_cov)
    params.setGyroscopeCovariance(gyro_cov)
    params.setIntegrationCovariance(np.eye(3) * conf.integration_sigma**2)
    rw_acc = (
        np.maximum(noise.accel_random_walk, conf.min_random_walk_accel) * conf.inflation
    )
    rw_gyro = (
        np.maximum(noise.gyro_random_walk, conf.min_random_walk_gyro) * conf.inflation
    )
    params.setBiasAccCovariance(np.diag(rw_acc**2))
    params.setBiasOmegaCovariance(np.diag(rw_gyro**2))
    return params


def inflated_params(
    params: gtsam.PreintegrationCombinedParams, variance_factor: float
) -> gtsam.PreintegrationCombinedParams:
    """A copy whose white-noise covariances are `variance_factor` times larger (an
    IMU interval bridged across missing samples is known less well)."""
    out = gtsam.PreintegrationCombinedParams(params.n_gravity)
    out.setAccelerometerCovariance(
        params.getAccelerometerCovariance() * variance_factor
    )
    out.setGyroscopeCovariance(params.getGyroscopeCovariance() * variance_factor)
    out.setIntegrationCovariance(params.getIntegrationCovariance())
    out.setBiasAccCovariance(params.getBiasAccCovariance())
    out.setBiasOmegaCovariance(params.getBiasOmegaCovariance())
    return out
