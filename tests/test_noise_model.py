import gtsam
import numpy as np
import pytest

from backend.vio.noise_model import (
    NoiseConfig,
    continuous_covariances,
    preintegration_params,
)
from frontend.noise import ImuNoiseModel


def test_reference_tablet_hand_computation(tablet_noise):
    params = preintegration_params(NoiseConfig(), tablet_noise)
    acc = params.getAccelerometerCovariance()
    # sigma_d = 0.0254 m/s^2 at 48.53 Hz -> density 3.646e-3 -> covariance 1.329e-5
    assert acc[0, 0] == pytest.approx(0.0254**2 / 48.53, rel=1e-9)
    assert acc[0, 0] == pytest.approx(1.329e-5, rel=1e-3)
    np.testing.assert_allclose(
        np.diag(params.getGyroscopeCovariance()),
        np.square([0.0011, 0.0008, 0.0007]) / 48.53,
    )
    assert params.getBiasAccCovariance()[0, 0] == pytest.approx(1e-3**2)
    np.testing.assert_allclose(params.n_gravity, [0, 0, -9.81])


def test_inflation_scales_sigmas(tablet_noise):
    acc1, _ = continuous_covariances(tablet_noise, 1.0)
    acc3, _ = continuous_covariances(tablet_noise, 3.0)
    np.testing.assert_allclose(acc3, 9 * acc1)


def test_full_covariance_and_zero_gravity():
    cov = np.array([[4e-4, 1e-4, 0], [1e-4, 9e-4, 0], [0, 0, 5e-4]])
    noise = ImuNoiseModel(
        rate_hz=100.0,
        accel_sigma=np.full(3, 0.02),
        gyro_sigma=np.full(3, 1e-3),
        accel_covariance=cov,
        gravity_removed=True,
    )
    params = preintegration_params(NoiseConfig(), noise)
    np.testing.assert_allclose(params.getAccelerometerCovariance(), cov / 100.0)
    np.testing.assert_allclose(params.n_gravity, [0, 0, 0])


def test_random_walk_floor_keeps_bias_observable():
    noise = ImuNoiseModel(
        rate_hz=100.0, accel_sigma=np.full(3, 0.02), gyro_sigma=np.full(3, 1e-3)
    )
    params = preintegration_params(NoiseConfig(min_random_walk_accel=2e-4), noise)
    assert params.getBiasAccCovariance()[0, 0] == pytest.approx(4e-8)
    assert isinstance(params, gtsam.PreintegrationCombinedParams)
