"""The outputs of `mobivio calibrate`: Kalibr camchain, calibration.json, report.md
and a figure (cross-correlation, rates, residuals)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from frontend.datasets.atomic import json_text, write_text_atomic
from frontend.datasets.kalibr import camchain_text
from frontend.geometry import log_so3
from frontend.selfcal import SelfCalConfig, SelfCalResult
from frontend.selfcal.calibrate import Unobservable
from frontend.selfcal.gyro_fit import GyroCameraFit
from frontend.selfcal.least_squares import Gyro
from frontend.types import CameraCalibration

AXES = ("x", "y", "z")
CAMCHAIN = "camchain-imucam.yaml"


def _vec(v: np.ndarray, digits: int = 3) -> str:
    return "(" + ", ".join(f"{x:.{digits}f}" for x in v) + ")"


def decision(result: SelfCalResult, conf: SelfCalConfig) -> tuple[bool, str]:
    """(write the camchain?, the sentence saying what was written and why)."""
    f = result.fit
    lost = [AXES[i] for i in range(3) if not f.observable[i]]
    if not f.td_observable:
        return False, (
            f"NOT written: td is unobservable from this motion (sigma"
            f" {f.td_sigma_s * 1e3:.1f} ms, coarse peak {f.coarse_td_s * 1e3:.1f} ms);"
            " record faster turns"
        )
    if not lost:
        return True, "written: the rotation about every camera axis is observable"
    unobs = _unobservable_directions(f, conf)
    what = (
        f"the rotation about camera {', '.join(lost)} is unobservable from this"
        f" motion (unobservable direction(s) {', '.join(_vec(d) for d in unobs)})"
    )
    if conf.unobservable is Unobservable.PRIOR:
        return True, (
            f"written with the stated prior: {what}, so it is the rotation written"
            " in the sequence there"
            + ("; the other directions are estimated" if len(unobs) < 3 else "")
        )
    return False, (
        f"NOT written: {what}; turn the camera about more axes, or pass --set"
        " unobservable=prior to keep the sequence's rotation about those directions"
    )


def _unobservable_directions(f: GyroCameraFit, conf: SelfCalConfig) -> list:
    sig = np.degrees(1.0 / np.sqrt(np.maximum(f.info_eigvals, 1e-30)))
    return [
        f.info_eigvecs[:, i] for i in range(3) if sig[i] > conf.max_rotation_sigma_deg
    ]


def camchain(result: SelfCalResult, rate_hz: float, note: str) -> str:
    cam = CameraCalibration("cam0", result.camera, result.body_from_cam, rate_hz)
    header = (
        "# mobivio calibrate (target-free: image rotations against the gyro)\n"
        f"# {note}\n"
        "# T_cam_imu translation: as the sequence wrote it (not estimated)\n"
    )
    return header + camchain_text([cam], result.fit.td_s, ["/cam0/image_raw"])


def _fit_dict(f: GyroCameraFit) -> dict[str, Any]:
    return {
        "body_from_cam_rotation": f.body_from_cam_rot.tolist(),
        "td_s": f.td_s,
        "td_sigma_s": f.td_sigma_s,
        "td_observable": f.td_observable,
        "coarse_td_s": f.coarse_td_s,
        "gyro_bias_rad_s": f.gyro_bias.tolist(),
        "gyro_bias_sigma_rad_s": f.bias_sigma.tolist(),
        "rotation_sigma_deg_xyz_cam": f.rotation_sigma_deg.tolist(),
        "observable_xyz_cam": [bool(x) for x in f.observable],
        "information_eigenvalues_per_rad2": f.info_eigvals.tolist(),
        "information_eigenvectors_cam": f.info_eigvecs.T.tolist(),
        "excitation_rms_rad_s_xyz_cam": f.excitation_rms_rad_s.tolist(),
        "residual_rms_deg": f.residual_rms_deg,
        "residual_median_deg": float(
            np.degrees(np.median(np.linalg.norm(f.residual, axis=1)))
        ),
        "num_pairs": f.num_pairs,
        "num_downweighted": int(np.sum(f.weight < 1)),
        "start": f.start,
        "iterations": f.iterations,
        "notes": f.notes,
    }


def window_agreement(result: SelfCalResult) -> dict[str, Any] | None:
    """Differences between the first two windows on the axes both claim."""
    fits = [w.fit for w in result.windows if w.fit is not None]
    if len(fits) < 2:
        return None
    a, b = fits[0], fits[1]
    both = a.observable & b.observable
    diff = np.degrees(log_so3(a.body_from_cam_rot.T @ b.body_from_cam_rot))
    both_td = a.td_observable and b.td_observable
    return {
        "axes_both_claim": [AXES[i] for i in range(3) if both[i]],
        "rotation_difference_deg_xyz_cam": diff.tolist(),
        "td_both_claim": both_td,
        "td_difference_s": b.td_s - a.td_s if both_td else None,
    }


def calibration_json(
    result: SelfCalResult, conf: SelfCalConfig, written: bool, note: str
) -> dict[str, Any]:
    change = np.degrees(
        log_so3(result.written_body_from_cam[:3, :3].T @ result.fit.body_from_cam_rot)
    )
    return {
        "intrinsics": result.intrinsics_source,
        "camera": {
            "resolution": [result.camera.width, result.camera.height],
            "intrinsics": result.camera.intrinsics.tolist(),
            "distortion_model": result.camera.distortion_model.value,
            "distortion_coeffs": result.camera.distortion_coeffs.tolist(),
        },
        "fit": _fit_dict(result.fit),
        "rotation_change_from_written_deg_xyz_cam": change.tolist(),
        "written_td_s": result.written_td_s,
        "residual_written_calibration_deg": {
            "rms": result.reference_residual_deg[0],
            "median": result.reference_residual_deg[1],
        },
        "windows": [
            {
                "t0": w.t0,
                "t1": w.t1,
                "fit": None if w.fit is None else _fit_dict(w.fit),
                "reason": w.reason,
            }
            for w in result.windows
        ],
        "window_agreement": window_agreement(result),
        "camchain_written": written,
        "decision": note,
        "rotation_model": conf.rotation_model.value,
    }


def _axis_rows(f: GyroCameraFit, conf: SelfCalConfig) -> list[str]:
    rows = [
        "| camera axis | RMS rate (rad/s) | excited | rotation sigma (deg)"
        " | rotation |",
        "|---|---|---|---|---|",
    ]
    for i in range(3):
        rate = f.excitation_rms_rad_s[i]
        excited = "yes" if rate >= conf.min_rate_rad_s else "no"
        sig = f.rotation_sigma_deg[i]
        sig_text = f"{sig:.3f}" if sig < 1e3 else "unbounded"
        claim = "estimated" if f.observable[i] else "**unobservable**"
        rows.append(f"| {AXES[i]} | {rate:.3f} | {excited} | {sig_text} | {claim} |")
    return rows


def report_md(
    result: SelfCalResult, conf: SelfCalConfig, info: dict[str, Any], command: str
) -> str:
    f = result.fit
    change = info["rotation_change_from_written_deg_xyz_cam"]
    ref = result.reference_residual_deg
    td_ref = result.written_td_s or 0.0
    lines = [
        "# Target-free camera-IMU calibration",
        "",
        f"Command: `{command}`",
        "",
        f"- Intrinsics: {result.intrinsics_source}",
        f"- Frame pairs: {f.num_pairs} (rotation model {conf.rotation_model.value},"
        f" span {conf.span_frames} frame(s)), {int(np.sum(f.weight < 1))}"
        " down-weighted by the Huber loss",
        f"- **td = {f.td_s * 1e3:.2f} ms**"
        f"{'' if f.td_observable else ' (UNOBSERVABLE)'}"
        f" (sigma {f.td_sigma_s * 1e3:.2f} ms;"
        f" t_imu = t_cam + td, Kalibr's timeshift_cam_imu); coarse cross-correlation"
        f" {f.coarse_td_s * 1e3:.1f} ms (peak correlation"
        f" {np.nanmax(f.td_corr):.3f})",
        f"- Rotation change from the sequence's written rotation, about camera x, y,"
        f" z: {_vec(np.asarray(change), 3)} deg",
        f"- Gyro bias (body frame): {_vec(f.gyro_bias * 1e3, 2)} mrad/s (sigma"
        f" {_vec(f.bias_sigma * 1e3, 2)})",
        "- Residual per frame pair (Huber-weighted RMS / median):"
        f" {f.residual_rms_deg:.4f}"
        f" / {info['fit']['residual_median_deg']:.4f} deg; with the written rotation"
        f" and td = {td_ref * 1e3:.1f} ms: {ref[0]:.4f} / {ref[1]:.4f} deg",
        f"- camchain-imucam.yaml: {info['decision']}",
        "",
        "## Excitation and observability",
        "",
        "A rotation of the extrinsic about an axis shows only while the camera turns"
        " about the other axes, so a motion about one axis leaves the extrinsic"
        " rotation about that axis unobservable. Sigma: standard deviation from the"
        f" residuals with td and bias marginalized; above {conf.max_rotation_sigma_deg}"
        " deg the axis is not estimated (held at the written rotation).",
        "",
        *_axis_rows(f, conf),
        "",
        "Information eigen-directions (camera frame): "
        + "; ".join(
            f"{_vec(f.info_eigvecs[:, i], 2)}: sigma"
            f" {np.degrees(1 / np.sqrt(max(f.info_eigvals[i], 1e-30))):.3g} deg"
            for i in range(3)
        ),
        "",
    ]
    if f.notes:
        lines += [f"- {n}" for n in f.notes] + [""]
    if result.windows:
        lines += [
            "## Windows (self-agreement)",
            "",
            "| window (s) | pairs | td (ms) | observable"
            " | rotation change x, y, z (deg) |",
            "|---|---|---|---|---|",
        ]
        t_first = result.rotations.t0[0]
        for w in result.windows:
            span = f"{w.t0 - t_first:.1f}-{w.t1 - t_first:.1f}"
            if w.fit is None:
                lines.append(f"| {span} | - | - | - | not fitted: {w.reason} |")
                continue
            ch = np.degrees(
                log_so3(
                    result.written_body_from_cam[:3, :3].T @ w.fit.body_from_cam_rot
                )
            )
            obs = ", ".join(AXES[i] for i in range(3) if w.fit.observable[i]) or "none"
            td_w = f"{w.fit.td_s * 1e3:.2f}" if w.fit.td_observable else "unobservable"
            lines.append(
                f"| {span} | {w.fit.num_pairs} | {td_w} | {obs} | {_vec(ch, 3)} |"
            )
        agree = info["window_agreement"]
        if agree is not None:
            d = agree["rotation_difference_deg_xyz_cam"]
            claimed = agree["axes_both_claim"]
            per = ", ".join(f"{a}: {d[AXES.index(a)]:+.3f} deg" for a in claimed)
            td_text = (
                f"td differs by {agree['td_difference_s'] * 1e3:+.2f} ms"
                if agree["td_both_claim"]
                else "td is not claimed by both"
            )
            lines += [
                "",
                f"First vs second window: {td_text}; rotation on the axes"
                f" both claim: {per or 'none claimed by both'}. Agreement"
                " between windows does not rule out a bias they share (e.g."
                " translation taken for rotation).",
                "",
            ]
    lines += [
        "## Not modelled",
        "",
        "- The camera-IMU translation (not observable from rotations): kept as"
        " written.",
        "- Rolling shutter: the frame's rotation is taken at its stamp; with a rolling"
        " shutter td refers to the rows the tracks sit on, on average.",
        "- The rotation-only pair model takes translation seen against near scenery for"
        " rotation (about |t| / depth); for such recordings use"
        " `--set rotation_model=essential --set span_frames=10`.",
        "",
        "![calibration](figures/calibration.png)",
        "",
    ]
    return "\n".join(lines)


def figure(result: SelfCalResult, imu_seq_gyro: Gyro, path: Path) -> None:
    """Cross-correlation over td, camera vs gyro rates (estimate), residuals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    f, rot = result.fit, result.rotations
    t_ref = rot.t0[0]
    mid = 0.5 * (rot.t0 + rot.t1) - t_ref
    dt = rot.t1 - rot.t0
    cam_rate = rot.rotvec / dt[:, None]
    body = imu_seq_gyro.mean_rates(rot.t0 + f.td_s, rot.t1 + f.td_s) - f.gyro_bias
    gyro_cam = body @ f.body_from_cam_rot  # R_bc^T w, row vectors
    ok = imu_seq_gyro.covers(rot.t0 + f.td_s, rot.t1 + f.td_s)
    fig, ax = plt.subplots(3, 1, figsize=(9, 9))
    ax[0].plot(f.td_grid_s * 1e3, f.td_corr, "k-")
    ax[0].axvline(f.coarse_td_s * 1e3, color="C0", ls="--", label="coarse")
    ax[0].axvline(f.td_s * 1e3, color="C3", label="refined")
    ax[0].set_xlabel("td (ms), t_imu = t_cam + td")
    ax[0].set_ylabel("corr. of angular speeds")
    ax[0].legend()
    for i, c in enumerate(("C0", "C1", "C2")):
        ax[1].plot(mid, cam_rate[:, i], ".", color=c, ms=3, label=f"image {AXES[i]}")
        ax[1].plot(
            mid[ok], gyro_cam[ok, i], "-", color=c, lw=0.8, label=f"gyro {AXES[i]}"
        )
    ax[1].set_ylabel("rate in camera frame (rad/s)")
    ax[1].legend(ncol=3, fontsize=7)
    tm = 0.5 * (f.pair_t0 + f.pair_t1) - t_ref
    res = np.degrees(f.residual)
    for i, c in enumerate(("C0", "C1", "C2")):
        ax[2].plot(tm, res[:, i], ".", color=c, ms=3, label=AXES[i])
    ax[2].set_ylabel("residual (deg)")
    ax[2].set_xlabel("time from the first frame (s)")
    ax[2].legend(ncol=3, fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_outputs(
    out_dir: Path,
    result: SelfCalResult,
    conf: SelfCalConfig,
    seq: Any,
    command: str,
) -> tuple[bool, str]:
    """camchain-imucam.yaml (when claimed), calibration.json, report.md, figure."""
    written, note = decision(result, conf)
    if written:
        text = camchain(result, seq.cameras[0].rate_hz, note)
        write_text_atomic(out_dir / CAMCHAIN, text)
    info = calibration_json(result, conf, written, note)
    write_text_atomic(out_dir / "calibration.json", json_text(info))
    write_text_atomic(out_dir / "report.md", report_md(result, conf, info, command))
    figure(result, Gyro(seq.imu), out_dir / "figures" / "calibration.png")
    return written, note
