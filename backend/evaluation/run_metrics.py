"""The numbers of one VIO run (`metrics.json`), as typed records.

`RunMetrics.to_json()` is the file, key for key in today's order
(`records.to_json`); `RunMetrics.from_json` reads it back. The accuracy fields are
there only when the sequence has ground truth; an accuracy number that cannot be
computed is None with its `undefined_reason`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .records import from_json, optional, to_json


@dataclass(frozen=True, kw_only=True)
class SegmentInfo:
    """One continuous tracking stretch (`vio.estimator.Segment`)."""

    id: int
    """Segment id, from 0 in time order."""
    init_method: str
    """How it started: static, visual_inertial, moving_approximate, ground_truth."""
    start_t: float
    """First estimated state, seconds (sequence clock)."""
    end_t: float
    """Last estimated state, seconds."""
    latency_s: float
    """From the start of the initialization wait to its success, seconds."""
    end_reason: str
    """Why it ended (`end_of_sequence`, or the health check that ended it)."""


@dataclass(frozen=True, kw_only=True)
class CameraTimingMetrics:
    """The camera clock and exposure as the run used them."""

    td_s: float
    """Camera-IMU offset at the last keyframe (t_imu = t_cam + td), seconds."""
    td_estimated: bool
    """Whether td was a smoother state (else the prior, held)."""
    readout_s: float
    """Rolling-shutter readout corrected for, seconds (0: global shutter)."""
    rolling_shutter_stamp: str
    """The image row cam0's stamps name (`frontend.clock`)."""
    td_at_bound_keyframes: int
    """Keyframes whose td estimate reached its bound."""
    exposure_changes: int
    """Frames at which exposure compensation engaged."""
    exposure_gain_range: tuple[float, float]
    """Smallest and largest exposure gain applied (1: none)."""


@dataclass(frozen=True, kw_only=True)
class CalibrationMetrics:
    """The refined calibration of the last segment (`vio.calibration.Refinement`);
    a field the refinement mode does not estimate is absent."""

    refine: str
    """What was refined: extrinsics or all."""
    body_from_cam0: list[list[float]]
    """(4, 4) refined cam0 extrinsics, metres."""
    body_from_cams: list[list[list[float]]]
    """(C, 4, 4) every camera's refined extrinsics, metres."""
    rotation_change_deg: float
    """Rotation of cam0's extrinsics from the written one, degrees."""
    translation_change_m: list[float]
    """(3,) translation change of cam0's extrinsics, metres."""
    rotation_sigma_deg: list[float] | None = optional()
    """(3,) posterior sigma of the rotation, degrees."""
    translation_sigma_m: list[float] | None = optional()
    """(3,) posterior sigma of the translation, metres."""
    rotation_observed: bool | None = optional()
    """Every rotation sigma below half its prior's."""
    translation_observed: bool | None = optional()
    """Every translation sigma below half its prior's."""
    intrinsics: list[float] | None = optional()
    """cam0's refined fx, fy, cx, cy, pixels (refine: all)."""
    intrinsics_sigma: list[float] | None = optional()
    """(4,) their posterior sigmas, pixels."""
    focal_observed: bool | None = optional()
    """Both focal sigmas below half their prior's."""
    principal_point_observed: bool | None = optional()
    """Both principal-point sigmas below half their prior's."""


@dataclass(frozen=True, kw_only=True)
class TimingMetrics:
    """Wall and CPU time of the run (contended on a shared host: judge speed with
    scripts/bench_speed.py)."""

    frontend_s: float
    """Wall time of the frontend, seconds."""
    backend_s: float
    """Wall time of the estimator, seconds."""
    total_s: float
    """Wall time of the whole run, seconds."""
    sequence_s: float
    """Span of the estimated frames, seconds of sequence."""
    real_time_factor: float
    """sequence_s / total_s (inf: no time spent)."""
    frontend_cpu_s: float
    """CPU time of the frontend's process, seconds."""
    estimator_cpu_s: float
    """CPU time of this process (the frontend too when not parallel), seconds."""
    cpu_per_sequence_s: float
    """CPU seconds per second of sequence."""
    update_ms_p50: float
    """Median smoother update, milliseconds."""
    update_ms_p95: float
    """95th percentile smoother update, milliseconds."""
    frontend_ms_per_frame: float
    """Frontend time per frame, milliseconds."""
    covariance_ms_p50: float | None = optional()
    """Median pose covariance computation, milliseconds (smoother.covariance)."""


@dataclass(frozen=True, kw_only=True)
class PoseCovarianceMetrics:
    """The keyframe pose covariances (smoother.covariance)."""

    position_sigma_m_p50: float | None
    """Median over keyframes of sqrt(trace) of the position block, metres (None:
    every one indeterminate)."""
    num_indeterminate: int
    """Keyframes whose covariance was indeterminate."""


@dataclass(frozen=True, kw_only=True)
class AteMetrics:
    """SE(3)-aligned ATE of the causal trajectory against interpolated truth."""

    alignment: str
    """Always "se3"."""
    reference: str
    """What the estimate is compared with."""
    rmse_m: float | None
    """Position RMSE, metres (None: undefined)."""
    mean_m: float | None
    """Mean position error, metres."""
    median_m: float | None
    """Median position error, metres."""
    max_m: float | None
    """Largest position error, metres."""
    rot_rmse_deg: float | None
    """Rotation RMSE, degrees."""
    num_pairs: int
    """Estimate poses compared."""
    path_length_m: float
    """Ground-truth path length over the estimate's span, metres."""
    rmse_percent_of_path: float | None
    """rmse_m as a percentage of path_length_m."""
    undefined_reason: str | None = optional()
    """Why the ATE is undefined (a static or too short stretch)."""


@dataclass(frozen=True, kw_only=True)
class SegmentAte:
    """SE(3) ATE of one segment aligned on its own (its own position and yaw)."""

    id: int
    """Segment id."""
    num_poses: int
    """Trajectory poses in the segment."""
    rmse_m: float | None
    """Position RMSE, metres (None: undefined)."""
    path_length_m: float | None
    """Ground-truth path over the segment, metres (None: fewer than 3 poses)."""
    rmse_percent_of_path: float | None
    """rmse_m as a percentage of path_length_m."""
    undefined_reason: str | None = optional()
    """Why the ATE is undefined."""


@dataclass(frozen=True, kw_only=True)
class PosyawAte:
    """4-DoF (position + yaw) aligned ATE, the VIO convention."""

    alignment: str
    """Always "posyaw"."""
    rmse_m: float | None
    """Position RMSE, metres (None: undefined)."""
    max_m: float | None
    """Largest position error, metres."""
    rot_rmse_deg: float | None
    """Rotation RMSE, degrees."""
    rmse_percent_of_path: float | None
    """rmse_m as a percentage of the ground-truth path."""
    undefined_reason: str | None = optional()
    """Why the ATE is undefined."""


@dataclass(frozen=True, kw_only=True)
class KeyframeAte:
    """SE(3) ATE of one keyframe estimate (causal, fixed-lag or batch)."""

    rmse_m: float | None
    """Position RMSE, metres (None: undefined)."""
    rot_rmse_deg: float | None
    """Rotation RMSE, degrees."""
    num_pairs: int
    """Keyframes compared."""
    undefined_reason: str | None = optional()
    """Why the ATE is undefined."""


@dataclass(frozen=True, kw_only=True)
class NoiseEstimate:
    """The white-noise floor read from the run's IMU spectrum
    (`frontend.imu_noise.in_motion`)."""

    method: str
    """How it was read."""
    band_hz: list[float]
    """The frequency band of the floor, Hz."""
    duration_s: float
    """IMU time used, seconds."""
    segment_samples: int
    """Samples per Welch segment."""
    num_segments: int
    """Welch segments."""
    density: dict[str, float]
    """Density per axis (accel_x..gyro_z): m/s^2/sqrt(Hz), rad/s/sqrt(Hz)."""
    sub_band_spread: dict[str, float]
    """Max / min of the sub-band densities per axis (1: a flat floor)."""
    sub_bands_kept: dict[str, int]
    """Sub-bands above the motion per axis."""


@dataclass(frozen=True, kw_only=True)
class RandomWalks:
    """Bias random walks: accel x, y, z (m/s^3/sqrt(Hz)), then gyro
    (rad/s^2/sqrt(Hz))."""

    stated: list[float]
    """As the noise model states them."""
    used: list[float]
    """As the run used them (noise.adapt_walks scales them)."""


@dataclass(frozen=True, kw_only=True)
class NoiseMetrics:
    """The IMU noise the run used and where it came from (`stages.run_noise`)."""

    source: str
    """The device file, the sequence's stated noise, or the estimate."""
    stated: dict[str, float]
    """Stated white-noise densities per axis (accel_x..gyro_z)."""
    used: dict[str, float]
    """The densities the run used."""
    adapted: bool
    """Whether `noise.adapt` replaced the white noise by the estimate."""
    inflation: float
    """noise.inflation, on every sigma."""
    adapt_failed: str | None = optional()
    """Why the stated model was kept although noise.adapt was on."""
    random_walks: RandomWalks | None = optional()
    """The random walks (adapted runs)."""
    estimate: NoiseEstimate | None = optional()
    """The spectrum's estimate (adapted runs)."""


@dataclass(frozen=True, kw_only=True)
class RunMetrics:
    """Everything `metrics.json` holds, in its key order."""

    sequence: str
    """Sequence name."""
    sequence_path: str
    """Absolute path of the sequence folder."""
    init_method: str
    """How the first segment started."""
    lag_s: float
    """Fixed-lag window, seconds."""
    num_frames: int
    """Frames the frontend delivered."""
    num_keyframes: int
    """Keyframes the smoother added."""
    num_landmarks: int
    """Landmarks the smoother added."""
    tracked_frames: int
    """Frames tracked (not skipped)."""
    dropped_frames: dict[str, int]
    """Frames neither tracked nor skipped, by status."""
    frames_without_imu: int
    """Frames outside the IMU's span."""
    frontend_resets: int
    """Times the frontend restarted its tracks."""
    recoveries: dict[str, int]
    """Smoother recoveries by kind."""
    num_recoveries: int
    """Their sum."""
    zupt_keyframes: int
    """Keyframes with a zero-velocity update."""
    first_frame_t: float
    """First delivered frame, seconds."""
    num_segments: int
    """Tracking segments."""
    num_reinitializations: int
    """num_segments - 1."""
    startup_latency_s: float
    """From the first frame to the first initialization, seconds."""
    time_initializing_s: float
    """From the first frame to the first estimated state, seconds."""
    time_lost_s: float
    """Time not tracking after the first estimate, seconds."""
    frames_tracking: int
    """Frames with status tracking."""
    frames_not_tracking: int
    """Frames with any other status."""
    segments: list[SegmentInfo]
    """The segments, in order."""
    camera_timing: CameraTimingMetrics
    """Clock offset, readout and exposure."""
    calibration: CalibrationMetrics | None
    """The refined calibration (None: as written)."""
    timing: TimingMetrics
    """Wall and CPU time."""
    pose_covariance: PoseCovarianceMetrics | None = optional()
    """Keyframe covariances (smoother.covariance only)."""
    ate: AteMetrics | None = optional()
    """SE(3) ATE (ground truth only)."""
    ate_segments: list[SegmentAte] | None = optional()
    """Per-segment ATE (ground truth only)."""
    ate_posyaw: PosyawAte | None = optional()
    """4-DoF ATE (ground truth only)."""
    rpe: dict[str, dict[str, float] | None] | None = optional()
    """RPE statistics (evo's: rmse, mean, ...; metres) by segment length ("1m");
    None where undefined (ground truth only)."""
    ate_keyframes: dict[str, KeyframeAte] | None = optional()
    """Keyframe ATE by estimate: causal, fixed_lag, batch (ground truth only)."""
    noise: NoiseMetrics | None = optional()
    """The IMU noise used (`run_sequence` sets it)."""

    def to_json(self) -> dict[str, Any]:
        """The mapping `metrics.json` holds."""
        return to_json(self)

    def __getitem__(self, key: str) -> Any:
        """`run.metrics["ate"]["rmse_m"]` as before the metrics were typed: the
        metrics.json value of `key` (KeyError for a key it does not hold)."""
        return self.to_json()[key]

    @classmethod
    def from_json(cls, data: dict[str, Any], where: str = "metrics.json") -> RunMetrics:
        """Read `metrics.json`'s mapping (ValueError names a key that does not fit)."""
        return from_json(cls, data, where)
