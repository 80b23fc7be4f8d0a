"""Keyframe policy: parallax, track survival and elapsed time."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config_ranges import UNIT, nonneg, pos, ranged


@dataclass(frozen=True, kw_only=True)
class KeyframeConfig:
    min_parallax_px: float = ranged(12.0, nonneg())
    """Median rotation-compensated displacement since the last keyframe, pixels."""
    min_tracked_fraction: float = ranged(0.7, UNIT)
    """New keyframe when fewer of the last keyframe's tracks survive."""
    max_interval_s: float = ranged(0.3, pos(3600), at_least="min_interval_s")
    """A keyframe at least this often, seconds."""
    min_interval_s: float = ranged(0.05, nonneg(3600))
    """Never two keyframes closer than this, seconds."""


def is_keyframe(
    conf: KeyframeConfig, dt_s: float, parallax_px: float, tracked_fraction: float
) -> bool:
    """Decide for the current frame given what changed since the last keyframe."""
    if dt_s >= conf.max_interval_s:
        return True
    if dt_s < conf.min_interval_s:
        return False
    return bool(
        parallax_px >= conf.min_parallax_px
        or tracked_fraction < conf.min_tracked_fraction
    )


def rotation_compensated_parallax(
    xy_kf: np.ndarray,
    xy_now: np.ndarray,
    cam_now_from_cam_kf: np.ndarray | None,
    focal_px: float,
) -> float:
    """Median pixel displacement of common tracks after removing the gyro rotation."""
    if len(xy_kf) == 0:
        return 0.0
    pred = xy_kf
    if cam_now_from_cam_kf is not None:
        rays = np.hstack([xy_kf, np.ones((len(xy_kf), 1))]) @ cam_now_from_cam_kf.T
        pred = rays[:, :2] / rays[:, 2:]
    return float(np.median(np.linalg.norm(xy_now - pred, axis=1)) * focal_px)
