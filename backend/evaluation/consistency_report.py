"""`mobivio imu consistency` outputs: consistency.json, the NEES figure, report.md."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import chi2

from .consistency import (
    COVERAGE,
    ConsistencyConfig,
    WindowNees,
    mean_nees_band,
    verdict,
)

DOF = {"position": 3, "rotation": 3, "pose": 6}


def window_summary(w: WindowNees, inflation: float = 1.0) -> dict[str, Any]:
    """One consistency.json entry: mean NEES, its two-sided band and verdict (for
    n_eff independent windows, ground-truth error included) and the chi^2 coverage
    of one length."""
    n_eff = w.n_eff
    out: dict[str, Any] = {"window_s": w.length_s, "n": len(w.error), "n_eff": n_eff}
    nees = w.nees(inflation)
    for c, (name, dof) in enumerate(DOF.items()):
        band = mean_nees_band(dof, n_eff)
        out[f"band_9973_mean_nees_{name}"] = list(band)
        out[f"verdict_{name}"] = verdict(float(nees[:, c].mean()), band)
    for tag, use_gt in (("", True), ("_imu_only", False)):
        nees = w.nees(inflation, use_gt)
        for c, (name, dof) in enumerate(DOF.items()):
            out[f"mean_nees_{name}{tag}"] = float(nees[:, c].mean())
            if name != "pose" or not tag:
                out[f"median_nees_{name}{tag}"] = float(np.median(nees[:, c]))
            inside = nees[:, c] < chi2.ppf(COVERAGE, dof)
            out[f"coverage_9973_{name}{tag}"] = float(inside.mean())
    out["median_position_error_m"] = float(
        np.median(np.linalg.norm(w.error[:, 3:], axis=1))
    )
    out["median_rotation_error_rad"] = float(
        np.median(np.linalg.norm(w.error[:, :3], axis=1))
    )
    return out


def consistency_numbers(
    windows: list[WindowNees],
    conf: ConsistencyConfig,
    recommended: float,
    meta: dict[str, Any],
) -> dict[str, Any]:
    """Everything consistency.json holds."""
    return {
        **meta,
        "recommended_inflation": recommended,
        "recommended_inflation_rule": (
            "factor on every IMU sigma that centres the mean position and rotation"
            f" NEES of the windows up to {conf.short_window_s:g} s on 3 (largest"
            " 3 r, smallest 3 / r; ground-truth error included); below 1 when the"
            " model is underconfident"
        ),
        "verdict_rule": (
            "per window length and block: consistent when the mean NEES is inside"
            " the central 99.73 % chi^2 band of the mean of n_eff independent"
            " windows (n_eff * mean ~ chi^2(n_eff * dof); n_eff = the most windows"
            " that do not overlap), overconfident above it, underconfident below"
        ),
        "ground_truth_error": {
            "position_sigma_m": conf.gt_position_sigma_m,
            "velocity_sigma_m_s": conf.gt_velocity_sigma_m_s,
            "attitude_sigma_rad": conf.gt_attitude_sigma_rad,
            "gyro_bias_sigma_rad_s": conf.gt_gyro_bias_sigma_rad_s,
            "accel_bias_sigma_m_s2": conf.gt_accel_bias_sigma_m_s2,
        },
        "windows": [window_summary(w) for w in windows],
    }


def write_figure(windows: list[WindowNees], title: str, path: Path) -> None:
    """Mean and per-window NEES against window length, with chi^2 bands."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lengths = np.array([w.length_s for w in windows])
    fig, axs = plt.subplots(1, 3, figsize=(14, 4.6), sharex=True)
    for c, (ax, (name, dof)) in enumerate(zip(axs, DOF.items(), strict=True)):
        lo, hi = chi2.ppf([(1 - COVERAGE) / 2, (1 + COVERAGE) / 2], dof)
        ax.axhspan(
            lo, hi, color="tab:green", alpha=0.12, label="χ² 99.73 % (one window)"
        )
        bands = np.array([mean_nees_band(dof, w.n_eff) for w in windows])
        ax.fill_between(
            lengths,
            bands[:, 0],
            bands[:, 1],
            color="tab:green",
            alpha=0.35,
            label="χ² 99.73 % (mean of n_eff independent windows)",
        )
        ax.axhline(dof, color="tab:green", lw=1)
        for tag, use_gt, colour in (
            ("IMU noise only", False, "tab:red"),
            ("IMU + ground-truth error", True, "tab:blue"),
        ):
            nees = [w.nees(use_gt=use_gt)[:, c] for w in windows]
            for L, v in zip(lengths, nees, strict=True):
                ax.scatter(np.full(len(v), L), v, s=4, color=colour, alpha=0.25)
            ax.plot(
                lengths,
                [v.mean() for v in nees],
                "o-",
                color=colour,
                label=f"mean, {tag}",
            )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xticks(lengths, [f"{v:g}" for v in lengths])
        ax.minorticks_off()
        ax.set_xlabel("preintegration window (s)")
        ax.set_ylabel(f"NEES, {name} ({dof} dof)")
        ax.grid(alpha=0.3, which="both")
    axs[0].legend(fontsize=7, loc="upper left")
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report_markdown(numbers: dict[str, Any]) -> str:
    """report.md: the table of consistency.json and how to read it."""
    g = numbers["ground_truth_error"]
    lines = [
        f"# IMU noise consistency: {numbers['sequence']}",
        "",
        f"- Noise model: {numbers['device']} x {numbers['inflation']:g}",
        f"- Windows start every {numbers['spacing_s']:g} s over the flight, from the"
        " ground-truth state with the ground-truth biases; GTSAM preintegration,"
        f" {numbers['substeps']} sub-steps per IMU interval.",
        "- NEES = squared Mahalanobis error against the preintegration covariance;"
        " chi^2 mean 3 (position, rotation) or 6 (pose) when the model is right."
        f" Verdict ({numbers['verdict_rule']}): overconfident = sigmas too small,"
        " underconfident = too large. Windows that overlap are not independent:"
        " n_eff < n for windows longer than the spacing.",
        "- Ground-truth error added to the covariance: position"
        f" {g['position_sigma_m']:g} m, velocity {g['velocity_sigma_m_s']:g} m/s,"
        f" attitude {g['attitude_sigma_rad']:g} rad, biases"
        f" {g['gyro_bias_sigma_rad_s']:g} rad/s,"
        f' {g["accel_bias_sigma_m_s2"]:g} m/s^2 ("IMU only": without it).',
        f"- **Recommended inflation: {numbers['recommended_inflation']:.3g}**"
        f" ({numbers['recommended_inflation_rule']}).",
        "",
        "| window (s) | n | n_eff | mean NEES position [band] | rotation [band] |"
        " pose (6) [band] |"
        " inside 99.73 % position | rotation | IMU only: mean NEES position |"
        " rotation |"
        " median error position (m) | rotation (rad) |",
        "| --- " * 12 + "|",
    ]

    def cell(w: dict[str, Any], name: str) -> str:
        lo, hi = w[f"band_9973_mean_nees_{name}"]
        return (
            f"{w[f'mean_nees_{name}']:.3g} [{lo:.3g}, {hi:.3g}] {w[f'verdict_{name}']}"
        )

    for w in numbers["windows"]:
        lines.append(
            f"| {w['window_s']:g} | {w['n']} | {w['n_eff']} |"
            f" {cell(w, 'position')} | {cell(w, 'rotation')} | {cell(w, 'pose')} |"
            f" {100 * w['coverage_9973_position']:.0f} % |"
            f" {100 * w['coverage_9973_rotation']:.0f} % |"
            f" {w['mean_nees_position_imu_only']:.3g} |"
            f" {w['mean_nees_rotation_imu_only']:.3g} |"
            f" {w['median_position_error_m']:.2g} |"
            f" {w['median_rotation_error_rad']:.2g} |"
        )
    lines += ["", "![NEES against window length](figures/consistency.png)", ""]
    return "\n".join(lines)


def write_consistency(
    out_dir: Path, windows: list[WindowNees], numbers: dict[str, Any]
) -> None:
    """Write consistency.json, figures/consistency.png and report.md into out_dir."""
    (out_dir / "consistency.json").write_text(json.dumps(numbers, indent=2) + "\n")
    title = (
        f"{numbers['sequence']}: preintegration NEES, {numbers['device']}"
        f" x {numbers['inflation']:g} ({numbers['windows'][0]['n']} windows per length,"
        " ground-truth biases)"
    )
    write_figure(windows, title, out_dir / "figures" / "consistency.png")
    (out_dir / "report.md").write_text(report_markdown(numbers))
