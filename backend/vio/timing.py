"""Camera timing: the camera-IMU clock offset td and the rolling shutter.

A frame stamped t_cam is placed at t_cam + td in the IMU clock (Kalibr's sign:
t_imu = t_cam + td); td comes from the config (e.g. Kalibr's `timeshift_cam_imu`).

Rolling shutter: a feature at row v (of H) was exposed readout * (v / H - 0.5) after
the stamp (stamp = mid-exposure of the middle row); over so short a time it moves at
its image velocity u (from the previous frame), so its position at the stamp is
xy - u * readout * (v / H - 0.5) (VINS-Mono's model). Approximations: constant image
velocity over the readout, first-order velocities from the previous frame.

Not yet: estimating td online. Aligning the frame-to-frame vision rotations with the
gyro was tried and is biased on hand-held motion (the translation flow of a device
that keeps looking at a point is absorbed into the vision rotation: ~12 % of the
per-frame rotation, far more than a 15 ms offset changes); the next step is td as a
state of the smoother (VINS-Mono) or rotations from essential matrices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from frontend.tracking.tracker import FrameResult
from frontend.types import CameraCalibration


@dataclass(frozen=True, kw_only=True)
class TimingConfig:
    td_s: float = 0.0
    """Prior camera-IMU clock offset, t_imu = t_cam + td (Kalibr's
    `timeshift_cam_imu`), seconds."""
    readout_s: float = 0.0
    """Rolling-shutter readout time of cam0, first row to last, seconds (0: global
    shutter)."""


class CameraTiming:
    """Shifts frame times by td (from the config) and corrects rolling shutter."""

    def __init__(self, conf: TimingConfig, cam: CameraCalibration):
        self.conf, self.cam = conf, cam
        self.td = conf.td_s
        self.prev: tuple[float, np.ndarray, np.ndarray] | None = None
        self.velocity: dict[int, np.ndarray] = {}

    @property
    def active(self) -> bool:
        return self.conf.readout_s > 0 or self.td != 0

    def apply(self, frame: FrameResult) -> FrameResult:
        """The frame at IMU time t + td, its observations rolling-shutter corrected."""
        t = frame.timestamp
        vel = np.zeros_like(frame.xy)
        if self.prev is not None and len(frame.ids):
            t0, ids0, xy0 = self.prev
            _, a, b = np.intersect1d(ids0, frame.ids, return_indices=True)
            if t > t0:
                vel[b] = (frame.xy[b] - xy0[a]) / (t - t0)
        self.prev = (t, frame.ids, frame.xy)
        self.velocity = dict(zip(frame.ids.tolist(), vel, strict=True))
        xy = frame.xy
        if self.conf.readout_s > 0 and len(xy):
            K = self.cam.model.K
            row = xy[:, 1] * K[1, 1] + K[1, 2]
            dt = self.conf.readout_s * (row / self.cam.model.height - 0.5)
            xy = xy - vel * dt[:, None]
        return FrameResult(
            frame.index,
            t + self.td,
            frame.status,
            frame.keyframe,
            frame.ids,
            xy,
            frame.xy_right,
        )
