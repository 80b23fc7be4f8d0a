"""Our metrics equal evo's (the library evo_ape / evo_rpe run) on real trajectories."""

import copy
import json

import numpy as np
import pytest
from evo.core import metrics, sync
from evo.tools import file_interface

from backend.evaluation.metrics import Alignment, ate, rpe
from backend.evaluation.trajectory_io import load_for_evaluation as load_trajectory
from frontend.geometry import exp_so3, make_pose
from frontend.types import Trajectory

from .conftest import run_cli, shared

STATS = ("rmse", "mean", "median", "std", "min", "max", "sse")


def evo_ape(
    ref_path,
    est_path,
    kind,
    correct_scale,
    align=True,
    max_diff=0.01,
    relation=metrics.PoseRelation.translation_part,
):
    """What evo_ape computes, through evo's own API."""
    if kind == "kitti":
        ref, est = (
            file_interface.read_kitti_poses_file(str(ref_path)),
            file_interface.read_kitti_poses_file(str(est_path)),
        )
    else:
        read = (
            file_interface.read_euroc_csv_trajectory
            if str(ref_path).endswith(".csv")
            else file_interface.read_tum_trajectory_file
        )
        ref, est = (
            read(str(ref_path)),
            file_interface.read_tum_trajectory_file(str(est_path)),
        )
        ref, est = sync.associate_trajectories(ref, est, max_diff=max_diff)
    est = copy.deepcopy(est)
    if align:
        est.align(ref, correct_scale=correct_scale)
    ape = metrics.APE(relation)
    ape.process_data((ref, est))
    return ape.get_all_statistics()


def evo_rpe(ref_path, est_path, delta_m, max_diff=0.01):
    ref, est = (
        file_interface.read_tum_trajectory_file(str(ref_path)),
        file_interface.read_tum_trajectory_file(str(est_path)),
    )
    ref, est = sync.associate_trajectories(ref, est, max_diff=max_diff)
    r = metrics.RPE(
        metrics.PoseRelation.translation_part,
        delta=delta_m,
        delta_unit=metrics.Unit.meters,
        all_pairs=False,
    )
    r.process_data((ref, est))
    return r.get_all_statistics()


CASES = [
    ("KITTI_00_gt.txt", "KITTI_00_ORB.txt", "kitti", Alignment.SE3),
    ("KITTI_00_gt.txt", "KITTI_00_SPTAM.txt", "kitti", Alignment.SE3),
    (
        "freiburg1_xyz-groundtruth.txt",
        "freiburg1_xyz-rgbdslam.txt",
        "tum",
        Alignment.SE3,
    ),
    (
        "freiburg1_xyz-groundtruth.txt",
        "freiburg1_xyz-ORB_kf_mono.txt",
        "tum",
        Alignment.SIM3,
    ),
    ("fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt", "tum", Alignment.SE3),
    ("V101_gt.txt", "V101_openvins.txt", "tum", Alignment.SE3),
    ("V102_groundtruth.csv", "V102.txt", "tum", Alignment.SE3),
    (
        "freiburg1_xyz-groundtruth.txt",
        "freiburg1_xyz-rgbdslam.txt",
        "tum",
        Alignment.NONE,
    ),
]


@pytest.mark.parametrize("ref_name, est_name, kind, align", CASES, ids=lambda x: str(x))
def test_ate_equals_evo(ref_name, est_name, kind, align):
    root = shared("trajectories/evo")
    ours = ate(
        load_trajectory(root / ref_name), load_trajectory(root / est_name), align
    )

    def evo(relation):
        return evo_ape(
            root / ref_name,
            root / est_name,
            kind,
            align is Alignment.SIM3,
            align is not Alignment.NONE,
            relation=relation,
        )

    theirs = evo(metrics.PoseRelation.translation_part)
    for key in STATS:
        assert ours.trans_stats[key] == pytest.approx(
            theirs[key], rel=1e-6, abs=1e-9
        ), key
    # the rotation errors are ours (stacked), evo's statistics: against evo's loop
    theirs = evo(metrics.PoseRelation.rotation_angle_deg)
    assert theirs["max"] > 0.5  # degrees: real rotation errors, not a trivial case
    for key in STATS:
        expected = pytest.approx(theirs[key], rel=1e-9, abs=1e-12)
        assert ours.rot_stats[key] == expected, key


@pytest.mark.parametrize(
    "name, est", [("orb_ape", "KITTI_00_ORB.txt"), ("sptam_ape", "KITTI_00_SPTAM.txt")]
)
def test_reproduces_evo_2018_saved_ape(name, est):
    root = shared("trajectories/evo")
    saved = json.loads((root / "res_files" / name / "stats.json").read_text())
    ours = ate(
        load_trajectory(root / "KITTI_00_gt.txt"),
        load_trajectory(root / est),
        Alignment.SE3,
    )
    for key in STATS:
        assert ours.trans_stats[key] == pytest.approx(saved[key], rel=1e-6), key
    errors = np.load(root / "res_files" / name / "error_array.npz")
    errors = errors[errors.files[0]] if hasattr(errors, "files") else errors
    np.testing.assert_allclose(ours.errors_m, errors, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize(
    "ref_name, est_name, delta",
    [
        ("freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt", 0.5),
        ("V101_gt.txt", "V101_openvins.txt", 5.0),
        ("fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt", 2.0),
    ],
)
def test_rpe_equals_evo(ref_name, est_name, delta):
    root = shared("trajectories/evo")
    ours = rpe(
        load_trajectory(root / ref_name), load_trajectory(root / est_name), delta
    )
    theirs = evo_rpe(root / ref_name, root / est_name, delta)
    for key in STATS:
        assert ours[key] == pytest.approx(theirs[key], rel=1e-6, abs=1e-9), key


@pytest.mark.parametrize(
    "run",
    [
        "laptop/vio_mono/laptop_vio_mono_MH_01",
        "laptop/vio_stereo/laptop_vio_stereo_V2_02",
    ],
)
def test_rpg_results_equal_evo(run):
    folder = shared("trajectories/rpg/euroc_mono_stereo") / run
    gt, est = folder / "stamped_groundtruth.txt", folder / "stamped_traj_estimate.txt"
    ours = ate(load_trajectory(gt), load_trajectory(est), Alignment.SE3)
    theirs = evo_ape(gt, est, "tum", False)
    assert ours.trans_stats["rmse"] == pytest.approx(theirs["rmse"], rel=1e-6)
    # 4-DoF alignment can only be worse than the 6-DoF one
    assert (
        ate(load_trajectory(gt), load_trajectory(est), Alignment.POSYAW).trans_stats[
            "rmse"
        ]
        >= ours.trans_stats["rmse"] - 1e-9
    )


def test_posyaw_removes_yaw_and_offset(rng):
    n = 200
    t = np.arange(n) * 0.1
    ref = Trajectory(
        t,
        make_pose(
            exp_so3(rng.normal(size=(n, 3)) * 0.3),
            np.cumsum(rng.normal(size=(n, 3)), 0),
        ),
    )
    moved = (
        make_pose(exp_so3(np.array([0, 0, 0.7])), [1.0, -2.0, 0.5])
        @ ref.world_from_body
    )
    assert ate(ref, Trajectory(t, moved), Alignment.POSYAW).trans_stats["rmse"] < 1e-9
    tilted = make_pose(exp_so3(np.array([0.2, 0, 0])), [0, 0, 0]) @ ref.world_from_body
    assert ate(ref, Trajectory(t, tilted), Alignment.POSYAW).trans_stats["rmse"] > 0.01


def test_sim3_recovers_scale(rng):
    n = 100
    t = np.arange(n) * 0.1
    ref = Trajectory(
        t, make_pose(exp_so3(rng.normal(size=(n, 3))), rng.normal(size=(n, 3)) * 5)
    )
    scaled = ref.world_from_body.copy()
    scaled[:, :3, 3] *= 0.25
    res = ate(ref, Trajectory(t, scaled), Alignment.SIM3)
    assert res.scale == pytest.approx(4.0) and res.trans_stats["rmse"] < 1e-9


def test_eval_cli(tmp_path):
    root = shared("trajectories/evo")
    out = tmp_path / "m.json"
    result = run_cli(
        "eval",
        str(root / "KITTI_00_gt.txt"),
        str(root / "KITTI_00_ORB.txt"),
        "--json",
        str(out),
    )
    assert result.returncode == 0, result.stderr
    assert json.loads(out.read_text())["ate_translation_m"]["rmse"] == pytest.approx(
        1.3034497145650266, rel=1e-9
    )
    bad = run_cli("eval", str(root / "KITTI_00_gt.txt"), str(tmp_path / "none.txt"))
    assert bad.returncode == 2 and "none.txt" in bad.stderr


def test_landmarks_ply_reads_back_in_open3d_bit_for_bit(tmp_path):
    """Our PLY writer (no open3d import in `run`) against open3d's reader: the same
    doubles, an empty cloud as zero points, no temporary file left."""
    import open3d as o3d

    from backend.evaluation.run_io import write_ply

    pts = np.random.default_rng(3).normal(scale=5.0, size=(737, 3))
    pts[0] = [1e-300, -0.0, 1e12]  # extremes survive as doubles
    write_ply(tmp_path / "landmarks.ply", pts)
    got = np.asarray(o3d.io.read_point_cloud(tmp_path / "landmarks.ply").points)
    assert got.shape == pts.shape and np.array_equal(got, pts)
    write_ply(tmp_path / "empty.ply", np.empty((0, 3)))
    assert len(o3d.io.read_point_cloud(tmp_path / "empty.ply").points) == 0
    assert b"\nelement vertex 0\n" in (tmp_path / "empty.ply").read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.ply", "landmarks.ply"]


def test_eval_interpolate_gt_reproduces_the_run_ate(tiny_seq, tmp_path):
    """`mobivio eval SEQ RUN/trajectory.txt --interpolate-gt` gives the run's own
    metrics.json ATE: the run interpolates the ground truth at the estimate times
    (`run_io.compute_metrics`), and so must the flag from the command line, where
    the estimate is an evo `PoseTrajectory3D` (evo's `read_tum_trajectory_file`).

    Fails without the interpolation of evo trajectories: eval then associates by
    nearest stamp against the 48.53 Hz truth (fewer pairs, another RMSE).
    """
    out = tmp_path / "run"
    result = run_cli("run", str(tiny_seq), "--out", str(out))
    assert result.returncode == 0, result.stderr
    saved = json.loads((out / "metrics.json").read_text())["ate"]
    for gt, est in [
        (tiny_seq, out / "trajectory.txt"),  # the documented form
        (tiny_seq, out),  # a run folder: its trajectory.txt
    ]:
        js = tmp_path / "eval.json"
        result = run_cli(
            "eval", str(gt), str(est), "--interpolate-gt", "--json", str(js)
        )
        assert result.returncode == 0, result.stderr
        ours = json.loads(js.read_text())
        assert ours["num_pairs"] == saved["num_pairs"]
        assert ours["ate_translation_m"]["rmse"] == pytest.approx(
            saved["rmse_m"], rel=1e-9, abs=1e-12
        )
        assert ours["ate_rotation_deg"]["rmse"] == pytest.approx(
            saved["rot_rmse_deg"], rel=1e-6
        )


@pytest.mark.parametrize(
    "source",
    [
        "euroc/V1_02_imu_gt/mav0/state_groundtruth_estimate0/data.csv",  # ETH header
        "euroc/V1_01_micro/mav0/state_groundtruth_estimate0/data.csv",  # vicon2gt's
    ],
)
def test_euroc_content_named_txt_evaluates(source, tmp_path):
    """EuRoC CSV is told by its content, not by a `.csv` suffix: a real EuRoC ground
    truth copied to `gt.txt` (what `export --format euroc OUT.txt` writes too)
    evaluates as the `.csv` does. evo reads EuRoC with `read_euroc_csv_trajectory`
    (evo 1.38 `evo/tools/file_interface.py`: comma-delimited, `#` comments, at least
    8 entries per row, first the stamp in ns) and TUM with
    `read_tum_trajectory_file` (space-delimited): so a comma-separated file with 8+
    columns and integer-ns stamps is EuRoC.

    Fails by suffix sniffing: "line 2 has 1 columns, expected 8" (read as TUM).
    """
    csv = shared(source)
    txt = tmp_path / "gt.txt"
    txt.write_bytes(csv.read_bytes())
    as_csv = load_trajectory(csv)
    as_txt = load_trajectory(txt)
    np.testing.assert_array_equal(as_txt.timestamps, as_csv.timestamps)
    np.testing.assert_array_equal(as_txt.positions_xyz, as_csv.positions_xyz)
    js = tmp_path / "e.json"
    result = run_cli("eval", str(txt), str(csv), "--json", str(js))
    assert result.returncode == 0, result.stderr
    assert json.loads(js.read_text())["ate_translation_m"]["rmse"] < 1e-12


def test_export_euroc_to_txt_evaluates(tiny_seq, tmp_path):
    """`mobivio export RUN OUT.txt --format euroc` then `mobivio eval SEQ OUT.txt`:
    the same ATE as the run's TUM trajectory.txt (the EuRoC file's ns stamps round
    the times to 1 ns, far inside the 10 ms association)."""
    from tests.synthetic_run import write_run

    run = tmp_path / "run"
    write_run(tiny_seq, run)
    out = tmp_path / "exported.txt"
    result = run_cli("export", str(run), str(out), "--format", "euroc")
    assert result.returncode == 0, result.stderr
    assert out.read_text().startswith("#timestamp")
    numbers = []
    for est in (out, run / "trajectory.txt"):
        js = tmp_path / f"{est.stem}.json"
        result = run_cli("eval", str(tiny_seq), str(est), "--json", str(js))
        assert result.returncode == 0, result.stderr
        numbers.append(json.loads(js.read_text())["ate_translation_m"]["rmse"])
    assert numbers[0] == pytest.approx(numbers[1], rel=1e-6)


def test_comma_separated_seconds_are_not_taken_for_euroc(tmp_path):
    """A comma-separated file with stamps in seconds is neither EuRoC (ns) nor TUM
    (space-separated): one line saying so, not a misread."""
    from backend.evaluation.trajectory_io import load_trajectory as ours
    from frontend.errors import InputError

    path = tmp_path / "est.txt"
    path.write_text("1.5,0,0,0,0,0,0,1\n1.6,0,0,0,0,0,0,1\n")
    with pytest.raises(InputError, match="comma-separated with 8 columns"):
        ours(path)
