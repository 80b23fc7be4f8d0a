"""Online calibration refinement (`backend/vio/calibration.py`): the rig factor's
Jacobians against numerical differentiation, a perturbed calibration recovered by a
small graph against the simulated truth, and a run that refines and reports it."""

from __future__ import annotations

import json

import gtsam
import numpy as np
from gtsam.symbol_shorthand import L, X

from backend.vio.calibration import (
    EXTRINSICS,
    INTRINSICS,
    CalibrationConfig,
    CalibrationRefinement,
    Refinement,
    rig_error,
)
from backend.vio.window import GraphDelta, KeyframeContext
from frontend.datasets import load_sequence
from frontend.datasets.euroc import read_camera_calibration, read_sensor_yaml
from frontend.types import CameraCalibration, CameraModel

from .conftest import run_cli


def _pose(rng, rot: float, trans: float) -> gtsam.Pose3:
    return gtsam.Pose3(
        gtsam.Rot3.Expmap(rot * rng.normal(size=3)), trans * rng.normal(size=3)
    )


def test_rig_factor_jacobians_match_numerical_differentiation(rng):
    """Central differences of Log((X E)^-1 C) in each argument, at a C 0.1 rad /
    0.1 m from X E: within 1.5e-9 (measured 3e-10 here, 4.8e-10 at most over five
    draws); a sign or frame error in a block is off by O(1)."""
    X_, E_ = _pose(rng, 1.0, 1.0), _pose(rng, 1.0, 1.0)
    C_ = X_ * E_ * _pose(rng, 0.1, 0.1)
    H: list = [None] * 3
    rig_error(X_, C_, E_, H)
    args = [X_, C_, E_]
    for n in range(3):
        numerical = np.zeros((6, 6))
        for i in range(6):
            d = np.zeros(6)
            d[i] = 1e-6
            plus, minus = list(args), list(args)
            plus[n], minus[n] = args[n].retract(d), args[n].retract(-d)
            numerical[:, i] = (rig_error(*plus) - rig_error(*minus)) / 2e-6
        assert np.abs(numerical).max() > 0.5
        assert np.abs(numerical - H[n]).max() < 1.5e-9, n


def _written(K: np.ndarray, body_from_cam: np.ndarray) -> CameraCalibration:
    return CameraCalibration("cam0", CameraModel(640, 480, K), body_from_cam, 30.0)


def _recover(rng, refine: CalibrationRefinement, K_written: np.ndarray):
    """The graph of the test below: (true, written, estimated) extrinsics and the
    estimated intrinsics (fx, fy, cx, cy; None without `all`)."""
    E_true = gtsam.Pose3(
        gtsam.Rot3(np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]])), [0.05, 0.03, 0]
    )
    dE = gtsam.Pose3(
        gtsam.Rot3.Expmap(np.radians(0.5) * np.array([0.6, -0.8, 0.0])),
        [0.003, -0.004, 0.0],
    )
    E_written = E_true * dE
    ref = Refinement(
        CalibrationConfig(refine=refine), (_written(K_written, E_written.matrix()),)
    )
    delta = GraphDelta()
    ref.begin(0.0, delta)
    graph, values = delta.graph, delta.values
    # the camera looks along world +z from around the origin; points ahead of it
    points = np.column_stack(
        [rng.uniform(-2, 2, 150), rng.uniform(-1.5, 1.5, 150), rng.uniform(1.5, 4, 150)]
    )
    look = E_true.inverse()
    noise = gtsam.noiseModel.Isotropic.Sigma(2, 0.5)
    pose_noise = gtsam.noiseModel.Isotropic.Sigma(6, 1e-4)
    K_true = gtsam.Cal3_S2(500.0, 500.0, 0.0, 319.5, 239.5)
    for j, p in enumerate(points):
        values.insert(L(j), p + rng.normal(0, 0.05, 3))
        graph.add(
            gtsam.PriorFactorPoint3(L(j), p, gtsam.noiseModel.Isotropic.Sigma(3, 10))
        )
    for k in range(20):
        a = 0.25 * k
        body = gtsam.Pose3(
            gtsam.Rot3.Ypr(0.3 * np.sin(a), 0.4 * np.sin(1.3 * a), 0.4 * np.cos(a)),
            [0.3 * np.sin(a), 0.2 * np.cos(0.7 * a), 0.1 * np.sin(2 * a)],
        ).compose(look)
        graph.add(gtsam.PriorFactorPose3(X(k), body, pose_noise))
        values.insert(X(k), body)
        kf = KeyframeContext(k, float(k), body.matrix(), k == 0, None, 5.0, 0.0, None)
        ref.keyframe(kf, delta)  # type: ignore[arg-type]
        camera = gtsam.PinholeCameraCal3_S2(body * E_true, K_true)
        for j, p in enumerate(points):
            uv = camera.project(p) + rng.normal(0, 0.5, 2)
            if 0 <= uv[0] < 640 and 0 <= uv[1] < 480:
                graph.add(ref.projection(k, j, 0, uv, noise))
    result = gtsam.LevenbergMarquardtOptimizer(graph, values).optimize()
    K_est = None
    if refine is CalibrationRefinement.ALL:
        c = result.atCal3_S2(INTRINSICS)
        K_est = np.array([c.fx(), c.fy(), c.px(), c.py()])
    return E_true, E_written, result.atPose3(EXTRINSICS), K_est


K_EXACT = np.array([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]])


def test_extrinsics_recovered_from_known_body_poses(rng):
    """The written extrinsics 0.5 deg and 5 mm off (a phone as it comes), 20
    keyframes of a body rotating by up to 0.4 rad and translating, their poses well
    known (priors 1e-4, what the IMU gives over a short window), 150 landmarks at
    1.5-4 m seen with 0.5 px noise, exact intrinsics: refine=extrinsics lands within
    0.15 deg and 2.5 mm of the truth (measured 0.04 deg, 0.8 mm); the written
    values fail both."""
    E_true, E_written, E_est, _ = _recover(
        rng, CalibrationRefinement.EXTRINSICS, K_EXACT
    )
    written = gtsam.Pose3.Logmap(E_true.between(E_written))
    err = gtsam.Pose3.Logmap(E_true.between(E_est))
    assert np.degrees(np.linalg.norm(written[:3])) > 0.45
    assert np.linalg.norm(written[3:]) > 0.0045
    assert np.degrees(np.linalg.norm(err[:3])) < 0.15, err
    assert np.linalg.norm(err[3:]) < 0.0025, err


def test_intrinsics_recovered_with_the_extrinsics(rng):
    """The same with the written focal lengths 0.4 % off and the principal point
    2.7 px off (the phone preset's error), refine=all: every intrinsic within 1.4 px
    of the truth (measured 0.47; written: up to 2.7 off) and the rotation within
    0.15 deg (measured 0.05). The translation trades off with the principal point
    and is only halved here (measured 2.3 of 5 mm), hence not asserted."""
    K_written = K_EXACT.copy()
    K_written[0, 0] *= 0.996
    K_written[1, 1] *= 1.004
    K_written[0, 2] += 2.7
    E_true, _, E_est, K_est = _recover(rng, CalibrationRefinement.ALL, K_written)
    assert K_est is not None
    truth = np.array([500.0, 500.0, 319.5, 239.5])
    written = np.array([K_written[0, 0], K_written[1, 1], K_written[0, 2], 239.5])
    assert np.abs(written - truth).max() > 2.5
    assert np.abs(K_est - truth).max() < 1.4, K_est
    err = gtsam.Pose3.Logmap(E_true.between(E_est))
    assert np.degrees(np.linalg.norm(err[:3])) < 0.15, err


def test_run_refines_and_reports_the_calibration(sim_stereo_seq, tmp_path):
    """A 3 s stereo run with `calibration.refine=all` (cam0's extrinsics and
    intrinsics; cam1 through the written rig). The written calibration is exact
    here, so what the refinement moved must be noise of the size its own posterior
    states: within 3 sigma (measured: rotation 0.34 deg against a sigma of 0.36 deg
    (the norm of the per-axis ones), translation 3.8 of 12.7 mm, intrinsics 0.12 px
    of 0.2). The data must have tightened the rotation and intrinsics below their
    priors (1 deg, 5 px), and metrics and report say what was refined."""
    out = tmp_path / "run"
    result = run_cli(
        "run", str(sim_stereo_seq), "--out", str(out), "--set", "calibration.refine=all"
    )
    assert result.returncode == 0, result.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    calib = metrics["calibration"]
    assert calib["refine"] == "all"
    rot_sigma = float(np.linalg.norm(calib["rotation_sigma_deg"]))
    assert rot_sigma < 1.0 and calib["rotation_observed"], calib  # prior: 1.7
    assert calib["rotation_change_deg"] < 3 * rot_sigma, calib
    move = np.linalg.norm(calib["translation_change_m"])
    assert move < 3 * np.linalg.norm(calib["translation_sigma_m"]), calib
    sigma = np.array(calib["intrinsics_sigma"])
    assert sigma.max() < 0.6, calib  # measured 0.18; prior: 5 px and 1 % (5 px)
    written = np.array([500.0, 500.0, 319.5, 239.5])
    assert np.all(np.abs(np.array(calib["intrinsics"]) - written) < 3 * sigma), calib
    assert metrics["ate"]["rmse_percent_of_path"] < 0.9  # measured 0.21
    report = (out / "report.md").read_text()
    assert "- Calibration: refined online (all): rotation moved" in report
    # the refined calibration, as a sensor.yaml the next run can read
    refined = read_camera_calibration(out / "cam0_refined.yaml", "cam0")
    assert np.allclose(refined.body_from_cam, calib["body_from_cam0"], atol=1e-9)
    K = refined.model.K
    assert np.allclose([K[0, 0], K[1, 1], K[0, 2], K[1, 2]], calib["intrinsics"])
    td = read_sensor_yaml(out / "cam0_refined.yaml")["timeshift_cam_imu"]
    assert td == metrics["camera_timing"]["td_s"]
    # cam1 moved with cam0: the rig's relative pose is the written one
    cam1 = read_camera_calibration(out / "cam1_refined.yaml", "cam1")
    seq = load_sequence(sim_stereo_seq)
    rel_written = (
        np.linalg.inv(seq.cameras[0].body_from_cam) @ seq.cameras[1].body_from_cam
    )
    rel_refined = np.linalg.inv(refined.body_from_cam) @ cam1.body_from_cam
    assert np.allclose(rel_refined, rel_written, atol=1e-9)
    assert np.allclose(cam1.model.K, seq.cameras[1].model.K)


def test_phone_preset_turns_the_refinement_on():
    """`--config phone` names the shipped pipeline preset; the defaults leave the
    calibration as written."""
    from backend.stages import pipeline_config

    assert pipeline_config().calibration.refine is CalibrationRefinement.OFF
    conf = pipeline_config("phone")
    assert conf.calibration.refine is CalibrationRefinement.ALL


def test_new_segment_starts_from_the_last_healthy_calibration(
    sim_stereo_seq, monkeypatch
):
    """A health failure ends a refining segment: the next segment starts its
    calibration at the estimate of the last keyframe that passed the checks, not at
    what the failing keyframe's update made of it (which differs)."""
    from backend.config import load_pipeline_config
    from backend.vio import estimator as est_mod
    from backend.vio.calibration import Refinement
    from backend.vio.pipeline import run
    from frontend.datasets.device import load_device

    calls = {"n": 0}
    real_check = est_mod.HealthMonitor.check

    def check(self, signals):
        calls["n"] += 1
        return "injected" if calls["n"] == 4 else real_check(self, signals)

    snapshots: list = []
    real_estimate = Refinement.estimate

    def estimate(self):
        out = real_estimate(self)
        snapshots.append((self, out[0].matrix().copy()))
        return out

    carried: list = []
    real_carry = Refinement.carry

    def carry(self, E, K):
        carried.append(E.matrix().copy())
        real_carry(self, E, K)

    monkeypatch.setattr(est_mod.HealthMonitor, "check", check)
    monkeypatch.setattr(Refinement, "estimate", estimate)
    monkeypatch.setattr(Refinement, "carry", carry)
    seq = load_sequence(sim_stereo_seq)
    conf = load_pipeline_config([], ["calibration.refine=extrinsics"])
    res = run(conf, seq, load_device(sim_stereo_seq / "device.yaml"))
    assert len(res.segments) >= 2 and res.segments[0].end_reason == "injected"
    failed_refinement, last_healthy = snapshots[2]  # the third check passed
    assert carried and np.array_equal(carried[0], last_healthy)
    # the failing keyframe moved the estimate on (so the test can tell them apart)
    final = failed_refinement.E.matrix()
    assert not np.array_equal(final, last_healthy)
