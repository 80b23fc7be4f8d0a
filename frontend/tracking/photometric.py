"""Photometric normalization for tracking under auto exposure.

Each pixel is replaced by its intensity standardized over a Gaussian neighbourhood:
z = (I - mean) / (std + eps). An affine intensity change a I + b (gain and offset, the
effect of auto exposure) leaves z unchanged, so KLT and the anchor-patch refinement,
which assume constant brightness, see the same image before and after it. Unlike
CLAHE's tile histograms, the mapping is the same function of every pixel's own
neighbourhood (shift-equivariant): it moves with the image and adds no drift.
"""

from __future__ import annotations

import cv2
import numpy as np


def normalize(image: np.ndarray, sigma_px: float, eps: float = 2.0) -> np.ndarray:
    """uint8 image of local z-scores (128 + 32 z, clipped): invariant to gain and
    offset. `eps` (grey levels) keeps flat regions from amplifying noise."""
    f = image.astype(np.float32)
    mean = cv2.GaussianBlur(f, (0, 0), sigma_px)
    sq = cv2.GaussianBlur(f * f, (0, 0), sigma_px)
    std = np.sqrt(np.maximum(sq - mean * mean, 0.0))
    z = (f - mean) / (std + eps)
    return np.clip(128.0 + 32.0 * z, 0, 255).astype(np.uint8)
