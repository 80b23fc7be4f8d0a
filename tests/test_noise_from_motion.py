"""Noise from a moving recording (`backend/evaluation/noise_estimation.py`) against
simulator truth: white-noise densities and random walks of a ScenarioRunner IMU."""

import dataclasses

import gtsam
import numpy as np
import pytest

from backend.evaluation.consistency import (
    ConsistencyConfig,
    flight_interval,
    window_nees,
)
from backend.evaluation.noise_estimation import (
    MotionNoiseConfig,
    component_covariances,
    estimation_windows,
    fit_variances,
    model_variances,
    tiled_windows,
)
from backend.evaluation.noise_from_motion import blocks_of, estimate_noise_from_motion
from backend.evaluation.smoother_shrinkage import shrinkage
from backend.vio.noise_model import NoiseConfig, preintegration_params
from backend.vio.preintegration import preintegrate
from frontend.geometry import exp_so3, make_pose
from frontend.noise import ImuNoiseModel
from frontend.types import ImuSamples, Sequence, Trajectory

RATE_HZ = 200.0
TRUTH = ImuNoiseModel(
    rate_hz=RATE_HZ,
    accel_sigma=np.array([0.3, 0.6, 0.15]),  # anisotropic: the axes must not mix
    gyro_sigma=np.array([0.02, 0.01, 0.04]),
    accel_random_walk=np.array([0.05, 0.05, 0.05]),
    gyro_random_walk=np.array([2e-3, 2e-3, 2e-3]),
)
NO_GT_ERROR = ConsistencyConfig(
    gt_position_sigma_m=0.0,
    gt_velocity_sigma_m_s=0.0,
    gt_attitude_sigma_rad=0.0,
    flight_speed_m_s=0.0,
)


def simulated(
    noise: ImuNoiseModel,
    duration_s: float,
    seed: int,
    walk: bool = False,
    gt_sigma: tuple[float, float] = (0.0, 0.0),
) -> Sequence:
    """Constant-twist motion (gtsam.ScenarioRunner) with white noise (and a bias
    random walk, `walk`) of `noise`; ground truth at the IMU rate with the true
    biases, its positions and attitudes perturbed by `gt_sigma` (m, rad)."""
    scenario = gtsam.ConstantTwistScenario(
        np.array([0.3, -0.2, 0.5]), np.array([1.0, 0.2, 0.1])
    )
    runner = gtsam.ScenarioRunner(
        scenario,
        gtsam.PreintegrationParams.MakeSharedU(9.81),
        1.0 / RATE_HZ,
        gtsam.imuBias.ConstantBias(),
    )
    rng = np.random.default_rng(seed)
    t = np.arange(0, duration_s, 1.0 / RATE_HZ)
    gyro = np.array([runner.actualAngularVelocity(x) for x in t])
    accel = np.array([runner.actualSpecificForce(x) for x in t])
    n = len(t)
    bg, ba = np.zeros((n, 3)), np.zeros((n, 3))
    if walk:
        step = np.sqrt(1.0 / RATE_HZ)
        bg = np.cumsum(rng.normal(size=(n, 3)) * noise.gyro_random_walk * step, 0)
        ba = np.cumsum(rng.normal(size=(n, 3)) * noise.accel_random_walk * step, 0)
    gyro += bg + rng.normal(size=gyro.shape) * noise.gyro_sigma
    accel += ba + rng.normal(size=accel.shape) * noise.accel_sigma
    poses = np.array([scenario.pose(x).matrix() for x in t])
    R = poses[:, :3, :3]
    p = poses[:, :3, 3] + rng.normal(size=(n, 3)) * gt_sigma[0]
    if gt_sigma[1] > 0:
        R = np.array([r @ exp_so3(rng.normal(size=3) * gt_sigma[1]) for r in R])
    velocity = np.array([scenario.velocity_n(x) for x in t])
    gt = Trajectory(t, make_pose(R, p), velocity, bg, ba)
    return Sequence(
        "simulated",
        __import__("pathlib").Path("."),
        ImuSamples(t, gyro, accel),
        (),
        (),
        gt,
    )


WHITE_ONLY = MotionNoiseConfig(
    walk_windows_s=(),
    check_windows_s=(0.25, 0.5, 1.0),
    consistency=NO_GT_ERROR,
)
WHITE = dataclasses.replace(  # no bias walk
    TRUTH, accel_random_walk=np.zeros(3), gyro_random_walk=np.zeros(3)
)
WRONG_BASE = dataclasses.replace(  # the start of the fit: far from the truth
    WHITE, accel_sigma=TRUTH.accel_sigma * 3, gyro_sigma=TRUTH.gyro_sigma * 0.4
)


def _truth_white(noise: ImuNoiseModel) -> np.ndarray:
    return np.sqrt(model_variances(noise)[:6])


def test_component_covariances_add_up_to_gtsam():
    """sum_k theta_k S_k equals the covariance GTSAM propagates for the model itself
    (consistency.py's, 4 substeps; the components use 1), within 1 %."""
    seq = simulated(TRUTH, 6.0, seed=3)
    conf = dataclasses.replace(NO_GT_ERROR, substeps=4)
    params = preintegration_params(NoiseConfig(integration_sigma=0.0), TRUTH)
    wn = window_nees(conf, params, seq, 2.0, np.array([1.0, 3.0]))
    for k, t0 in enumerate((1.0, 3.0)):
        S = component_covariances(
            seq, params.n_gravity, t0, 2.0, gtsam.imuBias.ConstantBias()
        )
        summed = np.einsum("k,kij->ij", model_variances(TRUTH)[:6], S[:6])
        scale = np.sqrt(np.outer(np.diag(summed), np.diag(summed)))
        assert np.abs(summed - wn.cov_imu[k]).max() / scale.max() < 0.01
        np.testing.assert_allclose(np.diag(summed), np.diag(wn.cov_imu[k]), rtol=0.01)


def test_consistency_random_walk_adds_the_walk_components():
    """`consistency.random_walk` (the held-out check's covariance): the window
    covariance is the sum of all 12 components, walks included, within 1 %
    (over 5 s the walk of TRUTH is 5.6-31x the white noise's variance, measured:
    a covariance without it fails)."""
    seq = simulated(TRUTH, 8.0, seed=3)
    conf = dataclasses.replace(NO_GT_ERROR, substeps=4, random_walk=True)
    params = preintegration_params(NoiseConfig(integration_sigma=0.0), TRUTH)
    wn = window_nees(conf, params, seq, 5.0, np.array([1.0]))
    S = component_covariances(
        seq, params.n_gravity, 1.0, 5.0, gtsam.imuBias.ConstantBias()
    )
    full = np.einsum("k,kij->ij", model_variances(TRUTH), S[:12])
    white = np.einsum("k,kij->ij", model_variances(TRUTH)[:6], S[:6])
    np.testing.assert_allclose(np.diag(wn.cov_imu[0]), np.diag(full), rtol=0.01)
    assert np.all(np.diag(full) > 3 * np.diag(white))


@pytest.fixture(scope="module")
def white_fit():
    seq = simulated(WHITE, 121.0, seed=1)
    return estimate_noise_from_motion(seq, WRONG_BASE, WHITE_ONLY)


def test_white_noise_recovered_within_its_error(white_fit):
    fit = white_fit.white
    truth = _truth_white(WHITE)
    err = fit.relative_error() * fit.density
    assert fit.converged
    assert np.all(fit.relative_error() < 0.1)  # 120 s: a useful precision
    assert np.all(np.abs(fit.density - truth) < 3 * err), (fit.density / truth, err)
    # the held-out windows judge the estimated model consistent at every length
    assert white_fit.trusted_windows_s == (0.25, 0.5, 1.0)


def test_the_reported_error_is_the_real_one():
    """Over 8 seeds (61 s each) the spread of the estimates matches the standard
    error the fit reports (measured over 12 seeds: ratio 0.85-1.22 per axis, mean
    estimate / truth 0.966-1.009), and the estimate is unbiased within 3 standard
    errors of the mean: the '3x its error' tolerances above rest on it."""
    truth = _truth_white(WHITE)
    est, se = [], []
    for seed in range(10, 18):
        seq = simulated(WHITE, 61.0, seed=seed)
        fit = estimate_noise_from_motion(seq, WRONG_BASE, WHITE_ONLY).white
        est.append(fit.density / truth)
        se.append(fit.relative_error())
    spread, reported = np.std(est, 0, ddof=1), np.mean(se, 0)
    assert np.all((spread / reported > 0.5) & (spread / reported < 2)), (
        spread / reported
    )
    assert np.all(np.abs(np.mean(est, 0) - 1) < 3 * reported / np.sqrt(len(est)))


def test_a_doubled_noise_is_seen(white_fit):
    """The same motion and seed with twice the noise: the estimate doubles (within
    3 of its errors), and each estimate's 95 % interval excludes the other."""
    doubled = dataclasses.replace(
        WHITE, accel_sigma=2 * WHITE.accel_sigma, gyro_sigma=2 * WHITE.gyro_sigma
    )
    fit2 = estimate_noise_from_motion(
        simulated(doubled, 121.0, seed=1), WRONG_BASE, WHITE_ONLY
    ).white
    fit1 = white_fit.white
    ratio = fit2.density / fit1.density
    rel = np.hypot(fit1.relative_error(), fit2.relative_error())
    assert np.all(np.abs(ratio - 2) < 3 * 2 * rel), ratio
    assert np.all(fit2.interval()[:, 0] > fit1.interval()[:, 1])


def test_trajectory_error_is_accounted_for():
    """A trajectory with 1 mm / 1 mrad errors at every sample: with those sigmas in
    the model the truth is recovered; without them the estimate absorbs them."""
    seq = simulated(WHITE, 121.0, seed=2, gt_sigma=(1e-3, 1e-3))
    sigmas = dict(gt_position_sigma_m=1e-3, gt_attitude_sigma_rad=1e-3)
    conf = dataclasses.replace(
        WHITE_ONLY, consistency=dataclasses.replace(NO_GT_ERROR, **sigmas)
    )
    fit = estimate_noise_from_motion(seq, WRONG_BASE, conf).white
    truth = _truth_white(WHITE)
    err = fit.relative_error() * fit.density
    assert np.all(np.abs(fit.density - truth) < 3 * err), fit.density / truth
    ignored = estimate_noise_from_motion(seq, WRONG_BASE, WHITE_ONLY).white
    assert np.mean(ignored.density[3:] / truth[3:]) > 1.3  # gyro: 1 mrad is large


def test_random_walk_recovered_within_its_error():
    seq = simulated(TRUTH, 241.0, seed=4, walk=True)
    conf = dataclasses.replace(
        WHITE_ONLY, walk_windows_s=(2.0, 5.0), check_windows_s=(0.5, 2.0)
    )
    base = dataclasses.replace(  # white noise from stage 1, walks from 1e-4 x truth
        WRONG_BASE,
        accel_random_walk=TRUTH.accel_random_walk * 1e-4,
        gyro_random_walk=TRUTH.gyro_random_walk * 1e-4,
    )
    res = estimate_noise_from_motion(seq, base, conf)
    walk = res.walk
    assert walk is not None
    truth = np.sqrt(model_variances(TRUTH)[6:])
    err = walk.relative_error() * walk.density
    assert np.all(np.abs(walk.density - truth) < 3 * err), (walk.density / truth, err)
    assert np.all(walk.relative_error() < 0.5)


def fused(
    seq: Sequence, noise: ImuNoiseModel, sigma_p: float, sigma_r: float, seed: int
) -> tuple[Trajectory, gtsam.NonlinearFactorGraph, gtsam.Values]:
    """A VIO-like trajectory: keyframes every 0.1 s of a GTSAM batch smoother with
    IMU factors (the true noise, zero bias) and pose priors at truth + noise
    (sigma_p m, sigma_r rad per axis) standing in for vision."""
    from gtsam.symbol_shorthand import B, V, X

    gt = seq.ground_truth
    assert gt is not None
    rng = np.random.default_rng(seed)
    params = preintegration_params(NoiseConfig(integration_sigma=0.0), noise)
    kf = np.arange(0, len(gt), int(round(0.1 * RATE_HZ)))
    t = gt.timestamps
    graph, init = gtsam.NonlinearFactorGraph(), gtsam.Values()
    bias = gtsam.imuBias.ConstantBias()
    graph.add(
        gtsam.PriorFactorConstantBias(
            B(0), bias, gtsam.noiseModel.Isotropic.Sigma(6, 1e-6)
        )
    )
    init.insert(B(0), bias)
    prior = gtsam.noiseModel.Diagonal.Sigmas(np.r_[[sigma_r] * 3, [sigma_p] * 3])
    for k, i in enumerate(kf):
        T = gt.world_from_body[i]
        R = T[:3, :3] @ exp_so3(rng.normal(size=3) * sigma_r)
        p = T[:3, 3] + T[:3, :3] @ (rng.normal(size=3) * sigma_p)
        graph.add(gtsam.PriorFactorPose3(X(k), gtsam.Pose3(make_pose(R, p)), prior))
        init.insert(X(k), gtsam.Pose3(T))
        init.insert(V(k), gt.velocity[i])
        if k:
            pim = preintegrate(params, seq.imu, t[kf[k - 1]], t[i], bias, 1, False)
            graph.add(gtsam.ImuFactor(X(k - 1), V(k - 1), X(k), V(k), B(0), pim))
    values = gtsam.LevenbergMarquardtOptimizer(graph, init).optimize()
    poses = np.array([values.atPose3(X(k)).matrix() for k in range(len(kf))])
    vel = np.array([values.atVector(V(k)) for k in range(len(kf))])
    zero = np.zeros((len(kf), 3))
    return Trajectory(t[kf], poses, vel, zero, zero), graph, values


SMOOTHED = MotionNoiseConfig(
    white_windows_s=(0.2, 0.5),  # keyframe to keyframe
    walk_windows_s=(),
    check_windows_s=(0.5,),
    block_s=5.0,
    consistency=NO_GT_ERROR,
)


def test_a_vio_like_trajectory_shrinks_and_the_correction_restores():
    """Along a smoothed trajectory (pose priors 1 cm / 5 mrad every 0.1 s) the
    residuals are shrunk by the fusion: the plain estimate is 0.19-0.55x the truth
    (measured). With the smoother's joint covariance subtracted
    (`smoother_shrinkage.shrinkage`, Cov(r) = S - H P H^T) it is the truth: measured
    within 3 % here (within 8 % with 3 mm / 1 mrad priors,
    scripts/bench_noise_smoother_shrink.py); asserted within 25 %."""
    seq = simulated(WHITE, 61.0, seed=1)
    traj, graph, values = fused(seq, WHITE, 1e-2, 5e-3, seed=0)
    est_blocks, _ = blocks_of(flight_interval(traj, SMOOTHED.consistency), SMOOTHED)
    starts, lengths, cluster = tiled_windows(est_blocks, (0.2, 0.5), traj.timestamps)
    along = dataclasses.replace(seq, ground_truth=traj)
    params = preintegration_params(NoiseConfig(), WHITE)
    w = estimation_windows(along, SMOOTHED, params, starts, lengths, cluster)
    removed = shrinkage(
        gtsam.Marginals(graph, values), values, traj.timestamps, seq, params,
        starts, lengths,
    )  # fmt: skip
    theta0 = np.r_[model_variances(WRONG_BASE), np.full(3, 1e-14)]
    truth = _truth_white(WHITE)
    plain = fit_variances(w, np.arange(6), theta0).density / truth
    corrected = (
        fit_variances(
            dataclasses.replace(w, cov_gt=w.cov_gt - removed), np.arange(6), theta0
        ).density
        / truth
    )
    assert np.mean(plain) < 0.6, plain  # the shrinkage is real
    assert np.all(np.abs(corrected - 1) < 0.25), corrected
