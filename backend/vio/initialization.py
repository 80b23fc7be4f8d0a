"""First state of the estimator: static start (gravity and gyro bias at rest), moving
start (visual-inertial alignment, `backend/vio/alignment.py`; approximate if it fails),
or ground truth (for experiments, clearly labelled)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from frontend.config import StrEnum
from frontend.config_ranges import pos, ranged
from frontend.errors import InputError
from frontend.geometry import (
    gravity_aligned_rotation,
    make_pose,
    matrix_from_quat_wxyz,
    quat_wxyz_from_matrix,
)
from frontend.noise import ImuNoiseModel
from frontend.types import ImuSamples, Trajectory

from .alignment_types import AlignmentConfig, AlignmentResult

# Yaw is unobservable from gravity: any value will do, and its prior only fixes the
# gauge. A loose one (1 rad) left iSAM2's Cholesky indeterminate next to the stiff IMU
# factors of a landmark-free first window (mono), so it is kept moderate.
YAW_SIGMA = 0.1


class InitMode(StrEnum):
    AUTO = "auto"
    STATIC = "static"
    VISUAL_INERTIAL = "visual_inertial"
    GROUND_TRUTH = "ground_truth"


@dataclass(frozen=True, kw_only=True)
class BiasPriorConfig:
    """Priors on the biases of a segment's first state."""

    accel_sigma_m_s2: float | None = ranged(None, pos())
    """Accelerometer bias (not estimated at start), m/s^2; None: the device file's
    `turn_on_bias_sigma` per axis, else 0.2."""
    gyro_sigma_rad_s: float | None = ranged(None, pos())
    """Gyro bias when it is not estimated (approximate start), rad/s; None: the
    device file's `turn_on_bias_sigma` per axis, else 0.05."""
    estimated_gyro_sigma_rad_s: float = ranged(0.005, pos())
    """Gyro bias estimated at start (mean at rest, or from the visual rotations),
    rad/s."""


def bias_sigmas(
    conf: BiasPriorConfig, noise: ImuNoiseModel | None, gyro_estimated: bool
) -> np.ndarray:
    """(6,) prior sigmas, accelerometer then gyro."""

    def pick(
        value: float | None, device: np.ndarray | None, default: float
    ) -> np.ndarray:
        if value is not None:
            return np.full(3, value)
        if device is not None and np.all(device > 0):
            return np.asarray(device, float)
        return np.full(3, default)

    acc_device = None if noise is None else noise.accel_turn_on_bias
    gyro_device = None if noise is None else noise.gyro_turn_on_bias
    acc = pick(conf.accel_sigma_m_s2, acc_device, 0.2)
    if gyro_estimated:
        gyro = np.full(3, conf.estimated_gyro_sigma_rad_s)
    else:
        gyro = pick(conf.gyro_sigma_rad_s, gyro_device, 0.05)
    return np.concatenate([acc, gyro])


@dataclass(frozen=True, kw_only=True)
class InitConfig:
    mode: InitMode = InitMode.AUTO
    """auto: static if the device rests at the start, else visual-inertial alignment
    (approximate moving start if that fails); visual_inertial: alignment even at rest;
    static: require rest; ground_truth: the first state from the ground truth
    (experiments only)."""
    window_s: float = ranged(1.0, pos(3600))
    """IMU window used to detect rest and average gravity and gyro bias, seconds."""
    max_gyro_std: float = ranged(0.01, pos())
    """At rest the std of 0.1 s gyro means is below this, rad/s."""
    max_accel_std: float = ranged(0.15, pos())
    """At rest the std of 0.1 s accelerometer means is below this, m/s^2."""
    block_s: float = ranged(0.1, pos(3600))
    """Block length whose means are compared: averages out vibration (rotors),
    seconds."""
    max_rest_rate_rad_s: float = ranged(0.15, pos())
    """At rest the mean gyro rate is its bias, below this (rad/s): a steady turn
    faster than it is not rest (its block means agree too). Below the health
    check's `recovery.max_gyro_bias_rad_s`, so a static start never begins with a
    bias the monitor rejects."""
    alignment: AlignmentConfig = field(default_factory=AlignmentConfig)
    """Moving start: visual-inertial alignment of the first keyframes."""
    bias_prior: BiasPriorConfig = field(default_factory=BiasPriorConfig)
    """Bias priors of the first state (from the device file by default)."""


@dataclass(frozen=True)
class InitialState:
    t: float
    world_from_body: np.ndarray  # (4, 4)
    velocity: np.ndarray  # (3,)
    gyro_bias: np.ndarray  # (3,)
    accel_bias: np.ndarray  # (3,)
    method: str  # "static", "visual_inertial", "moving_approximate", "ground_truth"
    pose_covariance: np.ndarray  # (6, 6) GTSAM Pose3 tangent (rotation rad, position m)
    velocity_sigma: float
    bias_sigma: np.ndarray  # (6,) accel, gyro


def is_static(conf: InitConfig, imu: ImuSamples, t0: float, t1: float) -> bool:
    """Rest: means over short blocks stay put (white noise and vibration average
    out), the mean rate is a plausible bias (a steady turn's block means agree too),
    and the samples move at all (a frozen IMU repeats one sample)."""
    w = imu.slice(t0, t1)
    per_block = max(1, int(round(conf.block_s * w.rate_hz))) if len(w) > 1 else 1
    num_blocks = len(w) // per_block
    if num_blocks < 4:
        return False
    if frozen(w) or np.linalg.norm(w.gyro.mean(0)) > conf.max_rest_rate_rad_s:
        return False
    n = num_blocks * per_block
    gyro = w.gyro[:n].reshape(num_blocks, per_block, 3).mean(1)
    accel = w.accel[:n].reshape(num_blocks, per_block, 3).mean(1)
    return bool(
        gyro.std(0).max() < conf.max_gyro_std
        and accel.std(0).max() < conf.max_accel_std
    )


def frozen(samples: ImuSamples) -> bool:
    """Every channel repeats one value: no sensor at rest does that (its noise or
    at least its quantization moves), a stalled driver does."""
    return bool(
        len(samples) >= 5
        and np.all(np.ptp(samples.gyro, axis=0) == 0)
        and np.all(np.ptp(samples.accel, axis=0) == 0)
    )


def pose_covariance(
    world_from_body: np.ndarray,
    tilt_sigma: float,
    yaw_sigma: float,
    position_sigma: float,
) -> np.ndarray:
    """(6, 6) covariance loose about world z (yaw), expressed in the body-local
    tangent."""
    R = world_from_body[:3, :3]
    cov = np.zeros((6, 6))
    cov[:3, :3] = R.T @ np.diag([tilt_sigma**2, tilt_sigma**2, yaw_sigma**2]) @ R
    cov[3:, 3:] = np.eye(3) * position_sigma**2
    return cov


def _interpolate_truth(
    gt: Trajectory, t: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    i = int(np.clip(np.searchsorted(gt.timestamps, t), 1, len(gt) - 1))
    w = (t - gt.timestamps[i - 1]) / (gt.timestamps[i] - gt.timestamps[i - 1])
    p = (1 - w) * gt.positions[i - 1] + w * gt.positions[i]
    q = quat_wxyz_from_matrix(gt.world_from_body[[i - 1, i], :3, :3])
    if q[0] @ q[1] < 0:
        q[1] = -q[1]
    R = matrix_from_quat_wxyz(((1 - w) * q[0] + w * q[1])[None])[0]

    def lerp(a: np.ndarray | None) -> np.ndarray:
        return np.zeros(3) if a is None else (1 - w) * a[i - 1] + w * a[i]

    return make_pose(R, p), lerp(gt.velocity), lerp(gt.gyro_bias), lerp(gt.accel_bias)


def aligned_state(t: float, a: AlignmentResult, bias_sigma: np.ndarray) -> InitialState:
    """The first keyframe's state from a visual-inertial alignment."""
    tilt = max(a.tilt_sigma, 0.01)  # floors: the alignment's own covariance is small
    return InitialState(
        t,
        a.world_from_body,
        a.velocity,
        a.gyro_bias,
        a.accel_bias,
        "visual_inertial",
        pose_covariance(a.world_from_body, tilt, YAW_SIGMA, 1e-3),
        max(a.velocity_sigma, 0.05),
        bias_sigma,
    )


def initialize(
    conf: InitConfig,
    imu: ImuSamples,
    t: float,
    ground_truth: Trajectory | None,
    noise: ImuNoiseModel | None = None,
) -> InitialState:
    """The state at time t (the first keyframe) and how certain it is; bias priors
    from `conf.bias_prior`, defaulting to the device's turn-on bias sigmas."""
    if conf.mode is InitMode.GROUND_TRUTH:
        if ground_truth is None:
            raise InputError(
                "init.mode is ground_truth but the sequence has no ground truth"
            )
        T, v, bg, ba = _interpolate_truth(ground_truth, t)
        return InitialState(
            t,
            T,
            v,
            bg,
            ba,
            "ground_truth",
            pose_covariance(T, 1e-3, 1e-3, 1e-3),
            0.01,
            np.array([0.02] * 3 + [2e-3] * 3),  # the truth's biases: known well
        )
    window = imu.slice(t - conf.window_s, t)
    if len(window) < 5:
        window = imu.slice(t, t + conf.window_s)
    static = is_static(conf, imu, window.timestamps[0], window.timestamps[-1])
    if conf.mode is InitMode.STATIC and not static:
        raise InputError(
            f"init.mode is static but the device moves at t={t:.3f} s; use"
            " init.mode=auto"
        )
    f = window.accel.mean(0)
    R = gravity_aligned_rotation(f) if not imu.gravity_removed else np.eye(3)
    T = make_pose(R, np.zeros(3))
    if (
        static
    ):  # yaw is unobservable: loose on yaw, tight on roll/pitch; gyro bias = mean
        return InitialState(
            t,
            T,
            np.zeros(3),
            window.gyro.mean(0),
            np.zeros(3),
            "static",
            pose_covariance(T, 0.01, YAW_SIGMA, 1e-3),
            0.01,
            bias_sigmas(conf.bias_prior, noise, gyro_estimated=True),
        )
    # moving: gravity from the mean specific force is only approximate (the device
    # accelerates); loose priors let vision and the IMU factors pull the state in
    return InitialState(
        t,
        T,
        np.zeros(3),
        np.zeros(3),
        np.zeros(3),
        "moving_approximate",
        pose_covariance(T, 0.1, YAW_SIGMA, 1e-3),
        1.0,
        bias_sigmas(conf.bias_prior, noise, gyro_estimated=False),
    )
