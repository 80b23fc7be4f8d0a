"""Small pure builders of GTSAM factors; keys from gtsam.symbol_shorthand."""

from __future__ import annotations

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, L, V, X

from frontend.config import StrEnum
from frontend.types import CameraCalibration


class RobustLoss(StrEnum):
    NONE = "none"
    HUBER = "huber"
    CAUCHY = "cauchy"


def calibration(cam: CameraCalibration) -> gtsam.Cal3_S2:
    """GTSAM pinhole of a camera (its observations are undistorted beforehand)."""
    K = cam.model.K
    return gtsam.Cal3_S2(K[0, 0], K[1, 1], 0.0, K[0, 2], K[1, 2])


def to_pixels(cam: CameraCalibration, xy: np.ndarray) -> np.ndarray:
    """Normalized coordinates (..., 2) -> undistorted pixels of the pinhole."""
    K = cam.model.K
    return xy * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]


def to_pose3(b_from_a: np.ndarray) -> gtsam.Pose3:
    return gtsam.Pose3(np.asarray(b_from_a, float))


def from_pose3(pose: gtsam.Pose3) -> np.ndarray:
    return pose.matrix()


def combined_imu_factor(
    i: int, j: int, pim: gtsam.PreintegratedCombinedMeasurements
) -> gtsam.CombinedImuFactor:
    """IMU between keyframes i and j with the bias random walk B(i) -> B(j) inside."""
    return gtsam.CombinedImuFactor(X(i), V(i), X(j), V(j), B(i), B(j), pim)


def imu_factor(
    i: int, j: int, bias: int, pim: gtsam.PreintegratedImuMeasurements
) -> gtsam.ImuFactor:
    """IMU between keyframes i and j, at the bias B(bias) (which may be shared)."""
    return gtsam.ImuFactor(X(i), V(i), X(j), V(j), B(bias), pim)


def bias_between(i: int, j: int, sigmas: np.ndarray) -> gtsam.BetweenFactorConstantBias:
    """Bias random walk from B(i) to B(j); sigmas (6,) accel then gyro, over the
    span."""
    return gtsam.BetweenFactorConstantBias(
        B(i),
        B(j),
        gtsam.imuBias.ConstantBias(),
        gtsam.noiseModel.Diagonal.Sigmas(sigmas),
    )


def state_priors(
    i: int,
    world_from_body: np.ndarray,
    velocity: np.ndarray,
    bias: gtsam.imuBias.ConstantBias,
    pose_cov: np.ndarray,
    vel_sigma: float,
    bias_sigma: np.ndarray,
) -> list[gtsam.NonlinearFactor]:
    """Priors on X(i) ((6, 6) tangent covariance), V(i) (m/s) and B(i) ((6,) acc,
    gyro)."""
    return [
        gtsam.PriorFactorPose3(
            X(i),
            to_pose3(world_from_body),
            gtsam.noiseModel.Gaussian.Covariance(pose_cov),
        ),
        gtsam.PriorFactorVector(
            V(i), velocity, gtsam.noiseModel.Isotropic.Sigma(3, vel_sigma)
        ),
        gtsam.PriorFactorConstantBias(
            B(i), bias, gtsam.noiseModel.Diagonal.Sigmas(bias_sigma)
        ),
    ]


def pixel_noise(sigma_px: float, loss: RobustLoss, k: float) -> gtsam.noiseModel.Base:
    base = gtsam.noiseModel.Isotropic.Sigma(2, sigma_px)
    if loss is RobustLoss.HUBER:
        return gtsam.noiseModel.Robust.Create(
            gtsam.noiseModel.mEstimator.Huber.Create(k), base
        )
    if loss is RobustLoss.CAUCHY:
        return gtsam.noiseModel.Robust.Create(
            gtsam.noiseModel.mEstimator.Cauchy.Create(k), base
        )
    return base


def projection_factor(
    i: int,
    j: int,
    pixel: np.ndarray,
    noise: gtsam.noiseModel.Base,
    K: gtsam.Cal3_S2,
    body_from_cam: gtsam.Pose3,
) -> gtsam.GenericProjectionFactorCal3_S2:
    """Undistorted pixel of landmark j seen from keyframe i's camera at
    body_from_cam."""
    return gtsam.GenericProjectionFactorCal3_S2(
        pixel, noise, X(i), L(j), K, body_from_cam
    )


def landmark_prior(
    j: int, point: np.ndarray, sigma_m: float
) -> gtsam.PriorFactorPoint3:
    """Weak prior that keeps a landmark determinate for iSAM2."""
    return gtsam.PriorFactorPoint3(
        L(j), point, gtsam.noiseModel.Isotropic.Sigma(3, sigma_m)
    )


def zero_motion(
    i: int, j: int, sigma_v: float, sigma_pose: float
) -> list[gtsam.NonlinearFactor]:
    """Zero velocity at j and no pose change i -> j (device at rest)."""
    return [
        gtsam.PriorFactorVector(
            V(j), np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(3, sigma_v)
        ),
        gtsam.BetweenFactorPose3(
            X(i), X(j), gtsam.Pose3(), gtsam.noiseModel.Isotropic.Sigma(6, sigma_pose)
        ),
    ]
