import json
import os

import numpy as np
import pytest

from backend.config import load_pipeline_config
from backend.evaluation.metrics import ate
from backend.vio.initialization import InitConfig, gravity_aligned_rotation, is_static
from backend.vio.pipeline import run
from frontend.datasets import load_sequence
from frontend.datasets.device import load_device
from frontend.datasets.tum import read_tum

from .conftest import run_cli, shared


def test_gravity_alignment(rng):
    f = rng.normal(size=3)
    R = gravity_aligned_rotation(f)
    np.testing.assert_allclose(R @ (f / np.linalg.norm(f)), [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)


@pytest.fixture(scope="module")
def stereo_run(sim_stereo_seq):
    seq = load_sequence(sim_stereo_seq)
    noise = load_device(sim_stereo_seq / "device.yaml")
    conf = load_pipeline_config([], ["smoother.also_batch=true"])
    return seq, run(conf, seq, noise)


def test_stereo_vio_accuracy(stereo_run):
    """Bounds at ~3x the measured 0.30 % of path (causal), 0.077 % (batch) and
    0.21 mrad/s (gyro bias); a constant pose scores ~40 % of path."""
    seq, res = stereo_run
    a = ate(seq.ground_truth, res.trajectory, interpolate_reference=True)
    path = seq.ground_truth.path_length_m
    assert a.trans_stats["rmse"] < 0.009 * path
    b = ate(seq.ground_truth, res.batch, interpolate_reference=True)
    assert b.trans_stats["rmse"] < 0.0025 * path
    assert not res.smoother.recoveries
    # biases converge towards the simulated truth
    gt = seq.ground_truth
    np.testing.assert_allclose(res.keyframes.gyro_bias[-1], gt.gyro_bias[-1], atol=7e-4)


@pytest.mark.parametrize(
    "bias_model, imu_factor", [("random_walk", "imu"), ("constant", "imu")]
)
def test_bias_models(sim_stereo_seq, bias_model, imu_factor):
    """ImuFactor + between-factor, and one bias shared per 1 s segment (both measured
    0.30 % of path; bound ~3x)."""
    seq = load_sequence(sim_stereo_seq)
    noise = load_device(sim_stereo_seq / "device.yaml")
    conf = load_pipeline_config(
        [],
        [
            f"smoother.bias_model={bias_model}",
            f"smoother.imu_factor={imu_factor}",
            "smoother.bias_segment_s=1.0",
        ],
    )
    res = run(conf, seq, noise)
    a = ate(seq.ground_truth, res.trajectory, interpolate_reference=True)
    assert a.trans_stats["rmse"] < 0.009 * seq.ground_truth.path_length_m
    distinct = len(np.unique(res.smoothed.gyro_bias, axis=0))
    span = res.smoothed.timestamps[-1] - res.smoothed.timestamps[0]
    segments = np.ceil(span / 1.0) + 1
    if bias_model == "constant":  # one value per segment, shared by its keyframes
        assert distinct <= segments
    else:  # a bias per keyframe
        assert distinct > segments


def test_marginalized_factors_slots_are_reused(sim_stereo_seq, monkeypatch):
    """The fixed-lag smoother's factor graph stays the size of its window: iSAM2
    keeps a removed factor's slot, and without findUnusedFactorSlots the empty
    slots pile up with sequence length (gtsam#1452). With a 1 s window on this 3 s
    sequence: 1872 slots for 1526 factors measured, 3157 without reuse."""
    from backend.vio.smoother import VioSmoother

    sizes = []
    update = VioSmoother._update

    def recorded(self, delta):
        ok = update(self, delta)
        factors = self.smoother.getFactors()
        sizes.append((factors.size(), factors.nrFactors()))
        return ok

    monkeypatch.setattr(VioSmoother, "_update", recorded)
    seq = load_sequence(sim_stereo_seq)
    conf = load_pipeline_config([], ["smoother.lag_s=1.0"])
    run(conf, seq, load_device(sim_stereo_seq / "device.yaml"))
    slots, live = sizes[-1]
    assert live > 500  # the window holds landmarks' factors
    assert slots - live < 0.5 * live  # measured 0.23, 1.07 without reuse


@pytest.mark.parametrize("ended", [True, False])
def test_marginal_prior_holds_only_tracked_landmarks(
    sim_stereo_seq, monkeypatch, ended
):
    """A landmark whose track ended leaves the window with the oldest keyframe that
    saw it, so the marginal prior ties poses, not landmarks that can never be seen
    again (issue #17: the prior's landmarks were most of an update's elimination).
    The reference is the frontend's tracks: a landmark is ended once a keyframe's
    observations lack its track id. With a 1 s window on this 3 s sequence the
    prior held 0 ended landmarks (of up to 148) measured, and up to 29 (of 155)
    with `vision.marginalize_ended=false`; the ATE is the same either way (0.095 %
    of path)."""
    import gtsam
    from gtsam.symbol_shorthand import L

    from backend.vio.landmarks import Landmarks
    from backend.vio.smoother import VioSmoother

    gone: set[int] = set()  # landmark keys of ended tracks
    in_prior: list[tuple[int, int]] = []  # per update: (ended, all) landmarks in it
    observe, update = Landmarks.observe, VioSmoother._update

    def observed(self, k, t, T, obs, *args):
        counts = observe(self, k, t, T, obs, *args)
        seen = set(obs.ids.tolist())
        gone.update(L(j) for tid, j in self.active.items() if tid not in seen)
        return counts

    def updated(self, delta):
        ok = update(self, delta)
        held = self.smoother.getFactors()
        keys = set()
        for i in range(held.size()):
            f = held.at(i) if held.exists(i) else None
            if isinstance(f, gtsam.LinearContainerFactor):
                keys.update(f.keys())
        marks = {key for key in keys if gtsam.Symbol(key).chr() == ord("l")}
        in_prior.append((len(marks & gone), len(marks)))
        return ok

    monkeypatch.setattr(Landmarks, "observe", observed)
    monkeypatch.setattr(VioSmoother, "_update", updated)
    seq = load_sequence(sim_stereo_seq)
    conf = load_pipeline_config(
        [], ["smoother.lag_s=1.0", f"vision.marginalize_ended={str(ended).lower()}"]
    )
    res = run(conf, seq, load_device(sim_stereo_seq / "device.yaml"))
    worst = max(n for n, _ in in_prior)
    assert max(m for _, m in in_prior) > 20  # tracked landmarks do enter it
    if ended:
        assert worst == 0
    else:  # the contrast: without it ended landmarks stay in the prior
        assert worst > 10
    a = ate(seq.ground_truth, res.trajectory, interpolate_reference=True)
    # 0.096 % of path measured; a constant pose scores ~40 %
    assert a.trans_stats["rmse"] < 0.003 * seq.ground_truth.path_length_m


def test_window_holds_at_most_its_keyframes(sim_stereo_seq, monkeypatch):
    """`smoother.max_window_keyframes` ends the window before `lag_s` when keyframes
    come fast: counted in the smoother's own estimate after each update. With 5 on
    this 3 s sequence (3 s window) at most 5 poses measured, 10 without the cap;
    the ATE 0.096 % of path either way."""
    import gtsam

    from backend.vio.smoother import VioSmoother

    poses: list[int] = []
    update = VioSmoother._update

    def counted(self, delta):
        ok = update(self, delta)
        keys = self.smoother.calculateEstimate().keys()
        poses.append(sum(gtsam.Symbol(k).chr() == ord("x") for k in keys))
        return ok

    monkeypatch.setattr(VioSmoother, "_update", counted)
    seq = load_sequence(sim_stereo_seq)
    noise = load_device(sim_stereo_seq / "device.yaml")
    for cap, check in ((5, lambda n: n <= 5), (0, lambda n: n > 7)):
        poses.clear()
        conf = load_pipeline_config(
            [], ["smoother.lag_s=3.0", f"smoother.max_window_keyframes={cap}"]
        )
        res = run(conf, seq, noise)
        assert check(max(poses)), (cap, max(poses))
        a = ate(seq.ground_truth, res.trajectory, interpolate_reference=True)
        # 0.096 % of path measured both ways
        assert a.trans_stats["rmse"] < 0.003 * seq.ground_truth.path_length_m
        assert not res.smoother.recoveries


def test_mono_moving_start(sim_stereo_seq):
    """0.2 s of rest is too short for a static start: the visual-inertial alignment
    (scale, gravity, velocity, gyro bias) starts mono VIO, far better than the
    approximate start it falls back to (measured 0.36 % of path vs 5.4 %)."""
    seq = load_sequence(sim_stereo_seq)
    noise = load_device(sim_stereo_seq / "device.yaml")
    mono = ["vision.use_stereo=false", "frontend.stereo.enabled=false"]
    errors = {}
    for name, extra in (
        ("aligned", []),
        ("approximate", ["init.alignment.give_up_s=0"]),
    ):
        res = run(conf := load_pipeline_config([], mono + extra), seq, noise)
        assert conf.init.mode == "auto"
        a = ate(seq.ground_truth, res.trajectory, interpolate_reference=True)
        errors[name] = a.trans_stats["rmse"]
        expected = "visual_inertial" if name == "aligned" else "moving_approximate"
        assert res.init_method == expected
    assert errors["aligned"] < 0.01 * seq.ground_truth.path_length_m
    assert errors["aligned"] < 0.2 * errors["approximate"]


def test_stereo_moving_start(sim_stereo_seq):
    """Started 0.5 s in (moving), stereo VIO aligns metrically and stays accurate
    (measured 0.37 % of path)."""
    seq = load_sequence(sim_stereo_seq)
    noise = load_device(sim_stereo_seq / "device.yaml")
    res = run(load_pipeline_config([], ["start_s=0.5"]), seq, noise)
    assert res.init_method == "visual_inertial"
    a = ate(seq.ground_truth, res.trajectory, interpolate_reference=True)
    assert a.trans_stats["rmse"] < 0.01 * seq.ground_truth.path_length_m
    assert res.trajectory.timestamps[0] >= seq.images[0].timestamps[0] + 0.5


def test_alignment_recovers_gravity_velocity_scale(sim_stereo_seq):
    """Alignment of a ground-truth camera structure at an unknown scale with the IMU."""
    import dataclasses

    from backend.vio.alignment import AlignmentConfig, VisualStructure, align
    from backend.vio.initialization import _interpolate_truth
    from backend.vio.noise_model import NoiseConfig, preintegration_params
    from frontend.geometry import inverse

    seq = load_sequence(sim_stereo_seq)
    gt = seq.ground_truth
    cam = seq.cameras[0].body_from_cam
    times = np.arange(gt.timestamps[0] + 0.5, gt.timestamps[0] + 2.6, 0.15)
    world_from_cam = [_interpolate_truth(gt, t)[0] @ cam for t in times]
    c0_from_world = inverse(world_from_cam[0])
    true_scale = 0.37  # metres per visual unit
    poses = np.stack([c0_from_world @ T for T in world_from_cam])
    poses[:, :3, 3] /= true_scale
    structure = VisualStructure(times, poses, False, 0, 0.0)
    # the accelerometer bias is not estimated by default: remove the simulated one
    ba = _interpolate_truth(gt, times[0])[3]
    imu = dataclasses.replace(seq.imu, accel=seq.imu.accel - ba)
    params = preintegration_params(
        NoiseConfig(), load_device(sim_stereo_seq / "device.yaml")
    )
    res = align(AlignmentConfig(), structure, cam, imu, params, substeps=4)
    assert res is not None
    T0, v0, bg, _ = _interpolate_truth(gt, times[0])
    assert abs(res.scale / true_scale - 1) < 0.02
    up_est = res.world_from_body[:3, :3].T @ [0, 0, 1]
    up_true = T0[:3, :3].T @ [0, 0, 1]
    assert np.degrees(np.arccos(np.clip(up_est @ up_true, -1, 1))) < 0.3
    v_body = res.world_from_body[:3, :3].T @ res.velocity
    assert np.linalg.norm(v_body - T0[:3, :3].T @ v0) < 0.02
    assert np.abs(res.gyro_bias - bg).max() < 1e-3


def test_wrong_noise_model_shows(sim_stereo_seq):
    """10x too small noise makes the IMU overconfident: the estimate gets worse
    (measured 1.45x the ATE, 1.91 vs 1.31 mm, on 644a4a8; 1.27x when the device's
    turn-on bias priors came in, 4.7x before)."""
    seq = load_sequence(sim_stereo_seq)
    noise = load_device(sim_stereo_seq / "device.yaml")
    errs = {}
    for inflation in (1.0, 0.1):
        conf = load_pipeline_config(
            [],
            [
                f"noise.inflation={inflation}",
                "vision.use_stereo=false",
                "frontend.stereo.enabled=false",
            ],
        )
        res = run(conf, seq, noise)
        errs[inflation] = ate(
            seq.ground_truth, res.trajectory, interpolate_reference=True
        ).trans_stats["rmse"]
    # measured 1.91 / 1.31 mm = 1.45x (the same in two runs: the run is
    # deterministic); 1.35 lets the effect (+45 %) shrink by at most a quarter,
    # 1.1 let it shrink to a fifth
    assert errs[0.1] > 1.35 * errs[1.0]


def test_run_cli_writes_run_folder(sim_stereo_seq, tmp_path):
    out = tmp_path / "run"
    result = run_cli("run", str(sim_stereo_seq), "--out", str(out))
    assert result.returncode == 0, result.stderr
    for name in (
        "config.yaml",
        "trajectory.txt",
        "states.csv",
        "landmarks.ply",
        "metrics.json",
        "report.md",
        "figures/trajectory.png",
        "figures/error.png",
        "figures/biases.png",
    ):
        assert (out / name).is_file(), name
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["ate"]["rmse_percent_of_path"] < 0.9  # measured 0.31
    # 4-DoF alignment (VIO convention) has fewer degrees of freedom than SE(3)
    posyaw = metrics["ate_posyaw"]["rmse_m"]
    assert metrics["ate"]["rmse_m"] <= posyaw + 1e-12 < 3 * metrics["ate"]["rmse_m"]
    traj = read_tum(out / "trajectory.txt")
    assert len(traj) == metrics["num_frames"]
    # CPU time of both processes, which bounds the real-time factor on few cores:
    # each worked, and together they cannot exceed the cores times the wall time
    t = metrics["timing"]
    cpu = t["frontend_cpu_s"] + t["estimator_cpu_s"]
    assert t["frontend_cpu_s"] > 0 and t["estimator_cpu_s"] > 0
    assert t["cpu_per_sequence_s"] == pytest.approx(cpu / t["sequence_s"])
    assert cpu <= (os.cpu_count() or 1) * t["total_s"] * 1.05
    assert "CPU " in (out / "report.md").read_text()
    # the camera line states what the run estimated (td on a stereo rig too)
    cam = metrics["camera_timing"]
    assert cam["td_estimated"] and cam["exposure_changes"] == 0
    assert "- Camera: td " in (out / "report.md").read_text()
    # calibration refinement is off by default, and the report says so
    assert metrics["calibration"] is None
    assert "- Calibration: as written" in (out / "report.md").read_text()
    bad = run_cli(
        "run",
        str(sim_stereo_seq),
        "--out",
        str(tmp_path / "x"),
        "--set",
        "smoother.lagg_s=2",
    )
    assert (
        bad.returncode == 2 and "lagg_s" in bad.stderr and not (tmp_path / "x").exists()
    )


def test_real_v1_01_micro_static_start():
    """Real V1_01_micro (the vehicle sits on the floor, rotors running: < 2 mm of
    motion, so a constant pose would pass any position check). Checked instead, what
    a constant or unaligned estimate fails: the gravity direction of every pose
    against the ground truth (measured max 0.78 deg; the vehicle's x axis points up,
    so an identity attitude is 90 deg off) and the gyro bias against the ground
    truth's (measured 1.2 mrad/s off; the bias is 77 mrad/s on z, so a zero bias
    fails)."""
    root = shared("euroc/V1_01_micro")
    seq = load_sequence(root)
    assert is_static(
        InitConfig(),
        seq.imu,
        seq.images[0].timestamps[0],
        seq.images[0].timestamps[0] + 1.0,
    )
    from backend.evaluation.metrics import interpolate
    from backend.stages import resolve_noise

    conf = load_pipeline_config()
    res = run(conf, seq, resolve_noise(conf, seq))
    assert res.init_method == "static"
    gt = seq.ground_truth
    truth = interpolate(gt, res.trajectory.timestamps)
    up_est = res.trajectory.world_from_body[:, 2, :3]  # world z in the body frame
    up_true = truth.world_from_body[:, 2, :3]
    tilt_deg = np.degrees(np.arccos(np.clip((up_est * up_true).sum(1), -1, 1)))
    assert len(tilt_deg) >= 0.9 * len(seq.images[0].timestamps)
    assert tilt_deg.max() < 2.5
    k = np.searchsorted(gt.timestamps, res.keyframes.timestamps[-1])
    assert np.abs(res.keyframes.gyro_bias[-1] - gt.gyro_bias[k]).max() < 3.5e-3
