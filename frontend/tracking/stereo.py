"""Stereo matching of left features into the right image: KLT + epipolar check +
depth."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..camera import project, undistort_points
from ..config_ranges import WINDOW_PX, pos, ranged
from ..geometry import StereoRig, triangulate
from .klt import KltConfig, track


@dataclass(frozen=True, kw_only=True)
class StereoConfig:
    enabled: bool = True
    """Match features into cam1 when the sequence has one."""
    max_epipolar_error_px: float = ranged(1.0, pos())
    """Distance of the right point to the epipolar line of the left one, pixels."""
    prior_depth_m: float = ranged(3.0, pos())
    """Depth assumed for the initial right-image guess, metres."""
    min_depth_m: float = ranged(0.1, pos())
    """Matches triangulating closer than this are rejected, metres."""
    max_depth_m: float = ranged(50.0, pos(), at_least="min_depth_m")
    """Matches triangulating farther than this are rejected, metres."""
    keyframes_only: bool = False
    """Match only on keyframes (all the smoother uses; saves ~9 ms per other frame)."""
    refine_window_px: int = ranged(11, WINDOW_PX)
    """KLT window of the full-resolution second pass, pixels."""


@dataclass(frozen=True)
class StereoMatches:
    ok: np.ndarray  # (N,) bool
    uv_right: np.ndarray  # (N, 2) pixels
    xy_right: np.ndarray  # (N, 2) normalized
    depth_left_m: (
        np.ndarray
    )  # (N,) depth along the left camera z axis, NaN where not ok


def match(
    conf: StereoConfig,
    klt: KltConfig,
    rig: StereoRig,
    image_left: np.ndarray,
    image_right: np.ndarray,
    uv_left: np.ndarray,
    xy_left: np.ndarray,
) -> StereoMatches:
    """Find each left feature in the right image and triangulate it."""
    n = len(uv_left)
    if n == 0:
        e = np.empty((0, 2))
        return StereoMatches(np.zeros(0, bool), e, e, np.empty(0))
    rays = np.hstack([xy_left, np.ones((n, 1))]) * conf.prior_depth_m
    guess = project(
        rig.right.model,
        rays @ rig.right_from_left[:3, :3].T + rig.right_from_left[:3, 3],
    )
    size = (rig.right.model.width, rig.right.model.height)
    uv_right, ok = track(klt, image_left, image_right, uv_left, guess, size)
    # second pass with a small window at full resolution: off occlusion edges, sharper
    fine = replace(klt, window_px=conf.refine_window_px, levels=0)
    uv_fine, ok_fine = track(
        fine, image_left, image_right, uv_left, uv_right, size, check_backward=False
    )
    ok &= ok_fine & (np.linalg.norm(uv_fine - uv_right, axis=1) < 1.0)
    uv_right = uv_fine
    xy_right = undistort_points(rig.right.model, uv_right)
    line = (
        np.hstack([xy_left, np.ones((n, 1))]) @ rig.essential.T
    )  # epipolar lines in right
    dist = np.abs(np.sum(line[:, :2] * xy_right, 1) + line[:, 2]) / np.linalg.norm(
        line[:, :2], axis=1
    )
    ok &= dist * rig.right.model.K[0, 0] < conf.max_epipolar_error_px
    depth = np.full(n, np.nan)
    if ok.any():
        X = triangulate(rig, xy_left[ok], xy_right[ok])
        z_right = X @ rig.right_from_left[2, :3] + rig.right_from_left[2, 3]
        d = X[:, 2]
        good = (
            (d > conf.min_depth_m)
            & (d < conf.max_depth_m)
            & (z_right > conf.min_depth_m)
        )
        idx = np.flatnonzero(ok)
        ok[idx[~good]] = False
        depth[idx[good]] = d[good]
    return StereoMatches(ok, uv_right, xy_right, depth)
