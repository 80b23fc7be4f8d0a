import json

import numpy as np
import pytest

from backend.baselines.compare_common import camera_trajectory
from backend.baselines.sfm import Matching, SfmConfig, reconstruct, world_from_cam
from backend.evaluation.metrics import Alignment, ate
from frontend.datasets import load_sequence
from frontend.geometry import inverse, make_pose
from frontend.types import Trajectory

from .conftest import run_cli, shared


def test_middlebury_temple_camera_centres():
    root = shared("sfm/middlebury_templeSparseRing")
    rows = [
        ln.split()
        for ln in (root / "templeSR_par.txt").read_text().splitlines()[1:]
        if ln.strip()
    ]
    names = [r[0] for r in rows]
    K = np.array(rows[0][1:10], float).reshape(3, 3)
    centres = {}
    for r in rows:
        R, t = np.array(r[10:19], float).reshape(3, 3), np.array(r[19:22], float)
        centres[r[0]] = -R.T @ t  # P = K [R | t], world to camera
    # COLMAP: pixel origin at the corner
    params = f"{K[0, 0]},{K[1, 1]},{K[0, 2] + 0.5},{K[1, 2] + 0.5}"
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        conf = SfmConfig(
            max_num_features=8192,
            first_octave=-1,
            matching=Matching.EXHAUSTIVE,
            abs_pose_min_num_inliers=15,
            init_min_num_inliers=50,
        )
        rec, _, _ = reconstruct(conf, root, names, "PINHOLE", params, Path(tmp))
        reg = {
            img.name: world_from_cam(img)[:3, 3]
            for img in rec.images.values()
            if img.has_pose
        }
    assert len(reg) == 16
    common = sorted(reg)
    t = np.arange(len(common), dtype=float)
    truth = Trajectory(
        t,
        make_pose(
            np.broadcast_to(np.eye(3), (len(t), 3, 3)),
            np.array([centres[n] for n in common]),
        ),
    )
    est = Trajectory(
        t,
        make_pose(
            np.broadcast_to(np.eye(3), (len(t), 3, 3)),
            np.array([reg[n] for n in common]),
        ),
    )
    res = ate(truth, est, Alignment.SIM3)
    diameter = np.max(
        np.linalg.norm(truth.positions[:, None] - truth.positions[None], axis=2)
    )
    assert res.trans_stats["max"] < 0.02 * diameter


def test_camera_trajectory_comparison_is_unbiased(rng):
    """Sim(3) on camera poses is exact for a scaled copy; body poses built with a metric
    lever arm from scale-free cameras are not (the bias the compare report avoids)."""
    n = 200
    t = np.arange(n) * 0.05
    ang = t * 0.6
    positions = np.column_stack([np.cos(ang), np.sin(ang), 0.1 * np.sin(3 * ang)]) * 2.5
    from frontend.geometry import exp_so3

    body = Trajectory(
        t,
        make_pose(
            exp_so3(np.column_stack([0.2 * np.sin(ang), 0.1 * np.cos(ang), ang])),
            positions,
        ),
    )
    body_from_cam = make_pose(exp_so3(np.array([1.2, -0.3, 0.4])), [0.05, 0.03, -0.02])
    cam = camera_trajectory(body, body_from_cam)
    scale = 0.13
    colmap = cam.world_from_body.copy()
    colmap[:, :3, 3] *= scale
    colmap_cam = Trajectory(t, colmap)
    assert ate(cam, colmap_cam, Alignment.SIM3).trans_stats["rmse"] < 1e-9
    wrong_body = Trajectory(
        t, colmap @ inverse(body_from_cam)
    )  # metric lever arm, unscaled camera
    assert ate(body, wrong_body, Alignment.SIM3).trans_stats["rmse"] > 1e-3


@pytest.fixture(scope="module")
def compared(sim_stereo_seq, tmp_path_factory):
    out = tmp_path_factory.mktemp("cmp") / "cmp"
    result = run_cli(
        "compare",
        str(sim_stereo_seq),
        "--out",
        str(out),
        "--sfm-set",
        "frame_step=2",
        "--sfm-set",
        "max_num_features=1024",
    )
    assert result.returncode == 0, result.stderr
    return out


def _tum_poses(rows: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    out = np.tile(np.eye(4), (len(rows), 1, 1))
    out[:, :3, :3] = Rotation.from_quat(rows[:, 4:8]).as_matrix()  # x y z w
    out[:, :3, 3] = rows[:, 1:4]
    return out


def _write_tum(path, t, world_from_x):
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(world_from_x[:, :3, :3]).as_quat()
    rows = np.column_stack([t, world_from_x[:, :3, 3], q])
    np.savetxt(path, rows, fmt="%.12f")


def _evo_ape_rmse(gt, body_from_cam, est_path, flags, tmp_path):
    """evo_ape's RMSE of est_path against the ground-truth camera at its times."""
    import subprocess
    import sys
    import zipfile
    from pathlib import Path

    from scipy.spatial.transform import Rotation, Slerp

    t = np.loadtxt(est_path)[:, 0]
    t = t[(t >= gt.timestamps[0]) & (t <= gt.timestamps[-1])]
    R = Slerp(gt.timestamps, Rotation.from_matrix(gt.world_from_body[:, :3, :3]))(t)
    world_from_body = np.tile(np.eye(4), (len(t), 1, 1))
    world_from_body[:, :3, :3] = R.as_matrix()
    world_from_body[:, :3, 3] = np.column_stack(
        [np.interp(t, gt.timestamps, gt.positions[:, i]) for i in range(3)]
    )
    ref_path = tmp_path / f"gt_{est_path.stem}.txt"
    _write_tum(ref_path, t, world_from_body @ body_from_cam)
    evo = Path(sys.executable).with_name("evo_ape")
    results = tmp_path / f"ape_{est_path.stem}.zip"
    subprocess.run(
        [str(evo), "tum", str(ref_path), str(est_path), flags, "--no_warnings"]
        + ["--save_results", str(results)],
        capture_output=True,
        check=True,
    )
    with zipfile.ZipFile(results) as z:  # the printout is rounded; the file is not
        return float(json.loads(z.read("stats.json"))["rmse"])


def test_compare_end_to_end(compared, sim_stereo_seq, tmp_path):
    """The report's ATE numbers equal evo_ape's on files (an independent tool); a
    report that aligned differently, scored bodies instead of cameras or used
    nearest-stamp ground truth would differ by far more than 1e-6."""
    numbers = json.loads((compared / "report" / "comparison.json").read_text())
    assert numbers["colmap"]["registered_percent"] >= 95
    for name in ("trajectories.png", "errors.png", "points.png"):
        assert (compared / "report" / "figures" / name).stat().st_size > 10_000
    # independent reference: the evo_ape executable on TUM files, the ground-truth
    # cameras composed here (numpy, scipy's Slerp) at the estimate's times
    seq = load_sequence(sim_stereo_seq)
    body_from_cam = seq.cameras[0].body_from_cam
    colmap_path = compared / "sfm" / "camera_trajectory.txt"
    assert numbers["colmap"]["ate_rmse_m"] == pytest.approx(
        _evo_ape_rmse(seq.ground_truth, body_from_cam, colmap_path, "-as", tmp_path),
        rel=1e-6,
    )
    vio_cam = tmp_path / "vio_camera.txt"
    vio = np.loadtxt(compared / "run" / "trajectory.txt")
    _write_tum(vio_cam, vio[:, 0], _tum_poses(vio) @ body_from_cam)
    assert numbers["vio"]["ate_rmse_m"] == pytest.approx(
        _evo_ape_rmse(seq.ground_truth, body_from_cam, vio_cam, "-a", tmp_path),
        rel=1e-6,
    )
    assert numbers["colmap"]["ate_rmse_m"] < 0.01 * numbers["path_length_m"]
    assert "nn_distance_m" in numbers["point_clouds"]


def test_compare_checks_colmap_against_the_gyro(compared):
    """A real COLMAP run on a simulated sequence (its IMU is the motion's exact
    derivative plus noise) agrees with the gyro: not flagged, in sfm.json, the
    comparison and the report, with the figure."""
    sfm_info = json.loads((compared / "sfm" / "sfm.json").read_text())
    assert sfm_info["gyro_check"]["flagged"] is False
    assert (compared / "sfm" / "figures" / "gyro_check.png").stat().st_size > 20_000
    numbers = json.loads((compared / "report" / "comparison.json").read_text())
    gyro = numbers["colmap"]["gyro_check"]
    assert gyro["flagged"] is False and gyro["num_images"] >= 10
    assert gyro["pair_fraction_over"] <= 0.1 and gyro["span_fraction_over"] <= 0.1
    assert "agrees with the gyro" in (compared / "report" / "report.md").read_text()
    assert (compared / "report" / "figures" / "gyro_check.png").is_file()
