"""Types of the moving start (visual-inertial alignment) that its modules share: the
config, the visual structure and the alignment's result. Below `structure.py`,
`bundle.py`, `alignment.py` and `initialization.py`, so none of them imports another
for a type."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from frontend.config_ranges import ANGLE, DAY_S, between, nonneg, pos, ranged


@dataclass(frozen=True, kw_only=True)
class AlignmentConfig:
    min_window_s: float = ranged(1.0, pos(3600))
    """The aligned keyframes must span at least this, seconds."""
    max_window_s: float = ranged(3.0, pos(3600), at_least="min_window_s")
    """The keyframe buffer slides: keyframes older than this before the newest are
    dropped (their tracks have left the view), seconds."""
    give_up_s: float = ranged(10.0, nonneg(DAY_S))
    """No alignment this long after the first keyframe: approximate moving start (a
    last resort, reported as such), seconds."""
    max_bootstrap_pairs: int = ranged(3, between(1, 1000))
    """Mono: keyframe pairs (ranked by gyro-compensated parallax) tried for the
    two-view bootstrap at each attempt."""
    min_keyframes: int = ranged(6, between(3, 10_000))
    """Keyframes needed for an alignment."""
    min_points: int = ranged(25, between(3, 1_000_000))
    """Triangulated points a keyframe pose (PnP) and the structure need."""
    min_parallax_deg: float = ranged(2.0, ANGLE)
    """Mono: median ray angle of the two-view bootstrap, degrees."""
    max_reprojection_px: float = ranged(2.0, pos())
    """Inlier threshold of the essential matrix, PnP and triangulation, pixels."""
    max_gravity_error: float = ranged(0.15, pos())
    """The unconstrained gravity magnitude must be within this fraction of 9.81."""
    max_scale_error: float = ranged(0.1, pos())
    """Stereo: the scale estimated freely must be within this fraction of 1."""
    accel_bias_sigma: float = ranged(0.2, pos())
    """Expected accelerometer bias, m/s^2: the prior when it is estimated, else the
    tilt and velocity uncertainty it leaves (an unmodelled bias tilts gravity)."""
    estimate_accel_bias: bool = False
    """Estimate the accelerometer bias with gravity (helps stereo after ~3 s of
    rotation; over 1-2 s of mono it trades with gravity and scale: measured)."""


@dataclass(frozen=True)
class VisualStructure:
    times: np.ndarray  # (n,) keyframe times, seconds
    c0_from_cam: np.ndarray  # (n, 4, 4) cam0 poses in the first camera's frame
    metric: bool  # stereo: metric; mono: up to scale
    num_points: int
    rms_px: float  # reprojection RMS after bundle adjustment


@dataclass(frozen=True)
class AlignmentResult:
    world_from_body: np.ndarray  # (4, 4) first keyframe, gravity-aligned, yaw as c0
    velocity: np.ndarray  # (3,) world frame, first keyframe
    gyro_bias: np.ndarray  # (3,)
    accel_bias: np.ndarray  # (3,)
    scale: float  # metres per visual unit (1 for stereo)
    velocity_sigma: float  # m/s, from the least-squares covariance
    tilt_sigma: float  # rad, roll/pitch uncertainty
    gravity_error: float  # relative |g| error before the sphere refinement
    structure: VisualStructure
