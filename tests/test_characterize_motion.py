"""`mobivio imu characterize SEQUENCE` (noise from motion, issue 41) on the recorded
V1_01 IMU: outputs, the rest segment against the static procedure's device file, the
held-out check; `--trajectory RUN_DIR`; options refused on a static log."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from backend.evaluation.run_io import states_csv
from backend.stages import characterize_sequence
from frontend.datasets.device import load_device
from frontend.types import Trajectory

from .conftest import ROOT, run_cli, shared

SMALL = [  # a cheap configuration: white noise only, one check length
    "motion.walk_windows_s=[]",
    "motion.check_windows_s=[0.5]",
]


@pytest.fixture(scope="module")
def v1_01(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    root = shared("euroc/V1_01_micro")
    out = tmp_path_factory.mktemp("motion") / "out"
    done = run_cli(
        "imu", "characterize", str(root), "--reference", "euroc_mav_rotors",
        "--out", str(out),
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    nums = json.loads((out / "characterization.json").read_text())
    return out, nums


def test_outputs_as_the_static_procedure(v1_01):
    out, nums = v1_01
    for name in ("device.yaml", "device_rest.yaml", "imu.yaml", "report.md"):
        assert (out / name).is_file(), name
    for fig in ("noise_from_motion.png", "held_out_nees.png", "rest/psd.png"):
        assert (out / "figures" / fig).stat().st_size > 10_000, fig
    model = load_device(out / "device.yaml")
    white = nums["white_noise_density"]
    np.testing.assert_allclose(
        np.r_[model.accel_density, model.gyro_density],
        [white[a]["value"] for a in ("accel_x", "accel_y", "accel_z")]
        + [white[a]["value"] for a in ("gyro_x", "gyro_y", "gyro_z")],
        rtol=1e-9,
    )
    for axis in ("accel_x", "gyro_z"):  # the intervals hold the estimate
        lo, hi = white[axis]["ci95"]
        assert 0 < lo < white[axis]["value"] < hi
    walk = nums["random_walk"]
    assert all(walk[a]["ci95"][0] > 0 for a in ("accel_rw_x", "gyro_rw_x"))


def test_rest_segment_is_the_static_procedure(v1_01):
    """The rest found in the recording (before take-off at 5.1 s) analysed the
    study's way gives the per-sample sigmas of configs/devices/euroc_mav_rotors.yaml,
    which the static path measured on 0.5-4.6 s: measured within 4 % per axis
    (3.6 % accel x), asserted within 12 %."""
    _, nums = v1_01
    lo, hi = nums["rest"]["interval_s"]
    assert 0.3 < lo < 1.0 and 4.0 < hi < 5.1
    ref = load_device(ROOT / "configs/devices/euroc_mav_rotors.yaml")
    rest = nums["rest"]["density_per_sample"]
    got = np.array([rest[a] for a in rest])
    np.testing.assert_allclose(
        got, np.r_[ref.accel_density, ref.gyro_density], rtol=0.12
    )


def test_motion_agrees_with_rest_at_the_windows_time_scale(v1_01):
    """The accelerometer densities from motion against the rest's Allan deviation
    at 0.25 s (the same time scale): measured ratios 0.84, 1.07, 0.86 (done-when:
    within 30 %). Against the per-sample sigma they are 0.33-0.89: rotor vibration
    at 15-100 Hz, which 0.25-1 s windows average away (docs/log)."""
    _, nums = v1_01
    ratio = nums["rest"]["motion_over_rest_at_tau"]
    for axis in ("accel_x", "accel_y", "accel_z"):
        assert 0.7 < ratio[axis] < 1.3, (axis, ratio[axis])
    per_sample = nums["rest"]["motion_over_rest_per_sample"]
    assert per_sample["accel_x"] < 0.5  # the vibration is really there


def test_held_out_check(v1_01):
    """Measured: 0.5 s 4.20 / 3.46 in [1.99, 4.26], 2 s 3.35 / 2.95 in
    [1.56, 5.03]; the datasheet (sensor.yaml) is 25.5 / 10.6 at 0.5 s."""
    _, nums = v1_01
    checks = {c["window_s"]: c for c in nums["held_out_check"]}
    assert checks[0.5]["verdict_position"] == "consistent"
    assert checks[0.5]["verdict_rotation"] == "consistent"
    assert 0.5 in nums["trusted_windows_s"]


def test_trajectory_from_a_run_folder(tmp_path):
    """--trajectory RUN_DIR reads the run's states.csv: a states.csv holding the
    ground truth gives the ground truth's estimate."""
    root = shared("euroc/V1_01_micro")
    by_gt = characterize_sequence(root, overrides=SMALL).found
    gt = by_gt.sequence.ground_truth
    run = tmp_path / "run"
    run.mkdir()
    zeros = np.zeros(len(gt))
    (run / "states.csv").write_text(states_csv(gt, zeros.astype(int), zeros))
    written = characterize_sequence(root, overrides=SMALL, trajectory_run=run)
    by_run = written.found
    assert "states.csv" in by_run.trajectory_source
    report = (written.write(tmp_path / "out") / "report.md").read_text()
    assert "biased low" in report  # the smoother's shrinkage is said
    np.testing.assert_allclose(
        by_run.estimate.white.density, by_gt.estimate.white.density, rtol=1e-5
    )


def test_sequence_options_refused_on_a_static_log(tmp_path):
    log = tmp_path / "log.csv"
    log.write_text("t,gx,gy,gz,ax,ay,az\n")
    done = run_cli("imu", "characterize", str(log), "--trajectory", str(tmp_path))
    assert done.returncode == 2
    assert "only for a SEQUENCE" in done.stderr
    assert "Traceback" not in done.stderr


def test_a_run_with_two_segments_keeps_the_longest(tmp_path):
    """A window across a re-initialization would compare unrelated states: only the
    longest tracking segment of states.csv is used."""
    from backend.stages import longest_segment
    from frontend.geometry import make_pose

    t = np.arange(5.0)
    traj = Trajectory(
        t, make_pose(np.tile(np.eye(3), (5, 1, 1)), np.zeros((5, 3))),
        np.zeros((5, 3)), np.zeros((5, 3)), np.zeros((5, 3)),
    )  # fmt: skip
    path = tmp_path / "states.csv"
    path.write_text(states_csv(traj, np.array([0, 0, 1, 1, 1]), np.zeros(5)))
    kept = longest_segment(path, traj)
    np.testing.assert_array_equal(kept.timestamps, [2.0, 3.0, 4.0])
    assert kept.velocity is not None and len(kept.velocity) == 3
