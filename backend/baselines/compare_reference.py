"""VIO vs COLMAP on a sequence without ground truth: COLMAP is the reference.

COLMAP's camera trajectory is mapped into the VIO's metric frame by the Sim(3) that
best aligns it (its scale is arbitrary; the VIO's is metric), so the numbers are the
*disagreement* of the two in metres, not an error against truth. The recovered scale
is metres per COLMAP unit. Camera trajectories are compared, as with ground truth, so
the lever arm never meets COLMAP's scale.

A reconstruction the gyro contradicts (`gyro_check`) is not a reference: then
`"reference"` is null, `"reference_rejected"` says why, and nothing is scored.
`AgainstSfm` is this reference strategy of `compare.Comparison`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from frontend.datasets.tum import read_tum  # noqa: E402
from frontend.types import Sequence  # noqa: E402

from ..evaluation.metrics import Alignment, ate, rpe  # noqa: E402
from ..evaluation.report import VIO_STYLE, plot_top_and_side  # noqa: E402
from .compare_common import (  # noqa: E402
    camera_trajectory,
    cloud_stats,
    colmap_numbers,
    gyro_line,
    read_point_clouds,
    scaled,
    transform_points,
)
from .compare_numbers import (  # noqa: E402
    ColmapReference,
    SfmNumbers,
    VioTime,
    VioVsColmap,
)
from .gyro_check import GyroCheck, GyroSummary, plot_gyro_check  # noqa: E402

REFERENCE_NOTE = (
    "no ground truth: COLMAP's camera trajectory is the reference, mapped into the"
    " VIO's metric frame by a Sim(3); the numbers are the disagreement of VIO and"
    " COLMAP in metres, not errors against truth"
)


REJECTED_NOTE = (
    "no ground truth, and COLMAP's reconstruction disagrees with the integrated gyro,"
    " so it is not used as the reference: the VIO is not scored"
)


@dataclass(frozen=True, kw_only=True)
class SfmFigures:
    """What the figures draw, in the VIO's frame (camera positions, metres)."""

    vio: np.ndarray
    """(N, 3) the VIO camera's positions."""
    colmap: np.ndarray | None
    """(N, 3) COLMAP's, mapped onto the VIO (None: rejected)."""
    t: np.ndarray | None
    """(N,) their stamps, seconds."""
    disagreement_m: np.ndarray | None
    """(N,) the position disagreement, metres."""
    gyro_check: GyroCheck | None
    """The gyro check (None: not checked)."""


@dataclass(frozen=True, kw_only=True)
class AgainstSfm:
    """The reference strategy without ground truth: COLMAP, if the gyro agrees."""

    numbers: SfmNumbers
    """comparison.json."""
    figures: SfmFigures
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
        n = self.numbers
        if n.vio_vs_colmap is None:
            return (
                f"wrote {report_dir}: no ground truth and COLMAP not used as the"
                f" reference: {n.reference_rejected}"
            )
        d = n.vio_vs_colmap
        return (
            f"wrote {report_dir}: no ground truth, COLMAP is the reference: VIO vs"
            f" COLMAP {d.ate_rmse_m * 100:.2f} cm after Sim(3) (COLMAP scale"
            f" {d.colmap_scale_m_per_unit:.4f} m/unit)"
        )


def compare_to_colmap(
    run_dir: Path,
    sfm_dir: Path,
    seq: Sequence,
    run_metrics: dict[str, Any],
    sfm_info: dict[str, Any],
    check: GyroCheck | None,
    gyro: GyroSummary,
) -> AgainstSfm:
    """The comparison without ground truth (`gyro`: the check as JSON holds it)."""
    body_from_cam = seq.cameras[sfm_info["camera"]].body_from_cam
    vio_cam = camera_trajectory(read_tum(run_dir / "trajectory.txt"), body_from_cam)
    colmap = ColmapReference(run=colmap_numbers(sfm_info), gyro_check=gyro)
    vio_time = VioTime(run_time_s=run_metrics["timing"]["total_s"])
    if check is not None and check.flagged:
        rejected = SfmNumbers(
            sequence=seq.name,
            reference=None,
            reference_rejected=f"COLMAP's reconstruction: {check.reason}",
            reference_note=REJECTED_NOTE,
            vio=vio_time,
            colmap=colmap,
        )
        figures = SfmFigures(
            vio=vio_cam.positions,
            colmap=None,
            t=None,
            disagreement_m=None,
            gyro_check=check,
        )
        return AgainstSfm(numbers=rejected, figures=figures)
    colmap_cam = read_tum(sfm_dir / "camera_trajectory.txt")
    a = ate(vio_cam, colmap_cam, Alignment.SIM3)
    path = float(np.linalg.norm(np.diff(a.ref.positions_xyz, axis=0), axis=1).sum())
    vio_pts, col_pts = read_point_clouds(run_dir, sfm_dir)
    col_pts = transform_points(col_pts, a.aligned_from_est, a.scale)
    numbers = SfmNumbers(
        sequence=seq.name,
        reference="colmap",
        reference_note=REFERENCE_NOTE,
        vio_vs_colmap=VioVsColmap(
            alignment="sim3 (COLMAP onto VIO)",
            ate_rmse_m=a.trans_stats["rmse"],
            ate_stats_m=a.trans_stats,
            rot_rmse_deg=a.rot_stats["rmse"],
            num_poses=a.num_pairs,
            colmap_scale_m_per_unit=a.scale,
            rpe_1m=rpe(vio_cam, scaled(colmap_cam, a.scale), 1.0),
            path_length_m=path,
        ),
        vio=vio_time,
        colmap=colmap,
        point_clouds=cloud_stats(vio_pts, col_pts),
    )
    figures = SfmFigures(
        vio=a.ref.positions_xyz,
        colmap=a.est_aligned.positions_xyz,
        t=a.timestamps,
        disagreement_m=a.errors_m,
        gyro_check=check,
    )
    return AgainstSfm(numbers=numbers, figures=figures)


def _rejected_markdown(n: SfmNumbers) -> str:
    c = n.colmap
    return "\n".join([
        f"# VIO vs COLMAP (no ground truth): {n.sequence}",
        "",
        f"**No reference.** {n.reference_note[0].upper()}"
        f"{n.reference_note[1:]}.",
        "",
        gyro_line(c.gyro_check),
        "",
        f"COLMAP registered {c.run.registered}/{c.run.num_images} images"
        f" ({c.run.registered_percent:.1f} %). Run time VIO"
        f" {n.vio.run_time_s:.1f} s, COLMAP {c.run.run_time_s:.1f} s.",
        "",
        "![gyro check](figures/gyro_check.png)",
        "",
        "![VIO trajectory](figures/trajectories.png)",
        "",
    ])  # fmt: skip


def report_markdown(n: SfmNumbers) -> str:
    v, c = n.vio_vs_colmap, n.colmap
    if v is None:
        return _rejected_markdown(n)
    rpe_1m = f"{v.rpe_1m['rmse']:.4f}" if v.rpe_1m else "–"
    lines = [
        f"# VIO vs COLMAP (no ground truth): {n.sequence}",
        "",
        f"**Reference: COLMAP.** {n.reference_note[0].upper()}{n.reference_note[1:]}.",
        "",
        "| poses | disagreement RMSE (m) | max (m) | rot. RMSE (deg) | RPE 1 m RMSE (m)"
        " | COLMAP scale (m/unit) | VIO path (m) |",
        "| --- | --- | --- | --- | --- | --- | --- |",
        f"| {v.num_poses} | {v.ate_rmse_m:.4f} | {v.ate_stats_m['max']:.4f}"
        f" | {v.rot_rmse_deg:.3f} | {rpe_1m} | {v.colmap_scale_m_per_unit:.4f}"
        f" | {v.path_length_m:.2f} |",
        "",
        f"COLMAP registered {c.run.registered}/{c.run.num_images} images"
        f" ({c.run.registered_percent:.1f} %). Run time VIO"
        f" {n.vio.run_time_s:.1f} s, COLMAP {c.run.run_time_s:.1f} s.",
        "",
        gyro_line(c.gyro_check),
        "",
    ]
    pc = n.point_clouds
    if pc is not None and pc.nn_distance_m is not None:
        lines += [
            f"Point clouds in the VIO frame: {pc.num_vio} VIO landmarks,"
            f" {pc.num_colmap} COLMAP points; VIO -> nearest COLMAP point median"
            f" {pc.nn_distance_m.median * 100:.2f} cm.",
            "",
        ]
    lines += [
        "![trajectories](figures/trajectories.png)",
        "",
        "![disagreement](figures/errors.png)",
        "",
    ]
    if c.gyro_check.flagged is not None:
        lines += ["![gyro check](figures/gyro_check.png)", ""]
    return "\n".join(lines)


def write_figures(out_dir: Path, figures: SfmFigures) -> None:
    figs = out_dir / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    if figures.gyro_check is not None:
        plot_gyro_check(figs / "gyro_check.png", figures.gyro_check)
    if figures.colmap is None:  # rejected: the VIO alone
        plot_top_and_side(figs / "trajectories.png",
                          [("VIO (camera)", figures.vio, VIO_STYLE)])  # fmt: skip
        return
    assert figures.t is not None and figures.disagreement_m is not None
    plot_top_and_side(
        figs / "trajectories.png",
        [
            ("VIO (camera)", figures.vio, VIO_STYLE),
            ("COLMAP (Sim(3) onto VIO)", figures.colmap, {"color": "tab:blue"}),
        ],
    )
    fig, ax = plt.subplots(figsize=(10, 3.5))
    ax.plot(figures.t - figures.t[0], figures.disagreement_m * 100, lw=1)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("VIO - COLMAP camera position (cm)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(figs / "errors.png", dpi=110)
    plt.close(fig)
