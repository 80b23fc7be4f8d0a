"""`mobivio view`: a saved .rrd read back with rerun's own reader; without rerun-sdk a
one-line error saying how to install the extra."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from .conftest import cli
from .synthetic_run import write_run


def test_view_saves_an_rrd_with_the_run(tiny_seq, tmp_path):
    pytest.importorskip("rerun")
    from rerun.chunk import RrdReader

    run = tmp_path / "run"
    write_run(tiny_seq, run)
    out = tmp_path / "run.rrd"
    code, stdout, err = cli(
        ["view", str(run), "--save", str(out), "--image-step", "5"], tmp_path
    )
    assert code == 0, err
    n = len((run / "states.csv").read_text().splitlines()) - 1
    assert f"{n - 1} covariance ellipsoids" in stdout  # the NaN row is skipped
    assert out.is_file() and not list(tmp_path.glob("*.tmp.rrd"))
    verify = subprocess.run(
        [sys.executable, "-m", "rerun", "rrd", "verify", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert verify.returncode == 0, verify.stderr  # rerun's own check of the file
    store = RrdReader(str(out)).store()
    entities = {chunk.entity_path for chunk in store.stream()}
    for entity in (
        "/world/estimate",
        "/world/ground_truth",
        "/world/landmarks",
        "/world/body",
        "/world/body/cam0/image",
        "/world/body/cam0/image/tracks",
        "/world/body/cam0/image/tails",
        "/world/keyframe_covariance_3sigma",
    ):
        assert entity in entities, (entity, sorted(entities))
    code, _, err = cli(["view", str(run), "--save", str(out)], tmp_path)
    assert code == 2 and "--overwrite" in err
    # a run folder from before keyframe_covariance.csv still views, without them
    (run / "keyframe_covariance.csv").unlink()
    code, stdout, err = cli(
        ["view", str(run), "--save", str(out), "--overwrite", "--image-step", "30"],
        tmp_path,
    )
    assert code == 0 and "0 covariance ellipsoids" in stdout, err
    entities = {chunk.entity_path for chunk in RrdReader(str(out)).store().stream()}
    assert "/world/estimate" in entities
    assert "/world/keyframe_covariance_3sigma" not in entities


def test_ellipsoid_axes_and_sizes_give_back_the_covariance(rng):
    """3-sigma half sizes along the eigenvectors, as a rotation (det +1) in xyzw:
    R diag((h / 3)^2) R^T is the covariance again."""
    from scipy.spatial.transform import Rotation

    from backend.viewer import COVARIANCE_SIGMAS, ellipsoids

    A = rng.normal(size=(20, 3, 3))
    cov = A @ A.transpose(0, 2, 1) + 0.01 * np.eye(3)
    half_sizes, quat_xyzw = ellipsoids(cov)
    R = Rotation.from_quat(quat_xyzw).as_matrix()
    sigma2 = (half_sizes / COVARIANCE_SIGMAS) ** 2
    back = R @ (sigma2[:, :, None] * R.transpose(0, 2, 1))
    np.testing.assert_allclose(back, cov, rtol=1e-9, atol=1e-12)
    # an axis-aligned one: the half sizes are 3 sigma along the axes
    half, _ = ellipsoids(np.diag([0.04, 0.01, 0.0009])[None])
    np.testing.assert_allclose(np.sort(half[0]), [0.09, 0.3, 0.6])


def test_without_rerun_one_line_with_the_install_hint(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun -> ImportError
    for argv in (
        ["view", str(tmp_path)],
        ["run", str(tmp_path), "--view"],  # refused before any work
    ):
        code, _, err = cli(argv, tmp_path)
        assert code == 2, err
        assert len(err.strip().splitlines()) == 1
        assert "pip install 'mobivio[view]'" in err


def test_ground_truth_is_shown_in_the_estimate_frame(tiny_seq):
    """The VIO's world has its own origin and yaw: the viewer moves the ground truth
    there (4-DoF), so the two lines overlay."""
    from backend.evaluation.exports import RunFolder
    from backend.evaluation.metrics import interpolate
    from backend.viewer import gt_in_estimate_frame
    from frontend.datasets import load_sequence
    from frontend.types import Trajectory

    gt = load_sequence(tiny_seq).ground_truth
    frames = interpolate(gt, gt.timestamps[10:-10:3])
    c, s = np.cos(1.0), np.sin(1.0)
    est_from_gt = np.array(
        [[c, -s, 0, 3.0], [s, c, 0, -1.0], [0, 0, 1, 0.5], [0, 0, 0, 1]]
    )
    est = Trajectory(frames.timestamps, est_from_gt @ frames.world_from_body)
    run = RunFolder(tiny_seq, est, "trajectory.txt", {})
    shown = gt_in_estimate_frame(gt, run)
    span = gt.between(est.timestamps[0] - 0.5, est.timestamps[-1] + 0.5)
    expected = span.positions @ est_from_gt[:3, :3].T + est_from_gt[:3, 3]
    np.testing.assert_allclose(shown, expected, atol=1e-6)
