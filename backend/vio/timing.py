"""Camera timing: the camera-IMU clock offset td and the rolling shutter.

A frame stamped t_cam is placed at t_cam + td in the IMU clock (Kalibr's sign:
t_imu = t_cam + td); td comes from the config (e.g. Kalibr's `timeshift_cam_imu`).

Rolling shutter: each camera's observations are moved to the stamp's instant
(`rolling_shutter.py`), by the row times of `frontend.clock.RollingShutter` (first-row
or middle-row stamps, stated per camera).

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

from frontend.clock import RollingShutter, ShutterStamp, TimeOffset
from frontend.config import StrEnum
from frontend.config_ranges import between, nonneg, pos, ranged
from frontend.contracts import FrameResult
from frontend.types import CameraCalibration, ImuSamples

from .rolling_shutter import ShutterCorrection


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
    shutter; None: the sequence's `rolling_shutter_readout_s`, else 0). Other
    cameras keep the readout their calibration states, else this one."""
    rolling_shutter_stamp: ShutterStamp | None = None
    """What cam0's stamps name: first_row (start of exposure of the first row, as
    Android stamps) or middle_row (mid-exposure of the middle row); None: the
    sequence's `rolling_shutter_stamp`, else middle_row (`frontend.clock`)."""
    exposure_s: float | None = ranged(None, nonneg(1))
    """cam0's exposure time, seconds (with first-row stamps a row's mid-exposure is
    half of it after its start); None: the sequence's `exposure_s`, else 0."""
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
    their rolling shutter (`rolling_shutter.py`), camera by camera."""

    def __init__(
        self,
        conf: TimingConfig,
        cameras: tuple[CameraCalibration, ...],
        frame_times: np.ndarray | None = None,
        imu: ImuSamples | None = None,
    ):
        """frame_times: cam0's stamps, indexed like the frames' `index` (they bound
        td's step); imu: the gyro predicts the motion of newborn tracks. `conf`
        must be resolved (`stages.resolve_timing`): None reads as unstated."""
        self.conf = conf
        self.offset = TimeOffset(
            conf.td_s or 0.0,
            conf.td_sigma_s,
            conf.estimate_td is TdEstimation.ON,
            conf.td_max_offset_s,
            frame_times,
        )
        self.shutters = [self.shutter_of(i, cam) for i, cam in enumerate(cameras)]
        self.readout = self.shutters[0].readout_s if self.shutters else 0.0
        self.corrections = [
            ShutterCorrection(cam, shutter, imu)
            for cam, shutter in zip(cameras, self.shutters, strict=True)
        ]

    def shutter_of(self, i: int, cam: CameraCalibration) -> RollingShutter:
        """cam0's shutter is the config's (resolved from the sequence's); another
        camera keeps the one its calibration states, else cam0's."""
        c = self.conf
        first = RollingShutter(
            c.readout_s or 0.0,
            c.rolling_shutter_stamp or ShutterStamp.MIDDLE_ROW,
            c.exposure_s or 0.0,
        )
        return first if i == 0 or cam.shutter is None else cam.shutter

    @property
    def estimate(self) -> bool:
        return self.offset.estimate

    @property
    def active(self) -> bool:
        rolling = any(not s.is_global for s in self.shutters)
        return rolling or self.offset.td != 0 or self.estimate

    def apply(self, frame: FrameResult) -> FrameResult:
        """The frame at IMU time t + td, its observations rolling-shutter corrected."""
        td = self.offset.place(frame.index)
        stamp, t = frame.timestamp, frame.timestamp + td
        xy = self.corrections[0].apply(stamp, t, frame.ids, frame.xy)
        xy_right = frame.xy_right
        if len(self.corrections) > 1 and len(xy_right):
            xy_right = self.corrections[1].apply(stamp, t, frame.ids, xy_right)
        return FrameResult(
            frame.index, t, frame.status, frame.keyframe, frame.ids, xy, xy_right
        )
