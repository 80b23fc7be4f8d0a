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
    out = tmp_path / "poses.txt"
    code, _, err = export([str(run), str(out), "--format", "kitti"], tmp_path)
    assert code == 0, err
    kitti = file_interface.read_kitti_poses_file(str(out))
    np.testing.assert_allclose(kitti.poses_se3, traj.world_from_body, atol=1e-12)
    times = np.loadtxt(tmp_path / "poses_times.txt")
    np.testing.assert_allclose(times, traj.timestamps, atol=1e-8)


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
