"""Timing quality of a log: rate, jitter, gaps."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TimingReport:
    rate_hz: float  # from the median interval
    mean_rate_hz: float  # (N - 1) / duration, gaps included
    duration_s: float
    num_samples: int
    jitter_s: float  # std of intervals, gaps excluded
    max_interval_s: float
    gaps: tuple[tuple[float, float], ...]  # (start time, length) of each gap, seconds
    segments: tuple[tuple[int, int], ...]  # [start, end) sample ranges without gaps


def analyse_timing(t: np.ndarray, gap_factor: float = 1.5) -> TimingReport:
    """Rate and gaps; an interval longer than `gap_factor` x the median is a gap."""
    dt = np.diff(t)
    median = float(np.median(dt))
    is_gap = dt > gap_factor * median
    gap_idx = np.flatnonzero(is_gap)
    bounds = np.concatenate([[0], gap_idx + 1, [len(t)]])
    regular = dt[~is_gap]
    return TimingReport(
        rate_hz=1.0 / float(np.mean(regular)) if len(regular) else 1.0 / median,
        mean_rate_hz=(len(t) - 1) / float(t[-1] - t[0]),
        duration_s=float(t[-1] - t[0]),
        num_samples=len(t),
        jitter_s=float(np.std(regular)) if len(regular) else 0.0,
        max_interval_s=float(dt.max()),
        gaps=tuple((float(t[i]), float(dt[i])) for i in gap_idx),
        segments=tuple(
            (int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)
        ),
    )
