"""Corner detection spread over the image: Shi-Tomasi, a grid cap and a minimum
distance."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..config_ranges import UNIT, Range, between, nonneg, ranged


@dataclass(frozen=True, kw_only=True)
class DetectorConfig:
    max_features: int = ranged(250, between(1, 100_000))
    """Target number of tracked features per image."""
    replenish_ratio: float = ranged(0.9, UNIT)
    """Detect new corners when fewer than this fraction of max_features are tracked."""
    min_distance_px: float = ranged(15.0, nonneg(1e4))
    """Minimum distance between features, pixels."""
    quality_level: float = ranged(0.001, Range(0.0, 1.0, True))
    """Shi-Tomasi quality relative to the best corner (0..1)."""
    block_size: int = ranged(5, between(1, 99))
    """Shi-Tomasi structure-tensor window, pixels."""
    grid_rows: int = ranged(6, between(1, 100))
    """Rows of the bucketing grid."""
    grid_cols: int = ranged(8, between(1, 100))
    """Columns of the bucketing grid."""
    border_px: int = ranged(8, between(0, 1000))
    """No detections this close to the image border, pixels."""


def detect(
    conf: DetectorConfig, image: np.ndarray, existing: np.ndarray, num_wanted: int
) -> np.ndarray:
    """Up to `num_wanted` new corners (K, 2), away from `existing` (N, 2) and evenly
    spread."""
    if num_wanted <= 0:
        return np.empty((0, 2))
    h, w = image.shape
    mask = np.zeros((h, w), np.uint8)
    b = conf.border_px
    mask[b : h - b, b : w - b] = 255
    radius = int(round(conf.min_distance_px))
    for x, y in np.round(existing).astype(int):
        cv2.circle(mask, (int(x), int(y)), radius, 0, -1)
    corners = cv2.goodFeaturesToTrack(
        image,
        maxCorners=4 * num_wanted,
        qualityLevel=conf.quality_level,
        minDistance=conf.min_distance_px,
        mask=mask,
        blockSize=conf.block_size,
    )
    if corners is None:
        return np.empty((0, 2))
    corners = corners.reshape(-1, 2).astype(np.float64)
    # bucketing: each grid cell holds at most its share of max_features (existing
    # included)
    cell_h, cell_w = h / conf.grid_rows, w / conf.grid_cols
    cap = int(np.ceil(conf.max_features / (conf.grid_rows * conf.grid_cols)))

    def cell_of(p: np.ndarray) -> np.ndarray:
        r = np.clip((p[:, 1] // cell_h).astype(int), 0, conf.grid_rows - 1)
        c = np.clip((p[:, 0] // cell_w).astype(int), 0, conf.grid_cols - 1)
        return r * conf.grid_cols + c

    counts = (
        np.bincount(cell_of(existing), minlength=conf.grid_rows * conf.grid_cols)
        if len(existing)
        else np.zeros(conf.grid_rows * conf.grid_cols, int)
    )
    keep = []
    for i, cell in enumerate(cell_of(corners)):  # strongest first
        if counts[cell] < cap:
            counts[cell] += 1
            keep.append(i)
            if len(keep) == num_wanted:
                break
    return corners[keep]
