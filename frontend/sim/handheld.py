"""Procedural hand-held motion: a person sweeping a tablet around a room (AR use)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config_ranges import between, nonneg, pos, ranged
from ..geometry import inverse, make_pose, quat_wxyz_from_matrix
from .motion import SplineMotion


@dataclass(frozen=True, kw_only=True)
class HandheldConfig:
    """Sum-of-sinusoids device path looking at a wandering target point."""

    center_m: tuple[float, ...] = ranged(
        (0.0, 0.0, 1.4), between(-1e3, 1e3), lengths=(3,)
    )
    """Mean device position, metres in the room frame (x, y, z up); (0, 0) = room
    centre."""
    amplitude_m: tuple[float, ...] = ranged((0.6, 0.4, 0.15), nonneg(100), lengths=(3,))
    """Per-axis amplitude of the slow device motion, metres."""
    target_distance_m: float = ranged(2.2, pos(1000))
    """Distance from the device to the point it looks at, metres."""
    target_amplitude_m: tuple[float, ...] = ranged(
        (1.2, 1.2, 0.4), nonneg(1000), lengths=(3,)
    )
    """Per-axis amplitude of the looked-at point's wandering, metres."""
    frequency_range_hz: tuple[float, ...] = ranged(
        (0.05, 0.35), pos(100), lengths=(2,), increasing=True
    )
    """Frequencies of the slow motion components, Hz."""
    num_components: int = ranged(3, between(1, 50))
    """Sinusoids per axis."""
    tremor_amplitude_m: float = ranged(0.002, nonneg(1))
    """Hand tremor amplitude, metres (2-6 Hz)."""
    roll_amplitude_deg: float = ranged(6.0, nonneg(90))
    """Roll of the device about its viewing axis, degrees."""
    static_start_s: float = ranged(1.0, nonneg(3600))
    """The device rests this long before moving (static initialization), seconds."""
    ramp_s: float = ranged(1.0, nonneg(3600))
    """Smooth ramp from rest to full motion, seconds."""
    translation_delay_s: float = ranged(0.0, nonneg(3600))
    """The position starts its ramp this much after the rotation (a start dominated
    by rotation: the device turns in place first), seconds."""
    sample_rate_hz: float = ranged(200.0, pos(10_000))
    """Grid on which the motion is sampled before the spline fit, Hz."""


def _sinusoids(
    t: np.ndarray, amplitude: np.ndarray, conf: HandheldConfig, rng
) -> np.ndarray:
    f_lo, f_hi = conf.frequency_range_hz
    out = np.zeros((len(t), 3))
    for axis in range(3):
        for _ in range(conf.num_components):
            f = rng.uniform(f_lo, f_hi)
            out[:, axis] += (
                amplitude[axis]
                / conf.num_components
                * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
            )
    return out


def _ramp(t: np.ndarray, start: float, length: float) -> np.ndarray:
    """Quintic smoothstep 0 -> 1: position, velocity and acceleration continuous."""
    x = np.clip((t - start) / max(length, 1e-9), 0.0, 1.0)
    return x**3 * (10 - 15 * x + 6 * x**2)


def look_at(eye: np.ndarray, target: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """(N, 3, 3) world_from_cam rotations, OpenCV camera (x right, y down, z
    forward)."""
    z = target - eye
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    x = np.cross(z, np.array([0.0, 0.0, 1.0]))
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    c, s = np.cos(roll)[:, None], np.sin(roll)[:, None]
    x, y = c * x + s * y, -s * x + c * y
    return np.stack([x, y, z], axis=2)


def handheld_motion(
    conf: HandheldConfig,
    duration_s: float,
    room_center: np.ndarray,
    body_from_cam: np.ndarray,
    rng: np.random.Generator,
) -> SplineMotion:
    """Motion over [0, duration_s] (plus a margin) of a body carrying the camera."""
    margin = 1.0
    t = np.arange(-margin, duration_s + margin + 1e-9, 1.0 / conf.sample_rate_hz)
    ramp = _ramp(t, conf.static_start_s, conf.ramp_s)[:, None]
    ramp_pos = _ramp(t, conf.static_start_s + conf.translation_delay_s, conf.ramp_s)
    ramp_pos = ramp_pos[:, None]
    center = np.array([room_center[0], room_center[1], 0.0]) + np.asarray(conf.center_m)
    eye = center + ramp_pos * _sinusoids(t, np.asarray(conf.amplitude_m), conf, rng)
    tremor_f = rng.uniform(2.0, 6.0, 3)
    eye = eye + ramp_pos * conf.tremor_amplitude_m * np.sin(
        2 * np.pi * tremor_f * t[:, None] + rng.uniform(0, 2 * np.pi, 3)
    )
    heading = rng.uniform(0, 2 * np.pi)
    ahead = np.array([np.cos(heading), np.sin(heading), -0.25]) * conf.target_distance_m
    wander = _sinusoids(t, np.asarray(conf.target_amplitude_m), conf, rng)
    target = center + ahead + ramp * wander
    roll = (
        ramp[:, 0]
        * np.deg2rad(conf.roll_amplitude_deg)
        * np.sin(2 * np.pi * rng.uniform(0.1, 0.3) * t + rng.uniform(0, 2 * np.pi))
    )
    world_from_cam = make_pose(look_at(eye, target, roll), eye)
    world_from_body = world_from_cam @ inverse(body_from_cam)
    quat = quat_wxyz_from_matrix(world_from_body[:, :3, :3])
    return SplineMotion(t, world_from_body[:, :3, 3], quat)
