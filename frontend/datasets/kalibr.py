"""Kalibr calibration files: `camchain-imucam.yaml` (cameras) and `imu.yaml` (noise).

Conventions (Kalibr's, checked against its own example files):
- `T_cam_imu` is cam_from_imu: a point in the IMU frame maps to the camera frame.
  mobivio's body is the IMU, so `body_from_cam = inverse(T_cam_imu)`.
- `T_cn_cnm1` is cam_n_from_cam_(n-1); used when a camera has no `T_cam_imu`, and
  checked against it when it has both.
- `timeshift_cam_imu` is td with t_imu = t_cam + td (an image stamped t_cam was
  taken at IMU time t_cam + td): the pipeline's `timing.td_s`, same sign.
- Camera models: `pinhole` with `radtan`, `equidistant` or `none` distortion. `ds`,
  `eucm`, `omni` and the `fov` distortion are refused (mobivio's camera has no such
  projection): recalibrate with `--models pinhole-radtan` or `pinhole-equi`.
- `imu.yaml`: continuous-time noise densities (m/s^2/sqrt(Hz), rad/s/sqrt(Hz)) and
  bias random walks, with `update_rate` in Hz; flat (Kalibr's input file) or nested
  under `imu0:` (its output). Per-sample sigma = density * sqrt(update_rate).
"""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..errors import InputError, MissingInputError
from ..geometry import inverse
from ..noise import ImuNoiseModel, sigma_from_density
from ..safe_yaml import parse_yaml
from ..types import CameraCalibration, CameraModel, DistortionModel

logger = logging.getLogger(__name__)

_DISTORTIONS = {
    "radtan": DistortionModel.RADTAN,
    "equidistant": DistortionModel.EQUIDISTANT,
    "equi": DistortionModel.EQUIDISTANT,
    "none": DistortionModel.NONE,
}
_MODEL_NAMES = {
    "ds": "double sphere",
    "eucm": "extended unified",
    "omni": "omnidirectional, Mei",
}
_FIX = "recalibrate with Kalibr's --models pinhole-radtan or pinhole-equi"
IMU_KEYS = (
    "accelerometer_noise_density",
    "accelerometer_random_walk",
    "gyroscope_noise_density",
    "gyroscope_random_walk",
    "update_rate",
)


@dataclass(frozen=True)
class Camchain:
    """The cameras of a `camchain-imucam.yaml`, in the IMU (= body) frame."""

    path: Path
    cameras: tuple[CameraCalibration, ...]  # cam0, cam1, ... (rate_hz 0: unknown)
    td_s: float  # cam0's timeshift_cam_imu: t_imu = t_cam + td, seconds
    topics: tuple[str | None, ...]  # each camera's rostopic, if the file names it


def read_kalibr_yaml(
    path: Path,
    loader: type[yaml.SafeLoader] = yaml.SafeLoader,
    what: str = "a mapping (cam0:, cam1:, ... or imu keys)",
) -> dict:
    """A Kalibr/EuRoC YAML mapping (an OpenCV `%YAML:1.0` first line is accepted)."""
    path = Path(path)
    if not path.is_file():
        raise MissingInputError(f"{path}: file not found")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a UTF-8 text file") from None
    if text.startswith("%YAML:"):  # OpenCV's directive, which PyYAML rejects
        text = "\n" + text.split("\n", 1)[1] if "\n" in text else ""  # keep lines
    data = parse_yaml(text, str(path), loader)
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected {what}")
    return data


def numbers(path: Path, field: str, value: object, n: int) -> np.ndarray:
    """`n` finite numbers from a YAML field (InputError naming it otherwise)."""
    try:
        arr = np.asarray(value, dtype=float).ravel()
    except (TypeError, ValueError):
        arr = np.empty(0)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise InputError(f"{path}: {field} must hold {n} finite numbers, got {value!r}")
    return arr


def _matrix(path: Path, field: str, value: object) -> np.ndarray:
    return numbers(path, field, value, 16).reshape(4, 4)


def _camera_model(path: Path, cam: str, block: dict) -> CameraModel:
    model = str(block.get("camera_model", "pinhole"))
    distortion = str(block.get("distortion_model", "none"))
    if model != "pinhole":
        long = _MODEL_NAMES.get(model, "unknown")
        raise InputError(
            f"{path}: {cam}.camera_model {model!r} ({long}) is not supported; {_FIX}"
        )
    if distortion not in _DISTORTIONS:
        raise InputError(
            f"{path}: {cam}.distortion_model {distortion!r} is not supported (radtan,"
            f" equidistant, none); {_FIX}"
        )
    for key in ("intrinsics", "resolution"):
        if key not in block:
            raise InputError(f"{path}: {cam}.{key} is missing; add it")
    fu, fv, cu, cv = numbers(path, f"{cam}.intrinsics", block["intrinsics"], 4)
    w, h = numbers(path, f"{cam}.resolution", block["resolution"], 2)
    coeffs = np.zeros(4)
    if _DISTORTIONS[distortion] is not DistortionModel.NONE:
        field = f"{cam}.distortion_coeffs"
        coeffs = numbers(path, field, block.get("distortion_coeffs"), 4)
    try:
        return CameraModel.from_intrinsics(
            int(w), int(h), [fu, fv, cu, cv], _DISTORTIONS[distortion], coeffs
        )
    except InputError as exc:
        raise InputError(f"{path}: {cam}: {exc}") from None


def _check_chain(path: Path, cam: str, cam_from_imu: np.ndarray, chained: np.ndarray):
    delta = cam_from_imu @ inverse(chained)
    angle = math.acos(max(-1.0, min(1.0, (np.trace(delta[:3, :3]) - 1) / 2)))
    offset = float(np.linalg.norm(delta[:3, 3]))
    if offset > 1e-3 or angle > 1e-3:
        raise InputError(
            f"{path}: {cam}.T_cn_cnm1 disagrees with the cameras' T_cam_imu by"
            f" {offset * 1000:.1f} mm, {math.degrees(angle):.2f} deg; keep the"
            " T_cam_imu of one calibration run (remove T_cn_cnm1 or fix it)"
        )


def read_camchain(path: Path) -> Camchain:
    """Cameras, extrinsics and time shift of a Kalibr `camchain-imucam.yaml`."""
    path = Path(path)
    data = read_kalibr_yaml(path)
    names = sorted((k for k in data if re.fullmatch(r"cam\d+", str(k))), key=_index)
    if not names:
        raise InputError(f"{path}: no cam0: block; not a Kalibr camchain file")
    if names != [f"cam{i}" for i in range(len(names))]:
        raise InputError(f"{path}: cameras {names} are not numbered cam0, cam1, ...")
    cameras, topics, shifts = [], [], []
    cam_from_imu_prev: np.ndarray | None = None
    for cam in names:
        block = data[cam]
        if not isinstance(block, dict):
            raise InputError(f"{path}: {cam} must be a mapping of camera fields")
        model = _camera_model(path, cam, block)
        chained = None
        if "T_cn_cnm1" in block and cam_from_imu_prev is not None:
            chained = _matrix(path, f"{cam}.T_cn_cnm1", block["T_cn_cnm1"])
            chained = chained @ cam_from_imu_prev
        if "T_cam_imu" in block:
            cam_from_imu = _matrix(path, f"{cam}.T_cam_imu", block["T_cam_imu"])
            if chained is not None:
                _check_chain(path, cam, cam_from_imu, chained)
        elif chained is not None:
            cam_from_imu = chained
        else:
            raise InputError(
                f"{path}: {cam}.T_cam_imu is missing (a camera-only calibration);"
                " calibrate the camera-IMU extrinsics with kalibr_calibrate_imu_camera"
            )
        try:
            calib = CameraCalibration(cam, model, inverse(cam_from_imu), 0.0)
        except InputError as exc:
            raise InputError(f"{path}: {cam}.T_cam_imu: {exc}") from None
        shift = as_number(block.get("timeshift_cam_imu", 0.0))
        if shift is None:
            raise InputError(
                f"{path}: {cam}.timeshift_cam_imu must be a number of seconds,"
                f" got {block.get('timeshift_cam_imu')!r}"
            )
        if not (math.isfinite(shift) and abs(shift) < 1.0):
            raise InputError(
                f"{path}: {cam}.timeshift_cam_imu {shift} is not a clock offset"
                " below 1 s; check the unit (seconds)"
            )
        topic = block.get("rostopic")
        cameras.append(calib)
        topics.append(str(topic) if topic is not None else None)
        shifts.append(float(shift))
        cam_from_imu_prev = cam_from_imu
    if len(shifts) > 1 and max(shifts) - min(shifts) > 1e-4:
        logger.warning(
            "%s: the cameras' timeshift_cam_imu differ (%s s); mobivio uses cam0's",
            path,
            ", ".join(f"{s:.6f}" for s in shifts),
        )
    return Camchain(path, tuple(cameras), shifts[0], tuple(topics))


def as_number(value: object) -> float | None:
    """A YAML scalar as a float, or None. PyYAML (YAML 1.1) reads `5e-05`, without a
    decimal point, as a string; Kalibr's files and hand-written ones have both."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return None
    return None


def _index(name: str) -> int:
    return int(str(name)[3:])


def read_kalibr_imu(path: Path, name: str | None = None) -> tuple[ImuNoiseModel, str]:
    """The noise of a Kalibr `imu.yaml` as a device model, and its rostopic ('' if
    the file names none)."""
    path = Path(path)
    data = read_kalibr_yaml(path)
    prefix = ""
    if "imu0" in data and isinstance(data["imu0"], dict):
        data, prefix = data["imu0"], "imu0."
    values = {}
    for key in IMU_KEYS:
        raw = data.get(key)
        if raw is None:
            raise InputError(f"{path}: {prefix}{key} is missing; add it (Kalibr units)")
        value = as_number(raw)
        if value is None:
            raise InputError(f"{path}: {prefix}{key} must be a number, got {raw!r}")
        if not (math.isfinite(value) and value > 0):
            raise InputError(f"{path}: {prefix}{key} must be > 0, got {raw!r}")
        values[key] = value
    if "T_i_b" in data:
        imu_from_body = _matrix(path, f"{prefix}T_i_b", data["T_i_b"])
        if not np.allclose(imu_from_body, np.eye(4), atol=1e-9):
            raise InputError(
                f"{path}: {prefix}T_i_b is not the identity; mobivio's body frame is"
                " this IMU's: use the file of the reference IMU (imu0)"
            )
    try:
        noise = noise_from_densities(name or path.stem, values["update_rate"], values)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
    topic = data.get("rostopic")
    return noise, "" if topic is None else str(topic)


def noise_from_densities(
    name: str, rate_hz: Any, values: Mapping[str, Any]
) -> ImuNoiseModel:
    """A device model from Kalibr's four scalars (continuous time: per-sample sigma =
    density * sqrt(rate)); TypeError/ValueError for a value that is not a number."""
    rate = float(rate_hz)
    return ImuNoiseModel(
        name=name,
        rate_hz=rate,
        accel_sigma=sigma_from_density(
            float(values["accelerometer_noise_density"]), rate
        ),
        gyro_sigma=sigma_from_density(float(values["gyroscope_noise_density"]), rate),
        accel_random_walk=np.full(3, float(values["accelerometer_random_walk"])),
        gyro_random_walk=np.full(3, float(values["gyroscope_random_walk"])),
    )


def _rows(m: np.ndarray) -> str:
    return "".join(
        "  - [" + ", ".join(f"{float(x):.17g}" for x in row) + "]\n" for row in m
    )


def camchain_text(
    cameras: tuple[CameraCalibration, ...] | list[CameraCalibration],
    td_s: float = 0.0,
    topics: tuple[str, ...] | list[str] = (),
) -> str:
    """A `camchain-imucam.yaml` for `cameras` (the inverse of `read_camchain`)."""
    names = {
        DistortionModel.RADTAN: "radtan",
        DistortionModel.EQUIDISTANT: "equidistant",
        DistortionModel.NONE: "none",
    }
    text = ""
    for i, cam in enumerate(cameras):
        m = cam.model
        cam_from_imu = inverse(cam.body_from_cam)
        text += f"cam{i}:\n  T_cam_imu:\n" + _rows(cam_from_imu)
        if i > 0:
            prev = inverse(cameras[i - 1].body_from_cam)
            text += "  T_cn_cnm1:\n" + _rows(cam_from_imu @ inverse(prev))
        coeffs = ", ".join(f"{float(x):.17g}" for x in m.distortion_coeffs)
        text += (
            "  camera_model: pinhole\n"
            f"  distortion_coeffs: [{coeffs}]\n"
            f"  distortion_model: {names[m.distortion_model]}\n"
            "  intrinsics: [" + ", ".join(f"{x:.17g}" for x in m.intrinsics) + "]\n"
            f"  resolution: [{m.width}, {m.height}]\n"
        )
        if i < len(topics):
            text += f"  rostopic: {topics[i]}\n"
        text += f"  timeshift_cam_imu: {td_s:.17g}\n"
    return text


def kalibr_imu_text(noise: ImuNoiseModel, topic: str = "/imu0") -> str:
    """A flat Kalibr `imu.yaml`: one value per sensor, the largest axis
    (conservative; Kalibr's format has no per-axis values), said in a comment."""

    def largest(v: np.ndarray) -> float:
        return float(np.max(np.asarray(v)))

    return (
        "# One value per sensor (Kalibr takes no per-axis values): the largest axis\n"
        f"accelerometer_noise_density: {largest(noise.accel_density):.9e}\n"
        f"accelerometer_random_walk: {largest(noise.accel_random_walk):.9e}\n"
        f"gyroscope_noise_density: {largest(noise.gyro_density):.9e}\n"
        f"gyroscope_random_walk: {largest(noise.gyro_random_walk):.9e}\n"
        f"rostopic: {topic}\n"
        f"update_rate: {noise.rate_hz:.9e}\n"
    )
