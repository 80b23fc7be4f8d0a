"""Why short windows: preintegration error on real EuRoC data against window length,
with the 3-sigma the noise model predicts (ground-truth biases, V1_01 full IMU).

Two noise models: the ADIS16448 datasheet values EuRoC ships, and the one measured the
study's way on this vehicle itself, at rest with its rotors running (the first seconds
of the recording, before it takes off): white-noise density from the Allan deviation
at `--allan-tau` (rotor vibration is far above the datasheet's noise and not white:
its Allan deviation falls faster than tau^-1/2, so the density is read at the time
scale of the windows, not from the per-sample sigma).

    .venv/bin/python scripts/fig_preintegration_windows.py [--out PNG] [--allan-tau S]
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402
import numpy as np  # noqa: E402

from backend.consistency import rest_noise_model, window_errors  # noqa: E402
from backend.noise_model import NoiseConfig, preintegration_params  # noqa: E402
from backend.resources import device_path  # noqa: E402
from frontend.datasets import load_sequence  # noqa: E402
from frontend.datasets.device import load_device  # noqa: E402

DEFAULT = Path(__file__).resolve().parents[2] / "shared/data/euroc/V1_01_micro"
WINDOWS_S = (0.25, 0.5, 1.0, 2.0, 3.0, 5.0)


def window_stats(seq, params, length: float, starts: np.ndarray) -> tuple:
    """(position errors, rotation errors, position sigmas, rotation sigmas)."""
    e = window_errors(seq, params, length, starts)
    return e.position_m, e.rotation_rad, e.position_sigma_m, e.rotation_sigma_rad


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--sequence", type=Path, default=DEFAULT)
    parser.add_argument(
        "--out", type=Path, default=Path("docs/figures/preintegration_windows.png")
    )
    parser.add_argument("--allan-tau", type=float, default=0.25, help="seconds")
    args = parser.parse_args()
    seq = load_sequence(args.sequence)
    datasheet = load_device(device_path("euroc_adis16448"))
    measured, rest_s = rest_noise_model(seq, datasheet, args.allan_tau)
    measured = dataclasses.replace(
        measured, name=f"measured at rest, rotors running ({rest_s:.1f} s)"
    )
    print(
        f"datasheet: accel {datasheet.accel_sigma.round(4)} m/s^2, gyro "
        f"{datasheet.gyro_sigma.round(5)} rad/s per sample at {datasheet.rate_hz:g} Hz"
    )
    print(
        f"{measured.name}: accel {measured.accel_sigma.round(4)}, gyro "
        f"{measured.gyro_sigma.round(5)} (white-equivalent at tau = {args.allan_tau} s)"
    )
    gt = seq.ground_truth
    starts = np.arange(
        gt.timestamps[0] + 1.0, gt.timestamps[-1] - max(WINDOWS_S) - 1.0, 1.5
    )
    fig, axs = plt.subplots(1, 2, figsize=(12, 4.8))
    curves = (  # (model, inflation, colour, style)
        (datasheet, 1.0, "tab:red", ":"),
        (measured, 1.0, "tab:blue", "-"),
        (measured, 0.1, "tab:blue", (0, (1, 3))),
        (measured, 10.0, "tab:blue", "--"),
    )
    print(
        f"{'noise model':44} {'x':>4} {'window s':>8} {'pos err med m':>13} "
        f"{'3 sigma m':>9} {'pos in %':>8} {'rot err med':>11} {'3 sigma':>8}"
        f" {'rot in %':>8}"
    )
    for c, (model, inflation, colour, style) in enumerate(curves):
        params = preintegration_params(NoiseConfig(inflation=inflation), model)
        rows = [window_stats(seq, params, L, starts) for L in WINDOWS_S]
        if c == 0:  # the errors do not depend on the noise model
            for ax, i in ((axs[0], 0), (axs[1], 1)):
                ax.plot(
                    WINDOWS_S,
                    [np.median(r[i]) for r in rows],
                    "ko-",
                    label="measured error (median)",
                )
                ax.fill_between(
                    WINDOWS_S,
                    [np.percentile(r[i], 10) for r in rows],
                    [np.percentile(r[i], 90) for r in rows],
                    color="k",
                    alpha=0.15,
                    label="10-90 %",
                )
        for L, r in zip(WINDOWS_S, rows, strict=True):
            print(
                f"{model.name[:44]:44} {inflation:4g} {L:8.2f} {np.median(r[0]):13.4f} "
                f"{np.median(3 * r[2]):9.4f} {100 * np.mean(r[0] < 3 * r[2]):8.0f} "
                f"{np.median(r[1]):11.5f} {np.median(3 * r[3]):8.5f} "
                f"{100 * np.mean(r[1] < 3 * r[3]):8.0f}"
            )
        label = (
            "3σ, ADIS16448 datasheet"
            if model is datasheet
            else f"3σ, measured at rest (rotors on) ×{inflation:g}"
        )
        for ax, i in ((axs[0], 2), (axs[1], 3)):
            ax.plot(
                WINDOWS_S,
                [np.median(3 * r[i]) for r in rows],
                color=colour,
                ls=style,
                lw=1.8 if inflation == 1.0 else 1.0,
                label=label,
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
        f"EuRoC V1_01 in flight ({len(starts)} windows each, ground-truth biases):"
        " error vs 3σ"
        " of the datasheet noise\nand of the noise measured on the vehicle at rest"
        " with its"
        f" rotors running ({rest_s:.1f} s, Allan density at τ = {args.allan_tau:g} s)"
    )
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
