"""What `mobivio export` writes for the evaluation tools, one record per format:
`TrajectoryFile` (TUM, EuRoC CSV), `KittiFiles` (poses, times, ground truth beside
them) and `RpgFiles` (an rpg_trajectory_evaluation folder). The COLMAP model is
`baselines.colmap_export.ColmapModel`. Each says which paths it writes (the CLI
claims them first), writes them atomically, and says what it wrote in one line.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from frontend.datasets.atomic import atomic_dir, write_text_atomic

from .exports import (
    KittiExport,
    RpgFolder,
    kitti_gt_path,
    kitti_text,
    kitti_times,
    kitti_times_path,
)


@dataclass(frozen=True, kw_only=True)
class TrajectoryFile:
    """One text file of body poses (TUM, or EuRoC CSV with ns stamps)."""

    format: str
    """tum or euroc."""
    text: str
    """The file's content."""
    num_poses: int
    """Poses in it."""

    folder = False

    def outputs(self, out: Path) -> list[Path]:
        return [out]

    def write(self, out: Path) -> None:
        write_text_atomic(out, self.text)

    def summary(self, out: Path) -> str:
        return f"wrote {out}: {self.num_poses} poses ({self.format})"


@dataclass(frozen=True, kw_only=True)
class KittiFiles:
    """KITTI poses of cam0 (first at identity), their times and, when the sequence
    has full-pose ground truth, the ground truth on the same frames."""

    kitti: KittiExport
    """The poses and times."""

    folder = False

    def outputs(self, out: Path) -> list[Path]:
        gt = [kitti_gt_path(out)] if self.kitti.ground_truth is not None else []
        return [out, kitti_times_path(out), *gt]

    def write(self, out: Path) -> None:
        write_text_atomic(out, kitti_text(self.kitti.poses))
        write_text_atomic(kitti_times_path(out), kitti_times(self.kitti.times))
        if self.kitti.ground_truth is not None:
            write_text_atomic(kitti_gt_path(out), kitti_text(self.kitti.ground_truth))

    def summary(self, out: Path) -> str:
        k = self.kitti
        text = f"wrote {out}: {len(k.times)} cam0 poses (kitti, first at identity)"
        if k.ground_truth is not None:
            text += f", {kitti_gt_path(out).name}: ground truth on the same frames"
            if k.num_dropped:
                text += f" ({k.num_dropped} frames without ground truth left out)"
        else:
            text += f"; no ground truth file: {k.note}"
        return text + f", {kitti_times_path(out).name}"


@dataclass(frozen=True, kw_only=True)
class RpgFiles:
    """An rpg_trajectory_evaluation result folder (trials of one sequence)."""

    rpg: RpgFolder
    """Ground truth, trials and eval_cfg.yaml."""

    folder = True

    def outputs(self, out: Path) -> list[Path]:
        return [out]

    def write(self, out: Path) -> None:
        files = self.rpg.files()
        with atomic_dir(out) as tmp:
            for name, text in files.items():
                write_text_atomic(tmp / name, text)

    def summary(self, out: Path) -> str:
        return (
            f"wrote {out}: {len(self.rpg.estimates)} trial(s), align_type"
            f" {self.rpg.align_type}"
        )
