"""Frame-to-frame camera rotations from feature tracks (the vision side of the
target-free camera-IMU calibration).

For each pair of consecutive tracked frames, the tracks seen in both are
unprojected through the camera model (distortion removed) to unit bearings b0, b1
and the rotation cam_t0_from_cam_t1 is fitted so that b0 ~= R b1:

- `rotation_only` (default): Kabsch on the bearings, twice, dropping tracks more
  than 3 median residuals off. Exact for a camera that only turns or a far scene;
  translation t at depth d adds flow that the fit takes for a rotation of about
  |t_lateral| / d (on a 30 Hz hand-held phone at 2 m: ~0.1-0.3 deg a frame).
- `essential`: the rotation of OpenCV's essential matrix (RANSAC on the normalized
  coordinates, `decomposeEssentialMat`, the candidate nearest the rotation-only fit),
  used where the rotation-only fit leaves more than `min_parallax_px` of residual;
  unbiased by translation but noisy at small baselines (the bas-relief ambiguity),
  so pairs with less parallax keep the rotation-only fit.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..camera import unproject
from ..config import StrEnum
from ..geometry import log_so3
from ..types import CameraModel, FrameStatus, Tracks


class RotationModel(StrEnum):
    ROTATION_ONLY = "rotation_only"
    ESSENTIAL = "essential"


@dataclass(frozen=True)
class ImageRotations:
    """Camera rotations between consecutive tracked frames (camera clock)."""

    t0: np.ndarray  # (K,) float64, s: stamp of the earlier frame
    t1: np.ndarray  # (K,) float64, s: stamp of the later frame
    rotvec: np.ndarray  # (K, 3) rad: log(cam_t0_from_cam_t1), camera frame
    num_tracks: np.ndarray  # (K,) int64: tracks the fit kept
    residual_px: np.ndarray  # (K,) float64: median rotation-only residual, pixels
    used_essential: np.ndarray  # (K,) bool

    def __len__(self) -> int:
        return len(self.t0)

    def subset(self, keep: np.ndarray) -> ImageRotations:
        return ImageRotations(
            self.t0[keep],
            self.t1[keep],
            self.rotvec[keep],
            self.num_tracks[keep],
            self.residual_px[keep],
            self.used_essential[keep],
        )


def kabsch(b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """(3, 3) R minimizing sum |b0 - R b1|^2 over unit vectors (N, 3)."""
    H = b1.T @ b0
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    return Vt.T @ D @ U.T


def rotation_only(
    b0: np.ndarray, b1: np.ndarray, min_tracks: int
) -> tuple[np.ndarray, np.ndarray] | None:
    """(R, kept mask) with b0 ~= R b1, two passes dropping > 3 median residuals."""
    keep = np.ones(len(b0), bool)
    R = np.eye(3)
    for _ in range(3):
        if keep.sum() < min_tracks:
            return None
        R = kabsch(b0[keep], b1[keep])
        err = np.linalg.norm(b0 - b1 @ R.T, axis=1)
        keep = err <= max(3.0 * float(np.median(err[keep])), 1e-5)
    return R, keep


def essential_rotation(
    b0: np.ndarray, b1: np.ndarray, near: np.ndarray, threshold: float
) -> np.ndarray | None:
    """The essential matrix's rotation (cam_t0_from_cam_t1) nearest `near`."""
    x0 = b0[:, :2] / b0[:, 2:]
    x1 = b1[:, :2] / b1[:, 2:]
    # E maps frame-1 rays to frame 0's epipolar lines: x0^T E x1 = 0, so
    # findEssentialMat(points1=x1, points2=x0) gives cam0_from_cam1's rotation
    E, _ = cv2.findEssentialMat(
        x1, x0, np.eye(3), method=cv2.RANSAC, prob=0.999, threshold=threshold
    )
    if E is None or E.shape != (3, 3):
        return None
    Ra, Rb, _ = cv2.decomposeEssentialMat(E)
    best = min((Ra, Rb), key=lambda R: np.linalg.norm(log_so3(near.T @ R)))
    if np.degrees(np.linalg.norm(log_so3(near.T @ best))) > 5.0:
        return None  # a degenerate essential matrix, not this motion
    return best


def image_rotations(
    tracks: Tracks,
    camera: CameraModel,
    model: RotationModel = RotationModel.ROTATION_ONLY,
    min_tracks: int = 20,
    min_parallax_px: float = 1.0,
    span: int = 1,
) -> ImageRotations:
    """Rotations between consecutive tracked cam0 frames (see the module doc)."""
    cam0 = tracks.cameras() == 0
    status = tracks.frame_status
    f = camera.K[0, 0]
    rows: list[tuple] = []
    by_frame = {}
    order = np.argsort(tracks.frame_idx[cam0], kind="stable")
    idx, ids, uv = (
        tracks.frame_idx[cam0][order],
        tracks.track_id[cam0][order],
        tracks.uv[cam0][order],
    )
    bounds = np.searchsorted(idx, np.arange(len(tracks.frame_timestamps) + 1))
    for i in range(len(tracks.frame_timestamps)):
        lo, hi = bounds[i], bounds[i + 1]
        if hi > lo:
            by_frame[i] = (ids[lo:hi], uv[lo:hi])
    frames = sorted(by_frame)
    for i, j in zip(frames[:-span], frames[span:], strict=True):
        if status is not None and (
            status[i] != FrameStatus.OK or status[j] != FrameStatus.OK
        ):
            continue
        between = status[i + 1 : j] if status is not None else np.zeros(0)
        if np.any((between != FrameStatus.OK) & (between != FrameStatus.SKIPPED)):
            continue  # a reset in between: the tracks do not connect
        ids0, uv0 = by_frame[i]
        ids1, uv1 = by_frame[j]
        _, a, b = np.intersect1d(ids0, ids1, return_indices=True)
        if len(a) < min_tracks:
            continue
        b0, b1 = unproject(camera, uv0[a]), unproject(camera, uv1[b])
        fit = rotation_only(b0, b1, min_tracks)
        if fit is None:
            continue
        R, keep = fit
        resid_px = float(np.median(np.linalg.norm(b0 - b1 @ R.T, axis=1)[keep])) * f
        essential = False
        if model is RotationModel.ESSENTIAL and resid_px > min_parallax_px:
            Re = essential_rotation(b0[keep], b1[keep], R, 1.0 / f)
            if Re is not None:
                R, essential = Re, True
        t = tracks.frame_timestamps
        rows.append((t[i], t[j], log_so3(R), int(keep.sum()), resid_px, essential))
    if not rows:
        z = np.zeros(0)
        return ImageRotations(z, z, np.zeros((0, 3)), z.astype(np.int64), z, z > 0)
    t0, t1, rv, n, res, ess = zip(*rows, strict=True)
    return ImageRotations(
        np.asarray(t0),
        np.asarray(t1),
        np.asarray(rv),
        np.asarray(n, np.int64),
        np.asarray(res),
        np.asarray(ess, bool),
    )
