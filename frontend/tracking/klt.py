"""Pyramidal Lucas-Kanade with a forward-backward check.

OpenCV's Python bindings (5.x) take no prebuilt pyramids, so each call builds them.
Under fast rotation about the optical axis the caller can pass the homography the
gyro predicts: the previous image is warped by it first, so that KLT's square
windows meet the patches as the new image shows them (a 15 px window rotated by 10
deg moves its corners by 1.8 px; translational KLT cannot follow that).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..config_ranges import ANGLE, WINDOW_PX, between, pos, ranged


@dataclass(frozen=True, kw_only=True)
class KltConfig:
    window_px: int = ranged(15, WINDOW_PX)
    """Lucas-Kanade window side, pixels. At ~170 points a call costs by the window's
    area more than by the pyramids: 15 px takes ~0.78x of 21 px's time, with tracks
    as close to the renderer's truth and the same ATE (scripts/bench_tracks.py and
    scripts/bench_vio.py --against; docs/log/2026-12-24-speed-sessions-7-21.md)."""
    levels: int = ranged(3, between(0, 8))
    """Pyramid levels above the full image."""
    max_iterations: int = ranged(30, between(1, 1000))
    """Iterations per level."""
    epsilon: float = ranged(0.01, pos())
    """Convergence threshold, pixels."""
    max_fb_error_px: float = ranged(0.5, pos())
    """Forward-backward round-trip error above which a track is dropped, pixels."""
    backward_levels: int | None = ranged(1, between(0, 8))
    """Pyramid levels above the full image for the backward pass (None: `levels`).
    It starts where the track began, so after a right forward track it is already
    at the answer, and the kept positions are the forward pass's whatever its
    levels. One coarse level still catches a track that matched a look-alike patch
    nearby; it costs ~0.9 ms less a tracked frame than 3 levels (the frontend
    0.3-1.2 ms a frame faster in the pipeline, 6-14 % more real time). The ATE over
    the ten bench_vio sequences is 0.955x that of 3 levels (every one within +4 %),
    and the tracks against the renderer's truth are as good (scripts/bench_vio.py
    --against, scripts/bench_tracks.py; docs/log/2026-12-24-speed-sessions-7-21.md).
    0 levels moved single seeds' ATE by -44 to +62 % (the same bench_vio check)."""
    prewarp_min_deg: float = ranged(2.0, ANGLE)
    """From this rotation about the optical axis between two frames (the gyro's),
    the previous image is warped by the rotation's homography before KLT, degrees
    (0: never). The presets' motion stays below 1.5 deg per frame; TUM-VI room2's
    hand-held motion at 20 Hz exceeds 2 deg on 59 % of the frames (up to 7)."""


def track(
    conf: KltConfig,
    image0: np.ndarray,
    image1: np.ndarray,
    points: np.ndarray,
    guess: np.ndarray | None = None,
    image_size: tuple[int, int] | None = None,
    check_backward: bool = True,
    prewarp: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Track (N, 2) points from image0 to image1; returns (positions (N, 2), ok (N,)
    bool). `prewarp` (3, 3): a homography from image0's pixels to image1's; image0
    is warped by it and the points tracked from their warped positions (the
    forward-backward check then runs in the warped image)."""
    if len(points) == 0:
        return np.empty((0, 2)), np.zeros(0, bool)
    p0 = points.astype(np.float32).reshape(-1, 1, 2)
    if prewarp is not None:
        h, w = image1.shape[:2]
        image0 = cv2.warpPerspective(
            image0, prewarp, (w, h), flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        )  # fmt: skip
        p0 = cv2.perspectiveTransform(p0, prewarp.astype(np.float64)).astype(np.float32)
    criteria = (
        cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS,
        conf.max_iterations,
        conf.epsilon,
    )
    win = (conf.window_px, conf.window_px)
    flags = 0
    start = p0.copy()  # ignored unless flags says otherwise
    if guess is not None:
        start = guess.astype(np.float32).reshape(-1, 1, 2).copy()
        flags = cv2.OPTFLOW_USE_INITIAL_FLOW
    p1, st1, _ = cv2.calcOpticalFlowPyrLK(
        image0,
        image1,
        p0,
        start,
        winSize=win,
        maxLevel=conf.levels,
        criteria=criteria,
        flags=flags,
    )
    ok = st1.ravel() == 1
    if check_backward:
        back = p0.copy()
        pb, st2, _ = cv2.calcOpticalFlowPyrLK(
            image1,
            image0,
            p1,
            back,
            winSize=win,
            maxLevel=conf.levels
            if conf.backward_levels is None
            else min(conf.backward_levels, conf.levels),
            criteria=criteria,
            flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
        )
        fb = np.linalg.norm((pb - p0).reshape(-1, 2), axis=1)
        ok &= (st2.ravel() == 1) & (fb < conf.max_fb_error_px)
    out = np.asarray(p1).reshape(-1, 2).astype(np.float64)
    if image_size is not None:
        w, h = image_size
        ok &= (
            (out[:, 0] >= 0)
            & (out[:, 0] <= w - 1)
            & (out[:, 1] >= 0)
            & (out[:, 1] <= h - 1)
        )
    return out, ok
