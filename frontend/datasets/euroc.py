"""EuRoC / ASL folder layout (also TUM-VI): read and write `mav0/`."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import yaml

from ..errors import InputError, MissingInputError
from ..geometry import make_pose, quat_wxyz_from_matrix
from ..paths import checked_name
from ..safe_yaml import parse_yaml
from ..types import (
    CameraCalibration,
    CameraModel,
    ImageStream,
    ImuSamples,
    Sequence,
    Trajectory,
)
from .checks import check_sequence
from .csvio import (
    check_increasing,
    check_nonnegative,
    read_numeric_csv,
    rotations_from_rows,
)

logger = logging.getLogger(__name__)

GROUND_TRUTH_DIRS = ("state_groundtruth_estimate0", "groundtruth", "vicon0", "leica0")


class _OpenCvYamlLoader(yaml.SafeLoader):
    """SafeLoader that also accepts OpenCV's `!!opencv-matrix` tag."""


def _opencv_matrix(loader: yaml.SafeLoader, node: yaml.Node) -> dict:
    return loader.construct_mapping(node, deep=True)  # type: ignore[arg-type]


_OpenCvYamlLoader.add_constructor("tag:yaml.org,2002:opencv-matrix", _opencv_matrix)


def read_sensor_yaml(path: Path) -> dict:
    """Parse a Kalibr/EuRoC `sensor.yaml`, including OpenCV's `%YAML:1.0` header."""
    if not path.is_file():
        raise MissingInputError(f"{path}: file not found")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a UTF-8 text file") from None
    if text.startswith("%YAML:"):  # OpenCV writes a directive PyYAML rejects
        text = "\n" + text.split("\n", 1)[1] if "\n" in text else ""  # keep lines
    data = parse_yaml(text, str(path), _OpenCvYamlLoader)
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a mapping of sensor fields")
    return data


def _matrix4(path: Path, value: object) -> np.ndarray:
    data = value.get("data") if isinstance(value, dict) else value
    try:
        m = np.asarray(data, dtype=float).reshape(4, 4)
    except (TypeError, ValueError):
        raise InputError(f"{path}: T_BS must hold 16 numbers, got {data!r}") from None
    return m


def read_camera_calibration(path: Path, name: str) -> CameraCalibration:
    """Camera intrinsics, distortion and `body_from_cam` from `camN/sensor.yaml`."""
    data = read_sensor_yaml(path)
    try:
        width, height = data["resolution"]
        model = CameraModel.from_intrinsics(
            width,
            height,
            data["intrinsics"],
            _distortion_name(data.get("distortion_model", "none")),
            data.get("distortion_coefficients", [0.0] * 4),
        )
        return CameraCalibration(
            name, model, _matrix4(path, data["T_BS"]), float(data.get("rate_hz", 0.0))
        )
    except KeyError as exc:
        raise InputError(f"{path}: missing field {exc.args[0]!r}") from None
    except (TypeError, ValueError) as exc:
        raise InputError(f"{path}: {exc}") from None


def _distortion_name(name: str) -> str:
    aliases = {
        "radtan": "radial-tangential",
        "equi": "equidistant",
        "fisheye": "equidistant",
    }
    return aliases.get(name, name)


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


def load_sequence(root: Path) -> Sequence:
    """Load an ASL folder (`root/mav0/...` or `root` itself being `mav0`)."""
    root = Path(root)
    if not root.is_dir():
        raise MissingInputError(f"{root}: sequence folder not found")
    mav0 = root / "mav0" if (root / "mav0").is_dir() else root
    if not (mav0 / "imu0").is_dir():
        raise MissingInputError(
            f"{root}: no mav0/imu0 folder; a sequence must use the EuRoC ASL layout"
        )
    imu = read_imu(mav0 / "imu0" / "data.csv")
    cam_dirs = sorted(p for p in mav0.glob("cam[0-9]") if p.is_dir())
    cameras = tuple(
        read_camera_calibration(d / "sensor.yaml", d.name) for d in cam_dirs
    )
    images = tuple(read_image_stream(d) for d in cam_dirs)
    ground_truth = None
    for name in GROUND_TRUTH_DIRS:
        if (mav0 / name / "data.csv").is_file():
            ground_truth = read_ground_truth(mav0 / name / "data.csv")
            break
    name = root.name if root.name != "mav0" else root.parent.name
    return check_sequence(Sequence(name, root, imu, cameras, images, ground_truth))


# --- writing -------------------------------------------------------------------------


def _ns(t: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(t) * 1e9).astype(np.int64)


def _write_rows(path: Path, header: str, ns: np.ndarray, values: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8") as f:
        f.write(header + "\n")
        for stamp, row in zip(ns, values, strict=True):
            f.write(f"{stamp}," + ",".join(f"{x:.17g}" for x in row) + "\n")


def write_imu(path: Path, imu: ImuSamples, ns: np.ndarray | None = None) -> None:
    """Write `imu0/data.csv`; pass `ns` to keep exact nanosecond stamps."""
    header = (
        "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
        "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]"
    )
    stamps = _ns(imu.timestamps) if ns is None else ns
    _write_rows(path, header, stamps, np.hstack([imu.gyro, imu.accel]))


def write_ground_truth(
    path: Path, traj: Trajectory, ns: np.ndarray | None = None
) -> None:
    """Write the 17-column (or shorter, by what `traj` holds) EuRoC ground truth CSV."""
    n = len(traj)
    quat_wxyz = quat_wxyz_from_matrix(traj.world_from_body[:, :3, :3])
    cols = [traj.positions, quat_wxyz]
    header = "#timestamp," + ",".join(
        [f"p_RS_R_{c} [m]" for c in "xyz"] + [f"q_RS_{c} []" for c in "wxyz"]
    )
    if traj.velocity is not None:
        cols.append(traj.velocity)
        header += ",v_RS_R_x [m s^-1],v_RS_R_y [m s^-1],v_RS_R_z [m s^-1]"
        if traj.gyro_bias is not None and traj.accel_bias is not None:
            cols += [traj.gyro_bias, traj.accel_bias]
            header += (
                ",b_w_RS_S_x [rad s^-1],b_w_RS_S_y [rad s^-1],b_w_RS_S_z [rad s^-1]"
                ",b_a_RS_S_x [m s^-2],b_a_RS_S_y [m s^-2],b_a_RS_S_z [m s^-2]"
            )
    stamps = _ns(traj.timestamps) if ns is None else ns
    assert len(stamps) == n
    _write_rows(path, header, stamps, np.hstack(cols))


def _yaml_list(values: np.ndarray) -> str:
    return "[" + ", ".join(f"{float(x):.12g}" for x in np.ravel(values)) + "]"


def write_camera_yaml(path: Path, cam: CameraCalibration) -> None:
    """Write `camN/sensor.yaml` in the EuRoC/Kalibr layout (with the OpenCV header)."""
    m = cam.model
    text = (
        "%YAML:1.0\n"
        "sensor_type: camera\n"
        f"comment: {cam.name}\n"
        "T_BS:\n  cols: 4\n  rows: 4\n"
        f"  data: {_yaml_list(cam.body_from_cam)}\n"
        f"rate_hz: {cam.rate_hz:.12g}\n"
        f"resolution: [{m.width}, {m.height}]\n"
        "camera_model: pinhole\n"
        f"intrinsics: {_yaml_list(m.intrinsics)}  # fu, fv, cu, cv\n"
        f"distortion_model: {m.distortion_model.value}\n"
        f"distortion_coefficients: {_yaml_list(m.distortion_coeffs)}\n"
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")


def write_imu_yaml(path: Path, rate_hz: float, noise: dict[str, float]) -> None:
    """Write `imu0/sensor.yaml` with Kalibr-style scalar noise values."""
    lines = [
        "%YAML:1.0",
        "sensor_type: imu",
        "comment: mobivio",
        "T_BS:\n  cols: 4\n  rows: 4",
        f"  data: {_yaml_list(np.eye(4))}",
        f"rate_hz: {rate_hz:.12g}",
    ] + [f"{k}: {v:.6g}" for k, v in noise.items()]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def write_image_list(cam_dir: Path, ns: np.ndarray) -> list[Path]:
    """Write `camN/data.csv` and return the image paths to fill, named `<ns>.png`."""
    cam_dir.joinpath("data").mkdir(parents=True, exist_ok=True)
    with open(cam_dir / "data.csv", "w", encoding="utf-8") as f:
        f.write("#timestamp [ns],filename\n")
        for stamp in ns:
            f.write(f"{stamp},{stamp}.png\n")
    return [cam_dir / "data" / f"{stamp}.png" for stamp in ns]
