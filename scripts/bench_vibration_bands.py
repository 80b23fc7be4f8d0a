"""Where a vibrating IMU's per-sample sigma lives: the raw signal's standard
deviation above a cut-off frequency (Welch PSD integrated from `--cutoff-hz` to
Nyquist), at rest and in flight, against a device file's per-sample sigmas.

    python scripts/bench_vibration_bands.py ../shared/data/euroc/V1_01_micro \
        --rest 0.5 4.6 --flight 7 137 --device euroc_mav_rotors

Prints one row per interval: sigma above the cut-off / the device's per-sample sigma
(accel x y z, gyro x y z). Used in docs/log/2026-12-25-noise-from-motion.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.signal import welch

from backend.resources import device_path
from frontend.datasets import load_sequence
from frontend.datasets.device import load_device


def band_sigma(x: np.ndarray, rate_hz: float, cutoff_hz: float) -> np.ndarray:
    """(3,) standard deviation of `x` (N, 3) above `cutoff_hz`."""
    f, P = welch(x - x.mean(0), fs=rate_hz, nperseg=256, axis=0, detrend="linear")
    keep = f >= cutoff_hz
    return np.sqrt(np.trapezoid(P[keep], f[keep], axis=0))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("sequence", type=Path)
    p.add_argument("--rest", type=float, nargs=2, default=(0.5, 4.6))
    p.add_argument("--flight", type=float, nargs=2, default=(7.0, 137.0))
    p.add_argument("--device", default="euroc_mav_rotors")
    p.add_argument("--cutoff-hz", type=float, default=5.0)
    args = p.parse_args()
    seq = load_sequence(args.sequence)
    dev = load_device(device_path(args.device))
    ref = np.r_[dev.accel_sigma, dev.gyro_sigma]
    t0 = seq.imu.timestamps[0]
    print(f"sigma above {args.cutoff_hz:g} Hz / {dev.name} per-sample sigma")
    print("interval          accel x  y  z          gyro x  y  z")
    for name, (a, b) in (("rest", args.rest), ("flight", args.flight)):
        s = seq.imu.slice(t0 + a, t0 + b)
        rate = s.rate_hz
        sig = np.r_[
            band_sigma(s.accel, rate, args.cutoff_hz),
            band_sigma(s.gyro, rate, args.cutoff_hz),
        ]
        ratio = " ".join(f"{x:5.2f}" for x in sig / ref)
        print(f"{name:6s} {a:5.1f}-{b:5.1f} s  {ratio}")


if __name__ == "__main__":
    main()
