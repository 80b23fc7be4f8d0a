"""TUM-VI as distributed: the ASL folders come without `camN/sensor.yaml`; the
calibration is Kalibr's, in `dso/camchain.yaml` (pinhole-equidistant, `T_cam_imu`
and `T_cn_cnm1`) and `dso/imu_config.yaml` (flat Kalibr noise file) beside the ASL
folder. The EuRoC reader falls back to these when a camera has no `sensor.yaml`.

The rest of TUM-VI already reads as EuRoC: `mocap0/data.csv` holds IMU poses
(ns, p, q wxyz, like `state_groundtruth_estimate0`), the 512x512 images are 16-bit
(or 8-bit) PNGs, which `ImageStream.load` reads as 8-bit with OpenCV's own
conversion (the high byte: value >> 8), the same for every frame, so brightness
constancy holds. Mocap covers only part of most sequences (the rig leaves the room):
evaluation uses only estimate times inside the ground truth's own sample spacing.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ..errors import InputError
from ..noise import ImuNoiseModel
from ..types import CameraCalibration
from .kalibr import read_camchain, read_kalibr_imu

CAMCHAIN = Path("dso") / "camchain.yaml"
IMU_CONFIG = Path("dso") / "imu_config.yaml"


def has_dso_calibration(seq_root: Path) -> bool:
    """True when `seq_root` (the folder holding the ASL folder) has TUM-VI's
    `dso/camchain.yaml`."""
    return (Path(seq_root) / CAMCHAIN).is_file()


def dso_cameras(
    seq_root: Path, names: list[str], rates_hz: list[float]
) -> tuple[tuple[CameraCalibration, ...], float]:
    """The cameras `names` (cam0, ...) from `dso/camchain.yaml`, with their measured
    frame rates, and cam0's time shift (TUM-VI states none: 0)."""
    path = Path(seq_root) / CAMCHAIN
    chain = read_camchain(path)
    by_name = {c.name: c for c in chain.cameras}
    missing = [n for n in names if n not in by_name]
    if missing:
        raise InputError(
            f"{path}: no {missing[0]} block, but the sequence has a {missing[0]}"
            " folder; add its calibration or remove the folder"
        )
    cams = tuple(
        dataclasses.replace(by_name[n], rate_hz=r)
        for n, r in zip(names, rates_hz, strict=True)
    )
    return cams, chain.td_s


def dso_noise(seq_root: Path) -> ImuNoiseModel | None:
    """The IMU noise of `dso/imu_config.yaml`, if the sequence has one."""
    path = Path(seq_root) / IMU_CONFIG
    if not path.is_file():
        return None
    noise, _ = read_kalibr_imu(path, name=f"{Path(seq_root).name} imu0 (TUM-VI)")
    return noise
