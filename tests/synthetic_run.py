"""Run and SfM folders written directly from a simulated sequence's ground truth (no
pipeline run): the exports, the viewer and the comparison only read these files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from backend.evaluation.metrics import interpolate
from backend.evaluation.run_io import covariance_csv, states_csv, write_ply
from frontend.datasets import load_sequence
from frontend.datasets.tum import format_tum
from frontend.types import Tracks, Trajectory


def write_run(
    seq_dir: Path,
    out: Path,
    noise_m: float = 0.002,
    seed: int = 0,
    skip_frames: int = 3,
    frame_step: int = 1,
    covariance: bool = True,
) -> Trajectory:
    """trajectory.txt (ground truth at the frames, plus noise), states.csv (every
    third frame), keyframe_covariance.csv (random, one row NaN: indeterminate),
    metrics.json, landmarks.ply, tracks.npz; returns the trajectory written."""
    rng = np.random.default_rng(seed)
    seq = load_sequence(seq_dir)
    assert seq.ground_truth is not None
    frames = seq.images[0].timestamps
    traj = interpolate(seq.ground_truth, frames[skip_frames::frame_step])
    T = traj.world_from_body.copy()
    T[:, :3, 3] += rng.normal(0, noise_m, (len(traj), 3))
    traj = Trajectory(traj.timestamps, T)
    out.mkdir(parents=True)
    (out / "trajectory.txt").write_text(format_tum(traj))
    keyframes = traj.subset(np.arange(0, len(traj), 3))
    n = len(keyframes)
    keyframes = Trajectory(
        keyframes.timestamps,
        keyframes.world_from_body,
        rng.normal(0, 0.3, (n, 3)),
        rng.normal(0, 0.01, (n, 3)),
        rng.normal(0, 0.1, (n, 3)),
    )
    (out / "states.csv").write_text(states_csv(keyframes, np.zeros(n), np.zeros(n)))
    if covariance:
        # its own generator: the other files stay as they were
        A = np.random.default_rng(seed + 1000).normal(0, 0.01, (n, 6, 6))
        cov = A @ np.swapaxes(A, 1, 2) + 1e-6 * np.eye(6)
        cov[n // 2] = np.nan
        text = covariance_csv(keyframes, np.zeros(n), cov)
        (out / "keyframe_covariance.csv").write_text(text)
    metrics = {
        "sequence": seq.name,
        "sequence_path": str(Path(seq_dir).resolve()),
        "timing": {"total_s": 1.0},
    }
    (out / "metrics.json").write_text(json.dumps(metrics))
    write_ply(out / "landmarks.ply", rng.uniform(-2, 2, (50, 3)))
    num_tracks, f = 20, len(frames)
    frame_idx = np.repeat(np.arange(f), num_tracks)
    track_id = np.tile(np.arange(num_tracks), f)
    uv = np.column_stack([20 + 10 * track_id + frame_idx, 30 + 5 * track_id])
    Tracks(frames.copy(), frame_idx, track_id, uv.astype(float)).save(
        out / "tracks.npz"
    )
    return traj


def write_sfm(
    seq_dir: Path,
    out: Path,
    scale: float = 0.5,
    frame_step: int = 2,
    turn_deg: float = 0.0,
) -> Trajectory:
    """An SfM folder whose camera trajectory is the true camera trajectory in another
    frame and scale (COLMAP's arbitrary gauge), optionally with a spurious turn of
    `turn_deg` about the vertical ramped in over the middle half of the frames (a
    rotation the camera never made); returns that trajectory."""
    seq = load_sequence(seq_dir)
    assert seq.ground_truth is not None
    frames = seq.images[0].timestamps[::frame_step]
    gt = interpolate(seq.ground_truth, frames)
    world_from_cam = gt.world_from_body @ seq.cameras[0].body_from_cam
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    colmap = world_from_cam.copy()
    colmap[:, :3, :3] = R @ world_from_cam[:, :3, :3]
    if turn_deg:
        from frontend.geometry import exp_so3

        n = len(frames)
        ramp = np.clip((np.arange(n) - n / 4) / (n / 2), 0.0, 1.0)
        turn = exp_so3(np.radians(turn_deg) * ramp[:, None] * [0.0, 0.0, 1.0])
        colmap[:, :3, :3] = turn @ colmap[:, :3, :3]
    colmap[:, :3, 3] = scale * world_from_cam[:, :3, 3] @ R.T + [1.0, -2.0, 0.5]
    traj = Trajectory(gt.timestamps, colmap)
    out.mkdir(parents=True)
    (out / "camera_trajectory.txt").write_text(format_tum(traj))
    write_ply(out / "points.ply", np.random.default_rng(1).uniform(-1, 1, (40, 3)))
    info = {
        "camera": 0,
        "num_images": len(frames),
        "num_registered": len(frames),
        "lost_images": [],
        "timings_s": {"total_s": 2.0},
    }
    (out / "sfm.json").write_text(json.dumps(info))
    return traj
