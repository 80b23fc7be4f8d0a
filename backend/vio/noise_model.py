"""The one place that turns a device noise model into GTSAM preintegration parameters.

GTSAM's accelerometer/gyroscope covariances are continuous-time (it divides by dt
itself): sigma_c^2 = sigma_d^2 / f, i.e. A / f and Omega / f for the per-sample
covariances A and Omega measured at rate f. Its defaults are identity, so every
covariance is set here, explicitly.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import gtsam
import numpy as np

from frontend.config_ranges import between, nonneg, pos, ranged
from frontend.imu_noise.in_motion import AXES, noise_in_motion
from frontend.noise import ImuNoiseModel
from frontend.types import ImuSamples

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
    adapt: bool = False
    """Replace the stated white-noise densities by the ones read from the run's own
    IMU spectrum (`frontend.imu_noise.in_motion`; random walks stay as stated);
    metrics.json's `noise` says which model was used and where it came from."""
    adapt_band: tuple[float, float] = ranged((0.2, 0.8), between(0, 1), lengths=(2,))
    """The band the white floor is read in, fractions of the Nyquist frequency."""
    adapt_num_bands: int = ranged(6, between(1, 100))
    """Sub-bands of `adapt_band` (`frontend.imu_noise.in_motion`)."""
    adapt_motion_factor: float = ranged(2.0, between(1, 1e6))
    """A sub-band starting below `adapt_motion_hz` is motion, not noise, while its
    power is above this many times the median of the ones above it."""
    adapt_motion_hz: float = ranged(10.0, nonneg(1e6))
    """No body motion above this frequency, Hz: sub-bands above it are all noise
    (vibration included)."""
    adapt_walks: bool = True
    """Scale the stated random walks by the geometric-mean ratio of the estimated to
    the stated white noise, per sensor (a run of seconds cannot measure them, and a
    sensor whose stated white noise is off is as a rule off in its walks as well)."""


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


def adapted_model(
    conf: NoiseConfig,
    noise: ImuNoiseModel,
    imu: ImuSamples,
    span: tuple[float, float],
) -> tuple[ImuNoiseModel, dict[str, object]]:
    """(the model a run uses, what metrics.json's `noise` says about it): the stated
    `noise`, or with `conf.adapt` its white-noise densities read from the IMU's
    spectrum over `span` (s, IMU clock). A span too short for a spectrum keeps the
    stated model, and says so."""
    info: dict[str, object] = {
        "stated": _densities(noise),
        "used": _densities(noise),
        "adapted": False,
        "inflation": conf.inflation,
    }
    if not conf.adapt:
        return noise, info
    try:
        est = noise_in_motion(
            imu,
            conf.adapt_band,
            conf.adapt_num_bands,
            conf.adapt_motion_factor,
            conf.adapt_motion_hz,
            t0=span[0],
            t1=span[1],
        )
    except ValueError as e:
        info["adapt_failed"] = f"kept the stated model: {e}"
        return noise, info
    rate = noise.rate_hz
    walk_a, walk_g = noise.accel_random_walk, noise.gyro_random_walk
    if conf.adapt_walks:
        ratio = np.log(est.density / np.r_[noise.accel_density, noise.gyro_density])
        walk_a = walk_a * np.exp(ratio[:3].mean())
        walk_g = walk_g * np.exp(ratio[3:].mean())
    model = replace(
        noise,
        name=f"{noise.name}, white noise estimated from the recording",
        accel_sigma=est.density[:3] * np.sqrt(rate),
        gyro_sigma=est.density[3:] * np.sqrt(rate),
        accel_random_walk=walk_a,
        gyro_random_walk=walk_g,
        accel_covariance=None,
        gyro_covariance=None,
    )
    info.update(
        adapted=True,
        used=_densities(model),
        random_walks={
            "stated": [
                *map(float, noise.accel_random_walk),
                *map(float, noise.gyro_random_walk),
            ],
            "used": [*map(float, walk_a), *map(float, walk_g)],
        },
        estimate=est.summary(),
    )
    return model, info


def _densities(noise: ImuNoiseModel) -> dict[str, float]:
    d = np.r_[noise.accel_density, noise.gyro_density]
    return dict(zip(AXES, map(float, d), strict=True))
