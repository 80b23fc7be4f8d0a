"""NEES of preintegration windows (`backend/evaluation/consistency.py`, `mobivio imu
consistency`) against analytic chi^2 values and an independent computation on real
EuRoC data."""

import json

import gtsam
import numpy as np
import pytest

from backend.evaluation.consistency import (
    ConsistencyConfig,
    recommended_inflation,
    usable_windows,
    window_nees,
)
from backend.vio.noise_model import NoiseConfig, preintegration_params
from frontend.geometry import make_pose
from frontend.noise import ImuNoiseModel
from frontend.types import ImuSamples, Sequence, Trajectory

from .conftest import run_cli, shared

RATE_HZ = 1000.0  # fine steps: the zero-order hold adds < 1 % of the noise
NO_GT_ERROR = ConsistencyConfig(
    gt_position_sigma_m=0.0, gt_velocity_sigma_m_s=0.0, gt_attitude_sigma_rad=0.0
)


def synthetic_sequence(noise: ImuNoiseModel, duration_s: float, seed: int) -> Sequence:
    """Constant-twist motion (gtsam.ScenarioRunner), white noise of `noise`, exact
    ground truth with velocity and zero biases at the IMU rate."""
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
    gyro += rng.normal(size=gyro.shape) * noise.gyro_sigma
    accel += rng.normal(size=accel.shape) * noise.accel_sigma
    poses = np.array([scenario.pose(x).matrix() for x in t])
    velocity = np.array([scenario.velocity_n(x) for x in t])
    zeros = np.zeros_like(velocity)
    gt = Trajectory(
        t, make_pose(poses[:, :3, :3], poses[:, :3, 3]), velocity, zeros, zeros
    )
    return Sequence(
        "synthetic",
        __import__("pathlib").Path("."),
        ImuSamples(t, gyro, accel),
        (),
        (),
        gt,
    )


NOISE = ImuNoiseModel(
    rate_hz=RATE_HZ,
    accel_sigma=np.array([0.3, 0.9, 2.0]),  # anisotropic: frames matter
    gyro_sigma=np.array([0.005, 0.02, 0.05]),
)
STARTS = np.arange(0.5, 200.0, 1.0)  # disjoint 1 s windows: independent draws


@pytest.fixture(scope="module")
def synthetic_seq():
    return synthetic_sequence(NOISE, 201.0, seed=0)


@pytest.fixture(scope="module")
def synthetic(synthetic_seq):
    params = preintegration_params(NoiseConfig(integration_sigma=0.0), NOISE)
    return window_nees(NO_GT_ERROR, params, synthetic_seq, 1.0, STARTS)


def test_nees_is_chi2_on_a_right_noise_model(synthetic):
    """White noise drawn with the model's own sigmas: the mean NEES of 200 windows is
    chi^2's mean (3, 3, 6) within 3.5 standard errors. Fails when GTSAM's [rot, pos]
    blocks are swapped or the position error is taken in the world frame instead of
    the start's body frame (both checked by hand: mean NEES 10-1000)."""
    mean = synthetic.nees().mean(0)
    n = len(synthetic.error)
    for dof, m in zip((3, 3, 6), mean, strict=True):
        assert abs(m - dof) < 3.5 * np.sqrt(2 * dof / n), mean


def test_recommended_inflation_undoes_a_wrong_scale(synthetic):
    """The model is right: the recommended inflation is ~1. Noise 3x too small in the
    model (errors unchanged, covariance / 9): recommended ~3."""
    assert 0.85 < recommended_inflation([synthetic], 1.0) < 1.15
    assert 2.5 < recommended_inflation([synthetic], 1.0, inflation=1 / 3) * 9 < 3.5


def test_a_short_sequence_keeps_the_windows_that_fit():
    """8 s of ground truth, 1 s margins, 1.5 s spacing: a window of L s has starts
    1, 2.5, ... below 7 - L, so 5 s leaves 1 start and 2 s leaves 3 (1, 2.5, 4): the
    5 s window is left out and the others kept; with only 5 s windows it fails."""
    from frontend.errors import InputError

    seq = synthetic_sequence(NOISE, 8.0, seed=1)
    conf = ConsistencyConfig(flight_speed_m_s=0.0)  # (0.25, 0.5, 1, 2, 5)
    assert usable_windows(seq.ground_truth, conf) == (0.25, 0.5, 1.0, 2.0)
    with pytest.raises(InputError, match="only 1 windows of 5"):
        usable_windows(seq.ground_truth, ConsistencyConfig(windows_s=(5.0,)))


def test_ground_truth_error_is_accounted_for(synthetic_seq):
    """Ground truth with a known attitude (3 mrad) and velocity (3 cm/s) error per
    sample: ignoring it the NEES is far above chi^2's mean (the tilt times gravity);
    with the same sigmas in `ConsistencyConfig` it is back at 3 / 3 / 6. Fails if the
    attitude error's gravity term ([dP]x) or the velocity term is dropped."""
    from dataclasses import replace

    from frontend.geometry import exp_so3

    rng = np.random.default_rng(1)
    gt = synthetic_seq.ground_truth
    att, vel = 3e-3, 3e-2
    tilted = gt.world_from_body.copy()
    tilted[:, :3, :3] = tilted[:, :3, :3] @ exp_so3(rng.normal(size=(len(gt), 3)) * att)
    noisy = replace(
        synthetic_seq,
        ground_truth=replace(
            gt,
            world_from_body=tilted,
            velocity=gt.velocity + rng.normal(size=gt.velocity.shape) * vel,
        ),
    )
    params = preintegration_params(NoiseConfig(integration_sigma=0.0), NOISE)
    conf = replace(NO_GT_ERROR, gt_attitude_sigma_rad=att, gt_velocity_sigma_m_s=vel)
    w = window_nees(conf, params, noisy, 1.0, STARTS)
    assert w.nees(use_gt=False)[:, 0].mean() > 6
    n = len(w.error)
    for dof, m in zip((3, 3, 6), w.nees().mean(0), strict=True):
        assert abs(m - dof) < 4 * np.sqrt(2 * dof / n), w.nees().mean(0)


def _independent_nees(seq, device, inflation, length_s, starts):
    """GTSAM preintegration with ground-truth biases and 4 sub-steps, with its own
    interpolation, error and covariance mapping (nothing from backend/)."""
    from scipy.spatial.transform import Rotation, Slerp

    gt = seq.ground_truth
    slerp = Slerp(gt.timestamps, Rotation.from_matrix(gt.world_from_body[:, :3, :3]))

    def truth(t):
        p = np.array(
            [np.interp(t, gt.timestamps, gt.positions[:, i]) for i in range(3)]
        )
        lerp = lambda a: np.array(  # noqa: E731
            [np.interp(t, gt.timestamps, a[:, i]) for i in range(3)]
        )
        return (
            gtsam.Pose3(gtsam.Rot3(slerp(t).as_matrix()), p),
            lerp(gt.velocity),
            (lerp(gt.gyro_bias), lerp(gt.accel_bias)),
        )

    params = gtsam.PreintegrationParams.MakeSharedU(9.81)
    params.setAccelerometerCovariance(np.eye(3) * (inflation * device["accel"]) ** 2)
    params.setGyroscopeCovariance(np.eye(3) * (inflation * device["gyro"]) ** 2)
    params.setIntegrationCovariance(np.eye(3) * 1e-8)
    imu = seq.imu
    out = []
    for t0 in starts:
        pose0, v0, (bg, ba) = truth(t0)
        pose1 = truth(t0 + length_s)[0]
        bias = gtsam.imuBias.ConstantBias(ba, bg)
        pim = gtsam.PreintegratedImuMeasurements(params, bias)
        t = np.concatenate(
            [
                [t0],
                imu.timestamps[
                    (imu.timestamps > t0) & (imu.timestamps < t0 + length_s)
                ],
                [t0 + length_s],
            ]
        )
        g = np.array([np.interp(t, imu.timestamps, imu.gyro[:, i]) for i in range(3)]).T
        a = np.array(
            [np.interp(t, imu.timestamps, imu.accel[:, i]) for i in range(3)]
        ).T
        for k in range(len(t) - 1):
            for s in range(4):
                w = (s + 0.5) / 4
                pim.integrateMeasurement(
                    (1 - w) * a[k] + w * a[k + 1],
                    (1 - w) * g[k] + w * g[k + 1],
                    (t[k + 1] - t[k]) / 4,
                )
        pred = pim.predict(gtsam.NavState(pose0, v0), bias).pose()
        # position error in the start's body frame, where GTSAM's dP lives
        e_p = pose0.rotation().unrotate(pose1.translation() - pred.translation())
        cov = pim.preintMeasCov()[3:6, 3:6]  # [rot, pos, vel]
        out.append(e_p @ np.linalg.solve(cov, e_p))
    return float(np.mean(out))


def test_cli_matches_independent_nees_on_euroc(tmp_path):
    """`mobivio imu consistency` on real V1_01 (datasheet x 10) reports the mean
    position NEES of an independent computation within 35 % (issue #12), at 0.25 s
    and 2 s; the datasheet x 10 is consistent at 0.25 s and overconfident at 2 s.
    Fails if the command's error or covariance mapping is wrong (e.g. the world
    frame: NEES x10), or if it stops using the ground-truth biases."""
    root = shared("euroc/V1_01_micro")
    out = tmp_path / "c"
    spacing = 1.5
    res = run_cli(
        "imu",
        "consistency",
        str(root),
        "--device",
        "euroc_adis16448",
        "--set",
        "noise.inflation=10",
        "--windows",
        "0.25,2",
        "--set",
        f"consistency.spacing_s={spacing}",
        "--out",
        str(out),
    )
    assert res.returncode == 0, res.stderr
    numbers = json.loads((out / "consistency.json").read_text())
    assert (out / "report.md").is_file()
    assert (out / "figures" / "consistency.png").stat().st_size > 20_000
    from frontend.datasets import load_sequence

    seq = load_sequence(root)
    gt = seq.ground_truth
    fast = gt.timestamps[np.linalg.norm(gt.velocity, axis=1) > 0.2]
    # spread over the flight, on ground-truth samples (no interpolation error)
    starts = np.linspace(fast[0] + 2, fast[-1] - 4, 80)
    starts = gt.timestamps[np.searchsorted(gt.timestamps, starts)]
    device = {"accel": 2.0e-3, "gyro": 1.6968e-4}  # ADIS16448, Kalibr densities
    for w in numbers["windows"]:
        ref = _independent_nees(seq, device, 10.0, w["window_s"], starts)
        assert w["mean_nees_position_imu_only"] == pytest.approx(ref, rel=0.35)
        assert w["mean_nees_position"] == pytest.approx(ref, rel=0.35)
    short, long = numbers["windows"]
    assert short["mean_nees_position"] < 3 < long["mean_nees_position"]
    assert 3 < numbers["recommended_inflation"] < 30
    bad = run_cli(
        "imu",
        "consistency",
        str(root),
        "--windows",
        "0.5,x",
        "--out",
        str(tmp_path / "bad"),
    )
    assert bad.returncode == 2 and "--windows" in bad.stderr
