"""Zero-velocity updates: when a keyframe interval counts as rest, and its config.

Rest between two keyframes = the tracked features barely moved (median flow in
pixels) and the gyro was quiet (per-axis std of the samples between them). The
smoother then ties the two keyframes' poses and velocities (`factors.zero_motion`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from frontend.config_ranges import nonneg, pos, ranged
from frontend.types import CameraCalibration, ImuSamples

from .observations import KeyframeObservations


@dataclass(frozen=True, kw_only=True)
class ZuptConfig:
    enabled: bool = True
    """Zero-velocity factors while the device rests."""
    max_flow_px: float = ranged(0.3, nonneg())
    """Median feature motion between keyframes below which the camera is still,
    pixels."""
    max_gyro_std: float = ranged(0.01, nonneg())
    """and the gyro std below this, rad/s."""
    sigma_velocity: float = ranged(0.005, pos())
    """Zero-velocity factor sigma, m/s."""


def is_still(
    conf: ZuptConfig,
    cam: CameraCalibration,
    imu: ImuSamples,
    prev: KeyframeObservations,
    now: KeyframeObservations,
    t0: float,
    t1: float,
) -> bool:
    """The device rested from keyframe `prev` (time t0) to `now` (t1)."""
    if not conf.enabled:
        return False
    _, a, b = np.intersect1d(prev.ids, now.ids, return_indices=True)
    if len(a) < 10:
        return False
    flow = np.median(np.linalg.norm(prev.xy[a] - now.xy[b], axis=1)) * cam.model.K[0, 0]
    window = imu.slice(t0, t1)
    return bool(
        flow < conf.max_flow_px
        and len(window) > 2
        and window.gyro.std(0).max() < conf.max_gyro_std
    )
