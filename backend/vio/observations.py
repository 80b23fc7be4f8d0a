"""What the estimator receives per keyframe from the frontend (the typed contract
shared by the smoother and the visual-inertial alignment)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class KeyframeObservations:
    ids: np.ndarray  # (N,) track ids seen in cam0
    xy: np.ndarray  # (N, 2) normalized cam0
    xy_right: np.ndarray  # (N, 2) normalized cam1, NaN where no stereo match


Keyframe = tuple[float, KeyframeObservations]
"""A keyframe's time (seconds) and observations."""

Obs = dict[int, tuple[np.ndarray, np.ndarray]]
"""One keyframe: track id -> (xy, xy_right) normalized coordinates."""
