"""Small SE(3)/SO(3) helpers over stacked arrays; quaternions only at I/O boundaries."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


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
        from .errors import InputError

        i = int(np.flatnonzero(np.ravel(bad))[0])
        raise InputError(f"quaternion {i} has zero or non-finite norm")
    return Rotation.from_quat(q[..., [1, 2, 3, 0]]).as_matrix()


def quat_wxyz_from_matrix(R: np.ndarray) -> np.ndarray:
    """(N, 3, 3) -> (N, 4) w, x, y, z with w >= 0."""
    q = Rotation.from_matrix(R).as_quat()[..., [3, 0, 1, 2]]
    return np.where(q[..., :1] < 0, -q, q)


def exp_so3(rotvec: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) in rad -> rotation matrices (..., 3, 3)."""
    return Rotation.from_rotvec(rotvec).as_matrix()


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> rotation vectors (..., 3) in rad."""
    return Rotation.from_matrix(R).as_rotvec()


def skew(w: np.ndarray) -> np.ndarray:
    """(3,) -> (3, 3) cross-product matrix."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
