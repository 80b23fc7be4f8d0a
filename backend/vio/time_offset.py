"""The camera-IMU clock offset td as a state of the smoother (`timing.estimate_td`).

A keyframe stamped t_cam is placed at t_p = t_cam + td_p in the IMU clock, td_p the
estimate when it arrived; its IMU state X(k), V(k) lives at t_p. Its images were
taken at t_cam + td, td the true offset, so its vision factors act on a second pose
C(k), the body at t_p + delta with delta = td - td_p. One factor per keyframe ties
the two through the body's motion over delta, from the IMU at t_p:

    C(k) = X(k) * S(delta),  S = (Exp(phi), u),
    phi = w delta + a_w delta^2 / 2        (gyro rate w and its rate of change a_w,
                                            body frame, bias removed)
    u   = R^T v delta + a_b delta^2 / 2    (v the velocity state, a_b = accel - bias
                                            + R^T g: body-frame acceleration)

and td is one variable D(0) (milliseconds, so that iSAM2's relinearization threshold
means 0.05 ms) that every keyframe of the window shares, with a prior from the
config or the calibration (Kalibr's `timeshift_cam_imu`). This is the pose-shift
form of the feature-velocity model of VINS-Mono (Qin & Shen, "Online temporal
calibration for monocular visual-inertial systems", 2018): instead of moving each
observation by its image velocity times td, the camera pose is moved by the body's
velocity times td, which costs one factor per keyframe instead of one per
observation. td is seen wherever the body moves: the vision poses then differ from
the IMU poses by ~ (w, v) x delta.

Approximations: second order in delta (the third-order rotation term, ~ jerk x
delta^3 / 6, is below 1e-5 rad at 20 ms); a_b's gravity term is taken at the
predicted rotation and the Jacobians drop the second-order terms (the residual is
exact to second order, so the solution does not depend on them).
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np
from gtsam.symbol_shorthand import C, D, V, X

from frontend.types import ImuSamples

TD_KEY = D(0)
MS = 1e-3  # D(0) is in milliseconds


@dataclass(frozen=True)
class BodyMotion:
    """The body's motion at a keyframe's placement time, from the IMU."""

    omega: np.ndarray  # (3,) body angular velocity, bias removed, rad/s
    omega_rate: np.ndarray  # (3,) its rate of change, rad/s^2
    accel: np.ndarray  # (3,) body-frame acceleration (gravity included), m/s^2


def body_motion(
    imu: ImuSamples,
    t: float,
    bias: gtsam.imuBias.ConstantBias,
    world_from_body: np.ndarray,
    gravity: np.ndarray,
) -> BodyMotion:
    """The IMU's rate and acceleration at t (linear between samples)."""
    ts = imu.timestamps
    i = int(np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 2))
    s = float(np.clip((t - ts[i]) / (ts[i + 1] - ts[i]), 0.0, 1.0))
    gyro = (1 - s) * imu.gyro[i] + s * imu.gyro[i + 1]
    accel = (1 - s) * imu.accel[i] + s * imu.accel[i + 1]
    rate = (imu.gyro[i + 1] - imu.gyro[i]) / (ts[i + 1] - ts[i])
    R = world_from_body[:3, :3]
    return BodyMotion(
        gyro - bias.gyroscope(),
        rate,
        accel - bias.accelerometer() + R.T @ gravity,
    )


def shift(motion: BodyMotion, R: np.ndarray, v: np.ndarray, delta: float):
    """S(delta) of the module docstring, as (rotation vector phi, translation u)."""
    phi = motion.omega * delta + 0.5 * motion.omega_rate * delta * delta
    u = R.T @ v * delta + 0.5 * motion.accel * delta * delta
    return phi, u


def shifted_pose(
    world_from_body: np.ndarray,
    v: np.ndarray,
    motion: BodyMotion,
    delta: float,
) -> np.ndarray:
    """The body pose delta seconds after world_from_body (4, 4)."""
    phi, u = shift(motion, world_from_body[:3, :3], v, delta)
    S = gtsam.Pose3(gtsam.Rot3.Expmap(phi), u)
    return (gtsam.Pose3(world_from_body) * S).matrix()


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def time_shift_factor(
    k: int, motion: BodyMotion, td_placed_s: float, sigma: float
) -> gtsam.CustomFactor:
    """C(k) = X(k) S(td - td_placed), with V(k) and td = D(0); residual
    Log(S^-1 X^-1 C) (rotation rad, translation m), isotropic sigma."""
    placed_ms = td_placed_s / MS

    def error(this, values: gtsam.Values, H) -> np.ndarray:
        Cp = values.atPose3(C(k))
        Xp = values.atPose3(X(k))
        v = values.atVector(V(k))
        td_ms = values.atVector(TD_KEY)[0]
        delta = (td_ms - placed_ms) * MS
        R = Xp.rotation().matrix()
        phi, u = shift(motion, R, v, delta)
        Rphi = gtsam.Rot3.Expmap(phi)
        S = gtsam.Pose3(Rphi, u)
        Dp = Xp.between(Cp)
        A = S.between(Dp)
        e = gtsam.Pose3.Logmap(A)
        if H is not None:
            Jinv = gtsam.Pose3.LogmapDerivative(A)
            # A's right perturbation from S's: -Ad(A^-1); S's from (phi, u)
            M = np.zeros((6, 6))
            M[:3, :3] = gtsam.Rot3.ExpmapDerivative(phi)
            M[3:, 3:] = Rphi.matrix().T
            Hq = -Jinv @ A.inverse().AdjointMap() @ M  # d e / d (phi, u)
            Hx = -Jinv @ Dp.inverse().AdjointMap()
            Hx[:, :3] += Hq[:, 3:] @ _skew(R.T @ v * delta)  # u through R^T
            dphi = motion.omega + motion.omega_rate * delta
            du = R.T @ v + motion.accel * delta
            H[0] = Jinv
            H[1] = Hx
            H[2] = Hq[:, 3:] @ R.T * delta
            H[3] = (Hq @ np.concatenate([dphi, du]) * MS).reshape(6, 1)
        return e

    return gtsam.CustomFactor(
        gtsam.noiseModel.Isotropic.Sigma(6, sigma),
        [C(k), X(k), V(k), TD_KEY],
        error,
    )


def td_prior(td_s: float, sigma_s: float) -> gtsam.PriorFactorVector:
    return gtsam.PriorFactorVector(
        TD_KEY, np.array([td_s / MS]), gtsam.noiseModel.Isotropic.Sigma(1, sigma_s / MS)
    )


def td_value(td_s: float) -> np.ndarray:
    return np.array([td_s / MS])


def td_of(values: gtsam.Values) -> float:
    """td in seconds from a solution."""
    return float(values.atVector(TD_KEY)[0]) * MS
