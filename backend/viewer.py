"""A run in the rerun viewer (optional extra `mobivio[view]`): the estimate with the
ground truth (4-DoF aligned into the estimate's frame), landmarks, and per frame the
body pose, the camera with its image and the feature tracks drawn on it, playable on
the `time` timeline (seconds from the first pose); or saved to an `.rrd` file for
sharing (`rerun FILE.rrd` opens it). When the run has `keyframe_covariance.csv`
(`smoother.covariance`), each keyframe's position covariance is drawn as its
3-sigma ellipsoid at the keyframe's time. matplotlib PNGs in the run folder stay the
default visual output.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from frontend.config_ranges import COUNT, between, ranged
from frontend.errors import InputError
from frontend.geometry import inverse, quat_wxyz_from_matrix
from frontend.types import Sequence, Tracks, Trajectory

from .baselines.colmap_export import matched_frames
from .evaluation.exports import (
    COVARIANCE_FILE,
    RunFolder,
    read_covariance,
    read_landmarks,
    read_states,
    run_sequence_of,
)
from .evaluation.metrics import Alignment, ate

logger = logging.getLogger(__name__)

INSTALL_HINT = (
    "the viewer needs rerun-sdk, which is not installed: pip install 'mobivio[view]'"
    " (or pip install rerun-sdk)"
)
TRACK_TAIL_FRAMES = 10
"""A track is drawn on an image as its last this-many positions."""
COVARIANCE_SIGMAS = 3
"""Position ellipsoids are drawn at this many sigmas (97 % of a 3-D Gaussian)."""
COVARIANCE_ENTITY = f"world/keyframe_covariance_{COVARIANCE_SIGMAS}sigma"


@dataclass(frozen=True)
class ViewConfig:
    image_step: int = ranged(1, COUNT)
    """Log every n-th frame's image and tracks (the poses are all logged)."""
    jpeg_quality: int = ranged(80, between(1, 100))
    """JPEG quality of the logged images (raw images make large .rrd files)."""


def import_rerun() -> Any:
    """The rerun module, or InputError saying how to install it."""
    try:
        import rerun
    except ImportError:
        raise InputError(INSTALL_HINT) from None
    return rerun


def gt_in_estimate_frame(gt: Trajectory, run: RunFolder) -> np.ndarray:
    """(N, 3) ground-truth positions over the run's span in the estimate's world
    frame (the VIO's origin and yaw are its own): the 4-DoF (position + yaw)
    alignment of the estimate onto the ground truth, inverted. Unaligned, with a
    warning, when the two cannot be associated."""
    t = run.trajectory.timestamps
    part = gt.between(t[0] - 0.5, t[-1] + 0.5)
    try:
        a = ate(gt, run.trajectory, Alignment.POSYAW, interpolate_reference=True)
    except InputError as exc:
        logger.warning("ground truth shown unaligned: %s", exc)
        return part.positions
    est_from_gt = inverse(a.aligned_from_est)
    return part.positions @ est_from_gt[:3, :3].T + est_from_gt[:3, 3]


def _log_static(rr: Any, rec: Any, run: RunFolder, seq: Sequence | None) -> None:
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(
        "world/estimate",
        rr.LineStrips3D([run.trajectory.positions], colors=[[220, 40, 40]]),
        static=True,
    )
    points = read_landmarks(run.path)
    if len(points):
        rec.log("world/landmarks", rr.Points3D(points, radii=0.01), static=True)
    gt = None if seq is None else seq.ground_truth
    if gt is not None:
        rec.log(
            "world/ground_truth",
            rr.LineStrips3D([gt_in_estimate_frame(gt, run)], colors=[[20, 20, 20]]),
            static=True,
        )
    if seq is not None:
        for calib in seq.cameras:
            m = calib.model
            rec.log(
                f"world/body/{calib.name}",
                rr.Transform3D(
                    translation=calib.body_from_cam[:3, 3],
                    mat3x3=calib.body_from_cam[:3, :3],
                ),
                static=True,
            )
            rec.log(
                f"world/body/{calib.name}/image",
                rr.Pinhole(
                    image_from_camera=m.K,
                    resolution=[m.width, m.height],
                    camera_xyz=rr.ViewCoordinates.RDF,  # OpenCV camera axes
                ),
                static=True,
            )


def ellipsoids(covariance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Half sizes (N, 3), m, and orientations quat_xyzw (N, 4) of the
    COVARIANCE_SIGMAS ellipsoids of (N, 3, 3) position covariances: the axes are the
    eigenvectors, the half sizes COVARIANCE_SIGMAS * sqrt(eigenvalues)."""
    eigval, eigvec = np.linalg.eigh(covariance)
    eigvec[:, :, 2] *= np.sign(np.linalg.det(eigvec))[:, None]  # a rotation
    half_sizes = COVARIANCE_SIGMAS * np.sqrt(np.clip(eigval, 0.0, None))
    return half_sizes, quat_wxyz_from_matrix(eigvec)[:, [1, 2, 3, 0]]


def _log_covariance(rr: Any, rec: Any, run: RunFolder) -> int:
    """The keyframes' position ellipsoids, each at its keyframe's time, centred on
    its state in states.csv (the rows the covariances belong to)."""
    loaded = read_covariance(run.path)
    states = run.path / "states.csv"
    if loaded is None or not states.is_file():
        logger.info(
            "%s: no %s, so no covariance ellipsoids (mobivio run --view, or --set"
            " smoother.covariance=true, writes it)",
            run.path,
            COVARIANCE_FILE,
        )
        return 0
    t, covariance = loaded
    keyframes = read_states(states)
    if not np.array_equal(np.round(keyframes.timestamps, 6), np.round(t, 6)):
        logger.warning(
            "%s: its rows are not those of states.csv; no ellipsoids",
            run.path / COVARIANCE_FILE,
        )
        return 0
    ok = np.flatnonzero(np.isfinite(covariance).all(axis=(1, 2)))
    half_sizes, quat_xyzw = ellipsoids(covariance[ok])
    t0 = run.trajectory.timestamps[0]
    for i, half, q in zip(ok, half_sizes, quat_xyzw, strict=True):
        rec.set_time("time", duration=float(t[i] - t0))
        rec.log(
            COVARIANCE_ENTITY,
            rr.Ellipsoids3D(
                centers=[keyframes.positions[i]],
                half_sizes=[half],
                quaternions=[rr.Quaternion(xyzw=q)],
                colors=[[220, 40, 40, 90]],
            ),
        )
    return len(ok)


class _TrackWindow:
    """Observations near a frame, found by bisection in a frame-sorted table (a
    scan of the whole table per frame would be quadratic in the run length)."""

    def __init__(self, tracks: Tracks) -> None:
        self.order = np.argsort(tracks.frame_idx, kind="stable")
        self.frames = tracks.frame_idx[self.order]
        self.tracks = tracks
        self.cams = tracks.cameras()

    def at(self, frame: int, camera: int) -> tuple[np.ndarray, list[np.ndarray]]:
        """Positions of the tracks `camera` sees in `frame`, and their tails (the
        last TRACK_TAIL_FRAMES positions)."""
        lo = np.searchsorted(self.frames, frame - TRACK_TAIL_FRAMES + 1)
        hi = np.searchsorted(self.frames, frame, side="right")
        rows = self.order[lo:hi]
        rows = rows[self.cams[rows] == camera]
        t = self.tracks
        here = rows[t.frame_idx[rows] == frame]
        rows = rows[np.isin(t.track_id[rows], t.track_id[here])]
        rows = rows[np.lexsort((t.frame_idx[rows], t.track_id[rows]))]
        starts = np.flatnonzero(np.diff(t.track_id[rows], prepend=-1))
        tails = [part for part in np.split(t.uv[rows], starts[1:]) if len(part) > 1]
        return t.uv[here], tails


def _log_frames(
    rr: Any,
    rec: Any,
    run: RunFolder,
    seq: Sequence | None,
    tracks: Tracks | None,
    conf: ViewConfig,
) -> int:
    traj = run.trajectory
    t0 = traj.timestamps[0]
    for k in range(len(traj)):
        rec.set_time("time", duration=float(traj.timestamps[k] - t0))
        T = traj.world_from_body[k]
        rec.log("world/body", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
    if seq is None:
        return 0
    num_images = 0
    track_frame = {} if tracks is None else _frame_lookup(tracks)
    window = None if tracks is None else _TrackWindow(tracks)
    for cam_index, (calib, stream) in enumerate(
        zip(seq.cameras, seq.images, strict=True)
    ):
        rows, idx = matched_frames(
            traj, stream.timestamps, run.pose_td(traj.timestamps)
        )
        for n, (row, i) in enumerate(zip(rows, idx, strict=True)):
            if n % conf.image_step:
                continue
            rec.set_time("time", duration=float(traj.timestamps[row] - t0))
            entity = f"world/body/{calib.name}/image"
            image = rr.Image(stream.load(i)).compress(jpeg_quality=conf.jpeg_quality)
            rec.log(entity, image)
            num_images += 1
            frame = track_frame.get(round(float(stream.timestamps[i]), 6))
            if window is not None and frame is not None:
                uv, tails = window.at(frame, cam_index)
                rec.log(f"{entity}/tracks", rr.Points2D(uv, radii=2.0))
                rec.log(f"{entity}/tails", rr.LineStrips2D(tails))
    return num_images


def _frame_lookup(tracks: Tracks) -> dict[float, int]:
    return {round(float(t), 6): i for i, t in enumerate(tracks.frame_timestamps)}


def view_run(
    run: RunFolder,
    save_path: Path | None = None,
    sequence: Path | None = None,
    conf: ViewConfig | None = None,
) -> dict[str, int]:
    """Log a run to rerun: to `save_path` (.rrd) if given, else to a spawned viewer.

    The sequence (for images, cameras and ground truth) is the run's, or
    `sequence`; a run whose sequence is gone shows its trajectory and landmarks only.
    """
    rr = import_rerun()
    conf = conf or ViewConfig()
    try:
        seq = run_sequence_of(run, sequence)
    except InputError as exc:
        if sequence is not None:
            raise
        logger.warning("%s; showing the trajectory and landmarks only", exc)
        seq = None
    tracks_path = run.path / "tracks.npz"
    tracks = Tracks.load(tracks_path) if tracks_path.is_file() else None
    rec = rr.RecordingStream("mobivio")
    tmp = None
    if save_path is not None:  # written beside, renamed when complete
        tmp = Path(save_path).with_name(Path(save_path).name + ".tmp.rrd")
        rec.save(str(tmp))
    else:
        rec.spawn()
    try:
        _log_static(rr, rec, run, seq)
        num_images = _log_frames(rr, rec, run, seq, tracks, conf)
        num_ellipsoids = _log_covariance(rr, rec, run)
        rec.flush()
        if save_path is not None and tmp is not None:
            rec.disconnect()
            os.replace(tmp, save_path)
    finally:
        if tmp is not None and tmp.exists():
            tmp.unlink()
    return {
        "num_poses": len(run.trajectory),
        "num_images": num_images,
        "num_ellipsoids": num_ellipsoids,
    }
