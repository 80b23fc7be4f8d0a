"""Figures of `imu characterize SEQUENCE` (matplotlib, headless): the white-noise
densities per axis and the held-out NEES against the band."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402
import numpy as np  # noqa: E402

from frontend.noise import ImuNoiseModel  # noqa: E402

from .motion_characterize import MotionCharacterization  # noqa: E402

UNITS = {"accel": "m/s²/√Hz", "gyro": "rad/s/√Hz"}


def densities(noise: ImuNoiseModel) -> np.ndarray:
    """(6,) accel xyz, gyro xyz white-noise densities."""
    return np.r_[noise.accel_density, noise.gyro_density]


def _axes_plot(
    ax: plt.Axes, rows: list[tuple[str, np.ndarray, str]], sl: slice
) -> None:
    x = np.arange(3)
    for k, (label, values, style) in enumerate(rows):
        ax.plot(x + 0.08 * (k - len(rows) / 2), values[sl], style, label=label, ms=7)


def density_figure(found: MotionCharacterization, path: Path) -> None:
    """White-noise densities per axis: motion (95 % CI), per window length, rest,
    base, reference."""
    est = found.estimate
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.2))
    ci = est.white.interval()
    for ax, sensor, sl in zip(
        axs, ("accel", "gyro"), (slice(0, 3), slice(3, 6)), strict=True
    ):
        d = est.white.density[sl]
        ax.errorbar(
            np.arange(3) - 0.3,
            d,
            yerr=[d - ci[sl, 0], ci[sl, 1] - d],
            fmt="o",
            color="k",
            capsize=4,
            label="from motion (95 % CI)",
        )
        rows: list[tuple[str, np.ndarray, str]] = [
            (f"windows of {L:g} s alone", f.density, "x")
            for L, f in est.per_length.items()
        ]
        if found.rest is not None:
            rows.append(
                ("rest, per-sample σ (study)", found.rest.density_per_sample, "s")
            )
            rows.append(
                (
                    f"rest, Allan at {found.rest.tau_s:g} s",
                    found.rest.density_at_tau,
                    "D",
                )
            )
        rows.append((f"base: {est.base.name}", densities(est.base), "v"))
        if found.reference is not None:
            rows.append(
                (f"reference: {found.reference.name}", densities(found.reference), "^")
            )
        _axes_plot(ax, rows, sl)
        ax.set_xticks(range(3), [f"{sensor} {c}" for c in "xyz"])
        ax.set_yscale("log")
        # a component the fit put at its floor (one window length alone) would
        # stretch the axis over decades: clip to a decade below the estimate
        ax.set_ylim(bottom=0.1 * float(ci[sl, 0].min()))
        ax.set_ylabel(f"white-noise density ({UNITS[sensor]})")
        ax.grid(alpha=0.3, which="both")
    axs[1].legend(fontsize=7, loc="best")
    fig.suptitle(f"White noise from motion: {found.sequence.name}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def nees_figure(found: MotionCharacterization, path: Path) -> None:
    """Held-out mean NEES per window length against the two-sided band."""
    checks = found.estimate.checks
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    L = np.array([c.length_s for c in checks])
    band = np.array([c.band for c in checks])
    ax.fill_between(L, band[:, 0], band[:, 1], color="0.85", label="99.73 % band")
    ax.plot(L, [c.mean_nees[0] for c in checks], "o-", label="position")
    ax.plot(L, [c.mean_nees[1] for c in checks], "s-", label="rotation")
    ax.axhline(3, color="0.5", lw=0.8)
    ax.set_xscale("log")
    ax.set_xticks(L, [f"{x:g}" for x in L])
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xlabel("window (s)")
    ax.set_ylabel("mean NEES (3 dof), held-out windows")
    ax.legend()
    ax.grid(alpha=0.3)
    ax.set_title("Estimated model on windows not used to estimate it")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
