"""The SfM reconstruction's relative rotations against the integrated gyro
(`backend.baselines.gyro_check`), on synthetic COLMAP-like poses and gyro built from
a motion whose rates are known in closed form."""

from __future__ import annotations

import numpy as np
import pytest

from backend.baselines.gyro_check import GyroCheckConfig, check_rotations
from frontend.geometry import exp_so3, make_pose
from frontend.types import ImuSamples, Trajectory

N1 = np.array([0.3, -0.5, 0.81]) / np.linalg.norm([0.3, -0.5, 0.81])
N2 = np.array([1.0, 0.2, -0.1]) / np.linalg.norm([1.0, 0.2, -0.1])
OMEGA = 0.35  # rad/s about N2, constant
BODY_FROM_CAM = make_pose(exp_so3(np.array([1.3, -0.4, 0.7])), [0.02, 0.01, -0.03])


def world_from_body_rotation(t: np.ndarray) -> np.ndarray:
    """R(t) = exp(a sin(b t) [n1]) exp(omega t [n2]), zero before t = 1 s (rest)."""
    s = np.clip(t - 1.0, 0.0, None)
    theta = 0.6 * np.sin(1.3 * s)
    return exp_so3(theta[:, None] * N1) @ exp_so3(OMEGA * s[:, None] * N2)


def body_rate(t: np.ndarray) -> np.ndarray:
    """Its body rate in closed form: R^T dR/dt = B^T n1 theta' + omega n2, with
    B = exp(omega t [n2])."""
    s = np.clip(t - 1.0, 0.0, None)
    dtheta = 0.6 * 1.3 * np.cos(1.3 * s)
    B = exp_so3(OMEGA * s[:, None] * N2)
    w = np.einsum("nji,j->ni", B, N1) * dtheta[:, None] + OMEGA * N2
    return np.where((t > 1.0)[:, None], w, 0.0)


def colmap_like(t_cam, td_s, rng, noise_deg=0.05, turn_deg=0.0):
    """world_from_cam as COLMAP would give it: its own world frame and scale, small
    rotation noise, and optionally a spurious turn of `turn_deg` about a fixed world
    axis, ramped in over 4-5.5 s (the camera never turned)."""
    R_wc = world_from_body_rotation(t_cam + td_s) @ BODY_FROM_CAM[:3, :3]
    colmap_from_world = exp_so3(np.array([0.4, 2.1, -1.0]))
    R = colmap_from_world @ R_wc
    if turn_deg:
        ramp = np.clip((t_cam - 4.0) / 1.5, 0.0, 1.0) * np.radians(turn_deg)
        R = exp_so3(ramp[:, None] * np.array([0.0, 0.0, 1.0])) @ R
    noise = rng.normal(0.0, np.radians(noise_deg) / np.sqrt(3), (len(t_cam), 3))
    R = R @ exp_so3(noise)
    positions = 0.37 * rng.normal(size=(len(t_cam), 3)).cumsum(0)
    return Trajectory(t_cam, make_pose(R, positions))


def gyro_samples(rng, bias=(0.0, 0.0, 0.0), rate_hz=200.0, duration_s=8.0, sigma=2e-3):
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    gyro = body_rate(t) + np.asarray(bias) + rng.normal(0.0, sigma, (len(t), 3))
    accel = np.tile([0.0, 0.0, 9.81], (len(t), 1)) + rng.normal(0, 0.02, (len(t), 3))
    return ImuSamples(t, gyro, accel)


T_CAM = np.arange(0.2, 7.8, 1 / 30)


def test_an_agreeing_reconstruction_is_not_flagged(rng):
    """Exact rates + white noise (2e-3 rad/s per sample at 200 Hz) + a 0.01 rad/s
    bias the rest at the start removes, COLMAP with 0.05 deg of noise: the pair
    errors are COLMAP's noise (measured median 0.06 deg, analytic: the angle of the
    product of two 0.05-deg noise rotations, ~0.07 deg), nothing exceeds its bound
    and the accumulated drift stays below 0.5 deg (measured 0.21; pair p90 0.10,
    bounds ~1 deg)."""
    imu = gyro_samples(rng, bias=np.array([0.01, -0.01, 0.005]))
    check = check_rotations(GyroCheckConfig(), colmap_like(T_CAM, 0.0, rng), imu,
                            BODY_FROM_CAM)  # fmt: skip
    assert check is not None and not check.flagged
    s = check.summary()
    assert s["gyro_bias"]["how"] == "rest"
    np.testing.assert_allclose(s["gyro_bias"]["rad_s"], [0.01, -0.01, 0.005], atol=2e-3)
    assert s["pair_error_deg"]["median"] < 0.2
    assert s["pair_fraction_over"] == 0 and s["span_fraction_over"] == 0
    assert check.drift_deg.max() < 0.5
    # the gyro's rotation from the first image is the analytic one
    R_wc = world_from_body_rotation(T_CAM) @ BODY_FROM_CAM[:3, :3]
    cos = (np.trace(R_wc[0].T @ R_wc, axis1=1, axis2=2) - 1) / 2
    analytic = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    np.testing.assert_allclose(check.gyro_angle_deg, analytic, atol=0.3)
    assert analytic.max() > 40  # the motion really turns


def test_a_spurious_30_degree_turn_is_flagged(rng):
    """The same motion, but COLMAP turns 30 deg about its vertical over 1.5 s that
    the camera never made: the accumulated drift ends at the analytic 30 deg (the
    conjugated turn keeps its angle), spans inside the ramp disagree by up to 20 deg
    per second (30 deg / 1.5 s; a span ends at the first image >= 1 s later, so
    1 + 1/30 s: 20.67 deg), and the reconstruction is flagged."""
    imu = gyro_samples(rng)
    traj = colmap_like(T_CAM, 0.0, rng, turn_deg=30.0)
    check = check_rotations(GyroCheckConfig(), traj, imu, BODY_FROM_CAM)
    assert check is not None and check.flagged
    s = check.summary()
    assert s["drift_end_deg"] == pytest.approx(30.0, abs=0.5)
    assert s["span_error_deg"]["max"] == pytest.approx(20.0 * (1 + 1 / 30), abs=0.3)
    assert s["span_fraction_over"] > 0.1
    assert "not used as a reference" in check.reason


def test_a_turn_within_the_bounds_is_not_flagged(rng):
    """The bound is not a hair trigger: a 1 deg turn over 1.5 s (0.67 deg/s, within
    the bias bound when the start does not rest) passes when no bias is estimated."""
    imu = gyro_samples(rng)
    traj = colmap_like(T_CAM, 0.0, rng, turn_deg=1.0)
    conf = GyroCheckConfig(bias_at_rest=False)
    check = check_rotations(conf, traj, imu, BODY_FROM_CAM)
    assert check is not None and not check.flagged
    assert check.summary()["drift_end_deg"] == pytest.approx(1.0, abs=0.3)


def test_the_stated_time_offset_is_used(rng):
    """Images exposed at t_cam + td (td = -0.12 s, stated): with td the pairs agree
    to COLMAP's noise; ignoring it costs |w_j - w_i| |td| per pair and |dR| over the
    spans (measured: span p90 6.4 deg against 0.13; flagged)."""
    td = -0.12
    imu = gyro_samples(rng)
    traj = colmap_like(T_CAM, td, rng)
    right = check_rotations(GyroCheckConfig(), traj, imu, BODY_FROM_CAM, td_s=td)
    wrong = check_rotations(GyroCheckConfig(), traj, imu, BODY_FROM_CAM, td_s=0.0)
    assert right is not None and wrong is not None
    assert right.summary()["span_error_deg"]["p90"] < 0.3
    assert wrong.summary()["span_error_deg"]["p90"] > 3 * max(
        right.summary()["span_error_deg"]["p90"], 0.2
    )


def test_a_wrong_camera_imu_rotation_shows(rng):
    """The check uses T_BS: with the identity instead of the true 85-deg rotation the
    gyro's rotation axes land elsewhere and the reconstruction is flagged."""
    imu = gyro_samples(rng)
    traj = colmap_like(T_CAM, 0.0, rng)
    check = check_rotations(GyroCheckConfig(), traj, imu, np.eye(4))
    assert check is not None and check.flagged


def test_too_few_images_inside_the_imu_span_is_no_check(rng):
    imu = gyro_samples(rng, duration_s=1.0)
    traj = colmap_like(np.array([0.5, 3.0, 3.1, 3.2]), 0.0, rng)
    assert check_rotations(GyroCheckConfig(), traj, imu, BODY_FROM_CAM) is None


def test_the_figure_is_written(rng, tmp_path):
    from backend.baselines.gyro_check import plot_gyro_check

    imu = gyro_samples(rng)
    check = check_rotations(GyroCheckConfig(), colmap_like(T_CAM, 0.0, rng,
                            turn_deg=30.0), imu, BODY_FROM_CAM)  # fmt: skip
    assert check is not None
    plot_gyro_check(tmp_path / "g.png", check)
    assert (tmp_path / "g.png").stat().st_size > 20_000


@pytest.mark.parametrize("turn_deg", [0.0, 30.0])
def test_compare_rejects_a_reference_the_gyro_contradicts(tiny_seq, tmp_path, turn_deg):
    """`mobivio compare RUN SFM` without ground truth: COLMAP is the reference when
    it agrees with the gyro (the true camera poses in another gauge), and is not when
    it holds a spurious 30 deg turn: then comparison.json says why, the report says
    so and draws the gyro check, and nothing is scored against it (measured: drift
    at the end 29.99 deg, every 1 s span over its bound)."""
    import json
    import shutil

    from .conftest import cli
    from .synthetic_run import write_run, write_sfm

    seq_dir = tmp_path / "no_gt"
    shutil.copytree(
        tiny_seq, seq_dir, ignore=shutil.ignore_patterns("state_groundtruth_estimate0")
    )
    sfm_dir, run = tmp_path / "sfm", tmp_path / "run"
    write_sfm(tiny_seq, sfm_dir, scale=0.5, turn_deg=turn_deg)
    write_run(tiny_seq, run)
    metrics = json.loads((run / "metrics.json").read_text())
    metrics["sequence_path"] = str(seq_dir)
    (run / "metrics.json").write_text(json.dumps(metrics))
    report = tmp_path / "report"
    code, stdout, err = cli(
        ["compare", str(run), str(sfm_dir), "--out", str(report)], tmp_path
    )
    assert code == 0, err
    numbers = json.loads((report / "comparison.json").read_text())
    gyro = numbers["colmap"]["gyro_check"]
    text = (report / "report.md").read_text()
    assert (report / "figures" / "gyro_check.png").stat().st_size > 20_000
    if turn_deg:
        assert gyro["flagged"] is True and numbers["reference"] is None
        assert "vio_vs_colmap" not in numbers
        assert "disagree with the gyro" in numbers["reference_rejected"]
        assert "not used as the reference" in stdout
        assert "No reference" in text and "DISAGREES with the gyro" in text
        assert gyro["drift_end_deg"] == pytest.approx(turn_deg, abs=1.0)
    else:
        assert gyro["flagged"] is False and numbers["reference"] == "colmap"
        assert "agrees with the gyro" in text
        assert gyro["drift_max_deg"] < 0.1  # measured 0.033 (bias at the 0.6 s rest)
