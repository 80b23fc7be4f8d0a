"""Welch power spectral density and the white-noise level read from it."""

from __future__ import annotations

import numpy as np
from scipy import signal


def welch_psd(
    x: np.ndarray, rate_hz: float, segment_s: float = 60.0
) -> tuple[np.ndarray, np.ndarray]:
    """One-sided PSD (unit^2/Hz) of each column of x (N, C): (freqs (F,), psd (F,
    C))."""
    nperseg = int(min(len(x), max(256, round(segment_s * rate_hz))))
    freqs, psd = signal.welch(
        x, fs=rate_hz, nperseg=nperseg, axis=0, detrend="constant"
    )
    return freqs, psd


def white_level(freqs: np.ndarray, psd: np.ndarray, rate_hz: float) -> np.ndarray:
    """Mean PSD over the band 0.1..0.8 Nyquist (away from the DC/bias term), (C,).

    The mean, not the median: Welch bins are scaled chi-square variables whose median
    sits below their mean, which would bias the level low.
    """
    band = (freqs > 0.1 * rate_hz / 2) & (freqs < 0.8 * rate_hz / 2)
    return psd[band].mean(axis=0)


def density_from_psd(level: np.ndarray) -> np.ndarray:
    """Noise density sigma_c (unit/sqrt(Hz)) from a one-sided PSD level S = 2
    sigma_c^2."""
    return np.sqrt(level / 2)
