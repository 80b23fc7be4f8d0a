"""Small SE(3)/SO(3) helpers over stacked arrays; quaternions only at I/O boundaries;
the geometry of a calibrated stereo pair (`StereoRig`, `triangulate`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .errors import InputError

if TYPE_CHECKING:
    from .types import CameraCalibration


def _rotation():
    """scipy's Rotation, imported when first needed: importing scipy.spatial takes
    ~0.4 s, which every frontend child process paid before its first frame."""
    from scipy.spatial.transform import Rotation

    return Rotation


def make_pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Stack rotations (..., 3, 3) and translations (..., 3) into (..., 4, 4) poses."""
    R = np.asarray(R, float)
    out = np.zeros(R.shape[:-2] + (4, 4))
    out[..., :3, :3] = R
    out[..., :3, 3] = t
    out[..., 3, 3] = 1.0
    return out


def inverse(b_from_a: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms (..., 4, 4)."""
    R = b_from_a[..., :3, :3]
    t = b_from_a[..., :3, 3]
    Rt = np.swapaxes(R, -1, -2)
    return make_pose(Rt, -np.einsum("...ij,...j->...i", Rt, t))


def matrix_from_quat_wxyz(quat_wxyz: np.ndarray) -> np.ndarray:
    """(N, 4) w, x, y, z -> (N, 3, 3); the quaternion need not be normalized."""
    q = np.asarray(quat_wxyz, float)
    norm = np.linalg.norm(q, axis=-1)
    bad = ~np.isfinite(norm) | (norm < 1e-6)
    if np.any(bad):
        i = int(np.flatnonzero(np.ravel(bad))[0])
        raise InputError(f"quaternion {i} has zero or non-finite norm")
    return _rotation().from_quat(q[..., [1, 2, 3, 0]]).as_matrix()


def quat_wxyz_from_matrix(R: np.ndarray) -> np.ndarray:
    """(N, 3, 3) -> (N, 4) w, x, y, z with w >= 0."""
    q = _rotation().from_matrix(R).as_quat()[..., [3, 0, 1, 2]]
    return np.where(q[..., :1] < 0, -q, q)


def exp_so3(rotvec: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) in rad -> rotation matrices (..., 3, 3)."""
    return _rotation().from_rotvec(rotvec).as_matrix()


def exp_one(rotvec: np.ndarray) -> np.ndarray:
    """exp_so3 of one rotation vector (3,) by Rodrigues' formula in scalar arithmetic
    (~4 us; scipy's Rotation costs ~50 us a call)."""
    x, y, z = (float(v) for v in rotvec)
    tt = x * x + y * y + z * z
    if tt < 1e-8:  # Taylor to the angle's 4th power: below 1e-16
        a, b = 1.0 - tt / 6.0, 0.5 - tt / 24.0
    else:
        th = math.sqrt(tt)
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / tt
    return np.array(
        [
            [1.0 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y],
            [b * x * y + a * z, 1.0 - b * (x * x + z * z), b * y * z - a * x],
            [b * x * z - a * y, b * y * z + a * x, 1.0 - b * (x * x + y * y)],
        ]
    )


def _log_one(R: np.ndarray) -> np.ndarray:
    """log_so3 of one (3, 3) matrix in scalar arithmetic (the frontend calls it a
    few times a frame: scipy's Rotation costs ~0.2 ms a call, this ~5 us)."""
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()
    tr = a + e + i
    k = max(range(4), key=(tr, a, e, i).__getitem__)
    if k == 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        x, y, z, w = (h - f) / s, (c - g) / s, (d - b) / s, 0.25 * s
    elif k == 1:
        s = 2.0 * math.sqrt(1.0 + a - e - i)
        x, y, z, w = 0.25 * s, (d + b) / s, (c + g) / s, (h - f) / s
    elif k == 2:
        s = 2.0 * math.sqrt(1.0 + e - a - i)
        x, y, z, w = (d + b) / s, 0.25 * s, (h + f) / s, (c - g) / s
    else:
        s = 2.0 * math.sqrt(1.0 + i - a - e)
        x, y, z, w = (c + g) / s, (h + f) / s, 0.25 * s, (d - b) / s
    if w < 0:
        x, y, z, w = -x, -y, -z, -w
    n = math.sqrt(x * x + y * y + z * z)
    norm = math.sqrt(n * n + w * w)
    scale = (2.0 if n < 1e-8 else 2.0 * math.atan2(n, w) / n) / norm
    return np.array([x * scale, y * scale, z * scale])


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> rotation vectors (..., 3) in rad, angle in
    [0, pi] (one matrix in scalar arithmetic, a stack by scipy)."""
    R = np.asarray(R, float)
    if R.shape == (3, 3):
        return _log_one(R)
    return _rotation().from_matrix(R).as_rotvec()


def skew(w: np.ndarray) -> np.ndarray:
    """(3,) -> (3, 3) cross-product matrix."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def gravity_aligned_rotation(mean_specific_force: np.ndarray) -> np.ndarray:
    """world_from_body rotation with body `f` mapped to world +z (yaw = 0)."""
    f = mean_specific_force / np.linalg.norm(mean_specific_force)
    z = np.array([0.0, 0.0, 1.0])
    v, c = np.cross(f, z), float(f @ z)
    if np.linalg.norm(v) < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx * (1 / (1 + c))


# --- stereo pairs -----------------------------------------------------------------


@dataclass(frozen=True)
class StereoRig:
    """Geometry of a calibrated pair."""

    left: CameraCalibration
    right: CameraCalibration
    right_from_left: np.ndarray  # (4, 4)
    essential: np.ndarray  # (3, 3), x_right^T E x_left = 0 in normalized coordinates

    @classmethod
    def from_calibrations(
        cls, left: CameraCalibration, right: CameraCalibration
    ) -> StereoRig:
        right_from_left = inverse(right.body_from_cam) @ left.body_from_cam
        R, t = right_from_left[:3, :3], right_from_left[:3, 3]
        return cls(left, right, right_from_left, skew(t) @ R)

    @property
    def baseline_m(self) -> float:
        return float(np.linalg.norm(self.right_from_left[:3, 3]))


def triangulate(
    rig: StereoRig, xy_left: np.ndarray, xy_right: np.ndarray
) -> np.ndarray:
    """(N, 3) points in the left camera frame (linear triangulation)."""
    import cv2  # this module stays numpy-only at import (see `_rotation`)

    P0 = np.hstack([np.eye(3), np.zeros((3, 1))])
    P1 = rig.right_from_left[:3, :]
    X = cv2.triangulatePoints(
        P0, P1, xy_left.T.astype(np.float64), xy_right.T.astype(np.float64)
    )
    return (X[:3] / X[3]).T
