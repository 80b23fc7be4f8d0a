"""Per-axis statistics of a static recording: the study's figures and beyond."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats
from scipy.ndimage import uniform_filter1d


@dataclass(frozen=True)
class AxisStats:
    """Statistics of one axis (one signal unit)."""

    mean: float
    raw_std: float  # std of the readings (the study's Table 1 procedure)
    white_std: float  # per-sample white noise with bias drift removed
    diff_std: float  # std(diff) / sqrt(2): another drift-free estimate
    skewness: float
    excess_kurtosis: float
    dagostino_p: float
    anderson_stat: float
    anderson_p: float  # interpolated from tables, clipped to 0.01..0.15 by SciPy
    shapiro_p: float  # on a random subsample of at most 5000
    ljung_box_q: float
    ljung_box_p: float
    max_abs_autocorr: float  # over lags 1..num_lags of the drift-free residual
    autocorr_band: float  # 95 % band for white noise, 1.96 / sqrt(N)
    quantization_step: float | None  # detected LSB, None if continuous


def drift_free_residual(x: np.ndarray, window: int) -> np.ndarray:
    """x minus its centred moving average over `window` samples (bias drift removed)."""
    window = max(3, min(window, len(x) // 2) | 1)
    return x - uniform_filter1d(x, window, mode="nearest")


def autocorrelation(x: np.ndarray, num_lags: int) -> np.ndarray:
    """Sample autocorrelation at lags 1..num_lags (FFT, O(N log N))."""
    x = x - x.mean()
    n = len(x)
    size = 1 << (2 * n - 1).bit_length()
    spec = np.fft.rfft(x, size)
    acov = np.fft.irfft(spec * np.conj(spec), size)[: num_lags + 1]
    return acov[1:] / acov[0]


def quantization_step(x: np.ndarray) -> float | None:
    """The grid spacing (LSB) of quantized data, or None when values look continuous."""
    u = np.unique(x)
    if len(u) < 3 or len(u) > 0.5 * len(x):
        return None
    d = np.diff(u)
    step = (
        float(np.min(d[d > 1e-12 * max(1.0, np.abs(u).max())]))
        if np.any(d > 0)
        else 0.0
    )
    if step <= 0:
        return None
    for _ in range(3):  # refine: values printed with few decimals make min(d) inexact
        k = np.round((u - u[0]) / step)
        if k[-1] == 0:
            return None
        step = float(np.polyfit(k, u, 1)[0])
    k = (u - u[0]) / step
    # 5 % of a step absorbs the rounding of values printed with few decimals
    on_grid = np.abs(k - np.round(k)) < 0.05
    return step if on_grid.mean() > 0.99 else None


def axis_stats(
    x: np.ndarray,
    rate_hz: float,
    window_s: float = 20.0,
    num_lags: int = 20,
    rng: np.random.Generator | None = None,
) -> AxisStats:
    """All per-axis statistics of one static signal."""
    rng = rng or np.random.default_rng(0)
    n = len(x)
    window = int(round(window_s * rate_hz))
    resid = drift_free_residual(x, window)
    w = max(3, min(window, n // 2) | 1)
    white_std = float(
        resid.std() / np.sqrt(1 - 1 / w)
    )  # the mean removed part of x itself
    z = (resid - resid.mean()) / (resid.std() or 1.0)
    dag = stats.normaltest(z) if n >= 20 else None
    anderson = _anderson(z[: min(n, 200_000)])
    sub = z if n <= 5000 else rng.choice(z, 5000, replace=False)
    shapiro_p = float(stats.shapiro(sub).pvalue) if n >= 3 else float("nan")
    rho = autocorrelation(resid, num_lags)
    q = float(n * (n + 2) * np.sum(rho**2 / (n - np.arange(1, num_lags + 1))))
    return AxisStats(
        mean=float(x.mean()),
        raw_std=float(x.std(ddof=1)),
        white_std=white_std,
        diff_std=float(np.diff(x).std() / np.sqrt(2)),
        skewness=float(stats.skew(z)),
        excess_kurtosis=float(stats.kurtosis(z)),
        dagostino_p=float(dag.pvalue) if dag is not None else float("nan"),
        anderson_stat=anderson[0],
        anderson_p=anderson[1],
        shapiro_p=shapiro_p,
        ljung_box_q=q,
        ljung_box_p=float(stats.chi2.sf(q, num_lags)),
        max_abs_autocorr=float(np.abs(rho).max()),
        autocorr_band=1.96 / np.sqrt(n),
        quantization_step=quantization_step(x),
    )


def _anderson(z: np.ndarray) -> tuple[float, float]:
    """Anderson-Darling statistic and p-value for normality."""
    try:
        res = stats.anderson(z, dist="norm", method="interpolate")
        return float(res.statistic), float(res.pvalue)
    except TypeError:  # SciPy < 1.17: no p-value, compare with the 5 % critical value
        res = stats.anderson(z, dist="norm")
        return float(res.statistic), 0.01 if res.statistic > res.critical_values[
            2
        ] else 0.15


def block_means(x: np.ndarray, block: int) -> np.ndarray:
    """Means of consecutive blocks of `block` samples (the study's bias-over-time
    plot)."""
    k = len(x) // block
    return x[: k * block].reshape(k, block, *x.shape[1:]).mean(axis=1)
