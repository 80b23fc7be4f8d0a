"""IMU measurements from a motion: exact kinematics plus a device's noise model."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..noise import ImuNoiseModel
from ..types import ImuSamples
from .motion import GRAVITY_W, SplineMotion


@dataclass(frozen=True)
class SimulatedImu:
    """Noisy measurements plus the true biases that produced them."""

    samples: ImuSamples  # timestamps relative to the motion's clock
    gyro_bias: np.ndarray  # (N, 3) rad/s
    accel_bias: np.ndarray  # (N, 3) m/s^2


def _white(rng: np.random.Generator, n: int, sigma: np.ndarray, cov: np.ndarray | None):
    if cov is not None:
        return rng.standard_normal((n, 3)) @ np.linalg.cholesky(cov).T
    return rng.standard_normal((n, 3)) * sigma


def _random_walk(
    rng, t: np.ndarray, density: np.ndarray, turn_on: np.ndarray
) -> np.ndarray:
    b0 = rng.standard_normal(3) * turn_on
    steps = (
        rng.standard_normal((len(t), 3))
        * density
        * np.sqrt(np.diff(t, prepend=t[0]))[:, None]
    )
    return b0 + np.cumsum(steps, axis=0)


def simulate_imu(
    motion: SplineMotion,
    t: np.ndarray,
    noise: ImuNoiseModel,
    rng: np.random.Generator,
    use_noise: bool = True,
) -> SimulatedImu:
    """Sample gyro and specific force at times t (relative seconds).

    The per-sample sigmas of `noise` hold at `noise.rate_hz`; they are rescaled to the
    actual sample rate (same density) when the two differ.
    """
    gravity = np.zeros(3) if noise.gravity_removed else GRAVITY_W
    state = motion.state(t, gravity)
    rate = (len(t) - 1) / (t[-1] - t[0])
    model = noise if abs(rate - noise.rate_hz) < 1e-6 * rate else noise.at_rate(rate)
    n = len(t)
    if use_noise:
        gyro_bias = _random_walk(
            rng, t, model.gyro_random_walk, model.gyro_turn_on_bias
        )
        accel_bias = _random_walk(
            rng, t, model.accel_random_walk, model.accel_turn_on_bias
        )
        gyro = (
            state.gyro
            + gyro_bias
            + _white(rng, n, model.gyro_sigma, model.gyro_covariance)
        )
        accel = (
            state.specific_force
            + accel_bias
            + _white(rng, n, model.accel_sigma, model.accel_covariance)
        )
    else:
        gyro_bias, accel_bias = np.zeros((n, 3)), np.zeros((n, 3))
        gyro, accel = state.gyro, state.specific_force
    return SimulatedImu(
        ImuSamples(t, gyro, accel, noise.gravity_removed), gyro_bias, accel_bias
    )
