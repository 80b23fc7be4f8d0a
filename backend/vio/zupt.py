"""Zero-velocity updates: when a keyframe interval counts as rest, and its config.

Rest between two keyframes = the tracked features barely moved (median flow in
pixels) and the gyro was quiet: the per-axis std of the samples between them, or of
their means over `block_s` blocks (the study's static statistics on a vibrating
device: EuRoC's rotors at rest give a sample std of 0.012-0.078 rad/s but block
means within 0.0063 rad/s, while its slowest flight, hover included, keeps block
means above 0.021 rad/s; tests/test_zupt.py). The smoother then ties the two
keyframes' poses and velocities (`factors.zero_motion`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from frontend.config_ranges import nonneg, pos, ranged
from frontend.types import CameraCalibration, ImuSamples

from .initialization import frozen
from .observations import KeyframeObservations


@dataclass(frozen=True, kw_only=True)
class ZuptConfig:
    enabled: bool = True
    """Zero-velocity factors while the device rests."""
    max_flow_px: float = ranged(0.3, nonneg())
    """Median feature motion between keyframes below which the camera is still,
    pixels."""
    max_gyro_std: float = ranged(0.01, nonneg())
    """and the gyro std (of the samples, or of their block means) below this,
    rad/s."""
    block_s: float = ranged(0.1, pos(3600))
    """Block length whose gyro means are compared (vibration averages out), s;
    used when the keyframe interval holds at least 4 blocks."""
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
    return bool(flow < conf.max_flow_px and gyro_at_rest(conf, imu, t0, t1))


def gyro_at_rest(conf: ZuptConfig, imu: ImuSamples, t0: float, t1: float) -> bool:
    """The gyro between t0 and t1 is quiet: its samples' per-axis std, or the std of
    its `block_s` means over at least 4 blocks, below `max_gyro_std`. Keyframes at
    rest come faster than 4 blocks (0.25 s apart on EuRoC-like rigs), so the block
    test looks back from t1 over 4 blocks when the interval is shorter."""
    window = imu.slice(t0, t1)
    if len(window) <= 2 or frozen(window):  # a stalled IMU is not a resting one
        return False
    if window.gyro.std(0).max() < conf.max_gyro_std:
        return True
    if t1 - t0 < 4 * conf.block_s:
        window = imu.slice(t1 - 4 * conf.block_s, t1)
    per_block = max(1, int(round(conf.block_s * window.rate_hz)))
    num_blocks = len(window) // per_block
    if num_blocks < 4:
        return False
    n = num_blocks * per_block
    means = window.gyro[:n].reshape(num_blocks, per_block, 3).mean(1)
    return bool(means.std(0).max() < conf.max_gyro_std)
