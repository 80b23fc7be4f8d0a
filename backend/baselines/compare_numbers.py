"""The numbers of a VIO-vs-COLMAP comparison (`comparison.json`), as typed records.

Two layouts, one per reference (`compare.Comparison`): `TruthNumbers` when the
sequence has ground truth (both methods scored against it), `SfmNumbers` when COLMAP
is the reference (their disagreement, or no score when the gyro rejects COLMAP).
ATE statistics are evo's (rmse, mean, median, std, min, max, sse), metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..evaluation.records import inline, optional, to_json
from .gyro_check import GyroSummary


@dataclass(frozen=True, kw_only=True)
class NearestNeighbour:
    """VIO landmark -> nearest COLMAP point distances, metres."""

    median: float
    """Median distance, metres."""
    mean: float
    """Mean distance, metres."""
    p90: float
    """90th percentile, metres."""


@dataclass(frozen=True, kw_only=True)
class IcpFit:
    """Point-to-point ICP of the VIO landmarks onto the COLMAP points (5 cm)."""

    fitness: float
    """Fraction of VIO landmarks with a correspondence."""
    inlier_rmse_m: float
    """RMSE of the correspondences, metres."""
    correction_translation_m: float
    """Translation of the ICP correction, metres."""


@dataclass(frozen=True, kw_only=True)
class PointCloudStats:
    """Both point clouds in one frame; distances only with 3 points in each."""

    num_vio: int
    """VIO landmarks."""
    num_colmap: int
    """COLMAP points."""
    nn_distance_m: NearestNeighbour | None = optional()
    """Nearest-neighbour distances."""
    icp: IcpFit | None = optional()
    """The ICP fit."""


@dataclass(frozen=True, kw_only=True)
class ColmapRun:
    """What `sfm.json` says of the reconstruction, as the comparison reports it."""

    registered: int
    """Registered images."""
    num_images: int
    """Images given to COLMAP."""
    registered_percent: float
    """registered / num_images, percent."""
    lost_images: list[str]
    """Names of the images COLMAP did not register."""
    run_time_s: float
    """COLMAP's total time, seconds."""


@dataclass(frozen=True, kw_only=True)
class VioAgainstTruth:
    """The VIO's camera trajectory against the ground-truth camera, SE(3)."""

    alignment: str
    """Always "se3" (the VIO is metric)."""
    ate_rmse_m: float
    """ATE RMSE, metres."""
    ate_stats_m: dict[str, float]
    """ATE statistics, metres."""
    rot_rmse_deg: float
    """Rotation RMSE, degrees."""
    num_poses: int
    """Poses compared."""
    sim3_scale: float
    """Scale of a Sim(3) alignment (1: metric)."""
    scale_error_percent: float
    """|sim3_scale - 1|, percent."""
    rpe_1m: dict[str, float] | None
    """RPE over 1 m, metres (None: path too short)."""
    run_time_s: float
    """The VIO run's total time, seconds."""


@dataclass(frozen=True, kw_only=True)
class ColmapAgainstTruth:
    """COLMAP's camera trajectory against the ground-truth camera, Sim(3)."""

    alignment: str
    """Always "sim3" (COLMAP's scale is arbitrary)."""
    ate_rmse_m: float
    """ATE RMSE, metres."""
    ate_stats_m: dict[str, float]
    """ATE statistics, metres."""
    rot_rmse_deg: float
    """Rotation RMSE, degrees."""
    num_poses: int
    """Poses compared."""
    sim3_scale: float
    """Recovered scale, metres per COLMAP unit."""
    rpe_1m: dict[str, float] | None
    """RPE over 1 m after scaling, metres (None: path too short)."""
    run: ColmapRun = inline()
    """The reconstruction's counts and time."""
    stage_times_s: dict[str, float]
    """COLMAP's stage times, seconds."""
    gyro_check: GyroSummary
    """The reconstruction against the gyro."""


@dataclass(frozen=True, kw_only=True)
class TruthNumbers:
    """`comparison.json` with ground truth."""

    sequence: str
    """Sequence name."""
    vio: VioAgainstTruth
    """The VIO against ground truth."""
    colmap: ColmapAgainstTruth
    """COLMAP against ground truth."""
    path_length_m: float
    """Ground-truth camera path over COLMAP's images, metres."""
    run_time_ratio_colmap_over_vio: float
    """COLMAP's time over the VIO's."""
    point_clouds: PointCloudStats
    """Both clouds in the ground-truth frame."""

    def to_json(self) -> dict[str, Any]:
        return to_json(self)


@dataclass(frozen=True, kw_only=True)
class VioVsColmap:
    """COLMAP's camera trajectory mapped onto the VIO's by Sim(3): disagreement."""

    alignment: str
    """Always "sim3 (COLMAP onto VIO)"."""
    ate_rmse_m: float
    """Disagreement RMSE, metres."""
    ate_stats_m: dict[str, float]
    """Disagreement statistics, metres."""
    rot_rmse_deg: float
    """Rotation disagreement RMSE, degrees."""
    num_poses: int
    """Poses compared."""
    colmap_scale_m_per_unit: float
    """Recovered scale, metres per COLMAP unit."""
    rpe_1m: dict[str, float] | None
    """RPE over 1 m, metres (None: path too short)."""
    path_length_m: float
    """The VIO camera's path, metres."""


@dataclass(frozen=True, kw_only=True)
class VioTime:
    """The VIO run's time."""

    run_time_s: float
    """Total, seconds."""


@dataclass(frozen=True, kw_only=True)
class ColmapReference:
    """The reconstruction when it is (or was to be) the reference."""

    run: ColmapRun = inline()
    """The reconstruction's counts and time."""
    gyro_check: GyroSummary
    """The reconstruction against the gyro."""


@dataclass(frozen=True, kw_only=True)
class SfmNumbers:
    """`comparison.json` without ground truth: COLMAP is the reference, or (the gyro
    rejects it) there is none and nothing is scored."""

    sequence: str
    """Sequence name."""
    reference: str | None
    """"colmap", or None when COLMAP was rejected."""
    reference_rejected: str | None = optional()
    """Why COLMAP is not the reference."""
    reference_note: str
    """What the numbers mean."""
    vio_vs_colmap: VioVsColmap | None = optional()
    """The disagreement (None: rejected)."""
    vio: VioTime
    """The VIO run's time."""
    colmap: ColmapReference
    """The reconstruction."""
    point_clouds: PointCloudStats | None = optional()
    """Both clouds in the VIO frame (None: rejected)."""

    def to_json(self) -> dict[str, Any]:
        return to_json(self)
