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


def _scaled(w, variance_factor):
    """The same windows under a model whose IMU variances are variance_factor times
    the right ones (integration_sigma = 0: the covariance is linear in them)."""
    from dataclasses import replace

    return replace(w, cov_imu=w.cov_imu * variance_factor)


def test_recommended_inflation_undoes_a_wrong_scale(synthetic):
    """The model is right: the recommended inflation is ~1 (measured 0.96). Noise 3x
    too small in the model (covariance / 9, overconfident): ~3 (2.89); 3x too
    large (covariance x 9, underconfident): ~1/3 (0.32), below 1. Bounds: the NEES
    mean of 200 windows has a standard error of 5.8 % per block, 2.9 % in sigma:
    +-9 %, 2.5x the measured 3.6 %."""
    for factor, want in ((1.0, 1.0), (1 / 9, 3.0), (9.0, 1 / 3)):
        k = recommended_inflation([_scaled(synthetic, factor)], 1.0)
        assert k == pytest.approx(want, rel=0.09), (factor, k)


def test_two_sided_verdict_on_a_known_scale(synthetic):
    """The right model is consistent in all three blocks; the covariance / 4 (sigmas
    2x too small) is overconfident, x 4 underconfident: the band is two-sided and
    the mean of 200 independent 1 s windows (n_eff = 200) is 4x off in each case."""
    from backend.evaluation.consistency_report import window_summary

    for factor, want in (
        (1.0, "consistent"),
        (0.25, "overconfident"),
        (4.0, "underconfident"),
    ):
        out = window_summary(_scaled(synthetic, factor))
        assert out["n_eff"] == 200
        for name in ("position", "rotation", "pose"):
            assert out[f"verdict_{name}"] == want, (factor, name, out)


def test_band_for_overlapping_windows_is_conservative():
    """Monte Carlo of the hypothesis the band is for (right model, white noise):
    the position error of a window is the double integral of white acceleration
    noise, exactly Gaussian with a known variance, so its NEES is chi^2(3). With 2 s
    windows started every 0.25 s over 100 s (393 windows, 8-fold overlap), the mean
    NEES of 2000 recordings leaves the band of n_eff = 50 non-overlapping windows at
    most at its nominal 0.27 % (measured 0.0 %), while the band that counts all 393
    windows as independent is left far more often (measured 11 %). (The simulated
    means' variance is that of ~108 independent windows: n_eff = 50 is
    conservative, as `independent_windows` says.)"""
    from backend.evaluation.consistency import independent_windows, mean_nees_band

    rng = np.random.default_rng(3)
    dt, T, L, spacing = 0.05, 100.0, 2.0, 0.25
    t = np.arange(0.0, T, dt)
    starts = np.arange(0.0, T - L + 1e-9, spacing)
    i0 = np.round(starts / dt).astype(int)
    m = int(round(L / dt))
    # e = sum over the window's steps of a_k dt (t_end - t_k): with S1 = cumsum(a dt),
    # S2 = cumsum(a dt t): e = t_end (S1[i1] - S1[i0]) - (S2[i1] - S2[i0])
    weights = (m - np.arange(m)) * dt  # t_end - t_k
    var = float(np.sum((weights * dt) ** 2)) / dt  # a_k ~ N(0, 1 / dt)
    means = []
    for _ in range(4):  # 4 x 500 recordings
        a = rng.normal(size=(500, len(t), 3)) / np.sqrt(dt)
        S1 = np.concatenate([np.zeros((500, 1, 3)), np.cumsum(a * dt, 1)], 1)
        S2 = np.concatenate(
            [np.zeros((500, 1, 3)), np.cumsum(a * dt * t[None, :, None], 1)], 1
        )
        i1 = i0 + m
        t_end = t[0] + i1 * dt
        e = t_end[None, :, None] * (S1[:, i1] - S1[:, i0]) - (S2[:, i1] - S2[:, i0])
        means.append((e**2).sum(2).mean(1) / var)
    means = np.concatenate(means)
    assert abs(means.mean() - 3) < 0.01  # the simulation is right: chi^2(3)'s mean
    n_eff = independent_windows(starts, L)
    assert (len(starts), n_eff) == (393, 50)
    lo, hi = mean_nees_band(3, n_eff)
    outside = float(np.mean((means < lo) | (means > hi)))
    lo_n, hi_n = mean_nees_band(3, len(starts))
    outside_naive = float(np.mean((means < lo_n) | (means > hi_n)))
    assert outside <= 0.0027 < 0.03 < outside_naive, (outside, outside_naive)


def test_mean_band_against_a_simulation():
    """The band of the mean of 87 independent chi^2(3) NEES, [2.27, 3.85] (issue 42),
    against 400,000 simulated means of 87 draws: its ends are their 0.135 % and 99.865 %
    quantiles within 0.5 % (measured 0.14 % and 0.09 %)."""
    from backend.evaluation.consistency import mean_nees_band

    lo, hi = mean_nees_band(3, 87)
    assert (round(lo, 2), round(hi, 2)) == (2.27, 3.85)
    rng = np.random.default_rng(4)
    sims = np.concatenate(
        [rng.chisquare(3, size=(100_000, 87)).mean(1) for _ in range(4)]
    )
    q = np.quantile(sims, [0.00135, 0.99865])
    np.testing.assert_allclose([lo, hi], q, rtol=0.005)  # measured 0.14 %, 0.09 %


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
    """Ground truth with a known attitude (5 mrad) and velocity (2.5 cm/s) error per
    sample: ignoring it the NEES is far above chi^2's mean (the tilt times gravity);
    with the same sigmas in `ConsistencyConfig` it is back at 3 / 3 / 6 within 3
    standard errors of the mean of 200 independent windows (+-0.52, +-0.73 for the
    pose; measured 3.16 / 3.04 / 6.27). The two terms are of the same size here, so
    each one counts: dropped locally, the start's tilt term [dP]x gives a position
    NEES of 4.55 (pose 7.58), the velocity term 6.83 (pose 11.9): either fails."""
    from dataclasses import replace

    from frontend.geometry import exp_so3

    rng = np.random.default_rng(1)
    gt = synthetic_seq.ground_truth
    att, vel = 5e-3, 2.5e-2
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
    assert w.nees(use_gt=False)[:, 0].mean() > 30  # measured 36.2
    n = len(w.error)
    for dof, m in zip((3, 3, 6), w.nees().mean(0), strict=True):
        assert abs(m - dof) < 3 * np.sqrt(2 * dof / n), w.nees().mean(0)


def _flight_starts(gt, spacing_s, longest_s, margin_s=1.0, speed_m_s=0.2):
    """The documented window starts, rebuilt here: every spacing_s from margin_s after
    the first time the ground-truth speed exceeds speed_m_s to longest_s + margin_s
    before the last, each moved to the next ground-truth sample."""
    fast = gt.timestamps[np.linalg.norm(gt.velocity, axis=1) > speed_m_s]
    wanted = np.arange(fast[0] + margin_s, fast[-1] - longest_s - margin_s, spacing_s)
    return np.unique(gt.timestamps[np.searchsorted(gt.timestamps, wanted)])


def _jr_numeric(theta):
    """Right Jacobian of SO(3) by central differences of GTSAM's Expmap/Logmap."""
    h = 1e-6
    R = gtsam.Rot3.Expmap(theta)
    J = np.empty((3, 3))
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        J[:, k] = (
            gtsam.Rot3.Logmap(R.between(gtsam.Rot3.Expmap(theta + d)))
            - gtsam.Rot3.Logmap(R.between(gtsam.Rot3.Expmap(theta - d)))
        ) / (2 * h)
    return J


def _independent_nees(seq, device, inflation, length_s, starts, gt_sigmas):
    """GTSAM preintegration with ground-truth biases and 4 sub-steps, with its own
    interpolation, error and covariance mapping (nothing from backend/): per window
    (position, rotation) NEES, IMU only and with the ground truth's errors
    gt_sigmas = (position m, velocity m/s, attitude rad) added as documented: 2
    sigma_p^2 + (sigma_v L)^2 and the start's tilt times dP on the position, 2
    sigma_att^2 on the rotation. Returns (W, 2) imu-only and (W, 2) with them."""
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

    sp, sv, sa = gt_sigmas
    params = gtsam.PreintegrationParams.MakeSharedU(9.81)
    params.setAccelerometerCovariance(np.eye(3) * (inflation * device["accel"]) ** 2)
    params.setGyroscopeCovariance(np.eye(3) * (inflation * device["gyro"]) ** 2)
    params.setIntegrationCovariance(np.eye(3) * 1e-8)
    imu = seq.imu
    imu_only, with_gt = [], []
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
        phi = gtsam.Rot3.Logmap(pred.rotation().between(pose1.rotation()))
        cov = pim.preintMeasCov()  # [rot, pos, vel]
        Jr = _jr_numeric(pim.preintegrated()[:3])
        cov_p, cov_r = cov[3:6, 3:6], Jr @ cov[:3, :3] @ Jr.T
        dP = pim.deltaPij()
        S = np.array([[0, -dP[2], dP[1]], [dP[2], 0, -dP[0]], [-dP[1], dP[0], 0]])
        gt_p = (2 * sp**2 + (sv * length_s) ** 2) * np.eye(3) + sa**2 * S @ S.T
        gt_r = 2 * sa**2 * np.eye(3)
        imu_only.append(
            [e_p @ np.linalg.solve(cov_p, e_p), phi @ np.linalg.solve(cov_r, phi)]
        )
        with_gt.append(
            [
                e_p @ np.linalg.solve(cov_p + gt_p, e_p),
                phi @ np.linalg.solve(cov_r + gt_r, phi),
            ]
        )
    return np.array(imu_only), np.array(with_gt)


def _disjoint(starts, length_s):
    """Most windows of length_s among these starts that do not overlap (greedy)."""
    kept = [starts[0]]
    for t in starts[1:]:
        if t >= kept[-1] + length_s - 1e-9:
            kept.append(t)
    return len(kept)


def test_cli_matches_independent_nees_on_euroc(tmp_path):
    """`mobivio imu consistency` on real V1_01 (datasheet x 10) against an independent
    computation over the same windows (starts rebuilt from the documented rule,
    checked equal to the command's): the mean position and rotation NEES, imu-only
    and with the ground-truth error, agree to 1e-6 relative (measured: 2e-14 in
    position, 6e-10 in rotation, whose Jr is a finite difference here), at 0.25 s
    and 2 s; so do the bands (n_eff = non-overlapping windows: 89 of 89 and 45 of
    89) and the two-sided verdicts: x10 is underconfident at 0.25 s (measured 0.99 /
    0.46, band [2.28, 3.84]) and overconfident at 2 s (5.32 / 2.41 vs [2.02, 4.21]).
    The recommended inflation centres the 0.25 s means on 3 (max * min = 9) when
    the independent computation is rerun with it. Fails if the command's error or
    covariance mapping is wrong (e.g. the world frame: NEES x10), if it stops using
    the ground-truth biases, or if the band ignores the overlap."""
    from scipy.stats import chi2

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
    assert "underconfident" in (out / "report.md").read_text()
    assert (out / "figures" / "consistency.png").stat().st_size > 20_000
    from frontend.datasets import load_sequence

    seq = load_sequence(root)
    starts = _flight_starts(seq.ground_truth, spacing, 2.0)
    assert len(starts) == 89
    np.testing.assert_array_equal(numbers["window_starts_s"], starts)
    device = {"accel": 2.0e-3, "gyro": 1.6968e-4}  # ADIS16448, Kalibr densities
    gt_sigmas = (2.5e-4, 2e-3, 2.5e-4)  # ConsistencyConfig's documented defaults
    expected = {0.25: ("underconfident", 89), 2.0: ("overconfident", 45)}
    for w in numbers["windows"]:
        L = w["window_s"]
        imu_only, with_gt = _independent_nees(seq, device, 10.0, L, starts, gt_sigmas)
        for c, name in enumerate(("position", "rotation")):
            ref, ref_gt = imu_only[:, c].mean(), with_gt[:, c].mean()
            assert w[f"mean_nees_{name}_imu_only"] == pytest.approx(ref, rel=1e-6)
            assert w[f"mean_nees_{name}"] == pytest.approx(ref_gt, rel=1e-6)
        n_eff = _disjoint(starts, L)
        assert (w["n_eff"], n_eff) == (expected[L][1],) * 2
        band = chi2.ppf([0.00135, 0.99865], 3 * n_eff) / n_eff
        np.testing.assert_allclose(w["band_9973_mean_nees_position"], band, rtol=1e-9)
        m = with_gt[:, 0].mean()
        assert w["verdict_position"] == expected[L][0]
        assert (m < band[0]) if L == 0.25 else (m > band[1])  # the data, not the code
    k = numbers["recommended_inflation"]
    assert 1 < k < 10  # x10 is underconfident: less than 10
    _, at_k = _independent_nees(seq, device, k, 0.25, starts, gt_sigmas)
    means = at_k.mean(0)
    # measured 2.96 -> 4.32 * 2.08 = 9 (1 - 0.004); 1 %: the command scales the
    # integration covariance (1e-8) with k too, this rerun does not
    assert means.max() * means.min() == pytest.approx(9.0, rel=0.01), means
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
