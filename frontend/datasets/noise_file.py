"""IMU noise from the files people hand over: mobivio's device file, a Kalibr
`imu.yaml` (flat, or under `imu0:` as in Kalibr's output and OpenVINS'
`kalibr_imu_chain.yaml`), an ASL/EuRoC `imu0/sensor.yaml` (Kalibr's keys with
`rate_hz`). Kalibr's and EuRoC's files hold one continuous value per sensor (the
same on the three axes); only the device file keeps per-axis values.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError, MissingInputError
from ..noise import ImuNoiseModel
from .device import load_device
from .euroc import read_sensor_yaml, sensor_yaml_noise
from .kalibr import IMU_KEYS, read_kalibr_imu

_DENSITY_KEYS = IMU_KEYS[:4]  # Kalibr's four noise values (without update_rate)


def noise_file_kind(path: Path, data: dict) -> str:
    """'device', 'kalibr' or 'sensor_yaml' for a parsed YAML mapping."""
    if "accelerometer" in data or "gyroscope" in data:
        return "device"
    block = data["imu0"] if isinstance(data.get("imu0"), dict) else data
    if any(k in block for k in _DENSITY_KEYS):
        if "update_rate" not in block and "rate_hz" in block:
            return "sensor_yaml"
        return "kalibr"
    raise InputError(
        f"{path}: neither a mobivio device file (accelerometer: and gyroscope:"
        " blocks) nor a Kalibr imu.yaml ("
        + ", ".join(IMU_KEYS)
        + "); found keys "
        + ", ".join(sorted(map(str, data))[:6])
    )


def load_noise_file(path: Path) -> ImuNoiseModel:
    """The noise model of a device file, Kalibr `imu.yaml` or EuRoC `sensor.yaml`;
    InputError names the file and the bad key."""
    path = Path(path)
    if not path.is_file():
        raise MissingInputError(f"{path}: device file not found")
    data = read_sensor_yaml(path)  # accepts OpenCV's %YAML:1.0 first line
    kind = noise_file_kind(path, data)
    if kind == "device":
        return load_device(path)
    if kind == "kalibr":
        return read_kalibr_imu(path)[0]
    return sensor_yaml_noise(path, data, str(data.get("comment") or path.stem))
