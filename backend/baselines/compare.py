"""VIO vs COLMAP vs ground truth: trajectories, scale, point clouds, run time.

`Comparison` is one result with a reference strategy: `AgainstGroundTruth` (here;
both methods scored against the sequence's ground truth) or
`compare_reference.AgainstSfm` (no ground truth: COLMAP is the reference if the
gyro agrees). Each strategy holds its typed numbers (`compare_numbers`), draws its
figures, writes its report and its summary line.
"""

from __future__ import annotations

from dataclasses import dataclass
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
from frontend.types import Sequence  # noqa: E402

from ..evaluation.metrics import Alignment, AteResult, ate, interpolate, rpe  # noqa: E402
from ..evaluation.report import GT_STYLE, VIO_STYLE, plot_top_and_side  # noqa: E402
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
from .compare_numbers import (  # noqa: E402
    ColmapAgainstTruth,
    PointCloudStats,
    TruthNumbers,
    VioAgainstTruth,
)
from .compare_reference import AgainstSfm, compare_to_colmap  # noqa: E402
from .gyro_check import (  # noqa: E402
    GyroCheck,
    GyroSummary,
    check_reconstruction,
    plot_gyro_check,
)
from .sfm import SfmConfig  # noqa: E402

NOT_CHECKED = (
    "not checked (gyro_check.enabled is false, or fewer than 3 registered images"
    " within the IMU's span)"
)


def gyro_check_of(sfm_dir: Path, seq: Sequence, camera: int) -> GyroCheck | None:
    """The SfM folder's reconstruction checked against the sequence's gyro, with the
    folder's config (its defaults for a folder written before the check)."""
    path = sfm_dir / "config.yaml"
    conf = layered(SfmConfig, [path] if path.is_file() else [], where=str(path))
    if not conf.gyro_check.enabled:
        return None
    colmap_cam = read_tum(sfm_dir / "camera_trajectory.txt")
    return check_reconstruction(conf.gyro_check, colmap_cam, seq, camera)


def _gyro_numbers(check: GyroCheck | None) -> GyroSummary:
    if check is None:
        return GyroSummary(flagged=None, reason=NOT_CHECKED)
    return check.record(with_report_line=True)


@dataclass(frozen=True, kw_only=True)
class TruthFigures:
    """What the figures draw, in the ground-truth frame (camera positions, m)."""

    gt: np.ndarray
    """(M, 3) the ground-truth camera at COLMAP's images."""
    vio: np.ndarray
    """(N, 3) the VIO camera, SE(3)-aligned."""
    colmap: np.ndarray
    """(M, 3) COLMAP's camera, Sim(3)-aligned."""
    vio_t: np.ndarray
    """(N,) VIO stamps, seconds."""
    vio_err: np.ndarray
    """(N,) VIO position errors, metres."""
    colmap_t: np.ndarray
    """(M,) COLMAP stamps, seconds."""
    colmap_err: np.ndarray
    """(M,) COLMAP position errors, metres."""
    vio_points: np.ndarray
    """(P, 3) VIO landmarks in the ground-truth frame."""
    colmap_points: np.ndarray
    """(Q, 3) COLMAP points in the ground-truth frame."""
    gyro_check: GyroCheck | None
    """The gyro check (None: not checked)."""


@dataclass(frozen=True, kw_only=True)
class AgainstGroundTruth:
    """The reference strategy with ground truth: both methods scored against it."""

    numbers: TruthNumbers
    """comparison.json."""
    figures: TruthFigures
    """The figures' arrays."""

    @property
    def gyro(self) -> GyroSummary:
        return self.numbers.colmap.gyro_check

    def report_markdown(self) -> str:
        return report_markdown(self.numbers)

    def write_figures(self, out_dir: Path) -> None:
        write_figures(out_dir, self.figures)

    def summary_line(self, report_dir: Path) -> str:
        """What `mobivio compare` prints."""
        v, c = self.numbers.vio, self.numbers.colmap
        return (
            f"wrote {report_dir}: VIO ATE {v.ate_rmse_m * 100:.2f} cm (SE(3), scale"
            f" error {v.scale_error_percent:.2f} %), COLMAP ATE"
            f" {c.ate_rmse_m * 100:.2f} cm (Sim(3)), registered"
            f" {c.run.registered_percent:.0f} %, time VIO {v.run_time_s:.1f} s vs"
            f" COLMAP {c.run.run_time_s:.1f} s"
        )


@dataclass(frozen=True)
class Comparison:
    """VIO vs COLMAP, against the reference the sequence allows (ground truth, or
    COLMAP itself when the gyro agrees with it)."""

    reference: AgainstGroundTruth | AgainstSfm
    """The reference strategy, with its typed numbers and its figures."""

    @property
    def numbers(self) -> dict[str, Any]:
        """comparison.json's mapping."""
        return self.reference.numbers.to_json()

    @property
    def gyro(self) -> GyroSummary:
        """COLMAP against the gyro."""
        return self.reference.gyro

    def summary_line(self, report_dir: Path) -> str:
        """What `mobivio compare` prints after the gyro line."""
        return self.reference.summary_line(report_dir)

    def write(self, out_dir: Path) -> Path:
        """comparison.json, report.md, figures/."""
        with atomic_dir(Path(out_dir)) as tmp:
            self.reference.write_figures(tmp)
            write_text_atomic(tmp / "comparison.json", json_text(self.numbers))
            write_text_atomic(tmp / "report.md", self.reference.report_markdown())
        return Path(out_dir)


def compare(run_dir: Path, sfm_dir: Path, seq: Sequence | None = None) -> Comparison:
    """Compare a run folder and an SfM folder (the sequence: from the run's
    metrics.json unless given)."""
    run_metrics = read_json(run_dir / "metrics.json")
    sfm_info = read_json(sfm_dir / "sfm.json")
    seq = seq or load_sequence(Path(run_metrics["sequence_path"]))
    check = gyro_check_of(sfm_dir, seq, sfm_info["camera"])
    gyro = _gyro_numbers(check)
    if seq.ground_truth is None:  # COLMAP becomes the reference, if the gyro agrees
        return Comparison(
            compare_to_colmap(run_dir, sfm_dir, seq, run_metrics, sfm_info, check, gyro)
        )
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
    vio_numbers = VioAgainstTruth(
        alignment="se3",
        ate_rmse_m=vio.trans_stats["rmse"],
        ate_stats_m=vio.trans_stats,
        rot_rmse_deg=vio.rot_stats["rmse"],
        num_poses=vio.num_pairs,
        sim3_scale=vio_scale,
        scale_error_percent=100 * abs(vio_scale - 1),
        rpe_1m=rpe(gt_for_vio, vio_cam, 1.0),
        run_time_s=run_metrics["timing"]["total_s"],
    )
    colmap_numbers_ = ColmapAgainstTruth(
        alignment="sim3",
        ate_rmse_m=col.trans_stats["rmse"],
        ate_stats_m=col.trans_stats,
        rot_rmse_deg=col.rot_stats["rmse"],
        num_poses=col.num_pairs,
        sim3_scale=col.scale,
        rpe_1m=rpe(gt_for_colmap, scaled(colmap_cam, col.scale), 1.0),
        run=colmap_numbers(sfm_info),
        stage_times_s=sfm_info["timings_s"],
        gyro_check=gyro,
    )
    clouds, vio_gt, col_gt = _clouds(run_dir, sfm_dir, vio, col)
    numbers = TruthNumbers(
        sequence=seq.name,
        vio=vio_numbers,
        colmap=colmap_numbers_,
        path_length_m=path,
        run_time_ratio_colmap_over_vio=colmap_numbers_.run.run_time_s
        / max(vio_numbers.run_time_s, 1e-9),
        point_clouds=clouds,
    )
    figures = TruthFigures(
        gt=gt_for_colmap.positions,
        vio=vio.est_aligned.positions_xyz,
        colmap=col.est_aligned.positions_xyz,
        vio_t=vio.timestamps,
        vio_err=vio.errors_m,
        colmap_t=col.timestamps,
        colmap_err=col.errors_m,
        vio_points=vio_gt,
        colmap_points=col_gt,
        gyro_check=check,
    )
    return Comparison(AgainstGroundTruth(numbers=numbers, figures=figures))


def _clouds(
    run_dir: Path, sfm_dir: Path, vio: AteResult, col: AteResult
) -> tuple[PointCloudStats, np.ndarray, np.ndarray]:
    vio_pts, col_pts = read_point_clouds(run_dir, sfm_dir)
    # evo scales first, then rotates and translates: p' = R (s p) + t
    vio_gt = transform_points(vio_pts, vio.aligned_from_est, vio.scale)
    col_gt = transform_points(col_pts, col.aligned_from_est, col.scale)
    return cloud_stats(vio_gt, col_gt), vio_gt, col_gt


def write_figures(out_dir: Path, figures: TruthFigures) -> list[str]:
    f = figures
    figs = out_dir / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    plot_top_and_side(
        figs / "trajectories.png",
        [
            ("ground truth (camera)", f.gt, {**GT_STYLE, "lw": 2}),
            ("VIO (SE(3))", f.vio, VIO_STYLE),
            ("COLMAP (Sim(3))", f.colmap, {"color": "tab:blue", "lw": 1, "ls": "--"}),
        ],
    )
    fig, ax = plt.subplots(figsize=(10, 3.5))
    t0 = min(f.vio_t[0], f.colmap_t[0])
    ax.plot(f.vio_t - t0, f.vio_err * 100, color="tab:red", lw=1, label="VIO")
    ax.plot(f.colmap_t - t0, f.colmap_err * 100, color="tab:blue", lw=1,
            label="COLMAP")  # fmt: skip
    ax.set_xlabel("time (s)")
    ax.set_ylabel("camera position error (cm)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(figs / "errors.png", dpi=110)
    plt.close(fig)
    vio_pts, col_pts = f.vio_points, f.colmap_points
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
    ax.plot(f.gt[:, 0], f.gt[:, 1], "k-", lw=1)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("Point clouds in the ground-truth frame (top view)")
    ax.axis("equal")
    ax.legend(fontsize=8, markerscale=8)
    fig.tight_layout()
    fig.savefig(figs / "points.png", dpi=110)
    plt.close(fig)
    names = ["trajectories.png", "errors.png", "points.png"]
    if f.gyro_check is not None:
        plot_gyro_check(figs / "gyro_check.png", f.gyro_check)
        names.append("gyro_check.png")
    return names


def report_markdown(n: TruthNumbers) -> str:
    v, c = n.vio, n.colmap

    def rpe_text(r: dict[str, float] | None) -> str:
        return f"{r['rmse']:.4f}" if r else "–"

    lines = [
        f"# VIO vs COLMAP: {n.sequence}",
        "",
        "Camera trajectories (ground-truth camera = world_from_body @ body_from_cam),"
        " path"
        f" {n.path_length_m:.2f} m.",
        "VIO is aligned with SE(3) (it is metric); COLMAP with Sim(3) (its scale is"
        " arbitrary).",
        "",
        "| method | alignment | poses | ATE RMSE (m) | ATE max (m) | rot. RMSE (deg)"
        " | RPE 1 m"
        " RMSE (m) | scale | run time (s) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        f"| VIO | SE(3) | {v.num_poses} | {v.ate_rmse_m:.4f} |"
        f" {v.ate_stats_m['max']:.4f}"
        f" | {v.rot_rmse_deg:.3f} |"
        f" {rpe_text(v.rpe_1m)} | {v.sim3_scale:.4f} (error"
        f" {v.scale_error_percent:.2f}"
        f" %) | {v.run_time_s:.1f} |",
        f"| COLMAP | Sim(3) | {c.num_poses} | {c.ate_rmse_m:.4f} |"
        f" {c.ate_stats_m['max']:.4f} | {c.rot_rmse_deg:.3f} |"
        f" {rpe_text(c.rpe_1m)} | {c.sim3_scale:.4f} (recovered) |"
        f" {c.run.run_time_s:.1f} |",
        "",
        f"COLMAP registered {c.run.registered}/{c.run.num_images} images"
        f" ({c.run.registered_percent:.1f} %)"
        + (f"; lost: {', '.join(c.run.lost_images[:10])}" if c.run.lost_images else "")
        + ".",
        "COLMAP stages (s): "
        + ", ".join(
            f"{k.replace('_s', '')} {val:.1f}" for k, val in c.stage_times_s.items()
        )
        + ".",
        f"Run time ratio COLMAP / VIO: {n.run_time_ratio_colmap_over_vio:.1f}.",
        "",
        gyro_line(c.gyro_check),
        "",
    ]
    pc = n.point_clouds
    if pc.nn_distance_m is not None and pc.icp is not None:
        nn, icp = pc.nn_distance_m, pc.icp
        lines += [
            "## Point clouds (both mapped into the ground-truth frame by their"
            " trajectory"
            " alignment)",
            "",
            f"{pc.num_vio} VIO landmarks, {pc.num_colmap} COLMAP points. VIO ->"
            " nearest"
            " COLMAP point:"
            f" median {nn.median * 100:.2f} cm, mean"
            f" {nn.mean * 100:.2f} cm,"
            f" p90 {nn.p90 * 100:.2f} cm. ICP (point-to-point, 5"
            " cm): fitness"
            f" {icp.fitness:.3f}, inlier RMSE"
            f" {icp.inlier_rmse_m * 100:.2f} cm,"
            " correction"
            f" {icp.correction_translation_m * 100:.2f} cm.",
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
    if c.gyro_check.flagged is not None:
        lines += ["![gyro check](figures/gyro_check.png)", ""]
    return "\n".join(lines)
