"""Geometric outlier rejection between two views: essential matrix with USAC, gyro
check."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..config_ranges import ANGLE, Range, between, nonneg, pos, ranged
from ..geometry import log_so3


@dataclass(frozen=True, kw_only=True)
class OutlierConfig:
    use_essential: bool = True
    """Reject tracks that violate the epipolar geometry of the two frames."""
    every_frame: bool = False
    """Test every frame's tracks against the previous frame's too, besides the tests
    against recent keyframes at each keyframe (`keyframe_threshold_px`). Off: over
    one frame's baseline the test is skipped for parallax or rejected by the gyro on
    half the frames, dropped 0-54 tracks per sequence where the keyframe tests drop
    290-1106, and cost ~2 ms a frame; without it the tracks against the renderer's
    truth and the ATE stay within no-op changes' spread (scripts/bench_tracks.py,
    scripts/bench_vio.py --against; docs/log/2026-12-24-speed-sessions-7-21.md)."""
    threshold_px: float = ranged(1.0, pos())
    """Epipolar distance threshold, pixels (converted with the focal length)."""
    confidence: float = ranged(0.999, Range(0.0, 0.999999, True))
    """RANSAC confidence."""
    min_parallax_px: float = ranged(1.5, nonneg())
    """Below this median rotation-compensated flow the essential matrix is ill-posed:
    skip it."""
    max_gyro_disagreement_deg: float = ranged(5.0, ANGLE)
    """An essential matrix whose rotation differs more from the gyro is rejected
    (flips)."""
    min_points: int = ranged(12, between(5, 100_000))
    """Fewer tracks than this: no geometric check."""


@dataclass(frozen=True)
class OutlierResult:
    inliers: np.ndarray  # (N,) bool
    status: str  # "ok", "skipped_parallax", "skipped_few", "rejected_gyro", "failed"
    rotation_error_deg: float | None  # vs gyro, when both exist


def reject_outliers(
    conf: OutlierConfig,
    xy0: np.ndarray,
    xy1: np.ndarray,
    focal_px: float,
    cam1_from_cam0_gyro: np.ndarray | None,
) -> OutlierResult:
    """Inliers among normalized correspondences xy0 -> xy1 (N, 2)."""
    n = len(xy0)
    everyone = np.ones(n, bool)
    if not conf.use_essential or n < conf.min_points:
        return OutlierResult(everyone, "skipped_few", None)
    flow = xy1 - xy0
    if cam1_from_cam0_gyro is not None:  # remove the rotation part of the flow
        rays = np.hstack([xy0, np.ones((n, 1))]) @ cam1_from_cam0_gyro.T
        flow = xy1 - rays[:, :2] / rays[:, 2:]
    if np.median(np.linalg.norm(flow, axis=1)) * focal_px < conf.min_parallax_px:
        return OutlierResult(everyone, "skipped_parallax", None)
    E, mask = cv2.findEssentialMat(
        xy0,
        xy1,
        np.eye(3),
        method=cv2.USAC_ACCURATE,
        prob=conf.confidence,
        threshold=conf.threshold_px / focal_px,
    )
    if E is None or E.shape != (3, 3) or mask is None:
        return OutlierResult(everyone, "failed", None)
    inliers = mask.ravel().astype(bool)
    if cam1_from_cam0_gyro is None:
        return OutlierResult(inliers, "ok", None)
    # E's four motions, as cv2.recoverPose: the one with the most inliers in front of
    # both cameras (by depths in closed form; recoverPose triangulates every point,
    # ~0.9 ms a call)
    R1, R2, t = cv2.decomposeEssentialMat(E)
    R = _in_front(xy0[inliers], xy1[inliers], (R1, R2), t.ravel())
    err = float(np.degrees(np.linalg.norm(log_so3(R @ cam1_from_cam0_gyro.T))))
    if err > conf.max_gyro_disagreement_deg:
        return OutlierResult(everyone, "rejected_gyro", err)
    return OutlierResult(inliers, "ok", err)


def _in_front(
    xy0: np.ndarray, xy1: np.ndarray, rotations: tuple[np.ndarray, ...], t: np.ndarray
) -> np.ndarray:
    """The rotation of the motion (R, +-t) that puts the most correspondences in
    front of both cameras (cheirality, as cv2.recoverPose; ties: the first). The
    depth z0 of x0 solves z1 x1 = z0 R x0 + t in least squares across x1; z1 is the
    third coordinate of z0 R x0 + t."""
    r0 = np.column_stack([xy0, np.ones(len(xy0))])
    r1 = np.column_stack([xy1, np.ones(len(xy1))])
    c = _cross(r1, np.broadcast_to(t, r1.shape))  # x1 x t
    best, best_count = rotations[0], -1
    for R in rotations:
        Rx0 = r0 @ R.T
        a = _cross(r1, Rx0)  # x1 x (R x0)
        denom = np.einsum("ij,ij->i", a, a)
        z0 = -np.einsum("ij,ij->i", a, c) / np.where(denom > 0, denom, np.inf)
        z1 = z0 * Rx0[:, 2] + t[2]
        # -t flips both depths exactly: in front there is behind here
        for count in (
            int(np.count_nonzero((z0 > 0) & (z1 > 0))),
            int(np.count_nonzero((z0 < 0) & (z1 < 0))),
        ):
            if count > best_count:
                best, best_count = R, count
    return best


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a x b of (N, 3) arrays (np.cross's own arithmetic, ~10x less
    overhead at these sizes)."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    return np.column_stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])
