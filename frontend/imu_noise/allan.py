"""Overlapping Allan deviation (O(N) per averaging time via cumulative sums) and fits.

For rate samples y_k at interval tau0, with phase x = tau0 * cumsum(y) (x_0 = 0) and
m samples per cluster (tau = m * tau0):
    avar(tau) = sum_k (x_{k+2m} - 2 x_{k+m} + x_k)^2 / (2 tau^2 (N + 1 - 2m))
which is the maximal-overlap estimator of IEEE Std 952 / allantools `oadev`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

BIAS_INSTABILITY_FACTOR = 0.664  # sigma_min = sqrt(2 ln 2 / pi) * B for flicker noise


@dataclass(frozen=True)
class AllanResult:
    """Allan deviation of each column of a (N, C) signal."""

    tau_s: np.ndarray  # (T,) averaging times, seconds
    adev: np.ndarray  # (T, C) Allan deviation, signal unit
    lower: np.ndarray  # (T, C) confidence interval, lower bound
    upper: np.ndarray  # (T, C) upper bound
    edf: np.ndarray  # (T,) equivalent degrees of freedom (white-noise model)


def cluster_sizes(
    num_samples: int, per_decade: int = 10, max_fraction: float = 1 / 9
) -> np.ndarray:
    """Log-spaced cluster sizes m from 1 to `max_fraction` * N (unique integers)."""
    m_max = max(1, int(num_samples * max_fraction))
    m = np.unique(
        np.round(np.logspace(0, np.log10(m_max), int(np.log10(m_max) * per_decade) + 1))
    )
    return m.astype(np.int64)


def edf_white(num_samples: int, m: np.ndarray) -> np.ndarray:
    """Equivalent degrees of freedom of the overlapping estimator for white noise
    (Howe)."""
    n = float(num_samples)
    m = np.asarray(m, float)
    return (3 * (n - 1) / (2 * m) - 2 * (n - 2) / n) * 4 * m**2 / (4 * m**2 + 5)


def overlapping_adev(
    y: np.ndarray, tau0_s: float, m: np.ndarray | None = None, confidence: float = 0.683
) -> AllanResult:
    """Overlapping Allan deviation of rate samples y (N,) or (N, C) at interval
    tau0_s."""
    y = np.asarray(y, float)
    y2 = y[:, None] if y.ndim == 1 else y
    n = len(y2)
    m = cluster_sizes(n) if m is None else np.asarray(m, np.int64)
    m = m[(m >= 1) & (2 * m < n)]
    if len(m) == 0:
        raise ValueError(f"{n} samples are too few for any Allan averaging time")
    adev = np.empty((len(m), y2.shape[1]))
    for c in range(y2.shape[1]):  # contiguous 1-D columns: memory-bound loops stay fast
        x = np.concatenate([[0.0], np.cumsum(y2[:, c] - y2[:, c].mean()) * tau0_s])
        for i, mi in enumerate(m):
            d = x[2 * mi :] - 2 * x[mi:-mi] + x[: -2 * mi]
            tau = mi * tau0_s
            adev[i, c] = np.sqrt(np.dot(d, d) / (2 * tau**2 * (n + 1 - 2 * mi)))
    edf = np.maximum(edf_white(n, m), 1.0)
    alpha = 1 - confidence
    lo = np.sqrt(edf / stats.chi2.ppf(1 - alpha / 2, edf))[:, None]
    hi = np.sqrt(edf / stats.chi2.ppf(alpha / 2, edf))[:, None]
    return AllanResult(m * tau0_s, adev, adev * lo, adev * hi, edf)


@dataclass(frozen=True)
class AllanFit:
    """Noise terms read off one Allan curve, with the averaging times used."""

    white_density: float  # N: sigma(1 s) of the -1/2 line, unit/sqrt(Hz)
    white_tau_range_s: tuple[float, float]
    bias_instability: float  # B = min sigma / 0.664, unit
    tau_min_s: float  # where the curve stops falling
    random_walk: (
        float | None
    )  # K: sigma(3 s) of the +1/2 line, unit/s/sqrt(Hz); None if unresolved
    random_walk_tau_range_s: tuple[float, float] | None


def _fit_fixed_slope(
    tau: np.ndarray, adev: np.ndarray, slope: float, at_tau: float
) -> float:
    """Least squares in log-log of a line with given slope; value at `at_tau`."""
    offset = np.mean(np.log(adev) - slope * np.log(tau))
    return float(np.exp(offset + slope * np.log(at_tau)))


def fit_allan(tau: np.ndarray, adev: np.ndarray, edf: np.ndarray) -> AllanFit:
    """N from the -1/2 region, B from the minimum, K from a +1/2 region if present."""
    i_min = int(np.argmin(adev))
    tau_min = float(tau[i_min])
    slope = np.gradient(np.log(adev), np.log(tau))
    # white noise: from the shortest tau while the local slope stays near -1/2,
    # never beyond a tenth of the minimum's tau
    white = (tau <= max(tau[0], tau_min / 10)) & (np.abs(slope + 0.5) < 0.15)
    if white.sum() < 2:
        white = np.zeros_like(white)
        white[: max(2, min(3, i_min))] = True
    n_density = _fit_fixed_slope(tau[white], adev[white], -0.5, 1.0)
    b = float(adev[i_min] / BIAS_INSTABILITY_FACTOR)
    # rate random walk: the +1/2 region after the minimum, with enough degrees of
    # freedom
    rw = (tau >= 3 * tau_min) & (np.abs(slope - 0.5) < 0.2) & (edf >= 5)
    k, k_range = None, None
    if rw.sum() >= 2:
        k = _fit_fixed_slope(tau[rw], adev[rw], 0.5, 3.0)
        k_range = (float(tau[rw].min()), float(tau[rw].max()))
    return AllanFit(
        n_density,
        (float(tau[white].min()), float(tau[white].max())),
        b,
        tau_min,
        k,
        k_range,
    )
