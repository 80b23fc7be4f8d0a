"""Continuous-time body motion: quintic splines whose exact derivatives give the IMU.

Position and orientation are quintic interpolating splines over a uniform grid.
The orientation spline runs through sign-continuous quaternion components and is
normalized on evaluation; angular velocity is the exact derivative of that
normalized quaternion, so an IMU sampled from it integrates back to the poses.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import make_interp_spline
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation, Slerp

from ..geometry import make_pose, matrix_from_quat_wxyz, quat_wxyz_from_matrix
from ..types import Trajectory

GRAVITY_W = np.array([0.0, 0.0, -9.81])  # m/s^2, world z up


@dataclass(frozen=True)
class MotionState:
    """Kinematics at times t, all stacked."""

    world_from_body: np.ndarray  # (N, 4, 4)
    velocity: np.ndarray  # (N, 3) m/s, world
    accel_world: np.ndarray  # (N, 3) m/s^2, world (kinematic, gravity excluded)
    gyro: np.ndarray  # (N, 3) rad/s, body frame angular velocity
    specific_force: np.ndarray  # (N, 3) m/s^2, body frame, gravity included


class SplineMotion:
    """Smooth motion over [t_start, t_end] (relative seconds)."""

    def __init__(self, t: np.ndarray, positions: np.ndarray, quat_wxyz: np.ndarray):
        q = np.array(quat_wxyz, dtype=float)
        for i in range(
            1, len(q)
        ):  # q and -q are the same rotation: keep the path continuous
            if np.dot(q[i], q[i - 1]) < 0:
                q[i] = -q[i]
        self._t_range = (float(t[0]), float(t[-1]))
        self._pos = make_interp_spline(t, positions, k=5)
        self._quat = make_interp_spline(t, q, k=5)
        self._shift = 0.0
        self._offset = np.zeros(3)

    @property
    def t_start(self) -> float:
        return self._t_range[0] - self._shift

    @property
    def t_end(self) -> float:
        return self._t_range[1] - self._shift

    def moved(
        self, shift_s: float = 0.0, offset_m: np.ndarray | None = None
    ) -> SplineMotion:
        """The same motion starting `shift_s` later on its clock, translated by
        `offset_m`."""
        out = copy.copy(self)
        out._shift = self._shift + shift_s
        out._offset = self._offset + (np.zeros(3) if offset_m is None else offset_m)
        return out

    def state(self, t: np.ndarray, gravity_w: np.ndarray = GRAVITY_W) -> MotionState:
        t = np.asarray(t, float)
        if t.min() < self.t_start - 1e-9 or t.max() > self.t_end + 1e-9:
            raise ValueError(f"motion defined on [{self.t_start}, {self.t_end}] only")
        t = t + self._shift
        p, v, a = self._pos(t) + self._offset, self._pos(t, 1), self._pos(t, 2)
        u, du = self._quat(t), self._quat(t, 1)
        norm = np.linalg.norm(u, axis=1, keepdims=True)
        q = u / norm
        dq = (du - q * np.sum(q * du, axis=1, keepdims=True)) / norm
        w, vec = q[:, :1], q[:, 1:]
        dw, dvec = dq[:, :1], dq[:, 1:]
        # q_dot = 1/2 q (x) (0, omega_body)  =>  omega_body = 2 vec(conj(q) (x) q_dot)
        gyro = 2.0 * (w * dvec - dw * vec - np.cross(vec, dvec))
        R = matrix_from_quat_wxyz(q)
        specific_force = np.einsum("nji,nj->ni", R, a - gravity_w)
        return MotionState(make_pose(R, p), v, a, gyro, specific_force)

    def trajectory(self, t: np.ndarray, t_offset: float = 0.0) -> Trajectory:
        """Poses and velocities at relative times t, stamped t + t_offset."""
        s = self.state(t)
        return Trajectory(
            np.asarray(t) + t_offset, s.world_from_body, velocity=s.velocity
        )


def motion_from_poses(
    t: np.ndarray,
    world_from_body: np.ndarray,
    smoothing_s: float,
    rate_hz: float = 100.0,
) -> SplineMotion:
    """Fit a SplineMotion to sampled poses, Gaussian-smoothed over `smoothing_s`.

    Real trajectories (Vicon, SLAM output) are noisy; differentiating them twice gives
    unrealistic accelerations, so they are resampled on a uniform grid and smoothed.
    """
    t = np.asarray(t, float)
    grid = np.arange(t[0], t[-1], 1.0 / rate_hz)
    positions = np.stack(
        [np.interp(grid, t, world_from_body[:, i, 3]) for i in range(3)], 1
    )
    rotations = Slerp(t, Rotation.from_matrix(world_from_body[:, :3, :3]))(grid)
    q = quat_wxyz_from_matrix(rotations.as_matrix())
    for i in range(1, len(q)):
        if np.dot(q[i], q[i - 1]) < 0:
            q[i] = -q[i]
    if smoothing_s > 0:
        sigma = smoothing_s * rate_hz
        positions = gaussian_filter1d(positions, sigma, axis=0, mode="nearest")
        q = gaussian_filter1d(q, sigma, axis=0, mode="nearest")
        q /= np.linalg.norm(q, axis=1, keepdims=True)
    return SplineMotion(grid - grid[0], positions, q)
