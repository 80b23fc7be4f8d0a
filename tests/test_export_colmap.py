"""COLMAP model of the VIO's camera poses, read back with pycolmap; `mobivio compare`
on a sequence without ground truth (COLMAP as the reference)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from frontend.datasets import load_sequence
from frontend.geometry import inverse

from .conftest import cli
from .synthetic_run import write_run, write_sfm


@pytest.fixture(scope="module")
def run_dir(tiny_seq, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("colmap") / "run"
    write_run(tiny_seq, out)
    return out


def test_colmap_model_reads_back_with_pycolmap(run_dir, tiny_seq, tmp_path):
    import pycolmap

    out = tmp_path / "model"
    code, stdout, err = cli(
        ["export", str(run_dir), str(out), "--format", "colmap", "--points"], tmp_path
    )
    assert code == 0, err
    rec = pycolmap.Reconstruction(str(out))
    seq = load_sequence(tiny_seq)
    traj_rows = np.loadtxt(run_dir / "trajectory.txt")
    assert rec.num_images() == rec.num_reg_images() == len(traj_rows)
    assert rec.num_points3D() == 50
    cam = rec.cameras[1]
    fx, fy, cx, cy = seq.cameras[0].model.intrinsics
    model = seq.cameras[0].model
    assert (cam.width, cam.height) == (model.width, model.height)
    # COLMAP's pixel centres are at +0.5
    np.testing.assert_allclose(cam.params[:4], [fx, fy, cx + 0.5, cy + 0.5])
    meta = json.loads((out / "export.json").read_text())
    root = Path(meta["image_path"])
    from backend.evaluation.exports import read_run

    traj = read_run(run_dir).trajectory
    body_from_cam = seq.cameras[0].body_from_cam
    stamps = seq.images[0].timestamps
    for image in rec.images.values():
        assert (root / image.name).is_file()
        k = int(np.argmin(np.abs(stamps - float(Path(image.name).stem) * 1e-9)))
        row = int(np.argmin(np.abs(traj.timestamps - stamps[k])))
        expected = inverse(traj.world_from_body[row] @ body_from_cam)
        np.testing.assert_allclose(
            image.cam_from_world().matrix(), expected[:3], atol=1e-9
        )


def test_exported_model_seeds_colmap_triangulation(tiny_seq, tmp_path):
    """COLMAP's known-poses recipe on the export: features into the exported
    database (ids and cameras as in the model), sequential matching, triangulation
    with the poses fixed. Wrong pose or pixel conventions would leave few points and
    large reprojection errors."""
    import pycolmap

    pycolmap.logging.minloglevel = 2
    run = tmp_path / "run"
    write_run(tiny_seq, run, skip_frames=21, frame_step=3)  # 12 moving frames
    out = tmp_path / "model"
    code, _, err = cli(["export", str(run), str(out), "--format", "colmap"], tmp_path)
    assert code == 0, err
    meta = json.loads((out / "export.json").read_text())
    db = out / "database.db"  # the model's cameras and images, with their ids
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.sift.max_num_features = 512
    extraction.num_threads = 2
    extraction.use_gpu = False
    pycolmap.extract_features(
        db,
        meta["image_path"],
        image_names=(out / "image_list.txt").read_text().split(),
        extraction_options=extraction,
        device=pycolmap.Device.cpu,
    )
    pairing = pycolmap.SequentialPairingOptions()
    pairing.overlap = 3
    matching = pycolmap.FeatureMatchingOptions()
    matching.use_gpu = False
    matching.num_threads = 2
    pycolmap.match_sequential(
        db,
        matching_options=matching,
        pairing_options=pairing,
        device=pycolmap.Device.cpu,
    )
    model = pycolmap.Reconstruction(str(out))
    (tmp_path / "tri").mkdir()
    tri = pycolmap.triangulate_points(model, db, meta["image_path"], tmp_path / "tri")
    assert tri.num_points3D() > 100
    assert tri.compute_mean_reprojection_error() < 1.0  # pixels
    for image_id, image in model.images.items():  # the poses are kept
        np.testing.assert_allclose(
            tri.images[image_id].cam_from_world().matrix(),
            image.cam_from_world().matrix(),
            atol=1e-6,
        )


def test_compare_without_ground_truth_uses_colmap(run_dir, tiny_seq, tmp_path):
    seq_dir = tmp_path / "no_gt"
    shutil.copytree(
        tiny_seq, seq_dir, ignore=shutil.ignore_patterns("state_groundtruth_estimate0")
    )
    assert load_sequence(seq_dir).ground_truth is None
    sfm_dir = tmp_path / "sfm"
    write_sfm(tiny_seq, sfm_dir, scale=0.5)
    run = tmp_path / "run"
    shutil.copytree(run_dir, run)
    metrics = json.loads((run / "metrics.json").read_text())
    metrics["sequence_path"] = str(seq_dir)
    (run / "metrics.json").write_text(json.dumps(metrics))
    report = tmp_path / "report"
    code, stdout, err = cli(
        ["compare", str(run), str(sfm_dir), "--out", str(report)], tmp_path
    )
    assert code == 0, err
    assert "COLMAP is the reference" in stdout
    numbers = json.loads((report / "comparison.json").read_text())
    assert numbers["reference"] == "colmap"
    d = numbers["vio_vs_colmap"]
    assert d["colmap_scale_m_per_unit"] == pytest.approx(2.0, rel=0.01)
    assert d["ate_rmse_m"] < 0.01  # the run's 2 mm noise, seen against COLMAP
    text = (report / "report.md").read_text()
    assert "Reference: COLMAP" in text and "not errors against truth" in text
    assert (report / "figures" / "trajectories.png").is_file()


def test_poses_match_their_images_across_the_clock_offset(tmp_path):
    """Run poses are stamped in the IMU clock, t_cam + td, with the td of the last
    keyframe before them (refined online; here 0 for the first 5 frames, then 30 ms,
    a phone's). Through states.csv's td every pose finds its own image; with the
    final td alone the early poses find none, and never a neighbour's image (a
    quarter-interval tolerance paired poses 1-4 with images 0-3; the old 1 ms match
    on camera stamps lost every pose after the step)."""
    from backend.baselines.colmap_export import matched_frames
    from backend.evaluation.exports import RunFolder
    from frontend.types import Trajectory

    stamps = 100.0 + np.arange(10) / 30.0
    td = np.where(np.arange(10) < 5, 0.0, 0.03)
    traj = Trajectory(stamps + td, np.broadcast_to(np.eye(4), (10, 4, 4)).copy())
    # keyframes 0 and 4 (at their placed times): frames after keyframe 4 use its td
    header = "t,px,py,pz,qw,qx,qy,qz,vx,vy,vz,bgx,bgy,bgz,bax,bay,baz,segment,td_s"
    rows = [[traj.timestamps[k], *[0.0] * 16, 0, [0.0, 0.03][k == 4]] for k in (0, 4)]
    (tmp_path / "states.csv").write_text(
        header + "\n" + "\n".join(",".join(map(str, r)) for r in rows) + "\n"
    )
    run = RunFolder(tmp_path, traj, "trajectory.txt", {"camera_timing": {"td_s": 0.03}})
    np.testing.assert_allclose(run.pose_td(traj.timestamps), td)
    rows_, idx = matched_frames(traj, stamps, run.pose_td(traj.timestamps))
    np.testing.assert_array_equal(rows_, np.arange(10))
    np.testing.assert_array_equal(idx, np.arange(10))
    rows_, idx = matched_frames(traj, stamps, run.td_s)
    np.testing.assert_array_equal(rows_, idx)  # never a neighbour's image
    np.testing.assert_array_equal(rows_, np.arange(5, 10))
    assert len(matched_frames(traj, stamps)[0]) == 5  # no td: the early ones only
