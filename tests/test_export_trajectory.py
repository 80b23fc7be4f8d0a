"""Trajectory exports read back by their readers: evo for TUM, EuRoC CSV and KITTI;
the rpg_trajectory_evaluation folder checked against rpg's own example results."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from evo.tools import file_interface

from frontend.geometry import quat_wxyz_from_matrix

from .conftest import cli, shared
from .synthetic_run import write_run

RPG_EXAMPLE = "trajectories/rpg/euroc_mono_stereo/laptop/vio_mono/laptop_vio_mono_MH_05"


@pytest.fixture(scope="module")
def runs(tiny_seq, tmp_path_factory):
    """Two synthetic run folders of the tiny sequence (two trials)."""
    root = tmp_path_factory.mktemp("runs")
    trajs = [write_run(tiny_seq, root / f"run{i}", seed=i) for i in range(2)]
    return [root / "run0", root / "run1"], trajs


def export(argv: list[str], cwd: Path) -> tuple[int, str, str]:
    return cli(["export", *argv], cwd)


def assert_same_poses(evo_traj, traj, stamps_atol: float = 1e-6) -> None:
    np.testing.assert_allclose(evo_traj.positions_xyz, traj.positions, atol=1e-12)
    q = quat_wxyz_from_matrix(traj.world_from_body[:, :3, :3])
    np.testing.assert_allclose(evo_traj.orientations_quat_wxyz, q, atol=1e-12)
    if stamps_atol is not None:
        np.testing.assert_allclose(evo_traj.timestamps, traj.timestamps, atol=1e-6)


def test_euroc_csv_is_read_by_evo(runs, tmp_path):
    (run, _), (traj, _) = runs
    out = tmp_path / "est.csv"
    code, _, err = export([str(run), str(out), "--format", "euroc"], tmp_path)
    assert code == 0, err
    lines = out.read_text().splitlines()
    assert lines[0].startswith("#timestamp [ns],")
    assert lines[1].split(",")[0].isdigit()  # integer nanoseconds
    assert_same_poses(file_interface.read_euroc_csv_trajectory(str(out)), traj)
    # and `mobivio eval` (evo underneath) sees the same trajectory as trajectory.txt
    code, stdout, err = cli(
        ["eval", str(run / "trajectory.txt"), str(out), "--align", "none"], tmp_path
    )
    assert code == 0, err
    assert "ATE translation (m)" in stdout
    rmse = float(stdout.split("ATE translation (m)")[1].split()[0])
    assert rmse < 1e-6


def test_states_as_euroc_ground_truth_columns(runs, tmp_path):
    """states.csv (not readable by evo) -> EuRoC's 17 ground-truth columns: evo reads
    the poses, mobivio's EuRoC reader the velocity and biases."""
    from backend.evaluation.exports import read_states
    from frontend.datasets.euroc import read_ground_truth

    (run, _), _ = runs
    out = tmp_path / "states_euroc.csv"
    argv = [str(run), str(out), "--format", "euroc", "--trajectory", "states.csv"]
    code, _, err = export(argv, tmp_path)
    assert code == 0, err
    states = read_states(run / "states.csv")
    assert_same_poses(file_interface.read_euroc_csv_trajectory(str(out)), states)
    back = read_ground_truth(out)
    np.testing.assert_allclose(back.velocity, states.velocity, atol=1e-12)
    np.testing.assert_allclose(back.gyro_bias, states.gyro_bias, atol=1e-12)
    np.testing.assert_allclose(back.accel_bias, states.accel_bias, atol=1e-12)


def test_tum_and_kitti_are_read_by_evo(runs, tmp_path):
    (run, _), (traj, _) = runs
    code, _, err = export(
        [str(run), str(tmp_path / "t.txt"), "--format", "tum"], tmp_path
    )
    assert code == 0, err
    assert_same_poses(
        file_interface.read_tum_trajectory_file(str(tmp_path / "t.txt")), traj
    )


def test_kitti_is_cam0_from_the_first_frame_with_ground_truth(runs, tiny_seq, tmp_path):
    """`--format kitti` writes KITTI odometry's convention: each line the 3x4 pose
    of cam0 in the first frame's cam0 (the first line the identity, as in evo's
    KITTI example MichaelGrupp/evo test/data/KITTI_00_gt.txt, in ../shared/data), and
    OUT_gt.txt, the ground truth the same way on the same frames. evo's own reader
    (evo/tools/file_interface.py `read_kitti_poses_file`) reads both, and evo's APE
    (evo/main_ape.py `ape`, SE(3) alignment: `evo_ape kitti OUT_gt.txt OUT -a`) on
    them equals the run's camera ATE (cam0 poses against the ground truth
    interpolated at the run's frames). Rotation noise is added so that the lever arm
    separates camera from body ATE. Fails while the export wrote body poses in the
    VIO world (first pose not the identity) and no ground truth."""
    import shutil

    from evo.core.metrics import PoseRelation
    from evo.main_ape import ape
    from scipy.spatial.transform import Rotation

    from backend.evaluation.metrics import Alignment, ate, interpolate
    from frontend.datasets import load_sequence
    from frontend.datasets.tum import format_tum, read_tum
    from frontend.types import Trajectory

    example = file_interface.read_kitti_poses_file(
        str(shared("trajectories/evo/KITTI_00_gt.txt"))
    )
    np.testing.assert_allclose(example.poses_se3[0], np.eye(4), atol=1e-6)
    (run0, _), _ = runs
    run = tmp_path / "run"
    shutil.copytree(run0, run)
    body = read_tum(run / "trajectory.txt")
    T = body.world_from_body.copy()
    tilt = Rotation.from_rotvec(np.random.default_rng(7).normal(0, 0.02, (len(T), 3)))
    T[:, :3, :3] = T[:, :3, :3] @ tilt.as_matrix()
    body = Trajectory(body.timestamps, T)
    (run / "trajectory.txt").write_text(format_tum(body))
    out = tmp_path / "poses.txt"
    code, stdout, err = export([str(run), str(out), "--format", "kitti"], tmp_path)
    assert code == 0, err
    assert "poses_gt.txt" in stdout
    est = file_interface.read_kitti_poses_file(str(out))
    ref = file_interface.read_kitti_poses_file(str(tmp_path / "poses_gt.txt"))
    times = np.loadtxt(tmp_path / "poses_times.txt")
    assert est.num_poses == ref.num_poses == len(times) > 10
    np.testing.assert_allclose(est.poses_se3[0], np.eye(4), atol=1e-12)
    np.testing.assert_allclose(ref.poses_se3[0], np.eye(4), atol=1e-12)
    got = ape(ref, est, PoseRelation.translation_part, align=True).stats["rmse"]
    seq = load_sequence(tiny_seq)
    assert seq.ground_truth is not None
    body_from_cam = seq.cameras[0].body_from_cam
    gt = seq.ground_truth
    # the body ground truth interpolated at the run's frames (the run's ATE pairs),
    # then cam0; interpolating the camera trajectory instead differs by the
    # interpolation of the 5.8 cm lever arm: 1.0e-6 relative here (3.7 nm)
    at = interpolate(gt, body.timestamps)
    gt_cam = Trajectory(at.timestamps, at.world_from_body @ body_from_cam)
    est_cam = Trajectory(body.timestamps, body.world_from_body @ body_from_cam)
    camera_ate = ate(gt_cam, est_cam, Alignment.SE3)
    assert camera_ate.num_pairs == est.num_poses
    assert got == pytest.approx(camera_ate.trans_stats["rmse"], rel=1e-9)
    body_ate = ate(gt, body, Alignment.SE3, interpolate_reference=True)
    assert abs(body_ate.trans_stats["rmse"] - got) > 1e-4  # the lever arm shows
    np.testing.assert_allclose(times, camera_ate.timestamps, atol=1e-8)


def test_rpg_folder_matches_rpg_example_layout(runs, tiny_seq, tmp_path):
    example = shared(RPG_EXAMPLE)
    (run0, run1), trajs = runs
    out = tmp_path / "laptop_mobivio_tiny"
    code, stdout, err = export(
        [str(run0), str(run1), str(out), "--format", "rpg"], tmp_path
    )
    assert code == 0, err
    names = sorted(p.name for p in out.iterdir())
    assert names == [
        "eval_cfg.yaml",
        "stamped_groundtruth.txt",
        "stamped_traj_estimate0.txt",
        "stamped_traj_estimate1.txt",
    ]
    ours = yaml.safe_load((out / "eval_cfg.yaml").read_text())
    theirs = yaml.safe_load((example / "eval_cfg.yaml").read_text())
    assert ours == theirs == {"align_type": "posyaw", "align_num_frames": -1}
    for name in ("stamped_groundtruth.txt", "stamped_traj_estimate0.txt"):
        ref = (example / name.replace("0.txt", ".txt")).read_text().splitlines()
        got = (out / name).read_text().splitlines()
        assert got[0].startswith("#") and ref[0].startswith("#")  # one comment line
        assert (
            np.loadtxt(out / name).shape[1]
            == np.loadtxt(example / name.replace("0.txt", ".txt")).shape[1]
            == 8
        )
    for i, traj in enumerate(trajs):
        est = file_interface.read_tum_trajectory_file(
            str(out / f"stamped_traj_estimate{i}.txt")
        )
        assert_same_poses(est, traj)
    gt = np.loadtxt(out / "stamped_groundtruth.txt")
    assert gt[0, 0] <= trajs[0].timestamps[0] and gt[-1, 0] >= trajs[0].timestamps[-1]
    # one run: the single-trial name rpg expects without --mul_trials
    code, _, err = export(
        [str(run0), str(tmp_path / "one"), "--format", "rpg"], tmp_path
    )
    assert code == 0, err
    assert (tmp_path / "one" / "stamped_traj_estimate.txt").is_file()


def test_bad_exports_fail_with_one_line(runs, tmp_path):
    import json
    import shutil

    (run0, run1), _ = runs
    other = tmp_path / "other_run"
    shutil.copytree(run1, other)
    metrics = json.loads((other / "metrics.json").read_text())
    metrics["sequence_path"] = str(tmp_path / "another_sequence")
    (other / "metrics.json").write_text(json.dumps(metrics))
    cases = [
        ([str(run0), str(run1), str(tmp_path / "x.txt"), "--format", "tum"], "trials"),
        (
            [str(tmp_path / "nope"), str(tmp_path / "y.txt"), "--format", "tum"],
            "not found",
        ),
        ([str(run0), str(tmp_path), "--format", "euroc"], "is a folder"),
        (
            [
                str(run0),
                str(tmp_path / "z"),
                "--format",
                "rpg",
                "--sequence",
                str(tmp_path),
            ],
            str(tmp_path),
        ),
    ]
    cases.append(
        (
            [str(run0), str(other), str(tmp_path / "w"), "--format", "rpg"],
            "one sequence",
        )
    )
    broken = tmp_path / "broken_run"
    broken.mkdir()
    (broken / "trajectory.txt").write_text("1 2 3\n")
    cases.append(([str(broken), str(tmp_path / "b.txt"), "--format", "tum"], "line 1"))
    bad_json = tmp_path / "bad_json_run"
    shutil.copytree(run0, bad_json)
    (bad_json / "metrics.json").write_text("{bad")
    cases.append(([str(bad_json), str(tmp_path / "j"), "--format", "rpg"], "JSON"))
    for argv, message in cases:
        code, _, err = export(argv, tmp_path)
        assert code == 2, (argv, err)
        assert len(err.strip().splitlines()) == 1 and message in err, err
