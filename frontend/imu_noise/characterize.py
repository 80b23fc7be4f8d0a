"""Static recording -> noise model: the reference study's procedure, then Allan and
more."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace

import numpy as np

from ..config_ranges import DAY_S, SEED, between, nonneg, pos, ranged
from ..datasets.imu_log import ImuLog
from ..errors import InputError
from ..noise import ImuNoiseModel
from .allan import (
    BIAS_INSTABILITY_FACTOR,
    AllanFit,
    AllanResult,
    cluster_sizes,
    fit_allan,
    overlapping_adev,
)
from .spectrum import density_from_psd, welch_psd, white_level
from .stats import AxisStats, axis_stats, block_means, drift_free_residual
from .timing import TimingReport, analyse_timing

logger = logging.getLogger(__name__)

AXES = ("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z")
GRAVITY = 9.81


@dataclass(frozen=True, kw_only=True)
class CharacterizeConfig:
    """Static-log analysis settings."""

    block_size: int = ranged(1000, between(2, 100_000_000))
    """Samples per block for the bias-over-time plot (the study used 1000)."""
    detrend_window_s: float = ranged(20.0, pos(DAY_S))
    """Moving-average window that separates bias drift from white noise, seconds."""
    welch_segment_s: float = ranged(60.0, pos(DAY_S))
    """Welch segment length, seconds."""
    allan_per_decade: int = ranged(10, between(1, 1000))
    """Averaging times per decade of the Allan curve."""
    min_duration_s: float = ranged(60.0, nonneg(DAY_S))
    """Shorter logs are analysed but get no Allan fit (stated in the report)."""
    agreement_tolerance: float = ranged(0.10, pos())
    """Relative disagreement between white-noise estimates that raises a warning."""
    num_lags: int = ranged(20, between(1, 10_000))
    """Autocorrelation / Ljung-Box lags."""
    seed: int = ranged(0, SEED)
    """Seed of the Shapiro-Wilk subsample."""


@dataclass(frozen=True)
class NoiseCharacterization:
    """Everything measured on one static log (signal units: rad/s and m/s^2)."""

    timing: TimingReport
    segment: tuple[int, int]  # sample range analysed (the longest without gaps)
    gravity_axis: str | None  # e.g. "accel_z" when gravity dominates one axis
    gravity_removed: bool
    axes: dict[str, AxisStats]
    block_t_s: np.ndarray  # (B,) block centres, seconds
    block_means: np.ndarray  # (B, 6)
    covariance_accel: np.ndarray  # (3, 3) per-sample, drift removed
    covariance_gyro: np.ndarray  # (3, 3)
    psd_freqs: np.ndarray  # (F,)
    psd: np.ndarray  # (F, 6)
    psd_density: np.ndarray  # (6,) sqrt(S/2), unit/sqrt(Hz)
    allan: AllanResult | None
    allan_fits: dict[str, AllanFit] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    limitations: tuple[str, ...] = ()

    @property
    def rate_hz(self) -> float:
        return self.timing.rate_hz

    def white_sigma(self) -> np.ndarray:
        """(6,) per-sample white-noise sigma (gyro xyz, accel xyz)."""
        return np.array([self.axes[a].white_std for a in AXES])

    def suggested_lag_s(self) -> float | None:
        """Where the slowest-falling Allan curve stops falling: bias drift dominates
        beyond."""
        if not self.allan_fits:
            return None
        return float(min(f.tau_min_s for f in self.allan_fits.values()))

    def noise_model(self, name: str) -> ImuNoiseModel:
        sigma = self.white_sigma()
        fits = self.allan_fits

        def walk(prefix: str) -> np.ndarray:
            if not fits:
                return np.zeros(3)
            return np.array(
                [random_walk_or_bound(fits[f"{prefix}_{c}"]) for c in "xyz"]
            )

        return ImuNoiseModel(
            name=name,
            rate_hz=self.rate_hz,
            accel_sigma=sigma[3:],
            gyro_sigma=sigma[:3],
            accel_random_walk=walk("accel"),
            gyro_random_walk=walk("gyro"),
            accel_covariance=self.covariance_accel,
            gyro_covariance=self.covariance_gyro,
            suggested_lag_s=self.suggested_lag_s(),
            gravity_removed=self.gravity_removed,
        )


def random_walk_or_bound(fit: AllanFit) -> float:
    """K where a +1/2 slope was resolved; else the bound from the curve's minimum.

    The random-walk line K sqrt(tau / 3) lies below the Allan curve everywhere, in
    particular at its minimum: K <= sigma_min sqrt(3 / tau_min). Using the bound keeps a
    smoother from treating an unresolved bias as constant.
    """
    if fit.random_walk is not None:
        return fit.random_walk
    return (
        fit.bias_instability
        * BIAS_INSTABILITY_FACTOR
        * float(np.sqrt(3.0 / fit.tau_min_s))
    )


def _gravity(accel_mean: np.ndarray) -> tuple[str | None, bool]:
    norm = float(np.linalg.norm(accel_mean))
    if norm < 0.5:
        return None, True
    axis = int(np.argmax(np.abs(accel_mean)))
    return (
        f"accel_{'xyz'[axis]}" if abs(accel_mean[axis]) > 0.8 * norm else None
    ), False


MOVING_ACCEL_STD = 0.3
"""m/s^2: per-sample accelerometer noise above this (consumer MEMS: 0.002-0.05) says
the device moved during the log."""
MOVING_GYRO_STD = 0.05
"""rad/s: the same for the gyroscope (consumer MEMS: 0.0005-0.01)."""


def _static_checks(
    accel_mean: np.ndarray, gravity_removed: bool, cov: np.ndarray
) -> list[str]:
    """Warnings when the log does not look like a device at rest, or like m/s^2."""
    out = []
    norm = float(np.linalg.norm(accel_mean))
    if not gravity_removed and not 8.8 <= norm <= 10.8:
        out.append(
            f"mean |accel| is {norm:.3g} m/s^2 where a device at rest reads ~9.81:"
            " check the accelerometer unit (--accel-unit)"
        )
    std = np.sqrt(np.diag(cov))
    gyro, accel = float(std[:3].max()), float(std[3:].max())
    if accel > MOVING_ACCEL_STD or gyro > MOVING_GYRO_STD:
        out.append(
            f"per-sample noise up to {accel:.3g} m/s^2 and {gyro:.3g} rad/s is far"
            " above a MEMS IMU's at rest: the device likely moved during the log;"
            " record it lying still"
        )
    return out


def characterize(conf: CharacterizeConfig, log: ImuLog) -> NoiseCharacterization:
    """Analyse a static log; raises InputError when it cannot be analysed at all."""
    samples = log.samples
    timing = analyse_timing(samples.timestamps)
    a, b = max(timing.segments, key=lambda s: s[1] - s[0])
    data = np.hstack([samples.gyro, samples.accel])[a:b]
    n, rate = len(data), timing.rate_hz
    warnings: list[str] = []
    limitations: list[str] = list(log.notes)
    if timing.gaps:
        limitations.append(
            f"{len(timing.gaps)} gap(s) in the timestamps (longest"
            f" {max(g[1] for g in timing.gaps):.3f} s);"
            f" statistics use the longest gap-free segment, samples {a}..{b}"
            f" ({n / rate:.1f} s)"
        )
    if n < 100:
        raise InputError(
            f"{log.path}: only {n} gap-free samples; a static log needs at least 100"
        )
    axes = {
        name: axis_stats(
            data[:, i],
            rate,
            conf.detrend_window_s,
            conf.num_lags,
            np.random.default_rng(conf.seed),
        )
        for i, name in enumerate(AXES)
    }
    gravity_axis, gravity_removed = _gravity(data[:, 3:].mean(0))
    window = int(round(conf.detrend_window_s * rate))
    resid = np.column_stack([drift_free_residual(data[:, i], window) for i in range(6)])
    w = max(3, min(window, n // 2) | 1)
    cov = np.cov(resid.T) / (1 - 1 / w)
    blocks = (
        block_means(data, conf.block_size)
        if n >= 2 * conf.block_size
        else np.empty((0, 6))
    )
    block_t = (np.arange(len(blocks)) + 0.5) * conf.block_size / rate
    if len(blocks) == 0:
        limitations.append(
            f"fewer than {2 * conf.block_size} samples: no bias-over-time blocks"
        )
    freqs, psd = welch_psd(data, rate, conf.welch_segment_s)
    psd_density = density_from_psd(white_level(freqs, psd, rate))
    allan, fits = None, {}
    if n / rate >= conf.min_duration_s:
        allan = overlapping_adev(
            data, 1.0 / rate, cluster_sizes(n, conf.allan_per_decade)
        )
        fits = {
            name: fit_allan(allan.tau_s, allan.adev[:, i], allan.edf)
            for i, name in enumerate(AXES)
        }
    else:
        limitations.append(
            f"log is {n / rate:.1f} s long; an Allan fit needs at least"
            f" {conf.min_duration_s:g} s"
            " (white noise from the sample statistics only)"
        )
    result = NoiseCharacterization(
        timing,
        (a, b),
        gravity_axis,
        gravity_removed,
        axes,
        block_t,
        blocks,
        cov[3:, 3:],
        cov[:3, :3],
        freqs,
        psd,
        psd_density,
        allan,
        fits,
    )
    warnings += _cross_check(result, conf.agreement_tolerance)
    warnings += _static_checks(data[:, 3:].mean(0), gravity_removed, cov)
    for s_name, st in axes.items():
        if (
            st.quantization_step is not None
            and st.quantization_step > 0.3 * st.white_std
        ):
            warnings.append(
                f"{s_name}: quantized with step {st.quantization_step:.3g} = "
                f"{st.quantization_step / st.white_std:.2f} sigma; noise figures near"
                " one LSB are"
                " coarse"
            )
    for w_ in warnings:
        logger.warning(w_)
    return _replace(result, warnings=tuple(warnings), limitations=tuple(limitations))


def _replace(result: NoiseCharacterization, **changes) -> NoiseCharacterization:
    return replace(result, **changes)


def white_noise_views(result: NoiseCharacterization) -> np.ndarray:
    """(6, 3) densities: sigma_d / sqrt(f), sqrt(S/2) from Welch, Allan N (NaN if
    none)."""
    rate = result.rate_hz
    allan_n = np.array(
        [
            result.allan_fits[a].white_density if result.allan_fits else np.nan
            for a in AXES
        ]
    )
    return np.column_stack(
        [result.white_sigma() / np.sqrt(rate), result.psd_density, allan_n]
    )


def _cross_check(result: NoiseCharacterization, tol: float) -> list[str]:
    views = white_noise_views(result)
    out = []
    for name, row in zip(AXES, views, strict=True):
        finite = row[np.isfinite(row)]
        spread = finite.max() / finite.min() - 1
        if spread > tol:
            out.append(
                f"{name}: white-noise density disagrees between estimates by"
                f" {spread:.0%} "
                f"(sigma/sqrt(f) {row[0]:.3g}, Welch {row[1]:.3g}, Allan"
                f" {row[2]:.3g}); "
                "the stream may be low-pass filtered or not white"
            )
    return out
