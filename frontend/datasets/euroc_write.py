"""EuRoC / ASL folder layout: write `mav0/` (IMU, ground truth, sensor files)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..clock import RollingShutter
from ..geometry import quat_wxyz_from_matrix
from ..types import CameraCalibration, ImuSamples, Trajectory

IMU_HEADER = (
    "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
    "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]"
)
"""Header of `imu0/data.csv`."""
POSE_HEADER = "#timestamp," + ",".join(
    [f"p_RS_R_{c} [m]" for c in "xyz"] + [f"q_RS_{c} []" for c in "wxyz"]
)
"""Header of an 8-column ground-truth CSV (ns, position, quaternion wxyz)."""


def write_png(path: Path, image: np.ndarray) -> None:
    """Write one image as PNG, stored (deflate level 0) and unfiltered: decoding a
    752x480 image takes ~0.3 ms, against ~1.9 ms for EuRoC's own stored files with
    per-row Average/Paeth filters and ~3.7 ms at level 1, where the sensor noise
    defeats deflate anyway (100 euroc_s0 images through cv2.imencode/imdecode,
    docs/log/2026-12-24-speed-sessions-7-21.md)."""
    import cv2

    params = [
        cv2.IMWRITE_PNG_COMPRESSION,
        0,
        cv2.IMWRITE_PNG_FILTER,
        cv2.IMWRITE_PNG_FILTER_NONE,
    ]
    if not cv2.imwrite(str(path), image, params):
        raise OSError(f"{path}: could not write the image")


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
    stamps = _ns(imu.timestamps) if ns is None else ns
    _write_rows(path, IMU_HEADER, stamps, np.hstack([imu.gyro, imu.accel]))


def write_ground_truth(
    path: Path, traj: Trajectory, ns: np.ndarray | None = None
) -> None:
    """Write the 17-column (or shorter, by what `traj` holds) EuRoC ground truth CSV."""
    n = len(traj)
    quat_wxyz = quat_wxyz_from_matrix(traj.world_from_body[:, :3, :3])
    cols = [traj.positions, quat_wxyz]
    header = POSE_HEADER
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


def write_camera_yaml(
    path: Path,
    cam: CameraCalibration,
    td_s: float | None = None,
    readout_s: float | None = None,
    extra: dict[str, str] | None = None,
) -> None:
    """Write `camN/sensor.yaml` in the EuRoC/Kalibr layout (with the OpenCV header);
    `td_s` (t_imu = t_cam + td) is kept as Kalibr's `timeshift_cam_imu`, a rolling
    shutter (`cam.shutter`, or `readout_s` with a middle-row stamp) as
    `rolling_shutter_readout_s`, `rolling_shutter_stamp` and `exposure_s`; `extra`
    lines (`key: value`, values already YAML text) are appended (readers ignore keys
    they do not know)."""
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
    if td_s is not None:
        text += f"timeshift_cam_imu: {td_s:.17g}  # s, t_imu = t_cam + td\n"
    shutter = cam.shutter or (RollingShutter(readout_s) if readout_s else None)
    if shutter is not None and shutter.readout_s > 0:
        text += (
            f"rolling_shutter_readout_s: {shutter.readout_s:.9g}  # first row to last\n"
            f"rolling_shutter_stamp: {shutter.stamp}  # what the stamp names\n"
        )
        if shutter.exposure_s > 0:
            text += f"exposure_s: {shutter.exposure_s:.9g}\n"
    for key, value in (extra or {}).items():
        text += f"{key}: {value}\n"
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
