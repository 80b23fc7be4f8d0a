"""Figures of a noise characterization (matplotlib, headless) and their numbers."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy import stats  # noqa: E402

from .allan import BIAS_INSTABILITY_FACTOR  # noqa: E402
from .characterize import AXES, NoiseCharacterization  # noqa: E402

UNITS = {"gyro": "rad/s", "accel": "m/s²"}
COLORS = {"x": "tab:red", "y": "tab:green", "z": "tab:blue"}


def _unit(axis: str) -> str:
    return UNITS[axis.split("_")[0]]


def _save(fig: plt.Figure, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def bias_blocks(
    result: NoiseCharacterization, block_size: int, path: Path
) -> dict[str, Any]:
    fig, axs = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
    for i, (ax, name) in enumerate(zip(axs.ravel(), AXES, strict=True)):
        ax.plot(
            result.block_t_s / 60,
            result.block_means[:, i],
            ".-",
            color=COLORS[name[-1]],
        )
        ax.set_title(f"{name}: mean of {block_size} samples")
        ax.set_ylabel(_unit(name))
        ax.ticklabel_format(axis="y", useOffset=False, style="sci", scilimits=(-3, 3))
        ax.grid(alpha=0.3)
    for ax in axs[1]:
        ax.set_xlabel("time (min)")
    fig.suptitle("Bias over time (block means)")
    _save(fig, path)
    return {"t_s": result.block_t_s.tolist(), "means": result.block_means.T.tolist()}


def histograms(
    result: NoiseCharacterization, data: np.ndarray, path: Path
) -> dict[str, Any]:
    fig, axs = plt.subplots(2, 3, figsize=(12, 6))
    out = {}
    for i, (ax, name) in enumerate(zip(axs.ravel(), AXES, strict=True)):
        st = result.axes[name]
        x = data[:, i] - st.mean
        edges = np.linspace(-5 * st.raw_std, 5 * st.raw_std, 81)
        if st.quantization_step:  # one bin per quantization level, no aliasing pattern
            q = st.quantization_step
            edges = (
                np.arange(
                    np.floor(-5 * st.raw_std / q), np.ceil(5 * st.raw_std / q) + 1
                )
                - 0.5
            ) * q
        counts, edges = np.histogram(x, edges, density=True)
        ax.stairs(
            counts,
            edges,
            fill=True,
            alpha=0.5,
            color=COLORS[name[-1]],
            label="readings - mean",
        )
        grid = np.linspace(edges[0], edges[-1], 300)
        ax.plot(
            grid,
            stats.norm.pdf(grid, 0, st.raw_std),
            "k-",
            lw=1.2,
            label=f"Gaussian σ={st.raw_std:.3g}",
        )
        ax.set_title(name)
        ax.set_xlabel(f"reading - mean ({_unit(name)})")
        ax.set_ylabel("density")
        ax.legend(fontsize=7)
        out[name] = {
            "edges": edges.tolist(),
            "density": counts.tolist(),
            "sigma": st.raw_std,
        }
    fig.suptitle("Distribution of the readings with Gaussian fits")
    _save(fig, path)
    return out


def psd(result: NoiseCharacterization, path: Path) -> dict[str, Any]:
    fig, axs = plt.subplots(1, 2, figsize=(12, 4.5))
    f = result.psd_freqs
    for ax, sensor, cols in (
        (axs[0], "gyro", range(3)),
        (axs[1], "accel", range(3, 6)),
    ):
        for i in cols:
            name = AXES[i]
            ax.loglog(
                f[1:], result.psd[1:, i], color=COLORS[name[-1]], lw=0.8, label=name
            )
            level = 2 * result.psd_density[i] ** 2
            ax.axhline(level, color=COLORS[name[-1]], ls="--", lw=0.8)
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel(f"PSD (({UNITS[sensor]})²/Hz)")
        ax.set_title(f"{sensor}: Welch PSD (dashed: white level)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    _save(fig, path)
    return {"freqs_hz": f.tolist(), "psd": result.psd.T.tolist()}


def allan(result: NoiseCharacterization, path: Path) -> dict[str, Any]:
    res = result.allan
    assert res is not None
    fig, axs = plt.subplots(1, 2, figsize=(12, 5))
    tau = res.tau_s
    for ax, sensor, cols in (
        (axs[0], "gyro", range(3)),
        (axs[1], "accel", range(3, 6)),
    ):
        for i in cols:
            name, c = AXES[i], COLORS[AXES[i][-1]]
            fit = result.allan_fits[name]
            ax.loglog(tau, res.adev[:, i], color=c, lw=1.2, label=name)
            ax.fill_between(tau, res.lower[:, i], res.upper[:, i], color=c, alpha=0.15)
            ax.loglog(tau, fit.white_density / np.sqrt(tau), color=c, ls=":", lw=0.9)
            ax.plot([1.0], [fit.white_density], "o", color=c, ms=6)
            b_level = fit.bias_instability * BIAS_INSTABILITY_FACTOR
            ax.plot([fit.tau_min_s], [b_level], "s", color=c, ms=6)
            if fit.random_walk is not None:
                ax.loglog(
                    tau, fit.random_walk * np.sqrt(tau / 3), color=c, ls="--", lw=0.9
                )
                ax.plot([3.0], [fit.random_walk], "^", color=c, ms=6)
        ax.set_xlabel("averaging time τ (s)")
        ax.set_ylabel(f"Allan deviation ({UNITS[sensor]})")
        ax.set_title(f"{sensor}: ●N at τ=1 s, ■ minimum (0.664 B), ▲K at τ=3 s")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    _save(fig, path)
    return {
        "tau_s": tau.tolist(),
        "adev": res.adev.T.tolist(),
        "lower": res.lower.T.tolist(),
        "upper": res.upper.T.tolist(),
    }


def qq(result: NoiseCharacterization, data: np.ndarray, path: Path) -> dict[str, Any]:
    fig, axs = plt.subplots(2, 3, figsize=(12, 6))
    probs = (np.arange(1, 501) - 0.5) / 500
    theory = stats.norm.ppf(probs)
    out = {}
    for i, (ax, name) in enumerate(zip(axs.ravel(), AXES, strict=True)):
        st = result.axes[name]
        sample = np.quantile((data[:, i] - st.mean) / st.raw_std, probs)
        ax.plot(theory, sample, ".", ms=3, color=COLORS[name[-1]])
        ax.plot([-4, 4], [-4, 4], "k-", lw=0.8)
        ax.set_title(
            f"{name}  skew {st.skewness:.2f}, exc. kurt. {st.excess_kurtosis:.2f}"
        )
        ax.set_xlabel("Gaussian quantile")
        ax.set_ylabel("sample quantile (σ)")
        ax.grid(alpha=0.3)
        out[name] = {"theoretical": theory.tolist(), "sample": sample.tolist()}
    fig.suptitle("QQ plots against a Gaussian")
    _save(fig, path)
    return out


def write_figures(
    result: NoiseCharacterization, data: np.ndarray, block_size: int, out_dir: Path
) -> dict[str, Any]:
    """All PNGs into `out_dir`; returns the numbers behind each figure."""
    out_dir.mkdir(parents=True, exist_ok=True)
    numbers: dict[str, Any] = {}
    if len(result.block_means):
        numbers["bias_blocks"] = bias_blocks(
            result, block_size, out_dir / "bias_blocks.png"
        )
    numbers["histograms"] = histograms(result, data, out_dir / "histograms.png")
    numbers["psd"] = psd(result, out_dir / "psd.png")
    if result.allan is not None:
        numbers["allan"] = allan(result, out_dir / "allan.png")
    numbers["qq"] = qq(result, data, out_dir / "qq.png")
    return numbers
