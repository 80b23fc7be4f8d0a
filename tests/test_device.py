import numpy as np
import pytest

from frontend.datasets.device import load_device, save_device
from frontend.errors import InputError
from frontend.noise import density_from_sigma, sigma_from_density

from .conftest import DEVICES


def test_reference_tablet_numbers(tablet_noise):
    noise = tablet_noise
    assert noise.rate_hz == 48.53
    np.testing.assert_allclose(noise.accel_sigma, [0.0254, 0.0311, 0.0238])
    np.testing.assert_allclose(noise.gyro_sigma, [0.0011, 0.0008, 0.0007])
    np.testing.assert_allclose(np.diag(noise.A), np.square([0.0254, 0.0311, 0.0238]))
    np.testing.assert_allclose(
        np.diag(noise.Omega), np.square([0.0011, 0.0008, 0.0007])
    )
    # hand computation: 0.0254 / sqrt(48.53) = 3.646e-3 m/s^2/sqrt(Hz); squared 1.329e-5
    assert noise.accel_density[0] == pytest.approx(3.646e-3, rel=1e-3)
    assert noise.accel_density[0] ** 2 == pytest.approx(1.3294e-5, rel=1e-3)


def test_euroc_densities():
    noise = load_device(DEVICES / "euroc_adis16448.yaml")
    np.testing.assert_allclose(noise.gyro_density, 1.6968e-4)
    np.testing.assert_allclose(noise.accel_sigma, 2.0e-3 * np.sqrt(200))
    np.testing.assert_allclose(noise.gyro_random_walk, 1.9393e-5)


def test_conversions_are_inverse(rng):
    sigma = rng.uniform(1e-4, 1e-1, 3)
    np.testing.assert_allclose(
        sigma_from_density(density_from_sigma(sigma, 48.53), 48.53), sigma
    )


def test_rate_change_keeps_density(tablet_noise):
    at_200 = tablet_noise.at_rate(200.0)
    np.testing.assert_allclose(at_200.accel_density, tablet_noise.accel_density)
    assert at_200.accel_sigma[0] > tablet_noise.accel_sigma[0]


def test_save_load_round_trip(tmp_path, tablet_noise):
    save_device(tmp_path / "d.yaml", tablet_noise, header="test")
    back = load_device(tmp_path / "d.yaml")
    np.testing.assert_allclose(back.accel_sigma, tablet_noise.accel_sigma)
    np.testing.assert_allclose(back.gyro_random_walk, tablet_noise.gyro_random_walk)
    assert back.rate_hz == tablet_noise.rate_hz


@pytest.mark.parametrize(
    "text, message",
    [
        (
            "rate_hz: 50\naccelerometer: {sigma_per_sample: 0.02}\n",
            "missing 'gyroscope:'",
        ),
        (
            "rate_hz: 50\naccelerometer: {sigma: 0.02}\ngyroscope:"
            " {sigma_per_sample: 0.001}\n",
            "unknown key accelerometer.sigma",
        ),
        (
            "rate_hz: -1\naccelerometer: {sigma_per_sample: 0.02}\ngyroscope:"
            " {sigma_per_sample: 0.001}\n",
            "rate_hz must be a positive",
        ),
        (
            "rate_hz: 50\naccelerometer: {sigma_per_sample: 0.02}\ngyroscope:"
            " {sigma_per_sample: 0.9}\n",
            "rad/s",
        ),
        (
            "rate_hz: 50\naccelerometer: {sigma_per_sample: [0.02, 0.03]}\ngyroscope:"
            " {sigma_per_sample: 0.001}\n",
            "3 numbers",
        ),
        (
            "rate_hz: 100\naccelerometer:"
            " {sigma_per_sample: 0.02, noise_density: 0.02}\n"
            "gyroscope: {sigma_per_sample: 0.001}\n",
            "disagrees",
        ),
    ],
)
def test_bad_device_files(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(InputError, match=message) as info:
        load_device(path)
    assert "bad.yaml" in str(info.value)
