"""The frontend -> backend contract: what the tracker streams per frame to the
estimator (`FrameResult`) and the statistics of its run (`FrontendStats`).

Light to import (numpy only): the estimator and the frontend's child process both
read it, and neither should pull in the other's dependencies."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class FrameResult:
    """One frame's output, for streaming consumers (see run_frontend's on_frame)."""

    index: int
    timestamp: float  # seconds
    status: int  # FrameStatus
    keyframe: bool
    ids: np.ndarray  # (N,) cam0 track ids
    xy: np.ndarray  # (N, 2) cam0 normalized coordinates
    xy_right: np.ndarray  # (N, 2) cam1 normalized coordinates, NaN where unmatched


@dataclass
class FrontendStats:
    """Counts and timings of one frontend run (plain types, JSON-ready)."""

    num_frames: int = 0
    frame_status: dict[str, int] = field(default_factory=dict)
    num_resets: int = 0
    num_keyframes: int = 0
    mean_features_per_frame: float = 0.0
    mean_stereo_matches_per_frame: float = 0.0
    median_track_length: float = 0.0
    mean_track_length: float = 0.0
    essential: dict[str, int] = field(default_factory=dict)
    dropped: dict[str, int] = field(default_factory=dict)  # tracks lost, by reason
    exposure_changes: int = 0  # frames whose exposure compensation was refitted
    prewarped_frames: int = 0  # frames tracked from a gyro-warped previous image
    prediction_error_px: float = 0.0
    """Median over the tracked steps of each step's median distance between where KLT
    found the tracks and where the motion prediction put them, pixels."""
    exposure_gain_range: tuple[float, float] = (1.0, 1.0)  # over the frames, min/max
    timing_ms: dict[str, float] = field(
        default_factory=dict
    )  # mean per processed frame
    ms_per_frame: float = 0.0
    cpu_s: float = 0.0  # CPU time of the frontend's process (all its threads), s
