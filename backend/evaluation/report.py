"""Figures and the Markdown report of a run."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from frontend.datasets.atomic import write_text_atomic  # noqa: E402
from frontend.types import Sequence  # noqa: E402

from ..vio.pipeline import RunResult  # noqa: E402
from .metrics import Alignment, UndefinedMetric, ate  # noqa: E402
from .run_metrics import (  # noqa: E402
    AteMetrics,
    CalibrationMetrics,
    CameraTimingMetrics,
    NoiseMetrics,
    RunMetrics,
)


def _tracked(metrics: RunMetrics) -> str:
    """' (N tracked)' when the frontend skipped frames (slow motion)."""
    n = metrics.tracked_frames
    return "" if n == metrics.num_frames else f" ({n} tracked)"


def _camera_line(cam: CameraTimingMetrics) -> str:
    """What the run did about the camera: clock offset, rolling shutter, exposure."""
    td = f"{1e3 * cam.td_s:.1f} ms" + (
        " (estimated)" if cam.td_estimated else " (fixed)"
    )
    readout = cam.readout_s or 0.0
    stamp = str(cam.rolling_shutter_stamp).replace("_", " ")
    shutter = (
        f"rolling, {1e3 * readout:.1f} ms readout, {stamp} stamps"
        if readout
        else "global"
    )
    if cam.td_at_bound_keyframes:
        td += (
            f" - **at its bound on {cam.td_at_bound_keyframes} keyframes**"
            " (timing.td_max_offset_s from the prior: check timing.td_s)"
        )
    changes = cam.exposure_changes
    lo, hi = cam.exposure_gain_range
    exposure = (
        f"compensated on {changes} frames (gain {lo:.2f}-{hi:.2f} of the first)"
        if changes
        else "steady"
    )
    return f"- Camera: td {td}; shutter {shutter}; exposure {exposure}"


def _noise_line(noise: NoiseMetrics | None) -> str:
    """Which IMU noise the run used and where it came from."""
    if noise is None:
        return "- IMU noise: not recorded"
    used = noise.used
    acc = ", ".join(f"{used[f'accel_{a}']:.3g}" for a in "xyz")
    gyr = ", ".join(f"{used[f'gyro_{a}']:.3g}" for a in "xyz")
    line = (
        f"- IMU noise: {noise.source}; white noise accel {acc} m/s^2/sqrt(Hz),"
        f" gyro {gyr} rad/s/sqrt(Hz)"
    )
    if noise.inflation != 1.0:
        line += f", x {noise.inflation:g} (noise.inflation)"
    if noise.adapted and noise.estimate is not None:
        stated = noise.stated
        ratio = [used[k] / stated[k] for k in used]
        lo, hi = noise.estimate.band_hz
        line += (
            f" (estimated / stated: {min(ratio):.2g}-{max(ratio):.2g}x; band"
            f" {lo:.3g}-{hi:.3g} Hz)"
        )
    elif noise.adapt_failed:
        line += f" ({noise.adapt_failed})"
    return line


def _calibration_line(calib: CalibrationMetrics | None) -> str:
    """What the run did about the written calibration (`calibration.refine`)."""
    if calib is None:
        return "- Calibration: as written"

    def seen(observed: bool | None) -> str:
        if observed is None:
            return ""
        return " observed" if observed else " not observed (the prior set it)"

    parts = [f"rotation moved {calib.rotation_change_deg:.2f} deg"]
    if calib.rotation_sigma_deg is not None:
        parts[-1] += f" (sigma {max(calib.rotation_sigma_deg):.2f} deg,"
        parts[-1] += seen(calib.rotation_observed) + ")"
    move = 1e3 * float(np.linalg.norm(calib.translation_change_m))
    parts.append(f"translation moved {move:.1f} mm")
    if calib.translation_sigma_m is not None:
        parts[-1] += f" (sigma {1e3 * max(calib.translation_sigma_m):.1f} mm,"
        parts[-1] += seen(calib.translation_observed) + ")"
    if calib.intrinsics is not None:
        fx, fy, cx, cy = calib.intrinsics
        parts.append(f"intrinsics {fx:.1f} {fy:.1f} {cx:.1f} {cy:.1f}")
        if calib.intrinsics_sigma is not None:
            s = calib.intrinsics_sigma
            parts[-1] += (
                f" (sigma focal {max(s[:2]):.1f} px,{seen(calib.focal_observed)};"
                f" principal point {max(s[2:]):.1f} px,"
                f"{seen(calib.principal_point_observed)})"
            )
    return f"- Calibration: refined online ({calib.refine}): " + "; ".join(parts)


def plot_top_and_side(
    path: Path, series: list[tuple[str, np.ndarray, dict[str, Any]]]
) -> None:
    """Top (x-y) and side (x-z) views of trajectories: (label, (N, 3) metres, plot
    style)."""
    fig, axs = plt.subplots(1, 2, figsize=(12.5, 5))
    for ax, (i, j, title) in zip(
        axs, ((0, 1, "top view (x-y)"), (0, 2, "side view (x-z)")), strict=True
    ):
        for label, xyz, style in series:
            ax.plot(xyz[:, i], xyz[:, j], label=label, **style)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)" if j == 1 else "z (m)")
        ax.set_title(title)
        ax.axis("equal")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


GT_STYLE = {"color": "k", "lw": 1.5}
VIO_STYLE = {"color": "tab:red", "lw": 1.0}


def _error_figure(path: Path, t: np.ndarray, err: np.ndarray) -> None:
    fig, ax = plt.subplots(figsize=(10, 3.5))
    ax.plot(t - t[0], err * 100, "tab:red", lw=1)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("position error (cm)")
    ax.set_title("Absolute position error after SE(3) alignment")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _bias_figure(path: Path, seq: Sequence, result: RunResult) -> None:
    kf, gt = result.keyframes, seq.ground_truth
    assert kf.gyro_bias is not None and kf.accel_bias is not None
    fig, axs = plt.subplots(1, 2, figsize=(12, 4))
    t0 = kf.timestamps[0]
    for ax, name, est, ref, unit in (
        (
            axs[0],
            "gyroscope bias",
            kf.gyro_bias,
            None if gt is None else gt.gyro_bias,
            "rad/s",
        ),
        (
            axs[1],
            "accelerometer bias",
            kf.accel_bias,
            None if gt is None else gt.accel_bias,
            "m/s²",
        ),
    ):
        for c, colour in enumerate(("tab:red", "tab:green", "tab:blue")):
            ax.plot(
                kf.timestamps - t0,
                est[:, c],
                color=colour,
                lw=1.2,
                label=f"{'xyz'[c]} estimate",
            )
            if ref is not None and gt is not None:
                sel = (gt.timestamps >= kf.timestamps[0]) & (
                    gt.timestamps <= kf.timestamps[-1]
                )
                ax.plot(
                    gt.timestamps[sel] - t0,
                    ref[sel, c],
                    color=colour,
                    ls="--",
                    lw=1,
                    label=f"{'xyz'[c]} truth",
                )
        ax.set_xlabel("time (s)")
        ax.set_ylabel(unit)
        ax.set_title(name)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _segment_lines(metrics: RunMetrics) -> list[str]:
    """A warning when tracking was lost or the start was approximate, and the table
    of segments (each aligned on its own for its ATE)."""
    segs = metrics.segments
    lines = []
    approx = [g.id for g in segs if g.init_method == "moving_approximate"]
    if len(segs) > 1:
        lines += [
            f"> **Tracking was lost {len(segs) - 1} time(s)**: the run re-initialized"
            f" into {len(segs)} segments, {metrics.time_lost_s:.2f} s without an"
            " estimate. Positions and yaw of different segments are not tied: compare"
            " each segment on its own (table below).",
            "",
        ]
    if approx:
        lines += [
            f"> **Approximate start** in segment(s) {approx}: the visual-inertial"
            " alignment did not succeed (last resort; expect a poor start).",
            "",
        ]
    segment_ates = metrics.ate_segments or []
    by_id = {e.id: e for e in segment_ates}
    t0 = metrics.first_frame_t
    lines += [
        f"Start-up latency {metrics.startup_latency_s:.2f} s.",
        "",
        "| segment | initialization | start (s after the first frame) | end (s) |"
        " latency (s) | ended by |"
        " ATE (m) | % of path |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for g in segs:
        e = by_id.get(g.id)
        ate_m = _num(None if e is None else e.rmse_m, ".4f",
                     "-" if e is None else "undefined")  # fmt: skip
        pct = _num(None if e is None else e.rmse_percent_of_path, ".3f", "-")
        lines.append(
            f"| {g.id} | {g.init_method} | {g.start_t - t0:.2f}"
            f" | {g.end_t - t0:.2f}"
            f" | {g.latency_s:.2f} | {g.end_reason} | {ate_m} | {pct} |"
        )
    undefined = [
        f"segment {e.id}: {e.undefined_reason}"
        for e in segment_ates
        if e.undefined_reason
    ]
    if undefined:
        lines += ["", "ATE undefined for " + "; ".join(undefined) + "."]
    return lines + [""]


def _num(value: float | None, fmt: str, missing: str = "undefined") -> str:
    """A metric's number, or `missing` when it is null (see `undefined_reason`)."""
    return missing if value is None else format(value, fmt)


def _accuracy_lines(metrics: RunMetrics, m: AteMetrics) -> list[str]:
    """The accuracy section: SE(3) and 4-DoF ATE, keyframe estimates, RPE."""
    lines = [
        "## Accuracy (evo, SE(3) alignment; 4-DoF below)",
        "",
        "| ATE RMSE (m) | % of path | mean (m) | max (m) | rotation RMSE (deg) |"
        " path (m) |",
        "| --- | --- | --- | --- | --- | --- |",
        f"| {_num(m.rmse_m, '.4f')} | {_num(m.rmse_percent_of_path, '.3f')} |"
        f" {_num(m.mean_m, '.4f')} |"
        f" {_num(m.max_m, '.4f')} |"
        f" {_num(m.rot_rmse_deg, '.3f')} | {m.path_length_m:.2f} |",
        "",
    ]
    if m.undefined_reason:
        lines += [f"ATE undefined: {m.undefined_reason}.", ""]
    p = metrics.ate_posyaw
    if p is not None and (p.rmse_m is None or p.rmse_percent_of_path is None):
        reason = p.undefined_reason
        lines += [f"4-DoF (position + yaw) alignment: undefined ({reason}).", ""]
    elif p is not None:
        lines += [
            "4-DoF (position + yaw) alignment, the VIO convention:"
            f" ATE RMSE {p.rmse_m:.4f} m ({p.rmse_percent_of_path:.3f} % of"
            f" path), max {_num(p.max_m, '.4f')} m, rotation RMSE"
            f" {_num(p.rot_rmse_deg, '.3f')} deg.",
            "",
        ]
    kf = metrics.ate_keyframes or {}
    if kf:
        labels = {
            "causal": "causal (as first estimated)",
            "fixed_lag": "fixed-lag smoothed (as it left the window)",
            "batch": "batch (full smoothing)",
        }
        lines += [
            "Keyframe states on the same tracks:",
            "",
            "| keyframe estimate | ATE RMSE (m) | rotation RMSE (deg) |",
            "| --- | --- | --- |",
        ]
        lines += [
            f"| {labels[k]} | {_num(v.rmse_m, '.4f')} | {_num(v.rot_rmse_deg, '.3f')} |"
            for k, v in kf.items()
        ] + [""]
    rows = [(k, v) for k, v in (metrics.rpe or {}).items() if v is not None]
    if rows:
        lines += ["| RPE over | RMSE (m) | mean (m) |", "| --- | --- | --- |"]
        lines += [f"| {k} | {v['rmse']:.4f} | {v['mean']:.4f} |" for k, v in rows] + [
            ""
        ]
    return lines


def write_report(
    out_dir: Path, seq: Sequence, result: RunResult, metrics: RunMetrics
) -> None:
    figs = out_dir / "figures"
    figs.mkdir(exist_ok=True)
    gt = seq.ground_truth
    est = result.trajectory.positions
    gt_xyz = None
    error_figure = False
    if gt is not None:
        try:
            a = ate(gt, result.trajectory, Alignment.SE3, interpolate_reference=True)
        except UndefinedMetric:  # metrics.json says why; the estimate is shown
            pass
        else:
            est, gt_xyz = a.est_aligned.positions_xyz, a.ref.positions_xyz
            _error_figure(figs / "error.png", a.timestamps, a.errors_m)
            error_figure = True
    series = [] if gt_xyz is None else [("ground truth", gt_xyz, GT_STYLE)]
    series.append(
        ("VIO (SE(3)-aligned)" if gt_xyz is not None else "VIO", est, VIO_STYLE)
    )
    plot_top_and_side(figs / "trajectory.png", series)
    if result.keyframes.gyro_bias is not None:
        _bias_figure(figs / "biases.png", seq, result)
    t = metrics.timing
    lines = [
        f"# mobivio run: {seq.name}",
        "",
        f"- {metrics.num_frames} frames{_tracked(metrics)},"
        f" {metrics.num_keyframes} keyframes,"
        f" {metrics.num_landmarks} landmarks;"
        f" initialization: **{metrics.init_method}**; window {metrics.lag_s:.3g}"
        " s",
        f"- Time: {t.total_s:.1f} s for {t.sequence_s:.1f} s of data (real-time"
        " factor"
        f" {t.real_time_factor:.2f});"
        f" frontend {t.frontend_ms_per_frame:.1f} ms/frame; smoother update p50"
        f" {t.update_ms_p50:.1f} ms,"
        f" p95 {t.update_ms_p95:.1f} ms;"
        f" CPU {t.cpu_per_sequence_s:.2f} s per s of data",
        f"- Recoveries: {metrics.num_recoveries} {metrics.recoveries or ''};"
        " dropped frames:"
        f" {metrics.dropped_frames or 'none'}; zero-velocity keyframes:"
        f" {metrics.zupt_keyframes}",
        _camera_line(metrics.camera_timing),
        _calibration_line(metrics.calibration),
        _noise_line(metrics.noise),
        "",
    ]
    lines += _segment_lines(metrics)
    if metrics.ate is not None:
        lines += _accuracy_lines(metrics, metrics.ate)
    lines += ["## Figures", "", "![trajectory](figures/trajectory.png)", ""]
    if error_figure:
        lines += ["![error over time](figures/error.png)", ""]
    lines += ["![bias estimates](figures/biases.png)", ""]
    write_text_atomic(out_dir / "report.md", "\n".join(lines) + "\n")
