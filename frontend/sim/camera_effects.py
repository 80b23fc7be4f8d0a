"""Phone-grade camera effects for the simulator, rendered physically (all off by
default): rolling shutter (each image row imaged at its own time), motion blur (the
mean over the exposure), auto exposure (a smooth gain and offset with occasional
steps), a camera-IMU clock offset on the written stamps, and a written calibration
perturbed from the one used to render.

Time convention (docs/conventions.md, `frontend.clock`; Kalibr's sign): t_imu =
t_cam + td. A frame's stamp names the mid-exposure of its middle row (`stamp:
middle_row`) or, as Android stamps, the start of exposure of its first row
(`first_row`); row v (of H) is exposed, mid-exposure, at t_cam + td +
`RollingShutter.row_offset_s(v)`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from ..clock import RollingShutter, ShutterStamp
from ..config_ranges import ANGLE, Range, between, nonneg, pos, ranged
from ..geometry import exp_so3, make_pose
from ..types import CameraCalibration, CameraModel


@dataclass(frozen=True, kw_only=True)
class AutoExposureConfig:
    enabled: bool = False
    """Vary the image gain and offset over time."""
    gain_amplitude: float = ranged(0.3, Range(0.0, 1.0))
    """Relative amplitude of the smooth gain swing (0.3: gain 0.7-1.3)."""
    period_s: float = ranged(5.0, pos(3600))
    """Period of the smooth swing, seconds."""
    step_rate_hz: float = ranged(0.2, nonneg(1000))
    """Mean rate of sudden gain steps (a light switched, a window in view), 1/s."""
    step_size: float = ranged(0.25, nonneg(10))
    """Relative size of a step, random sign."""
    offset_amplitude: float = ranged(6.0, nonneg(255))
    """Amplitude of the intensity offset swing, grey levels."""


@dataclass(frozen=True, kw_only=True)
class CameraEffectsConfig:
    readout_s: float = ranged(0.0, nonneg(1))
    """Rolling-shutter readout time, first row to last, seconds (0: global)."""
    stamp: ShutterStamp = ShutterStamp.MIDDLE_ROW
    """What a frame's stamp names: first_row (the start of exposure of the first
    row, as Android stamps) or middle_row (the mid-exposure of the middle row)."""
    exposure_s: float = ranged(0.0, nonneg(1))
    """Exposure time, seconds; > 0 renders motion blur."""
    blur_samples: int = ranged(5, between(1, 100))
    """Renders averaged over the exposure when `exposure_s` > 0."""
    td_s: float = ranged(0.0, between(-1, 1))
    """Camera-IMU clock offset (t_imu = t_cam + td): stamps written t_imu - td, so a
    negative td means late image stamps, seconds."""
    auto_exposure: AutoExposureConfig = field(default_factory=AutoExposureConfig)
    """Auto-exposure gain and offset changes."""
    intrinsics_error: float = ranged(0.0, nonneg(1))
    """Relative standard deviation of the written fx, fy, cx, cy (0.004: 0.4 %)."""
    extrinsics_rotation_error_deg: float = ranged(0.0, ANGLE)
    """Standard deviation of the written body_from_cam rotation error, degrees."""
    extrinsics_translation_error_m: float = ranged(0.0, nonneg(10))
    """Standard deviation of the written body_from_cam translation error, metres."""

    @property
    def enabled(self) -> bool:
        return self != CameraEffectsConfig()

    def shutter(self) -> RollingShutter:
        """The shutter as a camera would state it."""
        return RollingShutter(self.readout_s, self.stamp, self.exposure_s)


def exposure_times(
    t_frame: float, height: int, conf: CameraEffectsConfig
) -> np.ndarray:
    """(S, H) true (IMU-clock) times of each blur sample and image row; t_frame is
    the stamp's instant in the IMU clock (stamp + td)."""
    n = conf.blur_samples if conf.exposure_s > 0 else 1
    sub = (np.arange(n) + 0.5) / n - 0.5  # over the exposure, about its middle
    mid = conf.shutter().row_offset_s(np.arange(height), height)
    return t_frame + conf.exposure_s * sub[:, None] + mid[None, :]


def photometric(
    t: np.ndarray, conf: AutoExposureConfig, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """(gain (F,), offset (F,)) at frame times t: intensity' = gain * I + offset."""
    if not conf.enabled:
        return np.ones_like(t), np.zeros_like(t)
    phase = rng.uniform(0, 2 * np.pi, 2)
    w = 2 * np.pi / conf.period_s
    gain = 1 + conf.gain_amplitude * np.sin(w * t + phase[0])
    span = t[-1] - t[0] if len(t) > 1 else 0.0
    num_steps = rng.poisson(conf.step_rate_hz * span)
    for at in rng.uniform(t[0], t[0] + span, num_steps):
        gain *= np.where(t >= at, 1 + rng.choice([-1, 1]) * conf.step_size, 1.0)
    offset = conf.offset_amplitude * np.sin(0.7 * w * t + phase[1])
    return gain, offset


def perturbed(
    cam: CameraCalibration, conf: CameraEffectsConfig, rng: np.random.Generator
) -> CameraCalibration:
    """The calibration a user would have: intrinsics and extrinsics slightly off."""
    K = cam.model.K.copy()
    scale = 1 + conf.intrinsics_error * rng.standard_normal(4)
    K[0, 0], K[1, 1], K[0, 2], K[1, 2] = (
        K[0, 0] * scale[0],
        K[1, 1] * scale[1],
        K[0, 2] * scale[2],
        K[1, 2] * scale[3],
    )
    rot = exp_so3(np.radians(conf.extrinsics_rotation_error_deg) * rng.normal(size=3))
    shift = conf.extrinsics_translation_error_m * rng.normal(size=3)
    body_from_cam = cam.body_from_cam @ make_pose(rot, shift)
    model: CameraModel = dataclasses.replace(cam.model, K=K)
    return dataclasses.replace(cam, model=model, body_from_cam=body_from_cam)
