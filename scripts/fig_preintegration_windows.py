"""Why short windows, and which noise model to trust: preintegration on real EuRoC
V1_01 in flight (ground-truth biases), error and NEES against window length.

Left: the position error itself (median, 10-90 %). Middle and right: the mean NEES of
position and rotation (`backend/evaluation/consistency.py`, ground-truth error
included) for the ADIS16448 datasheet densities, the same x 10, and the noise
measured on the vehicle at rest with its rotors running
(`configs/devices/euroc_mav_rotors.yaml`), with the chi^2 99.73 % band of the mean
of each length's independent (non-overlapping) windows, n_eff: inside it a model is
consistent, above overconfident, below underconfident. Prints the table
docs/results.md quotes.

    .venv/bin/python scripts/fig_preintegration_windows.py [--sequence DIR] [--out PNG]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from backend.evaluation.consistency import (  # noqa: E402
    ConsistencyConfig,
    mean_nees_band,
    window_nees,
    window_starts,
)
from backend.resources import device_path  # noqa: E402
from backend.vio.noise_model import NoiseConfig, preintegration_params  # noqa: E402
from frontend.datasets import load_sequence  # noqa: E402
from frontend.datasets.device import load_device  # noqa: E402

DEFAULT = Path(__file__).resolve().parents[2] / "shared/data/euroc/V1_01_micro"
WINDOWS_S = (0.25, 0.5, 1.0, 2.0, 3.0, 5.0)
MODELS = (  # (device, inflation, colour, style)
    ("euroc_adis16448", 1.0, "tab:red", ":"),
    ("euroc_adis16448", 10.0, "tab:red", "--"),
    ("euroc_mav_rotors", 1.0, "tab:blue", "-"),
)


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
    conf = ConsistencyConfig(windows_s=WINDOWS_S)
    starts = window_starts(seq.ground_truth, conf)
    fig, axs = plt.subplots(1, 3, figsize=(15, 4.6))
    print(f"{len(starts)} windows per length; mean NEES position / rotation")
    print(f"{'model':40}" + "".join(f"{w:>14g}" for w in WINDOWS_S))
    for m, (name, inflation, colour, style) in enumerate(MODELS):
        device = load_device(device_path(name))
        params = preintegration_params(NoiseConfig(inflation=inflation), device)
        windows = [window_nees(conf, params, seq, L, starts) for L in WINDOWS_S]
        if m == 0:  # the errors and the bands do not depend on the noise model
            n_eff = [w.n_eff for w in windows]
            bands = np.array([mean_nees_band(3, k) for k in n_eff])
            err = [np.linalg.norm(w.error[:, 3:], axis=1) for w in windows]
            axs[0].plot(WINDOWS_S, [np.median(e) for e in err], "ko-", label="median")
            axs[0].fill_between(
                WINDOWS_S,
                [np.percentile(e, 10) for e in err],
                [np.percentile(e, 90) for e in err],
                color="k",
                alpha=0.15,
                label="10-90 %",
            )
        means = np.array([w.nees().mean(0) for w in windows])
        label = f"{device.name} x {inflation:g}"
        print(
            f"{label[:40]:40}" + "".join(f"{p:>7.3g} /{r:>5.3g}" for p, r, _ in means)
        )
        for c in (0, 1):
            axs[c + 1].plot(
                WINDOWS_S, means[:, c], "o", color=colour, ls=style, label=label
            )
    n = len(starts)
    print(
        "n_eff "
        + ", ".join(map(str, n_eff))
        + "; band "
        + ", ".join(f"[{a:.3g}, {b:.3g}]" for a, b in bands)
    )
    for ax, what in zip(
        axs,
        ("position error (m)", "mean NEES, position", "mean NEES, rotation"),
        strict=True,
    ):
        if ax is not axs[0]:
            ax.fill_between(
                WINDOWS_S,
                bands[:, 0],
                bands[:, 1],
                color="tab:green",
                alpha=0.3,
                label="χ²(3) 99.73 % band of the mean (n_eff independent windows)",
            )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xticks(WINDOWS_S, [f"{w:g}" for w in WINDOWS_S])
        ax.minorticks_off()
        ax.set_xlabel("preintegration window (s)")
        ax.set_ylabel(what)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="upper left" if ax is axs[0] else "lower right")
    fig.suptitle(
        f"EuRoC V1_01 in flight, {n} windows per length, ground-truth biases:"
        " the error, and its NEES against three noise models (3 if consistent)"
    )
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
