"""Exports of a characterization: device YAML, Kalibr imu.yaml, JSON, Markdown
report."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..datasets.atomic import write_text_atomic
from ..datasets.device import save_device
from ..datasets.imu_log import ImuLog
from .characterize import AXES, NoiseCharacterization, white_noise_views
from .export_vio import continuous_noise, kalibr_imu_yaml, one_value_note

FIGURES = (
    ("bias_blocks.png", "Bias over time (means of consecutive blocks)"),
    ("histograms.png", "Histograms with Gaussian fits"),
    ("psd.png", "Welch power spectral density"),
    ("allan.png", "Overlapping Allan deviation with fitted N, B, K"),
    ("qq.png", "QQ plots"),
)


KALIBR_DEFAULT_TOPIC = "/imu0"


def kalibr_yaml(result: NoiseCharacterization, topic: str | None = None) -> str:
    """Kalibr `imu.yaml` (one value per sensor: the largest axis, said in a comment;
    device.yaml keeps the per-axis values; a random walk the Allan analysis could
    not bound stays 0). `rostopic` is the topic the log was read from (a bag's),
    else /imu0: Kalibr finds the IMU in its bag by it."""
    model = result.noise_model("kalibr")
    noise = continuous_noise(model, require_walk=False)
    lines = [
        "Kalibr imu.yaml, written by mobivio imu characterize",
        "Continuous time: noise densities (m/s^2/sqrt(Hz), rad/s/sqrt(Hz)), bias"
        " random walks (m/s^3/sqrt(Hz), rad/s^2/sqrt(Hz))",
        *one_value_note(noise, "Kalibr", "device.yaml"),
    ]
    return "".join(f"# {line}\n" for line in lines) + yaml.safe_dump(
        kalibr_imu_yaml(noise, topic or KALIBR_DEFAULT_TOPIC)
    )


def summary_numbers(log: ImuLog, result: NoiseCharacterization) -> dict[str, Any]:
    """Every number of the report, JSON-ready (no NaN: missing values are null)."""

    def clean(v: Any) -> Any:
        if isinstance(v, float) and not np.isfinite(v):
            return None
        if isinstance(v, np.ndarray):
            return clean(v.tolist())
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, np.floating):
            return clean(float(v))
        return v

    fits = {
        k: {
            "white_density": f.white_density,
            "white_tau_range_s": f.white_tau_range_s,
            "bias_instability": f.bias_instability,
            "tau_min_s": f.tau_min_s,
            "random_walk": f.random_walk,
            "random_walk_tau_range_s": f.random_walk_tau_range_s,
        }
        for k, f in result.allan_fits.items()
    }
    return clean(
        {
            "log": str(log.path),
            "format": log.format.value,
            "units": log.units,
            "timing": {
                "rate_hz": result.timing.rate_hz,
                "mean_rate_hz": result.timing.mean_rate_hz,
                "duration_s": result.timing.duration_s,
                "num_samples": result.timing.num_samples,
                "jitter_s": result.timing.jitter_s,
                "gaps": result.timing.gaps,
                "duplicates_dropped": log.num_duplicates_dropped,
                "timestamps_synthesized": log.timestamps_synthesized,
            },
            "analysed_segment": result.segment,
            "gravity_axis": result.gravity_axis,
            "gravity_removed": result.gravity_removed,
            "axes": {k: vars(v) for k, v in result.axes.items()},
            "A": np.diag(np.diag(result.covariance_accel)),
            "Omega": np.diag(np.diag(result.covariance_gyro)),
            "covariance_accel": result.covariance_accel,
            "covariance_gyro": result.covariance_gyro,
            "white_noise_density_views": dict(
                zip(AXES, white_noise_views(result).tolist(), strict=True)
            ),
            "allan_fits": fits,
            "suggested_lag_s": result.suggested_lag_s(),
            "warnings": result.warnings,
            "limitations": result.limitations,
        }
    )


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _matrix(m: np.ndarray) -> list[str]:
    return [_row([f"{x:.3e}" for x in r]) for r in m]


def _correlation(cov: np.ndarray) -> np.ndarray:
    d = np.sqrt(np.diag(cov))
    return cov / np.outer(d, d)


def report_markdown(
    log: ImuLog, result: NoiseCharacterization, figures: set[str]
) -> str:
    """The report: the study's Table 1 layout first, then everything else."""
    t = result.timing
    ax = result.axes
    lines = [
        f"# IMU noise characterization: `{log.path.name}`",
        "",
        f"- Format: {log.format.value} ({log.units}); {t.num_samples} samples over "
        f"{t.duration_s:.1f} s ({t.duration_s / 60:.1f} min)",
        f"- Rate: **{t.rate_hz:.4f} Hz** (mean interval without gaps); overall "
        f"{t.mean_rate_hz:.4f} Hz; jitter {t.jitter_s * 1e3:.3f} ms; "
        f"{len(t.gaps)} gap(s); {log.num_duplicates_dropped} duplicate timestamp(s)"
        " dropped",
        "- Gravity: "
        + (
            "removed from the stream (mean |accel| < 0.5 m/s²)"
            if result.gravity_removed
            else f"on {result.gravity_axis or 'several axes'}; constant offsets and"
            " bias drift are removed before the noise figures"
        ),
        "",
        "## Table 1: per-sample standard deviations",
        "",
        "White noise with the bias drift removed (residual about a "
        "moving average); the study's plain std of the readings in brackets.",
        "",
        _row(["sensor", "x", "y", "z", "unit"]),
        _row(["---"] * 5),
    ]
    for sensor, unit in (("accel", "m/s²"), ("gyro", "rad/s")):
        cells = [
            f"{ax[f'{sensor}_{c}'].white_std:.4g} ({ax[f'{sensor}_{c}'].raw_std:.4g})"
            for c in "xyz"
        ]
        lines.append(
            _row(["accelerometer" if sensor == "accel" else "gyroscope", *cells, unit])
        )
    lines += ["", "**A** = diag(σ_acc²) (m/s²)², **Ω** = diag(σ_gyro²) (rad/s)²:", ""]
    for name, cov in (("A", result.covariance_accel), ("Ω", result.covariance_gyro)):
        lines += [
            f"{name}:",
            "",
            _row(["", "", ""]),
            _row(["---"] * 3),
            *_matrix(np.diag(np.diag(cov))),
            "",
        ]
    lines += [
        "## Full covariance and cross-axis correlation (tests the diagonal assumption)",
        "",
    ]
    for name, cov in (
        ("accelerometer", result.covariance_accel),
        ("gyroscope", result.covariance_gyro),
    ):
        corr = _correlation(cov)
        off = np.abs(corr[~np.eye(3, dtype=bool)]).max()
        lines += [
            f"{name} covariance:",
            "",
            _row(["", "", ""]),
            _row(["---"] * 3),
            *_matrix(cov),
            "",
            f"{name} correlation (max |off-diagonal| = {off:.3f}):",
            "",
            _row(["", "", ""]),
            _row(["---"] * 3),
            *[_row([f"{x:+.3f}" for x in r]) for r in corr],
            "",
        ]
    views = white_noise_views(result)
    lines += [
        "## White-noise density, three ways (unit/√Hz)",
        "",
        _row(["axis", "σ_d/√f", "√(S/2) Welch", "Allan N (τ=1 s)"]),
        _row(["---"] * 4),
        *[
            _row([a, *(f"{v:.4g}" if np.isfinite(v) else "–" for v in row)])
            for a, row in zip(AXES, views, strict=True)
        ],
        "",
    ]
    if result.allan_fits:
        lines += [
            "## Allan deviation fits",
            "",
            _row(
                [
                    "axis",
                    "N (unit/√Hz)",
                    "τ range (s)",
                    "B (unit)",
                    "τ at minimum (s)",
                    "K (unit/s/√Hz)",
                    "τ range (s)",
                ]
            ),
            _row(["---"] * 7),
        ]
        for a, f in result.allan_fits.items():
            k = f"{f.random_walk:.3g}" if f.random_walk is not None else "not resolved"
            kr = (
                f"{f.random_walk_tau_range_s[0]:.3g}–{f.random_walk_tau_range_s[1]:.3g}"
                if f.random_walk_tau_range_s
                else "–"
            )
            lines.append(
                _row(
                    [
                        a,
                        f"{f.white_density:.4g}",
                        f"{f.white_tau_range_s[0]:.3g}–{f.white_tau_range_s[1]:.3g}",
                        f"{f.bias_instability:.3g}",
                        f"{f.tau_min_s:.3g}",
                        k,
                        kr,
                    ]
                )
            )
        lag = result.suggested_lag_s()
        lines += [
            "",
            f"Suggested smoother window: **{lag:.3g} s** — the shortest averaging time"
            " at which an "
            "Allan curve stops falling; beyond it bias drift dominates, so inertial"
            " data should be "
            "trusted only over shorter windows (written to the device file as"
            " `suggested_lag_s`).",
            "",
        ]
    lines += [
        "## Distribution, whiteness and quantization",
        "",
        _row(
            [
                "axis",
                "skew",
                "exc. kurtosis",
                "D'Agostino p",
                "Anderson A² (p)",
                "Shapiro p (n≤5000)",
                "Ljung–Box Q (p)",
                "max |ρ| (band)",
                "LSB",
            ]
        ),
        _row(["---"] * 9),
    ]
    for a, s in ax.items():
        lsb = (
            f"{s.quantization_step:.3g} ({s.quantization_step / s.white_std:.2f} σ)"
            if s.quantization_step
            else "continuous"
        )
        lines.append(
            _row(
                [
                    a,
                    f"{s.skewness:+.3f}",
                    f"{s.excess_kurtosis:+.3f}",
                    f"{s.dagostino_p:.3g}",
                    f"{s.anderson_stat:.3g} ({s.anderson_p:.3g})",
                    f"{s.shapiro_p:.3g}",
                    f"{s.ljung_box_q:.1f} ({s.ljung_box_p:.3g})",
                    f"{s.max_abs_autocorr:.4f} ({s.autocorr_band:.4f})",
                    lsb,
                ]
            )
        )
    lines += [
        "",
        "Effect sizes (skew, kurtosis, |ρ|) matter more than p-values on long logs:"
        " with 10⁶"
        " samples "
        "a negligible deviation is 'significant'.",
        "",
    ]
    if result.warnings or result.limitations:
        lines += ["## Warnings and limitations", ""] + [
            f"- ⚠ {w}" for w in result.warnings
        ]
        lines += [f"- {w}" for w in result.limitations] + [""]
    present = [(f, c) for f, c in FIGURES if f in figures]
    if present:
        lines += ["## Figures", ""] + [
            f"### {c}\n\n![{c}](figures/{f})\n" for f, c in present
        ]
    return "\n".join(lines) + "\n"


def write_outputs(
    out_dir: Path,
    log: ImuLog,
    result: NoiseCharacterization,
    figure_numbers: dict,
    name: str,
) -> None:
    """device.yaml, imu.yaml, characterization.json, figures.json, report.md into
    out_dir."""
    figures = {p.name for p in (out_dir / "figures").glob("*.png")}
    save_device(
        out_dir / "device.yaml",
        result.noise_model(name),
        header=f"Written by mobivio imu characterize from {log.path.name}\n"
        "Per-sample sigmas are white noise with bias drift removed; covariances full.",
    )
    write_text_atomic(out_dir / "imu.yaml", kalibr_yaml(result, log.topic))
    write_text_atomic(
        out_dir / "characterization.json",
        json.dumps(summary_numbers(log, result), indent=1),
    )
    write_text_atomic(out_dir / "figures.json", json.dumps(figure_numbers))
    write_text_atomic(out_dir / "report.md", report_markdown(log, result, figures))
