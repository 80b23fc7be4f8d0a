"""IMU noise model of one device, and the discrete <-> continuous conversions.

Per-sample standard deviation sigma_d at rate f and continuous-time noise density
sigma_c are related by sigma_c = sigma_d / sqrt(f) (white noise integrated over one
sample period dt = 1/f). GTSAM's preintegration takes sigma_c^2.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .errors import InputError


def density_from_sigma(
    sigma_per_sample: np.ndarray | float, rate_hz: float
) -> np.ndarray:
    """Per-sample sigma (unit) -> continuous noise density (unit/sqrt(Hz))."""
    return np.asarray(sigma_per_sample, float) / np.sqrt(rate_hz)


def sigma_from_density(density: np.ndarray | float, rate_hz: float) -> np.ndarray:
    """Continuous noise density (unit/sqrt(Hz)) -> per-sample sigma (unit)."""
    return np.asarray(density, float) * np.sqrt(rate_hz)


def _vec3(name: str, value: object) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(3, float(arr))
    if arr.shape != (3,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise InputError(f"{name} must be a number or 3 numbers >= 0, got {value!r}")
    return arr


@dataclass(frozen=True, kw_only=True)
class ImuNoiseModel:
    """Noise of one IMU: white noise per sample (A, Omega), bias random walk, turn-on
    bias."""

    name: str = "unnamed"
    """Human-readable device name."""
    rate_hz: float
    """Sample rate in Hz at which the per-sample sigmas hold."""
    accel_sigma: np.ndarray
    """(3,) accelerometer white noise per sample, m/s^2; A = diag(accel_sigma^2)."""
    gyro_sigma: np.ndarray
    """(3,) gyroscope white noise per sample, rad/s; Omega = diag(gyro_sigma^2)."""
    accel_random_walk: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """(3,) accelerometer bias random walk, m/s^3/sqrt(Hz)."""
    gyro_random_walk: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """(3,) gyroscope bias random walk, rad/s^2/sqrt(Hz)."""
    accel_turn_on_bias: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """(3,) standard deviation of the accelerometer bias at switch-on, m/s^2."""
    gyro_turn_on_bias: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """(3,) standard deviation of the gyroscope bias at switch-on, rad/s."""
    accel_covariance: np.ndarray | None = None
    """(3, 3) full per-sample covariance, (m/s^2)^2, where measured; else diagonal."""
    gyro_covariance: np.ndarray | None = None
    """(3, 3) full per-sample covariance, (rad/s)^2, where measured; else diagonal."""
    suggested_lag_s: float | None = None
    """Smoother window suggested by the Allan analysis, seconds."""
    gravity_removed: bool = False
    """True when the accelerometer stream has gravity subtracted (phone linear
    accel)."""

    def __post_init__(self) -> None:
        if not (np.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise InputError(
                f"device {self.name!r}: rate_hz must be > 0, got {self.rate_hz}"
            )
        for name in (
            "accel_sigma",
            "gyro_sigma",
            "accel_random_walk",
            "gyro_random_walk",
            "accel_turn_on_bias",
            "gyro_turn_on_bias",
        ):
            object.__setattr__(
                self, name, _vec3(f"device {self.name!r} {name}", getattr(self, name))
            )
        if np.any(self.accel_sigma <= 0) or np.any(self.gyro_sigma <= 0):
            raise InputError(f"device {self.name!r}: white-noise sigmas must be > 0")
        for name in ("accel_covariance", "gyro_covariance"):
            cov = getattr(self, name)
            if cov is not None:
                cov = np.asarray(cov, float)
                if cov.shape != (3, 3) or not np.allclose(cov, cov.T):
                    raise InputError(
                        f"device {self.name!r}: {name} must be a symmetric 3x3"
                    )
                if np.linalg.eigvalsh(cov).min() <= 0:
                    raise InputError(
                        f"device {self.name!r}: {name} is not positive definite"
                    )
                object.__setattr__(self, name, cov)

    @property
    def A(self) -> np.ndarray:
        """(3, 3) per-sample accelerometer covariance, (m/s^2)^2."""
        return (
            self.accel_covariance
            if self.accel_covariance is not None
            else np.diag(self.accel_sigma**2)
        )

    @property
    def Omega(self) -> np.ndarray:
        """(3, 3) per-sample gyroscope covariance, (rad/s)^2."""
        return (
            self.gyro_covariance
            if self.gyro_covariance is not None
            else np.diag(self.gyro_sigma**2)
        )

    @property
    def accel_density(self) -> np.ndarray:
        """(3,) accelerometer noise density, m/s^2/sqrt(Hz)."""
        return density_from_sigma(self.accel_sigma, self.rate_hz)

    @property
    def gyro_density(self) -> np.ndarray:
        """(3,) gyroscope noise density, rad/s/sqrt(Hz)."""
        return density_from_sigma(self.gyro_sigma, self.rate_hz)

    def at_rate(self, rate_hz: float) -> ImuNoiseModel:
        """The same sensor (same densities) sampled at another rate."""
        scale = np.sqrt(rate_hz / self.rate_hz)
        cov_scale = rate_hz / self.rate_hz
        return replace(
            self,
            rate_hz=rate_hz,
            accel_sigma=self.accel_sigma * scale,
            gyro_sigma=self.gyro_sigma * scale,
            accel_covariance=None
            if self.accel_covariance is None
            else self.accel_covariance * cov_scale,
            gyro_covariance=None
            if self.gyro_covariance is None
            else self.gyro_covariance * cov_scale,
        )
