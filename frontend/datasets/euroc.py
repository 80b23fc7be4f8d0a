"""EuRoC / ASL folder layout (also TUM-VI): read and write `mav0/`."""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import numpy as np
import yaml

from ..clock import check_td, shutter_from_fields
from ..errors import InputError, MissingInputError
from ..geometry import inverse, make_pose
from ..noise import ImuNoiseModel
from ..paths import checked_name
from ..types import (
    CameraCalibration,
    CameraModel,
    DistortionModel,
    ImageStream,
    ImuSamples,
    Sequence,
    Trajectory,
)
from . import tumvi
from .checks import check_sequence
from .csvio import (
    check_increasing,
    check_nonnegative,
    read_numeric_csv,
    rotations_from_rows,
)
from .device import load_device
from .euroc_write import (  # noqa: F401  (the writers, re-exported)
    write_camera_yaml,
    write_ground_truth,
    write_image_list,
    write_imu,
    write_imu_yaml,
    write_png,
)
from .kalibr import as_number, noise_from_densities, numbers, read_kalibr_yaml
from .registry import register_reader

logger = logging.getLogger(__name__)

GROUND_TRUTH_DIRS = (
    "state_groundtruth_estimate0",
    "groundtruth",
    "mocap0",  # TUM-VI
    "vicon0",
    "leica0",  # positions only
)


class _OpenCvYamlLoader(yaml.SafeLoader):
    """SafeLoader that also accepts OpenCV's `!!opencv-matrix` tag."""


def _opencv_matrix(loader: yaml.SafeLoader, node: yaml.Node) -> dict:
    return loader.construct_mapping(node, deep=True)  # type: ignore[arg-type]


_OpenCvYamlLoader.add_constructor("tag:yaml.org,2002:opencv-matrix", _opencv_matrix)


def read_sensor_yaml(path: Path) -> dict:
    """Parse a Kalibr/EuRoC `sensor.yaml`, including OpenCV's `%YAML:1.0` header."""
    return read_kalibr_yaml(path, _OpenCvYamlLoader, "a mapping of sensor fields")


def _matrix4(path: Path, value: object) -> np.ndarray:
    data = value.get("data") if isinstance(value, dict) else value
    try:
        m = np.asarray(data, dtype=float).reshape(4, 4)
    except (TypeError, ValueError):
        raise InputError(f"{path}: T_BS must hold 16 numbers, got {data!r}") from None
    return m


_ASL_DISTORTIONS = {
    "none": DistortionModel.NONE,
    "radial-tangential": DistortionModel.RADTAN,
    "radtan": DistortionModel.RADTAN,
    "equidistant": DistortionModel.EQUIDISTANT,
    "equi": DistortionModel.EQUIDISTANT,
    "fisheye": DistortionModel.EQUIDISTANT,
}
"""`distortion_model` names of ASL `sensor.yaml` files (EuRoC, TUM-VI, Kalibr)."""


def read_camera_calibration(path: Path, name: str) -> CameraCalibration:
    """Camera intrinsics, distortion and `body_from_cam` from `camN/sensor.yaml`.
    Pinhole cameras only (`camera_model`), with radial-tangential, equidistant or no
    distortion."""
    data = read_sensor_yaml(path)
    camera = str(data.get("camera_model", "pinhole"))
    if camera.lower() != "pinhole":
        raise InputError(
            f"{path}: camera_model {camera!r} is not supported; mobivio reads pinhole"
            " cameras (radial-tangential or equidistant distortion): recalibrate"
            " with Kalibr's --models pinhole-radtan or pinhole-equi"
        )
    distortion = str(data.get("distortion_model", "none"))
    if distortion.lower() not in _ASL_DISTORTIONS:
        raise InputError(
            f"{path}: distortion_model {distortion!r} is not supported; use one of"
            f" {', '.join(_ASL_DISTORTIONS)}"
        )
    for key in ("resolution", "intrinsics", "T_BS"):
        if key not in data:
            raise InputError(f"{path}: missing field {key!r}")
    width, height = numbers(path, "resolution", data["resolution"], 2)
    intrinsics = numbers(path, "intrinsics [fu, fv, cu, cv]", data["intrinsics"], 4)
    model = _ASL_DISTORTIONS[distortion.lower()]
    coeffs = data.get("distortion_coefficients", [0.0] * 4)
    if model is DistortionModel.NONE and coeffs is None:
        coeffs = [0.0] * 4
    coeffs = numbers(path, "distortion_coefficients", coeffs, 4)
    try:
        cam = CameraModel.from_intrinsics(
            int(width), int(height), intrinsics, model, coeffs
        )
        rate = float(data.get("rate_hz", 0.0))
    except (TypeError, ValueError) as exc:
        raise InputError(f"{path}: {exc}") from None
    shutter = shutter_from_fields(
        data.get("rolling_shutter_readout_s"),
        data.get("rolling_shutter_stamp"),
        data.get("exposure_s"),
        str(path),
    )
    return CameraCalibration(name, cam, _matrix4(path, data["T_BS"]), rate, shutter)


def read_imu(path: Path) -> ImuSamples:
    """`imu0/data.csv`: ns, gyro xyz (rad/s), accel xyz (m/s^2)."""
    ns, values = read_numeric_csv(path, 7, int_first_column=True)
    check_increasing(path, ns)
    check_nonnegative(path, ns)
    return ImuSamples(ns * 1e-9, values[:, 0:3].copy(), values[:, 3:6].copy())


def read_ground_truth(path: Path) -> Trajectory:
    """EuRoC ground truth CSV: ns, p, q wxyz [, v, gyro bias, accel bias]."""
    with open(path, encoding="utf-8") as f:
        lines = (ln for ln in f if ln.strip() and not ln.startswith("#"))
        first = next(lines, "")
    num_cols = len(first.split(","))
    if num_cols not in (8, 11, 17):
        raise InputError(
            f"{path}: {num_cols} columns; expected 8 (t, p, q), 11 (+ velocity) "
            "or 17 (+ gyro and accel bias)"
        )
    ns, values = read_numeric_csv(path, num_cols, int_first_column=True)
    check_increasing(path, ns)
    check_nonnegative(path, ns)
    world_from_body = make_pose(
        rotations_from_rows(path, values[:, 3:7]), values[:, 0:3]
    )
    extra = {}
    if num_cols >= 11:
        extra["velocity"] = values[:, 7:10].copy()
    if num_cols == 17:
        extra["gyro_bias"] = values[:, 10:13].copy()
        extra["accel_bias"] = values[:, 13:16].copy()
    return Trajectory(ns * 1e-9, world_from_body, **extra)


def _body_from_sensor(folder: Path) -> np.ndarray:
    """`T_BS` of `folder/sensor.yaml` (identity when the file is absent)."""
    path = folder / "sensor.yaml"
    if not path.is_file():
        return np.eye(4)
    data = read_sensor_yaml(path)
    return _matrix4(path, data["T_BS"]) if "T_BS" in data else np.eye(4)


def read_leica(path: Path, body_from_prism: np.ndarray) -> Trajectory:
    """`leica0/data.csv`: ns, prism position (m); positions only."""
    ns, values = read_numeric_csv(path, 4, int_first_column=True)
    check_increasing(path, ns)
    n = len(ns)
    return Trajectory(
        ns * 1e-9,
        make_pose(np.broadcast_to(np.eye(3), (n, 3, 3)), values[:, 0:3]),
        point_in_body=body_from_prism[:3, 3].copy(),
    )


def read_ground_truth_dir(folder: Path) -> Trajectory:
    """A ground-truth folder: `state_groundtruth_estimate0`/`mocap0` (body poses),
    `vicon0` (marker poses, brought to the body by its `T_BS`), `leica0` (prism
    positions only)."""
    path = folder / "data.csv"
    body_from_sensor = _body_from_sensor(folder)
    if folder.name == "leica0":
        return read_leica(path, body_from_sensor)
    traj = read_ground_truth(path)
    if np.allclose(body_from_sensor, np.eye(4)):
        return traj
    if traj.velocity is not None and np.linalg.norm(body_from_sensor[:3, 3]) > 0:
        raise InputError(
            f"{folder / 'sensor.yaml'}: T_BS has a lever arm but {path} has"
            " velocities: moving them to the body is not supported; remove one"
        )
    sensor_from_body = inverse(body_from_sensor)  # world_from_body = w_f_s @ s_f_b
    return dataclasses.replace(
        traj, world_from_body=traj.world_from_body @ sensor_from_body
    )


def read_image_stream(cam_dir: Path) -> ImageStream:
    """`camN/data.csv` + `camN/data/`; listed images that do not exist are skipped."""
    csv_path = cam_dir / "data.csv"
    if not csv_path.is_file():
        raise MissingInputError(f"{csv_path}: file not found")
    ns_list, names = [], []
    with open(csv_path, encoding="utf-8") as f:
        for lineno, line in enumerate(f, start=1):
            if not line.strip() or line.startswith("#"):
                continue
            fields = [x.strip() for x in line.split(",")]
            if len(fields) != 2 or not fields[0].isdigit():
                raise InputError(
                    f"{csv_path}: line {lineno}: expected 'timestamp_ns,filename', got "
                    f"{line.strip()!r}"
                )
            ns_list.append(int(fields[0]))
            names.append(checked_name(fields[1], f"{csv_path}: line {lineno}"))
    ns = np.array(ns_list, dtype=np.int64)
    if np.any(
        np.diff(ns) <= 0
    ):  # out of order or duplicated rows: sort, keep the first
        order = np.argsort(ns, kind="stable")
        keep = np.r_[True, np.diff(ns[order]) > 0]
        logger.warning(
            "%s: image rows out of order (%d) or duplicated (%d); sorted by timestamp",
            csv_path,
            int(np.sum(np.diff(ns) < 0)),
            int((~keep).sum()),
        )
        ns, names = ns[order][keep], [names[i] for i in order[keep]]
    paths = [cam_dir / "data" / n for n in names]
    exists = np.array([p.is_file() for p in paths], dtype=bool)
    if not exists.all():
        missing = [p.name for p, e in zip(paths, exists, strict=True) if not e]
        logger.warning(
            "%s: %d listed images are missing and skipped (first: %s)",
            csv_path,
            len(missing),
            missing[0],
        )
    kept = [p for p, e in zip(paths, exists, strict=True) if e]
    return ImageStream(cam_dir.name, ns[exists] * 1e-9, tuple(kept))


def is_asl(root: Path) -> bool:
    """True for an ASL folder: `root/mav0/` or `root` itself being `mav0`."""
    root = Path(root)
    return (root / "mav0").is_dir() or (root.name == "mav0" and root.is_dir())


def asl_dir(root: Path) -> Path:
    """The `mav0` folder of a sequence folder (which may be `mav0` itself)."""
    root = Path(root)
    return (
        root if root.name == "mav0" and not (root / "mav0").is_dir() else root / "mav0"
    )


def read_imu_noise(root: Path) -> ImuNoiseModel | None:
    """The IMU noise a sequence states: `device.yaml` beside `mav0/` (written by
    `mobivio simulate` and `mobivio import`), else Kalibr-style densities in
    `imu0/sensor.yaml`, else TUM-VI's `dso/imu_config.yaml`."""
    root = Path(root)
    if (root / "device.yaml").is_file():
        return load_device(root / "device.yaml")
    path = asl_dir(root) / "imu0" / "sensor.yaml"
    if not path.is_file():
        return tumvi.dso_noise(root)
    data = read_sensor_yaml(path)
    if not any(k in data for k in SENSOR_NOISE_KEYS):
        return tumvi.dso_noise(root)  # None: a device file must name the noise
    return sensor_yaml_noise(path, data, f"{root.name} imu0")


SENSOR_NOISE_KEYS = (
    "rate_hz",
    "accelerometer_noise_density",
    "gyroscope_noise_density",
    "accelerometer_random_walk",
    "gyroscope_random_walk",
)


def sensor_yaml_noise(path: Path, data: dict, name: str) -> ImuNoiseModel:
    """The noise of an ASL `imu0/sensor.yaml` mapping (Kalibr's four continuous
    values with `rate_hz`); InputError naming the missing or bad key."""
    keys = SENSOR_NOISE_KEYS
    missing = [k for k in keys if k not in data]
    if missing:
        raise InputError(
            f"{path}: missing {missing[0]} (the other noise values are given); add"
            " it, or pass --set noise.device=NAME"
        )
    try:
        return noise_from_densities(name, data["rate_hz"], data)
    except (TypeError, ValueError) as exc:  # a non-numeric or out-of-range value
        key = next((k for k in keys if not _positive(data[k])), "a noise value")
        raise InputError(
            f"{path}: {key} must be a positive number ({exc}); or pass"
            " --set noise.device=NAME"
        ) from None


def _positive(value: object) -> bool:
    try:
        return float(value) > 0  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return False


def check_imu_is_body(imu_dir: Path) -> None:
    """The body frame is the IMU frame (cameras' and ground truth's `T_BS` are
    relative to it): refuse an `imu0/sensor.yaml` whose `T_BS` says otherwise."""
    body_from_imu = _body_from_sensor(imu_dir)
    if not np.allclose(body_from_imu, np.eye(4), atol=1e-9):
        raise InputError(
            f"{imu_dir / 'sensor.yaml'}: T_BS is not the identity; mobivio's body"
            " frame is the IMU's: re-express the cameras' and ground truth's T_BS"
            " relative to the IMU and set imu0's T_BS to the identity"
        )


def load_sequence(root: Path) -> Sequence:
    """Load an ASL folder (`root/mav0/...` or `root` itself being `mav0`)."""
    root = Path(root)
    if not root.is_dir():
        raise MissingInputError(f"{root}: sequence folder not found")
    mav0 = asl_dir(root)
    if not (mav0 / "imu0").is_dir():
        raise MissingInputError(
            f"{root}: no mav0/imu0 folder; a sequence must use the EuRoC ASL layout"
        )
    imu = read_imu(mav0 / "imu0" / "data.csv")
    check_imu_is_body(mav0 / "imu0")
    cam_dirs = sorted(p for p in mav0.glob("cam[0-9]") if p.is_dir())
    images = tuple(read_image_stream(d) for d in cam_dirs)
    seq_root = root if mav0 != root else root.parent
    cameras, td_s, readout_s = _cameras(seq_root, cam_dirs, images)
    ground_truth = read_ground_truth_of(root)
    name = root.name if root.name != "mav0" else root.parent.name
    noise = read_imu_noise(seq_root)
    return check_sequence(
        Sequence(
            name,
            root,
            imu,
            cameras,
            images,
            ground_truth,
            noise,
            td_s=td_s,
            readout_s=readout_s,
        )
    )


def _cameras(
    seq_root: Path, cam_dirs: list[Path], images: tuple[ImageStream, ...]
) -> tuple[tuple[CameraCalibration, ...], float | None, float | None]:
    """Each camera's `sensor.yaml`; TUM-VI ships none: its `dso/camchain.yaml`.
    Also cam0's `timeshift_cam_imu` (t_imu = t_cam + td) and
    `rolling_shutter_readout_s`, if stated."""
    if cam_dirs and not (cam_dirs[0] / "sensor.yaml").is_file():
        if tumvi.has_dso_calibration(seq_root):
            rates = [_rate_hz(s.timestamps) for s in images]
            cams, td = tumvi.dso_cameras(seq_root, [d.name for d in cam_dirs], rates)
            return cams, td, None
        raise MissingInputError(
            f"{cam_dirs[0] / 'sensor.yaml'}: file not found (and no TUM-VI"
            f" {seq_root / tumvi.CAMCHAIN}); add the calibration, or import the"
            " recording with mobivio import --calib CAMCHAIN_YAML"
        )
    cameras = tuple(
        read_camera_calibration(d / "sensor.yaml", d.name) for d in cam_dirs
    )
    td_s = readout_s = None
    if cam_dirs:
        path = cam_dirs[0] / "sensor.yaml"
        sensor = read_sensor_yaml(path)
        shift = sensor.get("timeshift_cam_imu")
        if shift is not None:
            value = as_number(shift)
            td_s = check_td(
                value if value is not None else float("nan"),
                str(path),
                "timeshift_cam_imu",
            )
        if cameras[0].shutter is not None:
            readout_s = cameras[0].shutter.readout_s
    return cameras, td_s, readout_s


def _rate_hz(t: np.ndarray) -> float:
    return float((len(t) - 1) / (t[-1] - t[0])) if len(t) > 1 else 0.0


def read_ground_truth_of(root: Path) -> Trajectory | None:
    """The ground truth of an ASL folder, without reading images or IMU."""
    mav0 = asl_dir(root)
    for name in GROUND_TRUTH_DIRS:
        if (mav0 / name / "data.csv").is_file():
            return read_ground_truth_dir(mav0 / name)
    return None


register_reader(
    "euroc",
    is_asl,
    load_sequence,
    "EuRoC/ASL folder with mav0/imu0, mav0/camN (also TUM-VI)",
)
