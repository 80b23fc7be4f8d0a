"""Is the estimator still tracking? Failure signals from its own state, and the
recovery policy's settings.

A segment ends (and the run re-initializes, starting a new segment) when:
- no usable image arrives for `max_vision_gap_s` (lens covered, dark, dropped frames):
  the IMU alone over that long is not trusted, whatever the smoother says;
- the IMU has a gap longer than `smoother.max_imu_gap_s` (checked by the smoother on
  the raw samples);
- the state leaves physical bounds: speed, accelerometer or gyro bias;
- vision and the IMU disagree: most observations of known landmarks are further than
  the reprojection gate from where the IMU prediction puts them, `max_disagreements`
  keyframes in a row;
- vision is lost: fewer than `min_tracked_landmarks` landmark observations for
  `max_vision_gap_s`, once the segment is older than the window. A keyframe at rest
  whose features are still tracked counts as seeing: a still camera has no parallax
  to place landmarks with, which is not a lost track;
- the smoother's update fails (indeterminate system) `max_resets` times within
  `reset_window_s`.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from frontend.config_ranges import UNIT, between, pos, ranged


@dataclass(frozen=True, kw_only=True)
class RecoveryConfig:
    enabled: bool = True
    """Detect failures and re-initialize (a new segment); off: carry on regardless."""
    max_vision_gap_s: float = ranged(1.0, pos(3600))
    """Longest time without usable images (or without tracked landmarks) that the
    IMU alone bridges, seconds."""
    max_speed_m_s: float = ranged(20.0, pos())
    """Speeds above this are a divergence, m/s."""
    max_accel_bias_m_s2: float = ranged(1.5, pos())
    """Accelerometer bias estimates above this are a divergence, m/s^2."""
    max_gyro_bias_rad_s: float = ranged(0.2, pos())
    """Gyro bias estimates above this are a divergence, rad/s."""
    max_rejected_fraction: float = ranged(0.6, UNIT)
    """IMU-vision disagreement: this fraction of known-landmark observations outside
    the reprojection gate of the IMU prediction..."""
    min_known_observations: int = ranged(10, between(1, 1_000_000))
    """...counted only when at least this many known landmarks are observed..."""
    max_disagreements: int = ranged(2, between(1, 10_000))
    """...this many keyframes in a row."""
    min_tracked_landmarks: int = ranged(5, between(0, 1_000_000))
    """Fewer landmark observations than this on a keyframe count as no vision."""
    max_resets: int = ranged(3, between(1, 10_000))
    """Indeterminate-system resets within `reset_window_s` that end a segment."""
    reset_window_s: float = ranged(5.0, pos(3600))
    """Window in which resets are counted, seconds."""


@dataclass(frozen=True)
class KeyframeSignals:
    t: float
    velocity: np.ndarray  # (3,) m/s
    accel_bias: np.ndarray  # (3,) m/s^2
    gyro_bias: np.ndarray  # (3,) rad/s
    num_known: int  # observations of existing landmarks at this keyframe
    num_rejected: int  # of those, outside the reprojection gate of the prediction
    num_vision_factors: int  # landmark observations added at this keyframe
    reset: bool  # the smoother's update failed and the window was reset
    num_tracks: int = 0  # features the frontend tracked into this keyframe
    still: bool = False  # the device rested since the last keyframe (zupt.py)


class HealthMonitor:
    """Feed one keyframe's signals at a time; `check` names the failure, or None."""

    def __init__(self, conf: RecoveryConfig, t_start: float, window_s: float):
        self.conf, self.t_start, self.window_s = conf, t_start, window_s
        self.disagreements = 0
        self.last_vision_t = t_start
        self.resets: deque[float] = deque()

    def check(self, s: KeyframeSignals) -> str | None:
        c = self.conf
        if not c.enabled:
            return None
        finite = all(
            np.all(np.isfinite(a)) for a in (s.velocity, s.accel_bias, s.gyro_bias)
        )
        if not finite or np.linalg.norm(s.velocity) > c.max_speed_m_s:
            return "speed_out_of_bounds"
        if np.linalg.norm(s.accel_bias) > c.max_accel_bias_m_s2:
            return "accel_bias_out_of_bounds"
        if np.linalg.norm(s.gyro_bias) > c.max_gyro_bias_rad_s:
            return "gyro_bias_out_of_bounds"
        if s.reset:
            self.resets.append(s.t)
        while self.resets and self.resets[0] < s.t - c.reset_window_s:
            self.resets.popleft()
        if len(self.resets) >= c.max_resets:
            return "repeated_resets"
        disagree = (
            s.num_known >= c.min_known_observations
            and s.num_rejected > c.max_rejected_fraction * s.num_known
        )
        self.disagreements = self.disagreements + 1 if disagree else 0
        if self.disagreements >= c.max_disagreements:
            return "imu_vision_disagreement"
        resting = s.still and s.num_tracks >= c.min_tracked_landmarks
        if s.num_vision_factors >= c.min_tracked_landmarks or resting:
            self.last_vision_t = s.t
        elif (
            s.t - self.t_start > self.window_s
            and s.t - self.last_vision_t > c.max_vision_gap_s
        ):
            return "vision_lost"
        return None
