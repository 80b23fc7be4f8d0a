"""Pyramidal Lucas-Kanade with a forward-backward check.

OpenCV's Python bindings (5.x) take no prebuilt pyramids, so each call builds them.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True, kw_only=True)
class KltConfig:
    window_px: int = 21
    """Lucas-Kanade window side, pixels."""
    levels: int = 3
    """Pyramid levels above the full image."""
    max_iterations: int = 30
    """Iterations per level."""
    epsilon: float = 0.01
    """Convergence threshold, pixels."""
    max_fb_error_px: float = 0.5
    """Forward-backward round-trip error above which a track is dropped, pixels."""


def track(
    conf: KltConfig,
    image0: np.ndarray,
    image1: np.ndarray,
    points: np.ndarray,
    guess: np.ndarray | None = None,
    image_size: tuple[int, int] | None = None,
    check_backward: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Track (N, 2) points from image0 to image1; returns (positions (N, 2), ok (N,)
    bool)."""
    if len(points) == 0:
        return np.empty((0, 2)), np.zeros(0, bool)
    p0 = points.astype(np.float32).reshape(-1, 1, 2)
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
            maxLevel=conf.levels,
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
