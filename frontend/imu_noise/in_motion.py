"""White-noise densities from a moving recording's own spectrum (issue 41, item 2).

The study's observation is that the IMU's noise has a white power spectrum except at
DC. A moving recording adds the motion, whose power falls off with frequency (a
hand-held device or a vehicle moves below a few hertz, its spline or physics is
smooth), so above the motion's band the spectrum is the noise floor again. Per axis,
the one-sided Welch PSD (Hann segments, linear detrend) is averaged in `num_bands`
equal sub-bands of `band` (fractions of the Nyquist frequency); the density is read
from the mean power of the sub-bands left once the motion is cut from below, S = 2
sigma_c^2 (`spectrum.density_from_psd`): a sub-band that starts below `motion_hz`
(a body's own motion, hand-held or vehicle, has no power above ~10 Hz; vibration
does) is dropped, from the lowest up, while its power is above `motion_factor` times
the median of the ones above it (a hand-held tablet at 48.53 Hz, simulated, leaks
into the 4.9-7.3 Hz sub-band at 1.5-7,000x the floor and nowhere above), and the
rest average, vibration included: a MAV's rotors spread 1-4x the median's power
over the sub-bands of EuRoC V1_01, power the IMU really has (the plain median read
EuRoC's gyro 2-3x lower, and runs with it were worse on the recorded-IMU benchmark).
The spread of the sub-band densities is reported: a floor that is not flat says the
axis is not white there.

What it cannot see: noise below the band (bias instability, which the random walk
models; the study trusts the IMU only over short windows for that reason) and the
random walks themselves (`noise.adapt_walks` scales the stated ones).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from frontend.types import ImuSamples

from .spectrum import density_from_psd

AXES = ("accel_x", "accel_y", "accel_z", "gyro_x", "gyro_y", "gyro_z")


@dataclass(frozen=True)
class MotionSpectrumNoise:
    """Per-axis white-noise densities of a moving recording."""

    density: np.ndarray  # (6,) accel m/s^2/sqrt(Hz) x y z, gyro rad/s/sqrt(Hz) x y z
    band_density: np.ndarray  # (num_bands, 6) the density each sub-band reads
    kept: np.ndarray  # (num_bands, 6) bool: the sub-bands the density averages
    band_hz: tuple[float, float]  # the band used
    rate_hz: float
    duration_s: float
    segment_samples: int
    num_segments: int

    @property
    def spread(self) -> np.ndarray:
        """(6,) max / min of the sub-band densities (1: a flat floor)."""
        return self.band_density.max(0) / self.band_density.min(0)

    def summary(self) -> dict[str, object]:
        return {
            "method": "Welch PSD floor above the motion (mean of the sub-bands"
            " above the motion)",
            "band_hz": list(self.band_hz),
            "duration_s": self.duration_s,
            "segment_samples": self.segment_samples,
            "num_segments": self.num_segments,
            "density": dict(zip(AXES, map(float, self.density), strict=True)),
            "sub_band_spread": dict(zip(AXES, map(float, self.spread), strict=True)),
            "sub_bands_kept": dict(zip(AXES, map(int, self.kept.sum(0)), strict=True)),
        }


def noise_in_motion(
    imu: ImuSamples,
    band: tuple[float, float] = (0.2, 0.8),
    num_bands: int = 6,
    motion_factor: float = 2.0,
    motion_hz: float = 10.0,
    segment_samples: int = 256,
    t0: float | None = None,
    t1: float | None = None,
) -> MotionSpectrumNoise:
    """The white-noise floor of `imu` between t0 and t1 (default: all of it) at its
    nominal rate. Raises ValueError when fewer than 4 segments fit."""
    ts = imu.timestamps
    keep = np.ones(len(ts), bool)
    if t0 is not None:
        keep &= ts >= t0
    if t1 is not None:
        keep &= ts <= t1
    x = np.c_[imu.accel[keep], imu.gyro[keep]]
    rate = float(imu.rate_hz)
    n = min(segment_samples, len(x) // 4)
    if n < 32:
        raise ValueError(
            f"{len(x)} IMU samples: too few for a noise spectrum (needs 128)"
        )
    freqs, psd = signal.welch(
        x, fs=rate, window="hann", nperseg=n, detrend="linear", axis=0
    )
    nyquist = rate / 2
    edges = np.linspace(band[0], band[1], num_bands + 1) * nyquist
    levels = np.array(
        [
            psd[(freqs >= lo) & (freqs < hi)].mean(0)
            for lo, hi in zip(edges[:-1], edges[1:], strict=True)
        ]
    )
    band_density = density_from_psd(levels)
    kept = np.ones_like(levels, bool)
    for axis in range(levels.shape[1]):
        for i in range(num_bands - 2):
            above = motion_factor * np.median(levels[i + 1 :, axis])
            if edges[i] >= motion_hz or levels[i, axis] <= above:
                break
            kept[i, axis] = False
    floor = (levels * kept).sum(0) / kept.sum(0)
    return MotionSpectrumNoise(
        density=density_from_psd(floor),
        kept=kept,
        band_density=band_density,
        band_hz=(float(edges[0]), float(edges[-1])),
        rate_hz=rate,
        duration_s=float(ts[keep][-1] - ts[keep][0]),
        segment_samples=n,
        num_segments=int(2 * len(x) // n - 1),
    )
