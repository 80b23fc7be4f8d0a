"""Rolling-shutter correction of a frame's observations (VINS-Mono's model).

Each observation at sensor row v (the distorted pixel's row: rows are read out on
the sensor, not in the undistorted image) was exposed `RollingShutter.row_offset_s(v)`
after the frame's stamp (`frontend.clock`: first-row or middle-row stamps). Over so
short a time the feature moves at its image velocity u, so its position at the stamp
is xy - u * offset. u is the track's velocity from the camera's previous frame; a
track born in this frame has none, and takes the rotational flow the gyro predicts
(the translation part, which needs the depth, is left out). Both cameras of a rig are
corrected, each with its own shutter.

Approximations: constant image velocity over the readout, first-order velocities from
the previous frame, the raw gyro (no bias) for newborn tracks.
"""

from __future__ import annotations

import numpy as np

from frontend.camera import project
from frontend.clock import RollingShutter
from frontend.types import CameraCalibration, ImuSamples


def rotational_flow(xy: np.ndarray, omega_cam: np.ndarray) -> np.ndarray:
    """(N, 2) image velocity (normalized coordinates per second) of points at xy
    (N, 2) seen by a camera turning at omega_cam (3,) rad/s in its own frame."""
    x, y = xy[:, 0], xy[:, 1]
    wx, wy, wz = omega_cam
    return np.column_stack(
        [wx * x * y - wy * (1 + x * x) + wz * y, wx * (1 + y * y) - wy * x * y - wz * x]
    )


def sensor_rows(cam: CameraCalibration, xy: np.ndarray) -> np.ndarray:
    """(N,) sensor rows of normalized undistorted points xy (N, 2)."""
    points = np.column_stack([xy, np.ones(len(xy))])
    return project(cam.model, points)[:, 1]


class ShutterCorrection:
    """One camera's correction, frame after frame (keeps its previous frame)."""

    def __init__(
        self, cam: CameraCalibration, shutter: RollingShutter, imu: ImuSamples | None
    ):
        self.cam, self.shutter, self.imu = cam, shutter, imu
        self.R_cb = np.asarray(cam.body_from_cam, float)[:3, :3].T  # cam_from_body
        self.prev: tuple[float, np.ndarray, np.ndarray] | None = None

    def velocity(
        self, t_cam: float, t_imu: float, ids: np.ndarray, xy: np.ndarray
    ) -> np.ndarray:
        """(N, 2) image velocity of each observation of a frame stamped t_cam (at
        t_imu in the IMU clock); NaN rows of xy stay NaN."""
        known = np.zeros(len(ids), bool)
        vel = np.zeros_like(xy)
        if self.prev is not None and len(ids):
            t0, ids0, xy0 = self.prev
            _, a, b = np.intersect1d(ids0, ids, return_indices=True)
            if t_cam > t0:
                vel[b] = (xy[b] - xy0[a]) / (t_cam - t0)
                known[b] = np.all(np.isfinite(xy0[a]), axis=1)
        new = ~known & np.all(np.isfinite(xy), axis=1)
        if self.imu is not None and new.any() and len(self.imu) > 1:
            ts = self.imu.timestamps
            gyro = np.array(
                [np.interp(t_imu, ts, self.imu.gyro[:, i]) for i in range(3)]
            )
            vel[new] = rotational_flow(xy[new], self.R_cb @ np.array(gyro))
        self.prev = (t_cam, ids, xy)
        return vel

    def apply(
        self, t_cam: float, t_imu: float, ids: np.ndarray, xy: np.ndarray
    ) -> np.ndarray:
        """xy (N, 2) of a frame stamped t_cam (placed at t_imu), moved to the stamp's
        instant (xy itself when every row shares the stamp's instant)."""
        if self.shutter.is_global:
            return xy
        vel = self.velocity(t_cam, t_imu, ids, xy)
        ok = np.all(np.isfinite(xy), axis=1)
        out = xy.copy()
        if ok.any():
            rows = sensor_rows(self.cam, xy[ok])
            dt = self.shutter.row_offset_s(rows, self.cam.model.height)
            out[ok] = xy[ok] - vel[ok] * dt[:, None]
        return out
