"""Device noise files (`configs/devices/*.yaml`): read, validate, write."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from ..errors import InputError, MissingInputError
from ..noise import ImuNoiseModel, sigma_from_density
from ..safe_yaml import read_yaml_file
from .atomic import write_text_atomic

_SENSOR_KEYS = {
    "sigma_per_sample",
    "noise_density",
    "random_walk",
    "turn_on_bias_sigma",
    "covariance_per_sample",
}
_TOP_KEYS = {
    "name",
    "rate_hz",
    "accelerometer",
    "gyroscope",
    "suggested_lag_s",
    "gravity_removed",
    "notes",
}
# A per-sample sigma above these is almost surely in the wrong unit (deg/s, g, mg).
_MAX_SIGMA = {"accelerometer": 5.0, "gyroscope": 0.5}
_UNIT_HINT = {"accelerometer": "m/s^2", "gyroscope": "rad/s (not deg/s)"}


def _sensor(path: Path, data: dict, which: str, rate_hz: float) -> dict:
    block = data.get(which)
    if not isinstance(block, dict):
        raise InputError(
            f"{path}: missing '{which}:' block with sigma_per_sample or noise_density"
        )
    unknown = set(block) - _SENSOR_KEYS
    if unknown:
        raise InputError(
            f"{path}: unknown key {which}.{sorted(unknown)[0]}; allowed:"
            f" {sorted(_SENSOR_KEYS)}"
        )

    def vec(key: str) -> np.ndarray | None:
        if key not in block:
            return None
        try:
            arr = np.asarray(block[key], float)
            arr = np.full(3, float(arr)) if arr.ndim == 0 else arr
        except (TypeError, ValueError):
            arr = np.empty(0)
        if arr.shape != (3,) or np.any(~np.isfinite(arr)) or np.any(arr < 0):
            raise InputError(
                f"{path}: {which}.{key} must be a number or 3 numbers >= 0, got"
                f" {block[key]!r}"
            )
        return arr

    sigma, density = vec("sigma_per_sample"), vec("noise_density")
    if sigma is None and density is None:
        raise InputError(f"{path}: {which} needs sigma_per_sample or noise_density")
    if density is not None:
        from_density = sigma_from_density(density, rate_hz)
        if sigma is not None and not np.allclose(sigma, from_density, rtol=0.01):
            raise InputError(
                f"{path}: {which}.sigma_per_sample {sigma.tolist()} disagrees with "
                f"noise_density*sqrt(rate_hz) = {from_density.tolist()}; give one of"
                " them"
            )
        sigma = from_density if sigma is None else sigma
    assert sigma is not None
    if np.any(sigma > _MAX_SIGMA[which]) or np.any(sigma <= 0):
        raise InputError(
            f"{path}: {which} per-sample sigma {sigma.tolist()} is implausible; "
            f"values must be > 0 and in {_UNIT_HINT[which]}"
        )
    cov = block.get("covariance_per_sample")
    return {
        "sigma": sigma,
        "random_walk": vec("random_walk"),
        "turn_on": vec("turn_on_bias_sigma"),
        "cov": None if cov is None else np.asarray(cov, float),
    }


def load_device(path: Path) -> ImuNoiseModel:
    """Read a device noise YAML file; InputError names the bad key and file."""
    path = Path(path)
    if not path.is_file():
        raise MissingInputError(f"{path}: device file not found")
    data = read_yaml_file(path)
    if not isinstance(data, dict):
        raise InputError(
            f"{path}: expected a mapping with rate_hz, accelerometer, gyroscope"
        )
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise InputError(
            f"{path}: unknown key {sorted(unknown)[0]!r}; allowed: {sorted(_TOP_KEYS)}"
        )
    rate = data.get("rate_hz")
    if not isinstance(rate, (int, float)) or rate <= 0:
        raise InputError(
            f"{path}: rate_hz must be a positive number in Hz, got {rate!r}"
        )
    acc = _sensor(path, data, "accelerometer", float(rate))
    gyr = _sensor(path, data, "gyroscope", float(rate))
    zeros = np.zeros(3)

    def pick(value: np.ndarray | None) -> np.ndarray:
        return zeros if value is None else value

    try:
        return ImuNoiseModel(
            name=str(data.get("name", path.stem)),
            rate_hz=float(rate),
            accel_sigma=acc["sigma"],
            gyro_sigma=gyr["sigma"],
            accel_random_walk=pick(acc["random_walk"]),
            gyro_random_walk=pick(gyr["random_walk"]),
            accel_turn_on_bias=pick(acc["turn_on"]),
            gyro_turn_on_bias=pick(gyr["turn_on"]),
            accel_covariance=acc["cov"],
            gyro_covariance=gyr["cov"],
            suggested_lag_s=data.get("suggested_lag_s"),
            gravity_removed=bool(data.get("gravity_removed", False)),
        )
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None


def device_to_dict(noise: ImuNoiseModel) -> dict:
    """The YAML mapping of a noise model (per-sample sigmas and densities both
    given)."""

    def block(sigma, density, rw, turn_on, cov) -> dict:  # type: ignore[no-untyped-def]
        out = {
            "sigma_per_sample": [float(x) for x in sigma],
            "noise_density": [float(x) for x in density],
            "random_walk": [float(x) for x in rw],
            "turn_on_bias_sigma": [float(x) for x in turn_on],
        }
        if cov is not None:
            out["covariance_per_sample"] = np.asarray(cov).tolist()
        return out

    data: dict = {"name": noise.name, "rate_hz": float(noise.rate_hz)}
    if noise.gravity_removed:
        data["gravity_removed"] = True
    data["accelerometer"] = block(
        noise.accel_sigma,
        noise.accel_density,
        noise.accel_random_walk,
        noise.accel_turn_on_bias,
        noise.accel_covariance,
    )
    data["gyroscope"] = block(
        noise.gyro_sigma,
        noise.gyro_density,
        noise.gyro_random_walk,
        noise.gyro_turn_on_bias,
        noise.gyro_covariance,
    )
    if noise.suggested_lag_s is not None:
        data["suggested_lag_s"] = float(noise.suggested_lag_s)
    return data


def save_device(path: Path, noise: ImuNoiseModel, header: str = "") -> None:
    """Write a device file atomically."""
    text = "".join(f"# {line}\n" for line in header.splitlines())
    text += yaml.safe_dump(device_to_dict(noise), sort_keys=False)
    write_text_atomic(path, text)
