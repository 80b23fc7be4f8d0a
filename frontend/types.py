"""Data contracts between the stages: frozen dataclasses of stacked numpy arrays."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path

import numpy as np

from .clock import RollingShutter
from .errors import InputError, MissingInputError
from .files import npz_array, npz_file
from .noise import ImuNoiseModel


class DistortionModel(str, Enum):
    """Lens distortion models (EuRoC/Kalibr names)."""

    NONE = "none"
    RADTAN = "radial-tangential"
    EQUIDISTANT = "equidistant"

    def __str__(self) -> str:
        return self.value


class ImageSizeError(InputError):
    """An image's size differs from its camera's calibrated resolution."""


def _check_shape(name: str, array: np.ndarray, shape: tuple[int | None, ...]) -> None:
    ok = array.ndim == len(shape) and all(
        s is None or s == a for s, a in zip(shape, array.shape, strict=True)
    )
    if not ok:
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise InputError(f"{name} has shape {array.shape}, expected {want}")


MAX_ACCEL_M_S2 = 1e4
"""Largest plausible specific force (about 1000 g), m/s^2: beyond, a log is garbage."""
MAX_GYRO_RAD_S = 1e3
"""Largest plausible angular rate, rad/s."""


def _check_finite(name: str, array: np.ndarray, limit: float = np.inf) -> None:
    bad = ~np.isfinite(array) | (np.abs(array) > limit)
    if np.any(bad):
        i = np.unravel_index(int(np.flatnonzero(bad)[0]), array.shape)
        where = ", ".join(str(int(j)) for j in i)
        what = "not finite" if not np.isfinite(array[i]) else f"beyond +-{limit:g}"
        raise InputError(f"{name} is {what} at [{where}]: {float(array[i])}")


def _check_rigid(name: str, b_from_a: np.ndarray) -> None:
    """A 4x4 rigid transform: finite, bottom row [0 0 0 1], rotation block."""
    _check_finite(name, b_from_a)
    if not np.allclose(b_from_a[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
        raise InputError(
            f"{name} bottom row is {b_from_a[3].tolist()}, expected [0, 0, 0, 1]"
        )
    R = b_from_a[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-5) or np.linalg.det(R) < 0:
        raise InputError(f"{name} rotation is not a rotation matrix")


def _check_timestamps(name: str, t: np.ndarray) -> None:
    _check_shape(name, t, (None,))
    if not np.all(np.isfinite(t)):
        i = int(np.flatnonzero(~np.isfinite(t))[0])
        raise InputError(f"{name} is not finite at index {i}: {t[i]}")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise InputError(f"{name} not increasing at index {i}: {t[i - 1]} >= {t[i]}")


@dataclass(frozen=True)
class ImuSamples:
    """Raw IMU readings in the IMU (= body) frame."""

    timestamps: np.ndarray  # (N,) float64, seconds
    gyro: np.ndarray  # (N, 3) float64, rad/s, IMU frame
    accel: np.ndarray  # (N, 3) float64, m/s^2 specific force, IMU frame
    gravity_removed: bool = False
    """True for phone "linear acceleration" streams: gravity already subtracted."""

    def __post_init__(self) -> None:
        _check_timestamps("IMU timestamps", self.timestamps)
        n = len(self.timestamps)
        _check_shape("IMU gyro", self.gyro, (n, 3))
        _check_shape("IMU accel", self.accel, (n, 3))
        _check_finite("IMU gyro (rad/s)", self.gyro, MAX_GYRO_RAD_S)
        _check_finite("IMU accel (m/s^2)", self.accel, MAX_ACCEL_M_S2)

    def __len__(self) -> int:
        return len(self.timestamps)

    @property
    def duration_s(self) -> float:
        return float(self.timestamps[-1] - self.timestamps[0]) if len(self) else 0.0

    @property
    def rate_hz(self) -> float:
        """Mean sample rate from the timestamps."""
        return (len(self) - 1) / self.duration_s if len(self) > 1 else 0.0

    def slice(self, t_start: float, t_end: float) -> ImuSamples:
        """Samples with t_start <= t <= t_end."""
        keep = (self.timestamps >= t_start) & (self.timestamps <= t_end)
        return ImuSamples(
            self.timestamps[keep],
            self.gyro[keep],
            self.accel[keep],
            self.gravity_removed,
        )


@dataclass(frozen=True)
class CameraModel:
    """Pinhole intrinsics with lens distortion; pixel centres at integer coordinates."""

    width: int  # pixels
    height: int  # pixels
    K: (
        np.ndarray
    )  # (3, 3) float64 intrinsic matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]
    distortion_model: DistortionModel = DistortionModel.NONE
    distortion_coeffs: np.ndarray = field(default_factory=lambda: np.zeros(4))
    # (4,) float64: radtan k1 k2 p1 p2, equidistant k1 k2 k3 k4

    def __post_init__(self) -> None:
        _check_shape("camera K", self.K, (3, 3))
        _check_shape("camera distortion_coeffs", self.distortion_coeffs, (4,))
        _check_finite("camera K", self.K)
        _check_finite("camera distortion_coeffs", self.distortion_coeffs)
        if self.width <= 0 or self.height <= 0:
            raise InputError(
                f"camera resolution {self.width}x{self.height} must be > 0"
            )
        if self.K[0, 0] <= 0 or self.K[1, 1] <= 0:
            raise InputError(
                f"camera focal lengths {self.K[0, 0]}, {self.K[1, 1]} must be > 0"
            )

    @classmethod
    def from_intrinsics(
        cls,
        width: int,
        height: int,
        intrinsics: tuple[float, float, float, float] | np.ndarray | list[float],
        distortion_model: DistortionModel | str = DistortionModel.NONE,
        distortion_coeffs: np.ndarray | list[float] | None = None,
    ) -> CameraModel:
        """Build from EuRoC-style `[fu, fv, cu, cv]`."""
        fx, fy, cx, cy = (float(x) for x in intrinsics)
        K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        coeffs = (
            np.zeros(4)
            if distortion_coeffs is None
            else np.asarray(distortion_coeffs, float)
        )
        return cls(
            int(width), int(height), K, DistortionModel(distortion_model), coeffs
        )

    @property
    def intrinsics(self) -> np.ndarray:
        """(4,) fx, fy, cx, cy in pixels."""
        return np.array([self.K[0, 0], self.K[1, 1], self.K[0, 2], self.K[1, 2]])


@dataclass(frozen=True)
class CameraCalibration:
    """One camera of a rig: intrinsics and where it sits on the body."""

    name: str  # folder name, e.g. "cam0"
    model: CameraModel
    body_from_cam: np.ndarray  # (4, 4) float64, EuRoC T_BS
    rate_hz: float
    shutter: RollingShutter | None = None  # as the source states it; None: none

    def __post_init__(self) -> None:
        _check_shape(f"{self.name} body_from_cam", self.body_from_cam, (4, 4))
        _check_rigid(f"{self.name} body_from_cam (T_BS)", self.body_from_cam)
        if not (np.isfinite(self.rate_hz) and self.rate_hz >= 0):
            raise InputError(f"{self.name} rate_hz {self.rate_hz} must be >= 0")


@dataclass(frozen=True)
class ImageStream:
    """Timestamps and file paths of one camera's images (loaded on demand)."""

    camera: str  # camera name, e.g. "cam0"
    timestamps: np.ndarray  # (N,) float64, seconds
    paths: tuple[Path, ...]  # N image files
    size: tuple[int, int] | None = None
    """(width, height) every image must have (the calibration's), pixels."""

    def __post_init__(self) -> None:
        _check_timestamps(f"{self.camera} image timestamps", self.timestamps)
        if len(self.paths) != len(self.timestamps):
            raise InputError(
                f"{self.camera}: {len(self.paths)} paths for {len(self.timestamps)}"
                " timestamps"
            )

    def __len__(self) -> int:
        return len(self.timestamps)

    def load(self, i: int) -> np.ndarray:
        """Image `i` as (H, W) uint8 grayscale; InputError when unreadable."""
        import cv2

        image = cv2.imread(str(self.paths[i]), cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise InputError(
                f"{self.paths[i]}: cannot read image (missing or corrupt file)"
            )
        if self.size is not None and image.shape[::-1] != tuple(self.size):
            w, h = self.size
            raise ImageSizeError(
                f"{self.paths[i]}: image is {image.shape[1]}x{image.shape[0]},"
                f" the calibration says {w}x{h}; fix sensor.yaml resolution"
            )
        return image


@dataclass(frozen=True)
class Trajectory:
    """Body poses over time, optionally with velocity and IMU biases."""

    timestamps: np.ndarray  # (N,) float64, seconds
    world_from_body: np.ndarray  # (N, 4, 4) float64
    velocity: np.ndarray | None = None  # (N, 3) float64, m/s, world frame
    gyro_bias: np.ndarray | None = None  # (N, 3) float64, rad/s
    accel_bias: np.ndarray | None = None  # (N, 3) float64, m/s^2
    point_in_body: np.ndarray | None = None
    """(3,) m: the positions are of this point of the body (a Leica prism), not of
    its origin, and the rotations are unknown (identity): evaluate translation only.
    None: full poses of the body origin."""

    def __post_init__(self) -> None:
        _check_timestamps("trajectory timestamps", self.timestamps)
        if self.point_in_body is not None:
            _check_shape("trajectory point_in_body", self.point_in_body, (3,))
        n = len(self.timestamps)
        _check_shape("trajectory world_from_body", self.world_from_body, (n, 4, 4))
        _check_finite("trajectory world_from_body", self.world_from_body)
        for name in ("velocity", "gyro_bias", "accel_bias"):
            value = getattr(self, name)
            if value is not None:
                _check_shape(f"trajectory {name}", value, (n, 3))

    def __len__(self) -> int:
        return len(self.timestamps)

    @property
    def positions(self) -> np.ndarray:
        """(N, 3) body origins in world, metres."""
        return self.world_from_body[:, :3, 3]

    @property
    def position_only(self) -> bool:
        """True when only positions (of `point_in_body`) are known."""
        return self.point_in_body is not None

    @property
    def path_length_m(self) -> float:
        return float(np.linalg.norm(np.diff(self.positions, axis=0), axis=1).sum())

    def subset(self, rows: np.ndarray) -> Trajectory:
        """The rows `rows` (indices or a boolean mask), in order."""

        def pick(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else a[rows]

        return Trajectory(
            self.timestamps[rows],
            self.world_from_body[rows],
            pick(self.velocity),
            pick(self.gyro_bias),
            pick(self.accel_bias),
            self.point_in_body,
        )

    def between(self, t0: float, t1: float) -> Trajectory:
        """The rows with t0 <= t <= t1."""
        return self.subset(
            np.flatnonzero((self.timestamps >= t0) & (self.timestamps <= t1))
        )


@dataclass(frozen=True)
class Sequence:
    """Everything recorded in one sequence folder."""

    name: str
    root: Path  # the path the sequence was read from
    imu: ImuSamples
    cameras: tuple[CameraCalibration, ...]
    images: tuple[ImageStream, ...]  # one per camera, same order
    ground_truth: Trajectory | None = None
    noise: ImuNoiseModel | None = None  # the IMU noise the source states, if any
    frames_without_imu: int = 0
    """cam0 frames dropped at load because the IMU does not cover their time."""
    td_s: float | None = None
    """Camera-IMU clock offset the source states, t_imu = t_cam + td (Kalibr's
    `timeshift_cam_imu` of cam0), seconds; None when it states none."""
    readout_s: float | None = None
    """Rolling-shutter readout time of cam0 the source states (first row to last,
    seconds; `rolling_shutter_readout_s` in its sensor.yaml); None when it states
    none. Each camera's full statement is its `CameraCalibration.shutter`."""

    def __post_init__(self) -> None:
        if len(self.cameras) != len(self.images):
            raise InputError(
                f"{self.name}: {len(self.cameras)} cameras, {len(self.images)} streams"
            )

    @property
    def is_stereo(self) -> bool:
        return len(self.cameras) >= 2


class FrameStatus(int, Enum):
    """Why a frame has (or lacks) observations."""

    OK = 0
    MISSING = 1  # image file unreadable
    BLANK = 2  # (nearly) uniform image: lens cap, dark
    SATURATED = 3  # mostly white
    SKIPPED = 4  # not tracked: slow motion (the frontend's `skip`)


@dataclass(frozen=True)
class Tracks:
    """Flat table of feature observations (one row per track, frame and camera).

    File format `tracks.npz`: one array per field below, same names. Pixels are
    distorted image coordinates (OpenCV, pixel centres at integers); `xy` are the
    undistorted normalized coordinates (z = 1) of the same observation.
    """

    frame_timestamps: np.ndarray  # (F,) float64, seconds
    frame_idx: np.ndarray  # (M,) int64, index into frame_timestamps
    track_id: np.ndarray  # (M,) int64
    uv: np.ndarray  # (M, 2) float64, pixels
    camera: np.ndarray | None = None  # (M,) int64, 0 = cam0 (left), 1 = cam1 (right)
    xy: np.ndarray | None = None  # (M, 2) float64, normalized image coordinates
    keyframe: np.ndarray | None = None  # (F,) bool
    frame_status: np.ndarray | None = None  # (F,) int64 FrameStatus values

    def __post_init__(self) -> None:
        m = len(self.frame_idx)
        f = len(self.frame_timestamps)
        _check_shape("tracks frame_timestamps", self.frame_timestamps, (None,))
        _check_shape("tracks frame_idx", self.frame_idx, (m,))
        _check_shape("tracks track_id", self.track_id, (m,))
        _check_shape("tracks uv", self.uv, (m, 2))
        if self.camera is not None:
            _check_shape("tracks camera", self.camera, (m,))
        if self.xy is not None:
            _check_shape("tracks xy", self.xy, (m, 2))
        if self.keyframe is not None:
            _check_shape("tracks keyframe", self.keyframe, (f,))
        if self.frame_status is not None:
            _check_shape("tracks frame_status", self.frame_status, (f,))
        if m and (self.frame_idx.min() < 0 or self.frame_idx.max() >= f):
            raise InputError(f"tracks frame_idx outside 0..{f - 1}")

    def __len__(self) -> int:
        return len(self.frame_idx)

    def cameras(self) -> np.ndarray:
        """(M,) camera index of each row (all 0 for mono tables)."""
        return self.camera if self.camera is not None else np.zeros(len(self), np.int64)

    def save(self, path: Path) -> None:
        """Write `tracks.npz` atomically (np.load reads it)."""
        with npz_file(path) as zf:
            for name, array in self.__dict__.items():
                if array is not None:
                    npz_array(zf, name, array)

    @classmethod
    def load(cls, path: Path) -> Tracks:
        """Read a `tracks.npz` written by `save`."""
        path = Path(path)
        if not path.is_file():
            raise MissingInputError(f"{path}: tracks file not found")
        with np.load(path) as data:
            fields = {k: data[k] for k in data.files}
        unknown = set(fields) - set(cls.__dataclass_fields__)
        if unknown or "frame_idx" not in fields:
            raise InputError(f"{path}: not a tracks file (fields {sorted(fields)})")
        return cls(**fields)
