"""Outputs of `imu characterize SEQUENCE`: device.yaml, imu.yaml (Kalibr),
characterization.json, report.md and figures/ (the static figures of the rest
segment in figures/rest/)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from frontend.config import to_dict
from frontend.datasets.atomic import atomic_dir, write_text_atomic
from frontend.datasets.device import save_device
from frontend.imu_noise.export import KALIBR_DEFAULT_TOPIC
from frontend.imu_noise.export_vio import (
    continuous_noise,
    kalibr_imu_yaml,
)
from frontend.imu_noise.figures import write_figures
from frontend.noise import ImuNoiseModel

from .motion_characterize import MotionCharacterization
from .motion_figures import UNITS, densities, density_figure, nees_figure
from .noise_estimation import WALK, WHITE, VarianceFit

WALK_UNITS = {"accel": "m/s³/√Hz", "gyro": "rad/s²/√Hz"}


def _walks(noise: ImuNoiseModel) -> np.ndarray:
    return np.r_[noise.accel_random_walk, noise.gyro_random_walk]


def _fit_numbers(fit: VarianceFit) -> dict[str, Any]:
    ci = fit.interval()
    return {
        name: {
            "value": float(fit.density[k]),
            "ci95": [float(ci[k, 0]), float(ci[k, 1])],
            "relative_error": float(fit.relative_error()[k]),
        }
        for k, name in enumerate(fit.names)
    } | {
        "num_windows": fit.num_windows,
        "num_clusters": fit.num_clusters,
        "converged": fit.converged,
    }


def numbers(found: MotionCharacterization) -> dict[str, Any]:
    """Everything the report states, for characterization.json."""
    est = found.estimate
    t0 = float(found.sequence.imu.timestamps[0])
    out: dict[str, Any] = {
        "sequence": found.sequence.name,
        "trajectory": found.trajectory_source,
        "base_model": est.base.name,
        "flight_s": [est.flight[0] - t0, est.flight[1] - t0],
        "estimate_blocks_s": [[a - t0, b - t0] for a, b in est.estimate_blocks],
        "check_blocks_s": [[a - t0, b - t0] for a, b in est.check_blocks],
        "white_noise_density": _fit_numbers(est.white),
        "white_per_window_length": {
            f"{L:g}": dict(
                zip(est.white.names, map(float, f.density), strict=True),
            )
            for L, f in est.per_length.items()
        },
        "random_walk": None if est.walk is None else _fit_numbers(est.walk),
        "held_out_check": [
            {
                "window_s": c.length_s,
                "num_windows": c.num_windows,
                "n_eff": c.n_eff,
                "mean_nees_position": c.mean_nees[0],
                "mean_nees_rotation": c.mean_nees[1],
                "band_9973_mean_nees": list(c.band),
                "verdict_position": c.verdicts[0],
                "verdict_rotation": c.verdicts[1],
            }
            for c in est.checks
        ],
        "trusted_windows_s": list(est.trusted_windows_s),
        "config": to_dict(found.config),
    }
    if found.rest is not None:
        r = found.rest
        out["rest"] = {
            "interval_s": [r.interval[0] - t0, r.interval[1] - t0],
            "density_per_sample": dict(
                zip(WHITE, map(float, r.density_per_sample), strict=True)
            ),
            f"density_allan_at_{r.tau_s:g}_s": dict(
                zip(WHITE, map(float, r.density_at_tau), strict=True)
            ),
            "motion_over_rest_per_sample": dict(
                zip(
                    WHITE,
                    map(float, est.white.density / r.density_per_sample),
                    strict=True,
                )
            ),
            "motion_over_rest_at_tau": dict(
                zip(
                    WHITE, map(float, est.white.density / r.density_at_tau), strict=True
                )
            ),
        }
    if found.spectrum is not None:
        out["spectrum_floor"] = found.spectrum.summary()
    if found.reference is not None:
        out["reference"] = {
            "name": found.reference.name,
            "motion_over_reference": dict(
                zip(
                    WHITE,
                    map(float, est.white.density / densities(found.reference)),
                    strict=True,
                )
            ),
        }
    return out


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def report_markdown(found: MotionCharacterization, nums: dict[str, Any]) -> str:
    """report.md: the model, its intervals, the check, the rest comparison."""
    est = found.estimate
    w, ci = est.white, est.white.interval()
    lines = [
        f"# IMU noise from motion: {found.sequence.name}",
        "",
        f"Trajectory: {found.trajectory_source}. Flight {nums['flight_s'][0]:.1f}-"
        f"{nums['flight_s'][1]:.1f} s, cut into blocks of"
        f" {found.config.motion.block_s:g} s: {len(est.estimate_blocks)} estimated"
        f" on, {len(est.check_blocks)} held"
        " out. Start of the fit and fallback: "
        f"{est.base.name}.",
        "",
        *(
            []
            if found.trajectory_source == "ground truth"
            else [
                "⚠ Along the VIO's own estimate the residuals are shrunk by the"
                " smoother's fusion of this same IMU (their covariance is the noise's"
                " minus the smoother's relative-state covariance, which a run folder"
                " does not hold), so the densities are biased low and the intervals do"
                " not cover it: measured 0.19-0.55x the truth with pose information of"
                " 1 cm / 5 mrad per 0.1 s keyframe, 0.62-1.06x with 1 mm / 0.3 mrad"
                " (scripts/bench_noise_smoother_shrink.py; with the smoother's joint"
                " covariance the bias is removed, backend/evaluation/"
                "smoother_shrinkage.py). Prefer ground truth; read these as lower"
                " bounds.",
                "",
            ]
        ),
        "## White-noise densities (95 % confidence intervals, clustered sandwich)",
        "",
        _row(
            ["axis", "from motion", "95 % CI", "rel. error"]
            + [f"{L:g} s alone" for L in est.per_length]
            + (
                ["rest per-sample", f"rest Allan {found.rest.tau_s:g} s"]
                if found.rest is not None
                else []
            )
            + (["spectrum floor"] if found.spectrum is not None else [])
            + ["base"]
            + (["reference"] if found.reference is not None else [])
        ),
        _row(
            ["---"]
            * (
                5
                + len(est.per_length)
                + (2 if found.rest is not None else 0)
                + (1 if found.spectrum is not None else 0)
                + (1 if found.reference is not None else 0)
            )
        ),
    ]
    for k, name in enumerate(WHITE):
        cells = [
            name,
            f"{w.density[k]:.4g}",
            f"[{ci[k, 0]:.4g}, {ci[k, 1]:.4g}]",
            f"{w.relative_error()[k]:.0%}",
        ]
        cells += [f"{f.density[k]:.4g}" for f in est.per_length.values()]
        if found.rest is not None:
            cells += [
                f"{found.rest.density_per_sample[k]:.4g}",
                f"{found.rest.density_at_tau[k]:.4g}",
            ]
        if found.spectrum is not None:
            cells.append(f"{found.spectrum.density[k]:.4g}")
        cells.append(f"{densities(est.base)[k]:.4g}")
        if found.reference is not None:
            cells.append(f"{densities(found.reference)[k]:.4g}")
        lines.append(_row(cells))
    lines += ["", f"Units: {UNITS['accel']} (accel), {UNITS['gyro']} (gyro).", ""]
    if found.spectrum is not None:
        lo, hi = found.spectrum.band_hz
        lines += [
            "Spectrum floor: the white level of the IMU's own spectrum over the flight"
            f" ({lo:.3g}-{hi:.3g} Hz, vibration included), what"
            " `--set noise.adapt=true` gives a run (frontend/imu_noise/in_motion.py)."
            " It sees every frequency's power per sample; the windows above see what"
            " survives 0.25-0.5 s of integration, so on a vibrating device it reads"
            " higher.",
            "",
        ]
    if est.walk is not None:
        wk, wci = est.walk, est.walk.interval()
        lines += [
            "## Bias random walks (95 % CI)",
            "",
            "No independent reference exists for these on a recording of this length"
            " (a static log would need hours); they absorb whatever grows faster than"
            " white noise over the long windows (bias motion, the trajectory's own"
            " slow errors).",
            "",
            _row(["axis", "from motion", "95 % CI", "rel. error", "base"]),
            _row(["---"] * 5),
        ]
        for k, name in enumerate(WALK):
            lines.append(
                _row(
                    [
                        name,
                        f"{wk.density[k]:.4g}",
                        f"[{wci[k, 0]:.4g}, {wci[k, 1]:.4g}]",
                        f"{wk.relative_error()[k]:.0%}",
                        f"{_walks(est.base)[k]:.4g}",
                    ]
                )
            )
        lines += ["", f"Units: {WALK_UNITS['accel']}, {WALK_UNITS['gyro']}.", ""]
    lines += [
        "## Held-out consistency (windows not used to estimate)",
        "",
        "Mean NEES of each window length against the 99.73 % band of the mean of its"
        " n_eff independent windows (`imu consistency`'s band and verdict, the"
        " covariance with the estimated random walks: the computation of `mobivio"
        " imu consistency SEQUENCE --device device.yaml --set"
        " consistency.random_walk=true`,"
        " which takes every flight window, estimated-on ones included).",
        "",
        _row(["window", "windows", "n_eff", "position", "rotation", "band", "verdict"]),
        _row(["---"] * 7),
    ]
    for c in est.checks:
        lines.append(
            _row(
                [
                    f"{c.length_s:g} s",
                    str(c.num_windows),
                    str(c.n_eff),
                    f"{c.mean_nees[0]:.3g}",
                    f"{c.mean_nees[1]:.3g}",
                    f"[{c.band[0]:.3g}, {c.band[1]:.3g}]",
                    " / ".join(c.verdicts),
                ]
            )
        )
    trusted = ", ".join(f"{x:g}" for x in est.trusted_windows_s) or "none"
    lines += [
        "",
        f"**Trusted window lengths** (consistent in position and rotation):"
        f" {trusted} s.",
        "",
    ]
    if found.rest is not None:
        r = found.rest
        lines += [
            "## The rest inside the recording (the study's procedure)",
            "",
            f"{nums['rest']['interval_s'][0]:.2f}-{nums['rest']['interval_s'][1]:.2f} s"
            f" ({len(r.log.samples)} samples, speed below"
            f" {found.config.rest_max_speed_m_s:g} m/s): per-sample sigma with the"
            " drift removed, as `imu characterize LOG` (figures in figures/rest/,"
            " model in device_rest.yaml with the random walks from motion). The"
            " per-sample sigma counts every frequency up to Nyquist; the windows see"
            " the noise below ~1/L, which the rest's Allan deviation at"
            f" {r.tau_s:g} s measures.",
            "",
            _row(
                [
                    "axis",
                    "motion / rest per-sample",
                    f"motion / rest Allan {r.tau_s:g} s",
                ]
            ),
            _row(["---"] * 3),
        ]
        for k, name in enumerate(WHITE):
            lines.append(
                _row(
                    [
                        name,
                        f"{w.density[k] / r.density_per_sample[k]:.2f}",
                        f"{w.density[k] / r.density_at_tau[k]:.2f}",
                    ]
                )
            )
        lines.append("")
    else:
        lines += [
            "No rest segment found (no stretch of"
            f" {found.config.rest_min_s:g} s below"
            f" {found.config.rest_max_speed_m_s:g} m/s).",
            "",
        ]
    if found.reference is not None:
        ratio = est.white.density / densities(found.reference)
        lines += [
            f"## Against {found.reference.name}",
            "",
            "motion / reference: "
            + ", ".join(f"{n} {x:.2f}" for n, x in zip(WHITE, ratio, strict=True)),
            "",
        ]
    lines += [
        "## Figures",
        "",
        "![densities](figures/noise_from_motion.png)",
        "",
        "![held-out NEES](figures/held_out_nees.png)",
        "",
    ]
    return "\n".join(lines) + "\n"


def kalibr_text(model: ImuNoiseModel) -> str:
    """Kalibr imu.yaml of the estimated model (one value per sensor)."""
    noise = continuous_noise(model, require_walk=False)
    head = (
        "# Kalibr imu.yaml, written by mobivio imu characterize (noise from motion)\n"
    )
    return head + yaml.safe_dump(kalibr_imu_yaml(noise, KALIBR_DEFAULT_TOPIC))


def write_motion(found: MotionCharacterization, out_dir: Path) -> Path:
    """The output folder, atomically."""
    est = found.estimate
    nums = numbers(found)
    with atomic_dir(Path(out_dir)) as tmp:
        fig_dir = tmp / "figures"
        fig_dir.mkdir()
        density_figure(found, fig_dir / "noise_from_motion.png")
        nees_figure(found, fig_dir / "held_out_nees.png")
        trusted = ", ".join(f"{x:g}" for x in est.trusted_windows_s) or "none"
        save_device(
            tmp / "device.yaml",
            est.model,
            header=f"Written by mobivio imu characterize from {found.sequence.root}"
            f" (noise from motion along {found.trajectory_source})\n"
            "White noise from windows of "
            + ", ".join(f"{x:g}" for x in found.config.motion.white_windows_s)
            + " s, random walks from "
            + (", ".join(f"{x:g}" for x in found.config.motion.walk_windows_s) or "-")
            + f" s; trusted (held-out NEES) at {trusted} s.\n"
            "95 % intervals in characterization.json and report.md.",
        )
        if found.rest is not None:
            r = found.rest
            a, b = r.result.segment
            signals = np.hstack([r.log.samples.gyro, r.log.samples.accel])[a:b]
            rest_figures = write_figures(
                r.result, signals, found.config.static.block_size, fig_dir / "rest"
            )
            nums["rest"]["figures"] = sorted(rest_figures)
            save_device(
                tmp / "device_rest.yaml",
                r.noise_model(est.model, f"{found.sequence.name} at rest"),
                header="The study's procedure on the rest segment of the recording;"
                " random walks from motion.",
            )
        write_text_atomic(tmp / "imu.yaml", kalibr_text(est.model))
        write_text_atomic(tmp / "characterization.json", json.dumps(nums, indent=1))
        write_text_atomic(tmp / "report.md", report_markdown(found, nums))
    return Path(out_dir)
