"""An ASL folder written a row at a time, for imports: memory stays flat however long
the recording (IMU rows, images and ground-truth poses go to disk as they come; the
calibration and noise files are written at the end, when the rates are known).

Streams must arrive in time order (each stream on its own); a repeated stamp is
dropped and counted, a stamp that goes back is an error naming where it came from.
"""

from __future__ import annotations

import contextlib
import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np

from ..errors import InputError
from ..noise import ImuNoiseModel
from ..types import CameraCalibration
from .device import save_device
from .euroc import asl_dir
from .euroc_write import (
    IMU_HEADER,
    POSE_HEADER,
    write_camera_yaml,
    write_imu_yaml,
    write_png,
)

GROUND_TRUTH = "state_groundtruth_estimate0"


@dataclass
class StreamStats:
    """What one stream received."""

    count: int = 0
    first_ns: int = -1
    last_ns: int = -1
    duplicates: int = 0

    @property
    def rate_hz(self) -> float:
        span = (self.last_ns - self.first_ns) * 1e-9
        return (self.count - 1) / span if self.count > 1 and span > 0 else 0.0

    def accept(self, ns: int, where: str) -> bool:
        """True for a new stamp; False for a repeat; InputError when it goes back."""
        if self.count and ns == self.last_ns:
            self.duplicates += 1
            return False
        if self.count and ns < self.last_ns:
            raise InputError(
                f"{where}: stamp {ns} ns is before the previous {self.last_ns} ns;"
                " the recording's stamps must increase"
            )
        if ns < 0:
            raise InputError(f"{where}: negative stamp {ns} ns")
        if not self.count:
            self.first_ns = ns
        self.count += 1
        self.last_ns = ns
        return True


@dataclass
class AslStats:
    """Counts of an import, per stream."""

    imu: StreamStats = field(default_factory=StreamStats)
    cameras: list[StreamStats] = field(default_factory=list)
    ground_truth: StreamStats = field(default_factory=StreamStats)
    image_sizes: list[tuple[int, int] | None] = field(default_factory=list)


def _row(values: np.ndarray | list[float]) -> str:
    return ",".join(f"{float(x):.17g}" for x in values)


class AslStreamWriter:
    """Writes `root/<asl>/imu0`, `camN`, ground truth; use as a context manager."""

    def __init__(self, root: Path, num_cameras: int):
        self.root = Path(root)
        self.asl = asl_dir(self.root)
        self.stats = AslStats(
            cameras=[StreamStats() for _ in range(num_cameras)],
            image_sizes=[None] * num_cameras,
        )
        self._files = contextlib.ExitStack()
        self._imu = self._open(self.asl / "imu0" / "data.csv")
        self._imu.write(IMU_HEADER + "\n")
        self._cams: list[TextIO] = []
        for i in range(num_cameras):
            (self.asl / f"cam{i}" / "data").mkdir(parents=True, exist_ok=True)
            f = self._open(self.asl / f"cam{i}" / "data.csv")
            f.write("#timestamp [ns],filename\n")
            self._cams.append(f)
        self._gt: TextIO | None = None

    def _open(self, path: Path) -> TextIO:
        path.parent.mkdir(parents=True, exist_ok=True)
        return self._files.enter_context(open(path, "w", encoding="utf-8"))

    def __enter__(self) -> AslStreamWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self._files.close()

    def imu(self, ns: int, gyro: np.ndarray, accel: np.ndarray, where: str) -> None:
        """One IMU sample: gyro rad/s, accel m/s^2 (IMU frame)."""
        if not (np.all(np.isfinite(gyro)) and np.all(np.isfinite(accel))):
            raise InputError(f"{where}: IMU values are not finite ({gyro}, {accel})")
        if self.stats.imu.accept(ns, where):
            self._imu.write(f"{ns},{_row(gyro)},{_row(accel)}\n")

    def image(self, cam: int, ns: int, image: np.ndarray, where: str) -> None:
        """One grayscale image (uint8 or uint16), stored as `<ns>.png`."""
        if not self.stats.cameras[cam].accept(ns, where):
            return
        size = (int(image.shape[1]), int(image.shape[0]))
        first = self.stats.image_sizes[cam]
        if first is None:
            self.stats.image_sizes[cam] = size
        elif size != first:
            raise InputError(
                f"{where}: image is {size[0]}x{size[1]}, the first was"
                f" {first[0]}x{first[1]}; a camera stream must keep one size"
            )
        path = self.asl / f"cam{cam}" / "data" / f"{ns}.png"
        write_png(path, image)  # stored and unfiltered: fast to decode in every run
        self._cams[cam].write(f"{ns},{ns}.png\n")

    def pose(self, ns: int, position: np.ndarray, quat_wxyz: np.ndarray, where: str):
        """One ground-truth pose of the body (IMU) in the world."""
        norm = float(np.linalg.norm(quat_wxyz))
        if not (np.all(np.isfinite(position)) and abs(norm - 1) < 1e-3):
            raise InputError(
                f"{where}: pose {list(position)}, quaternion {list(quat_wxyz)} is not"
                " finite with a unit quaternion"
            )
        if self._gt is None:
            self._gt = self._open(self.asl / GROUND_TRUTH / "data.csv")
            self._gt.write(POSE_HEADER + "\n")
        if self.stats.ground_truth.accept(ns, where):
            self._gt.write(f"{ns},{_row(position)},{_row(quat_wxyz)}\n")

    def finish(
        self,
        cameras: tuple[CameraCalibration, ...],
        noise: ImuNoiseModel | None,
        td_s: float | None,
        calib_where: str = "the calibration",
        readout_s: float | None = None,
        camera_extra: dict[str, str] | None = None,
    ) -> AslStats:
        """Write `camN/sensor.yaml` (measured rates, `timeshift_cam_imu`; cam0 also
        `rolling_shutter_readout_s` and `camera_extra` lines when given),
        `imu0/sensor.yaml` and `device.yaml` (when the noise is known)."""
        for i, cam in enumerate(cameras):
            size = self.stats.image_sizes[i]
            want = (cam.model.width, cam.model.height)
            if size is not None and size != want:
                raise InputError(
                    f"{calib_where}: cam{i}.resolution is {want[0]}x{want[1]} but its"
                    f" images are {size[0]}x{size[1]}; fix the resolution or the"
                    " camera topic"
                )
            rate = self.stats.cameras[i].rate_hz
            calib = dataclasses.replace(cam, name=f"cam{i}", rate_hz=rate)
            write_camera_yaml(
                self.asl / f"cam{i}" / "sensor.yaml",
                calib,
                td_s,
                readout_s if i == 0 else None,
                camera_extra if i == 0 else None,
            )
        if noise is not None:  # without, no imu0/sensor.yaml: a rate alone reads
            # as a partial noise statement
            values = {
                "gyroscope_noise_density": float(np.max(noise.gyro_density)),
                "gyroscope_random_walk": float(np.max(noise.gyro_random_walk)),
                "accelerometer_noise_density": float(np.max(noise.accel_density)),
                "accelerometer_random_walk": float(np.max(noise.accel_random_walk)),
            }
            save_device(self.root / "device.yaml", noise, "written by mobivio import")
            rate = self.stats.imu.rate_hz or noise.rate_hz
            write_imu_yaml(self.asl / "imu0" / "sensor.yaml", rate, values)
        return self.stats
