"""Camera timing: the camera-IMU clock offset td and the rolling shutter.

A frame stamped t_cam is placed at t_cam + td in the IMU clock (Kalibr's sign:
t_imu = t_cam + td); td comes from the config (e.g. Kalibr's `timeshift_cam_imu`).

Rolling shutter: a feature at row v (of H) was exposed readout * (v / H - 0.5) after
the stamp (stamp = mid-exposure of the middle row); over so short a time it moves at
its image velocity u (from the previous frame), so its position at the stamp is
xy - u * readout * (v / H - 0.5) (VINS-Mono's model). Approximations: constant image
velocity over the readout, first-order velocities from the previous frame.

Online td (`timing.estimate_td`): td is a state of the smoother, each keyframe's
vision pose tied to its IMU pose by the body's motion over the offset
(`td_state.py`, `time_offset.py`); frames are placed with the latest estimate by
the rules of `frontend.clock` (within `td_max_offset_s` of the prior, moved by under
half a frame interval per keyframe).

Tried and dropped (docs/log/2026-12-24-results-history.md): PnP rotations of every
tracked frame against the gyro over shifted intervals (sigma ~2 ms over 5 s: a mono
window's PnP rotations carry ~3 mrad of error per pair); the reprojection residuals
of the smoothed pose against image velocities (the smoother pulls the poses onto the
image times, so the residuals do not show the offset); frame-to-frame rotations from
two-view geometry (they absorb the translation flow of hand-held motion).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from frontend.clock import TimeOffset
from frontend.config import StrEnum
from frontend.config_ranges import between, nonneg, pos, ranged
from frontend.tracking.tracker import FrameResult
from frontend.types import CameraCalibration


class TdEstimation(StrEnum):
    ON = "on"
    OFF = "off"

    @classmethod
    def _missing_(cls, value: object) -> TdEstimation | None:
        if value is True or value == "auto":  # YAML's true / false; auto: the old
            return cls.ON  # default (on with one camera), now on with any rig
        if value is False:
            return cls.OFF
        return None


@dataclass(frozen=True, kw_only=True)
class TimingConfig:
    td_s: float | None = ranged(None, between(-1, 1))
    """Prior camera-IMU clock offset, t_imu = t_cam + td (Kalibr's
    `timeshift_cam_imu`), seconds; None: the sequence's, else 0
    (`frontend.clock.prior_td`)."""
    readout_s: float | None = ranged(None, nonneg(1))
    """Rolling-shutter readout time of cam0, first row to last, seconds (0: global
    shutter; None: the sequence's `rolling_shutter_readout_s`, else 0)."""
    estimate_td: TdEstimation = TdEstimation.ON
    """Estimate td online as a state of the smoother (`time_offset.py`) from the
    prior td_s: on or off (true / false). On by default with any rig, as OpenVINS
    does on EuRoC: phones and tablets do not share a clock between camera and IMU,
    and a stereo rig's stamps can be late too; on a hardware-synchronized rig it
    stays near 0 and costs the smoother 10-60 % per update (docs/results.md,
    "Phone-grade cameras")."""
    td_sigma_s: float = ranged(0.02, pos(1))
    """Standard deviation of the td prior, s."""
    td_max_offset_s: float = ranged(0.1, pos(1))
    """Frames are placed with an estimated td at most this far from td_s, s."""


class CameraTiming:
    """Places frames in the IMU clock (`frontend.clock.TimeOffset`) and corrects
    their rolling shutter."""

    def __init__(
        self,
        conf: TimingConfig,
        cam: CameraCalibration,
        frame_times: np.ndarray | None = None,
    ):
        """frame_times: cam0's stamps, indexed like the frames' `index` (they bound
        td's step). `conf.td_s` must be resolved (`stages.resolve_timing`); None
        reads as 0."""
        self.conf, self.cam = conf, cam
        self.readout = conf.readout_s or 0.0
        self.offset = TimeOffset(
            conf.td_s or 0.0,
            conf.td_sigma_s,
            conf.estimate_td is TdEstimation.ON,
            conf.td_max_offset_s,
            frame_times,
        )
        self.prev: tuple[float, np.ndarray, np.ndarray] | None = None
        self.velocity: dict[int, np.ndarray] = {}

    @property
    def estimate(self) -> bool:
        return self.offset.estimate

    @property
    def active(self) -> bool:
        return self.readout > 0 or self.offset.td != 0 or self.estimate

    def apply(self, frame: FrameResult) -> FrameResult:
        """The frame at IMU time t + td, its observations rolling-shutter corrected."""
        t = frame.timestamp
        td = self.offset.place(frame.index)
        vel = np.zeros_like(frame.xy)
        if self.prev is not None and len(frame.ids):
            t0, ids0, xy0 = self.prev
            _, a, b = np.intersect1d(ids0, frame.ids, return_indices=True)
            if t > t0:
                vel[b] = (frame.xy[b] - xy0[a]) / (t - t0)
        self.prev = (t, frame.ids, frame.xy)
        self.velocity = dict(zip(frame.ids.tolist(), vel, strict=True))
        xy = frame.xy
        if self.readout > 0 and len(xy):
            K = self.cam.model.K
            row = xy[:, 1] * K[1, 1] + K[1, 2]
            dt = self.readout * (row / self.cam.model.height - 0.5)
            xy = xy - vel * dt[:, None]
        return FrameResult(
            frame.index,
            t + td,
            frame.status,
            frame.keyframe,
            frame.ids,
            xy,
            frame.xy_right,
        )
