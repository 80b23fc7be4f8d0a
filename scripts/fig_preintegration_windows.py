"""Why short windows: preintegration error on real EuRoC data against window length,
with the 3-sigma the noise model predicts (ground-truth biases, V1_01 full IMU).

    .venv/bin/python scripts/fig_preintegration_windows.py [--out docs/figures/preintegration_windows.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gtsam
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402
import numpy as np  # noqa: E402

from backend.initialization import _interpolate_truth  # noqa: E402
from backend.noise_model import NoiseConfig, preintegration_params  # noqa: E402
from backend.preintegration import preintegrate  # noqa: E402
from backend.resources import device_path  # noqa: E402
from frontend.datasets import load_sequence  # noqa: E402
from frontend.datasets.device import load_device  # noqa: E402
from frontend.geometry import log_so3  # noqa: E402

DEFAULT = Path(__file__).resolve().parents[2] / "shared/data/euroc/V1_01_micro"
WINDOWS_S = (0.25, 0.5, 1.0, 2.0, 3.0, 5.0)


def window_stats(
    seq, params, length: float, starts: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    dp, dr, sp, sr = [], [], [], []
    gt = seq.ground_truth
    for t0 in starts:
        T0, v0, bg, ba = _interpolate_truth(gt, t0)
        T1, _, _, _ = _interpolate_truth(gt, t0 + length)
        bias = gtsam.imuBias.ConstantBias(ba, bg)
        pim = preintegrate(params, seq.imu, t0, t0 + length, bias, substeps=1)
        pred = pim.predict(gtsam.NavState(gtsam.Pose3(T0), v0), bias)
        dp.append(np.linalg.norm(pred.pose().translation() - T1[:3, 3]))
        dr.append(
            np.linalg.norm(log_so3(pred.pose().rotation().matrix().T @ T1[:3, :3]))
        )
        cov = (
            pim.preintMeasCov()
        )  # (9, 9): rotation, position, velocity (tangent at t0)
        sr.append(np.sqrt(np.trace(cov[:3, :3])))
        sp.append(np.sqrt(np.trace(cov[3:6, 3:6])))
    return np.array(dp), np.array(dr), np.array(sp), np.array(sr)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--sequence", type=Path, default=DEFAULT)
    parser.add_argument(
        "--out", type=Path, default=Path("docs/figures/preintegration_windows.png")
    )
    args = parser.parse_args()
    seq = load_sequence(args.sequence)
    noise = load_device(device_path("euroc_adis16448"))
    gt = seq.ground_truth
    starts = np.arange(
        gt.timestamps[0] + 1.0, gt.timestamps[-1] - max(WINDOWS_S) - 1.0, 1.5
    )
    fig, axs = plt.subplots(1, 2, figsize=(12, 4.8))
    print(
        f"{'window s':>8} {'pos err med (m)':>16} {'3 sigma (m)':>12} {'inside %':>9} {'rot err med (rad)':>18} {'3 sigma':>9}"
    )
    for inflation, style in ((1.0, "-"), (0.1, ":"), (10.0, "--")):
        params = preintegration_params(NoiseConfig(inflation=inflation), noise)
        rows = [window_stats(seq, params, L, starts) for L in WINDOWS_S]
        if inflation == 1.0:
            axs[0].plot(
                WINDOWS_S,
                [np.median(r[0]) for r in rows],
                "ko-",
                label="measured error (median)",
            )
            axs[0].fill_between(
                WINDOWS_S,
                [np.percentile(r[0], 10) for r in rows],
                [np.percentile(r[0], 90) for r in rows],
                color="k",
                alpha=0.15,
                label="10-90 %",
            )
            axs[1].plot(
                WINDOWS_S,
                [np.median(r[1]) for r in rows],
                "ko-",
                label="measured error (median)",
            )
            axs[1].fill_between(
                WINDOWS_S,
                [np.percentile(r[1], 10) for r in rows],
                [np.percentile(r[1], 90) for r in rows],
                color="k",
                alpha=0.15,
            )
            for L, r in zip(WINDOWS_S, rows, strict=True):
                print(
                    f"{L:8.2f} {np.median(r[0]):16.4f} {np.median(3 * r[2]):12.4f} {100 * np.mean(r[0] < 3 * r[2]):9.1f}"
                    f" {np.median(r[1]):18.5f} {np.median(3 * r[3]):9.5f}"
                )
        axs[0].plot(
            WINDOWS_S,
            [np.median(3 * r[2]) for r in rows],
            "r" + style,
            label=f"3σ predicted, noise ×{inflation:g}",
        )
        axs[1].plot(
            WINDOWS_S,
            [np.median(3 * r[3]) for r in rows],
            "r" + style,
            label=f"3σ predicted, noise ×{inflation:g}",
        )
    for ax, what in ((axs[0], "position error (m)"), (axs[1], "rotation error (rad)")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xticks(WINDOWS_S, [f"{w:g}" for w in WINDOWS_S])
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel("preintegration window (s)")
        ax.set_ylabel(what)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.suptitle(
        f"EuRoC V1_01 IMU ({len(starts)} windows each), ground-truth biases, ADIS16448 noise model"
    )
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
