"""A camera turned in place (the motion a target-free camera-IMU calibration asks
for), as a TUM trajectory of the body for `motion.source: file`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..geometry import exp_so3, quat_wxyz_from_matrix

TABLET_ROT = np.diag([1.0, -1.0, -1.0])  # the simulator's default body_from_cam
TABLET_CAM_IN_BODY = np.array([0.05, 0.03, 0.0])


def turning_in_place(
    path: Path,
    kind: str,
    lever_m: float = 0.01,
    duration_s: float = 12.0,
    body_from_cam_rot: np.ndarray = TABLET_ROT,
    cam_in_body_m: np.ndarray = TABLET_CAM_IN_BODY,
    about_body: bool = False,
) -> None:
    """Write a TUM trajectory of the body whose camera turns about a point
    `lever_m` behind its centre (a phone turned in the hand), looking horizontally
    from (0, 0, 1.4): `all` about the three camera axes (15, 25, 12 deg at 0.45,
    0.62, 0.33 Hz), `pan` about the camera's y axis only (30 deg at 0.4 Hz). With
    `about_body` the body's origin is the point turned about (the camera then
    swings on its offset in the body, 5.8 cm for the tablet, plus `lever_m`)."""
    t = np.arange(0.0, duration_s, 0.005)
    world_from_cam0 = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])
    phi = np.zeros((len(t), 3))
    if kind == "all":
        f, ph = np.array([0.45, 0.62, 0.33]), np.array([0.3, 2.1, 4.0])
        phi = np.radians([15, 25, 12]) * np.sin(2 * np.pi * f * t[:, None] + ph)
    elif kind == "pan":
        phi[:, 1] = np.radians(30) * np.sin(2 * np.pi * 0.4 * t)
    else:
        raise ValueError(f"unknown turning motion {kind!r} (all, pan)")
    world_from_cam = world_from_cam0 @ exp_so3(phi)
    cam_pos = np.array([0.0, 0.0, 1.4]) + world_from_cam[:, :, 2] * lever_m
    world_from_body = world_from_cam @ body_from_cam_rot.T
    body_pos = cam_pos - (0.0 if about_body else world_from_body @ cam_in_body_m)
    q = quat_wxyz_from_matrix(world_from_body)
    rows = np.column_stack([t, body_pos, q[:, 1:], q[:, :1]])
    np.savetxt(path, rows, fmt="%.9f")


def turning_simulation(trajectory_name: str, td_s: float) -> dict:
    """The simulator overrides (on the `tablet` preset) of the calibration tests and
    benchmark: 6 s of the trajectory file `trajectory_name` (beside the overrides'
    file), a 200 Hz IMU, a small 30 Hz camera with images `-td_s` late and its written
    camera-IMU rotation 2 deg off per axis."""
    return {
        "duration_s": 6.0,
        "imu": {"device": "asus_tf201", "rate_hz": 200.0},
        "camera": {
            "rate_hz": 30.0,
            "width": 240,
            "height": 180,
            "intrinsics": [190.0, 190.0, 119.5, 89.5],
            "effects": {"td_s": td_s, "extrinsics_rotation_error_deg": 2.0},
        },
        "motion": {
            "source": "file",
            "trajectory_path": trajectory_name,
            "start_s": 1.0,
        },
    }
