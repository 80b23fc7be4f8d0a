"""VIO vs COLMAP vs ground truth: trajectories, scale, point clouds, run time."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from frontend.config import layered  # noqa: E402
from frontend.datasets import load_sequence  # noqa: E402
from frontend.datasets.atomic import atomic_dir, json_text, write_text_atomic  # noqa: E402
from frontend.datasets.tum import read_tum  # noqa: E402
from frontend.types import Sequence, Trajectory  # noqa: E402

from ..evaluation.metrics import Alignment, AteResult, ate, interpolate, rpe  # noqa: E402
from ..evaluation.report import GT_STYLE, VIO_STYLE, plot_top_and_side  # noqa: E402
from . import compare_reference  # noqa: E402
from .compare_common import (  # noqa: E402
    camera_trajectory,
    cloud_stats,
    colmap_numbers,
    gyro_line,
    read_json,
    read_point_clouds,
    scaled,
    transform_points,
)
from .compare_reference import compare_to_colmap  # noqa: E402
from .gyro_check import check_reconstruction, plot_gyro_check  # noqa: E402
from .sfm import SfmConfig  # noqa: E402


def gyro_check_of(sfm_dir: Path, seq: Sequence, camera: int):  # -> GyroCheck | None
    """The SfM folder's reconstruction checked against the sequence's gyro, with the
    folder's config (its defaults for a folder written before the check)."""
    path = sfm_dir / "config.yaml"
    conf = layered(SfmConfig, [path] if path.is_file() else [], where=str(path))
    if not conf.gyro_check.enabled:
        return None
    colmap_cam = read_tum(sfm_dir / "camera_trajectory.txt")
    return check_reconstruction(conf.gyro_check, colmap_cam, seq, camera)


def _gyro_numbers(check) -> dict[str, Any]:
    if check is None:
        return {
            "flagged": None,
            "reason": "not checked (gyro_check.enabled is false, or fewer than 3"
            " registered images within the IMU's span)",
        }
    return {**check.summary(), "report_line": check.report_line()}


def compare(
    run_dir: Path, sfm_dir: Path, seq: Sequence | None = None
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Numbers of the comparison plus the arrays the figures need."""
    run_metrics = read_json(run_dir / "metrics.json")
    sfm_info = read_json(sfm_dir / "sfm.json")
    seq = seq or load_sequence(Path(run_metrics["sequence_path"]))
    check = gyro_check_of(sfm_dir, seq, sfm_info["camera"])
    if seq.ground_truth is None:  # COLMAP becomes the reference, if the gyro agrees
        ref_numbers, ref_arrays = compare_to_colmap(
            run_dir, sfm_dir, seq, run_metrics, sfm_info, check
        )
        ref_numbers["colmap"]["gyro_check"] = _gyro_numbers(check)
        return ref_numbers, {**ref_arrays, "gyro_check": check}
    body_from_cam = seq.cameras[sfm_info["camera"]].body_from_cam
    vio_cam = camera_trajectory(read_tum(run_dir / "trajectory.txt"), body_from_cam)
    colmap_cam = read_tum(sfm_dir / "camera_trajectory.txt")
    gt = seq.ground_truth
    gt_for_vio = camera_trajectory(interpolate(gt, vio_cam.timestamps), body_from_cam)
    gt_for_colmap = camera_trajectory(
        interpolate(gt, colmap_cam.timestamps), body_from_cam
    )
    # COLMAP's scale is unknown: compare *camera* trajectories, so the metric lever arm
    # never meets the arbitrary scale (body poses from scale-free cameras are biased)
    vio = ate(gt_for_vio, vio_cam, Alignment.SE3)
    vio_scale = ate(gt_for_vio, vio_cam, Alignment.SIM3).scale
    col = ate(gt_for_colmap, colmap_cam, Alignment.SIM3)
    path = float(np.linalg.norm(np.diff(gt_for_colmap.positions, axis=0), axis=1).sum())
    numbers: dict[str, Any] = {
        "sequence": seq.name,
        "vio": {
            "alignment": "se3",
            "ate_rmse_m": vio.trans_stats["rmse"],
            "ate_stats_m": vio.trans_stats,
            "rot_rmse_deg": vio.rot_stats["rmse"],
            "num_poses": vio.num_pairs,
            "sim3_scale": vio_scale,
            "scale_error_percent": 100 * abs(vio_scale - 1),
            "rpe_1m": rpe(gt_for_vio, vio_cam, 1.0),
            "run_time_s": run_metrics["timing"]["total_s"],
        },
        "colmap": {
            "alignment": "sim3",
            "ate_rmse_m": col.trans_stats["rmse"],
            "ate_stats_m": col.trans_stats,
            "rot_rmse_deg": col.rot_stats["rmse"],
            "num_poses": col.num_pairs,
            "sim3_scale": col.scale,
            "rpe_1m": rpe(gt_for_colmap, scaled(colmap_cam, col.scale), 1.0),
            **colmap_numbers(sfm_info),
            "stage_times_s": sfm_info["timings_s"],
            "gyro_check": _gyro_numbers(check),
        },
        "path_length_m": path,
    }
    numbers["run_time_ratio_colmap_over_vio"] = numbers["colmap"]["run_time_s"] / max(
        numbers["vio"]["run_time_s"], 1e-9
    )
    arrays = {
        "gt": gt_for_colmap.positions,
        "vio": vio.est_aligned.positions_xyz,
        "colmap": col.est_aligned.positions_xyz,
        "vio_t": vio.timestamps,
        "vio_err": vio.errors_m,
        "colmap_t": col.timestamps,
        "colmap_err": col.errors_m,
        "gyro_check": check,
    }
    numbers["point_clouds"], arrays["clouds"] = _clouds(
        run_dir, sfm_dir, vio, col, vio_cam, colmap_cam
    )
    return numbers, arrays


def _clouds(
    run_dir,
    sfm_dir,
    vio: AteResult,
    col: AteResult,
    vio_cam: Trajectory,
    colmap_cam: Trajectory,
):
    vio_pts, col_pts = read_point_clouds(run_dir, sfm_dir)
    # evo scales first, then rotates and translates: p' = R (s p) + t
    vio_gt = transform_points(vio_pts, vio.aligned_from_est, vio.scale)
    col_gt = transform_points(col_pts, col.aligned_from_est, col.scale)
    return cloud_stats(vio_gt, col_gt), (vio_gt, col_gt)


def write_figures(out_dir: Path, arrays: dict[str, Any]) -> list[str]:
    figs = out_dir / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    plot_top_and_side(
        figs / "trajectories.png",
        [
            ("ground truth (camera)", arrays["gt"], {**GT_STYLE, "lw": 2}),
            ("VIO (SE(3))", arrays["vio"], VIO_STYLE),
            (
                "COLMAP (Sim(3))",
                arrays["colmap"],
                {"color": "tab:blue", "lw": 1, "ls": "--"},
            ),
        ],
    )
    fig, ax = plt.subplots(figsize=(10, 3.5))
    t0 = min(arrays["vio_t"][0], arrays["colmap_t"][0])
    ax.plot(
        arrays["vio_t"] - t0,
        arrays["vio_err"] * 100,
        color="tab:red",
        lw=1,
        label="VIO",
    )
    ax.plot(
        arrays["colmap_t"] - t0,
        arrays["colmap_err"] * 100,
        color="tab:blue",
        lw=1,
        label="COLMAP",
    )
    ax.set_xlabel("time (s)")
    ax.set_ylabel("camera position error (cm)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(figs / "errors.png", dpi=110)
    plt.close(fig)
    vio_pts, col_pts = arrays["clouds"]
    fig, ax = plt.subplots(figsize=(7, 6))
    if len(col_pts):
        ax.scatter(
            col_pts[:, 0],
            col_pts[:, 1],
            s=1,
            c="tab:blue",
            alpha=0.4,
            label=f"COLMAP points ({len(col_pts)})",
        )
    if len(vio_pts):
        ax.scatter(
            vio_pts[:, 0],
            vio_pts[:, 1],
            s=1,
            c="tab:red",
            alpha=0.4,
            label=f"VIO landmarks ({len(vio_pts)})",
        )
    ax.plot(arrays["gt"][:, 0], arrays["gt"][:, 1], "k-", lw=1)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("Point clouds in the ground-truth frame (top view)")
    ax.axis("equal")
    ax.legend(fontsize=8, markerscale=8)
    fig.tight_layout()
    fig.savefig(figs / "points.png", dpi=110)
    plt.close(fig)
    names = ["trajectories.png", "errors.png", "points.png"]
    if arrays.get("gyro_check") is not None:
        plot_gyro_check(figs / "gyro_check.png", arrays["gyro_check"])
        names.append("gyro_check.png")
    return names


def report_markdown(n: dict[str, Any]) -> str:
    v, c = n["vio"], n["colmap"]

    def rpe_text(r):
        return f"{r['rmse']:.4f}" if r else "–"

    lines = [
        f"# VIO vs COLMAP: {n['sequence']}",
        "",
        "Camera trajectories (ground-truth camera = world_from_body @ body_from_cam),"
        " path"
        f" {n['path_length_m']:.2f} m.",
        "VIO is aligned with SE(3) (it is metric); COLMAP with Sim(3) (its scale is"
        " arbitrary).",
        "",
        "| method | alignment | poses | ATE RMSE (m) | ATE max (m) | rot. RMSE (deg)"
        " | RPE 1 m"
        " RMSE (m) | scale | run time (s) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        f"| VIO | SE(3) | {v['num_poses']} | {v['ate_rmse_m']:.4f} |"
        f" {v['ate_stats_m']['max']:.4f}"
        f" | {v['rot_rmse_deg']:.3f} |"
        f" {rpe_text(v['rpe_1m'])} | {v['sim3_scale']:.4f} (error"
        f" {v['scale_error_percent']:.2f}"
        f" %) | {v['run_time_s']:.1f} |",
        f"| COLMAP | Sim(3) | {c['num_poses']} | {c['ate_rmse_m']:.4f} |"
        f" {c['ate_stats_m']['max']:.4f} | {c['rot_rmse_deg']:.3f} |"
        f" {rpe_text(c['rpe_1m'])} | {c['sim3_scale']:.4f} (recovered) |"
        f" {c['run_time_s']:.1f} |",
        "",
        f"COLMAP registered {c['registered']}/{c['num_images']} images"
        f" ({c['registered_percent']:.1f} %)"
        + (f"; lost: {', '.join(c['lost_images'][:10])}" if c["lost_images"] else "")
        + ".",
        "COLMAP stages (s): "
        + ", ".join(
            f"{k.replace('_s', '')} {val:.1f}" for k, val in c["stage_times_s"].items()
        )
        + ".",
        f"Run time ratio COLMAP / VIO: {n['run_time_ratio_colmap_over_vio']:.1f}.",
        "",
        gyro_line(c["gyro_check"]),
        "",
    ]
    pc = n["point_clouds"]
    if "nn_distance_m" in pc:
        lines += [
            "## Point clouds (both mapped into the ground-truth frame by their"
            " trajectory"
            " alignment)",
            "",
            f"{pc['num_vio']} VIO landmarks, {pc['num_colmap']} COLMAP points. VIO ->"
            " nearest"
            " COLMAP point:"
            f" median {pc['nn_distance_m']['median'] * 100:.2f} cm, mean"
            f" {pc['nn_distance_m']['mean'] * 100:.2f} cm,"
            f" p90 {pc['nn_distance_m']['p90'] * 100:.2f} cm. ICP (point-to-point, 5"
            " cm): fitness"
            f" {pc['icp']['fitness']:.3f}, inlier RMSE"
            f" {pc['icp']['inlier_rmse_m'] * 100:.2f} cm,"
            " correction"
            f" {pc['icp']['correction_translation_m'] * 100:.2f} cm.",
            "",
        ]
    lines += [
        "## Figures",
        "",
        "![trajectories](figures/trajectories.png)",
        "",
        "![errors](figures/errors.png)",
        "",
        "![points](figures/points.png)",
        "",
    ]
    if c["gyro_check"]["flagged"] is not None:
        lines += ["![gyro check](figures/gyro_check.png)", ""]
    return "\n".join(lines)


def write_comparison(
    out_dir: Path, numbers: dict[str, Any], arrays: dict[str, Any]
) -> None:
    if "reference" in numbers:  # no ground truth: COLMAP, or none
        compare_reference.write_comparison(out_dir, numbers, arrays)
        return
    with atomic_dir(out_dir) as tmp:
        write_figures(tmp, arrays)
        write_text_atomic(tmp / "comparison.json", json_text(numbers))
        write_text_atomic(tmp / "report.md", report_markdown(numbers))
