"""Procedural motions for far scenes (`coast.py`): a drone cruising along a cliff
with a gimbal, a walk past a distant façade, panning, a tripod turn, and a hover.

The camera is placed in the coast's frame (x along the shore, y inland towards the
cliff face at y = 0, z up); yaw 0 looks at the cliff (+y), positive yaw turns left
(towards -x). Each motion starts at rest for `static_start_s` and ramps up over
`ramp_s` (quintic smoothstep: velocity and acceleration continuous), so the motion
onset is well defined. The camera pose is built first and the body (IMU) pose
follows it through `body_from_cam`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import StrEnum
from ..config_ranges import ANGLE, between, nonneg, pos, ranged
from ..geometry import inverse, make_pose, quat_wxyz_from_matrix
from .handheld import _ramp, look_at
from .motion import SplineMotion


class OutdoorMotion(StrEnum):
    DRONE_CRUISE = "drone_cruise"
    WALK = "walk"
    PAN = "pan"
    TRIPOD_TURN = "tripod_turn"
    HOVER = "hover"


@dataclass(frozen=True, kw_only=True)
class OutdoorMotionConfig:
    """A camera path in front of the coast's cliff (motion.source: outdoor)."""

    kind: OutdoorMotion = OutdoorMotion.DRONE_CRUISE
    """drone_cruise: forward flight along the shore with speed changes and turns, the
    gimbal keeping the camera level and its yaw following the heading; walk: a
    hand-held camera carried along the shore (step bob, sway, hand shake, looking
    around); pan: a hand-held camera turned about a vertical axis `pivot_m` behind
    it; tripod_turn: pure rotation about the camera centre (turn out and back);
    hover: a drone holding position (drift jitter) while yawing slowly."""
    distance_m: float = ranged(80.0, pos(1e5))
    """Distance of the camera from the cliff face at the start, metres."""
    height_m: float = ranged(30.0, between(0.1, 1e4))
    """Camera height above the water, metres."""
    speed_m_s: float = ranged(6.0, nonneg(100))
    """Mean speed along the shore (drone_cruise, walk), m/s."""
    speed_variation: float = ranged(0.3, between(0.0, 0.9))
    """Relative amplitude of the speed changes (drone_cruise): speed swings between
    (1 -+ this) x `speed_m_s`."""
    speed_period_s: float = ranged(8.0, pos(3600))
    """Period of the speed changes, seconds."""
    turn_deg: float = ranged(20.0, ANGLE)
    """Amplitude of the heading changes (drone_cruise turns), degrees."""
    turn_period_s: float = ranged(12.0, pos(3600))
    """Period of the heading changes, seconds."""
    look_deg: float = ranged(15.0, ANGLE)
    """Yaw amplitude of the camera: looking around (walk), the pan (pan), the turn
    (tripod_turn, out and back), the slow yaw (hover), degrees."""
    look_period_s: float = ranged(10.0, pos(3600))
    """Period of that yaw motion, seconds."""
    tilt_deg: float = ranged(0.0, ANGLE)
    """Pitch swing during a pan or tripod turn (same period), degrees."""
    pitch_deg: float = ranged(-5.0, between(-90, 90))
    """Mean camera pitch (gimbal or hand), degrees; negative looks down."""
    jitter_m: float = ranged(0.0, nonneg(10))
    """Position jitter amplitude: step bob (walk), hand tremor (pan), drift (hover),
    metres."""
    jitter_frequency_hz: tuple[float, ...] = ranged(
        (0.3, 2.0), pos(100), lengths=(2,), increasing=True
    )
    """Frequency range of the position jitter; a walk's steps are at the upper end,
    Hz."""
    rotation_jitter_deg: float = ranged(0.0, ANGLE)
    """Rotation jitter amplitude per axis: gimbal residual, hand shake, degrees."""
    rotation_jitter_hz: float = ranged(1.5, pos(100))
    """Highest frequency of the rotation jitter, Hz."""
    pivot_m: float = ranged(0.0, nonneg(10))
    """Pan: distance from the vertical rotation axis to the camera centre, metres
    (a person turning holds the camera at arm's length)."""
    static_start_s: float = ranged(0.5, nonneg(3600))
    """The camera rests this long before moving, seconds."""
    ramp_s: float = ranged(2.0, nonneg(3600))
    """Ramp from rest to the full motion, seconds."""
    sample_rate_hz: float = ranged(200.0, pos(10_000))
    """Grid on which the motion is sampled before the spline fit, Hz."""


def _jitter(
    t: np.ndarray, amplitude: float, f_range: tuple[float, ...], rng, num: int = 3
) -> np.ndarray:
    """(N, 3) sum of `num` sinusoids per axis, each axis peaking at about
    `amplitude`."""
    out = np.zeros((len(t), 3))
    for axis in range(3):
        for _ in range(num):
            f = rng.uniform(f_range[0], f_range[1])
            out[:, axis] += (
                amplitude / num * np.sin(2 * np.pi * f * t + rng.uniform(0, 6.3))
            )
    return out


def _forward(yaw: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """(N, 3) viewing directions; yaw 0 looks along +y, positive turns to -x."""
    return np.stack(
        [-np.sin(yaw) * np.cos(pitch), np.cos(yaw) * np.cos(pitch), np.sin(pitch)],
        axis=1,
    )


def _integrate(t: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """(N, 3) positions from velocities (N, 3) by the trapezoid rule, 0 at t[0]."""
    steps = 0.5 * (velocity[1:] + velocity[:-1]) * np.diff(t)[:, None]
    return np.vstack([np.zeros((1, 3)), np.cumsum(steps, axis=0)])


def _path(conf: OutdoorMotionConfig, t: np.ndarray, ramp: np.ndarray, rng):
    """Camera centre (N, 3), yaw (N,) and pitch (N,) of the configured motion."""
    start = np.array([0.0, -conf.distance_m, conf.height_m])
    pitch = np.full(len(t), np.radians(conf.pitch_deg))
    phase = rng.uniform(0, 2 * np.pi, 3)
    look = np.radians(conf.look_deg) * np.sin(
        2 * np.pi * (t - conf.static_start_s) / conf.look_period_s
    )
    jitter = _jitter(t, conf.jitter_m, conf.jitter_frequency_hz, rng)
    kind = conf.kind
    if kind is OutdoorMotion.DRONE_CRUISE:
        speed = (
            conf.speed_m_s
            * ramp
            * (
                1
                + conf.speed_variation
                * np.sin(2 * np.pi * t / conf.speed_period_s + phase[0])
            )
        )
        heading = (
            ramp
            * np.radians(conf.turn_deg)
            * np.sin(2 * np.pi * t / conf.turn_period_s + phase[1])
        )
        velocity = speed[:, None] * np.stack(
            [np.cos(heading), np.sin(heading), np.zeros_like(t)], axis=1
        )
        centre = start + _integrate(t, velocity) + ramp[:, None] * jitter
        centre -= centre[np.searchsorted(t, 0.0)] - start  # at `start` at t = 0
        return centre, heading, pitch
    if kind is OutdoorMotion.WALK:
        velocity = conf.speed_m_s * ramp[:, None] * np.array([1.0, 0.0, 0.0])
        step_hz = conf.jitter_frequency_hz[1]
        bob = conf.jitter_m * np.stack(
            [
                np.zeros_like(t),
                0.5 * np.sin(np.pi * step_hz * t + phase[0]),  # sway: once per stride
                np.sin(2 * np.pi * step_hz * t + phase[1]),  # bob: once per step
            ],
            axis=1,
        )
        centre = start + _integrate(t, velocity) + ramp[:, None] * bob
        centre -= centre[np.searchsorted(t, 0.0)] - start
        return centre, ramp * look, pitch
    if kind is OutdoorMotion.HOVER:
        return start + ramp[:, None] * jitter, ramp * look, pitch
    if kind is OutdoorMotion.PAN:
        yaw = ramp * look
        tilt = (
            ramp
            * np.radians(conf.tilt_deg)
            * np.sin(
                2 * np.pi * (t - conf.static_start_s) / conf.look_period_s + phase[2]
            )
        )
        axis = start - conf.pivot_m * _forward(np.zeros(1), np.zeros(1))[0]
        centre = axis + conf.pivot_m * _forward(yaw, np.zeros_like(t))
        return centre + ramp[:, None] * jitter, yaw, pitch + tilt
    # tripod turn: out to `look_deg` and back, once per period, about the centre
    turn = (
        np.radians(conf.look_deg)
        * 0.5
        * (
            1
            - np.cos(
                2 * np.pi * np.maximum(t - conf.static_start_s, 0) / conf.look_period_s
            )
        )
    )
    tilt = np.radians(conf.tilt_deg) * np.sin(
        np.pi * np.maximum(t - conf.static_start_s, 0) / conf.look_period_s
    )
    return np.tile(start, (len(t), 1)), ramp * turn, pitch + ramp * tilt


def outdoor_motion(
    conf: OutdoorMotionConfig,
    duration_s: float,
    body_from_cam: np.ndarray,
    rng: np.random.Generator,
) -> SplineMotion:
    """Motion over [0, duration_s] (plus a margin) of the body carrying the camera."""
    margin = 1.0
    t = np.arange(-margin, duration_s + margin + 1e-9, 1.0 / conf.sample_rate_hz)
    ramp = _ramp(t, conf.static_start_s, conf.ramp_s)
    centre, yaw, pitch = _path(conf, t, ramp, rng)
    shake = ramp[:, None] * np.radians(
        _jitter(t, conf.rotation_jitter_deg, (0.2, conf.rotation_jitter_hz), rng)
    )
    yaw, pitch, roll = yaw + shake[:, 0], pitch + shake[:, 1], shake[:, 2]
    world_from_cam = make_pose(
        look_at(centre, centre + _forward(yaw, pitch), roll), centre
    )
    world_from_body = world_from_cam @ inverse(body_from_cam)
    quat = quat_wxyz_from_matrix(world_from_body[:, :3, :3])
    return SplineMotion(t, world_from_body[:, :3, 3], quat)
