"""Allowed ranges of every numeric config field, checked when a config is built.

Keys are `ClassName.field`; the table is kept next to the loader (and not in each
stage module) so one test can assert that no numeric field of any config class is
missing from it. Every number must also be finite. Tuples are checked per item.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from .errors import InputError


class Range(NamedTuple):
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    """True: the value must be strictly greater than `low`."""

    def holds(self, x: float) -> bool:
        above = x > self.low if self.low_open else x >= self.low
        return above and x <= self.high

    def text(self) -> str:
        low = f"> {self.low:g}" if self.low_open else f">= {self.low:g}"
        if math.isinf(self.high):
            return low
        return f"{low} and <= {self.high:g}"


def pos(high: float = math.inf) -> Range:
    return Range(0.0, high, True)


def nonneg(high: float = math.inf) -> Range:
    return Range(0.0, high)


def between(low: float, high: float) -> Range:
    return Range(low, high)


ANY = Range()
UNIT = between(0.0, 1.0)
ANGLE = between(0.0, 180.0)
DAY_S = 86_400.0
COUNT = between(1, 1_000_000)
SEED = between(0, 2**32 - 1)
WINDOW_PX = between(3, 101)

RANGES: dict[str, Range] = {
    # pipeline (backend)
    "PipelineConfig.start_s": nonneg(DAY_S),
    "PipelineConfig.frontend_threads": between(0, 1024),
    "PipelineConfig.max_duration_s": pos(DAY_S),
    "SmootherConfig.lag_s": pos(3600),
    "SmootherConfig.max_window_keyframes": between(0, 1_000_000),
    "SmootherConfig.bias_segment_s": pos(3600),
    "SmootherConfig.substeps": between(1, 100),
    "SmootherConfig.relinearize_threshold": nonneg(),
    "SmootherConfig.extra_iterations": between(0, 100),
    "SmootherConfig.relinearize_skip": COUNT,
    "SmootherConfig.max_imu_gap_s": pos(3600),
    "SmootherConfig.gap_variance_factor": Range(1.0, 1e6),
    "SmootherConfig.td_random_walk_s": pos(1),
    "SmootherConfig.reset_rotation_sigma_rad": pos(10),
    "SmootherConfig.reset_position_sigma_m": pos(),
    "SmootherConfig.reset_velocity_sigma_m_s": pos(),
    "SmootherConfig.reset_accel_bias_sigma_m_s2": pos(),
    "SmootherConfig.reset_gyro_bias_sigma_rad_s": pos(),
    "BiasPriorConfig.accel_sigma_m_s2": pos(),
    "BiasPriorConfig.gyro_sigma_rad_s": pos(),
    "BiasPriorConfig.estimated_gyro_sigma_rad_s": pos(),
    "RecoveryConfig.max_vision_gap_s": pos(3600),
    "RecoveryConfig.max_speed_m_s": pos(),
    "RecoveryConfig.max_accel_bias_m_s2": pos(),
    "RecoveryConfig.max_gyro_bias_rad_s": pos(),
    "RecoveryConfig.max_rejected_fraction": UNIT,
    "RecoveryConfig.min_known_observations": between(1, 1_000_000),
    "RecoveryConfig.max_disagreements": between(1, 10_000),
    "RecoveryConfig.min_tracked_landmarks": between(0, 1_000_000),
    "RecoveryConfig.max_resets": between(1, 10_000),
    "RecoveryConfig.reset_window_s": pos(3600),
    "SmootherConfig.gap_gate_factor": Range(1.0, 1e6),
    "TimingConfig.td_s": between(-1, 1),
    "TimingConfig.readout_s": nonneg(1),
    "TimingConfig.exposure_s": nonneg(1),
    "TimingConfig.td_sigma_s": pos(1),
    "CalibrationConfig.rotation_sigma_deg": pos(30),
    "CalibrationConfig.translation_sigma_m": pos(1),
    "CalibrationConfig.focal_sigma": pos(0.5),
    "CalibrationConfig.principal_point_sigma_px": pos(1000),
    "TimingConfig.td_max_offset_s": pos(1),
    "VisionConfig.pixel_sigma_px": pos(1e3),
    "VisionConfig.robust_k": pos(),
    "VisionConfig.max_reprojection_error_px": pos(),
    "VisionConfig.landmark_prior_sigma_m": pos(),
    "VisionConfig.min_depth_m": pos(),
    "VisionConfig.max_depth_m": pos(),
    "VisionConfig.min_parallax_deg": ANGLE,
    "VisionConfig.min_mono_observations": between(2, 10_000),
    "VisionConfig.max_new_landmarks": between(0, 1_000_000),
    "VisionConfig.max_right_views": between(0, 1_000_000),
    "VisionConfig.stereo_min_keyframes": between(1, 2),
    "ZuptConfig.max_flow_px": nonneg(),
    "ZuptConfig.max_gyro_std": nonneg(),
    "ZuptConfig.sigma_velocity": pos(),
    "NoiseConfig.inflation": pos(1e6),
    "NoiseConfig.integration_sigma": nonneg(),
    "NoiseConfig.min_random_walk_accel": nonneg(),
    "NoiseConfig.min_random_walk_gyro": nonneg(),
    "InitConfig.window_s": pos(3600),
    "InitConfig.max_gyro_std": pos(),
    "InitConfig.max_accel_std": pos(),
    "InitConfig.block_s": pos(3600),
    "AlignmentConfig.min_window_s": pos(3600),
    "AlignmentConfig.max_window_s": pos(3600),
    "AlignmentConfig.min_keyframes": between(3, 10_000),
    "AlignmentConfig.min_points": between(3, 1_000_000),
    "AlignmentConfig.min_parallax_deg": ANGLE,
    "AlignmentConfig.max_reprojection_px": pos(),
    "AlignmentConfig.max_gravity_error": pos(),
    "AlignmentConfig.max_scale_error": pos(),
    "AlignmentConfig.accel_bias_sigma": pos(),
    "AlignmentConfig.give_up_s": nonneg(DAY_S),
    "AlignmentConfig.max_bootstrap_pairs": between(1, 1000),
    "SfmConfig.camera": between(0, 9),
    "SfmConfig.frame_step": COUNT,
    "SfmConfig.max_frames": between(2, 1_000_000),
    "SfmConfig.max_num_features": between(1, 100_000),
    "SfmConfig.first_octave": between(-1, 8),
    "SfmConfig.overlap": COUNT,
    "SfmConfig.abs_pose_min_num_inliers": between(3, 1_000_000),
    "SfmConfig.init_min_num_inliers": between(3, 1_000_000),
    "SfmConfig.init_min_tri_angle_deg": pos(180),
    "SfmConfig.num_threads": between(-1, 1024),
    "SfmConfig.seed": SEED,
    # frontend
    "FrontendConfig.refine_window_px": between(3, 11),  # the mosaic's 15 px cells
    "FrontendConfig.refine_every": between(0, 1_000_000),
    "SkipConfig.max_in_row": between(0, 100),
    "SkipConfig.max_flow_px": nonneg(),
    "SkipConfig.max_rotation_deg": nonneg(180),
    "FrontendConfig.photometric_sigma_px": nonneg(1000),
    "FrontendConfig.max_anchor_disagreement_px": pos(),
    "FrontendConfig.keyframe_threshold_px": nonneg(),
    "FrontendConfig.num_check_keyframes": between(0, 100),
    "FrontendConfig.blank_max_std": nonneg(255),
    "FrontendConfig.saturated_fraction": UNIT,
    "FrontendConfig.max_stereo_dt_s": nonneg(1),
    "FrontendConfig.stereo_clahe_clip_limit": nonneg(1e3),
    "ExposureConfig.min_points": between(3, 100_000),
    "ExposureConfig.min_change_grey": nonneg(255),
    "ExposureConfig.min_significance": nonneg(1000),
    "ExposureConfig.step_grey": nonneg(255),
    "DetectorConfig.max_features": between(1, 100_000),
    "DetectorConfig.replenish_ratio": UNIT,
    "DetectorConfig.min_distance_px": nonneg(1e4),
    "DetectorConfig.quality_level": Range(0.0, 1.0, True),
    "DetectorConfig.block_size": between(1, 99),
    "DetectorConfig.grid_rows": between(1, 100),
    "DetectorConfig.grid_cols": between(1, 100),
    "DetectorConfig.border_px": between(0, 1000),
    "KltConfig.window_px": WINDOW_PX,
    "KltConfig.levels": between(0, 8),
    "KltConfig.max_iterations": between(1, 1000),
    "KltConfig.epsilon": pos(),
    "KltConfig.max_fb_error_px": pos(),
    "KltConfig.backward_levels": between(0, 8),
    "KltConfig.prewarp_min_deg": ANGLE,
    "OutlierConfig.threshold_px": pos(),
    "OutlierConfig.confidence": Range(0.0, 0.999999, True),
    "OutlierConfig.min_parallax_px": nonneg(),
    "OutlierConfig.max_gyro_disagreement_deg": ANGLE,
    "OutlierConfig.min_points": between(5, 100_000),
    "StereoConfig.max_epipolar_error_px": pos(),
    "StereoConfig.prior_depth_m": pos(),
    "StereoConfig.min_depth_m": pos(),
    "StereoConfig.max_depth_m": pos(),
    "StereoConfig.refine_window_px": WINDOW_PX,
    "KeyframeConfig.min_parallax_px": nonneg(),
    "KeyframeConfig.min_tracked_fraction": UNIT,
    "KeyframeConfig.max_interval_s": pos(3600),
    "KeyframeConfig.min_interval_s": nonneg(3600),
    # IMU logs and their analysis
    "LogConfig.rate_hz": pos(1e6),
    "LogConfig.accel_lsb_per_g": pos(),
    "LogConfig.gyro_lsb_per_dps": pos(),
    "CharacterizeConfig.block_size": between(2, 100_000_000),
    "CharacterizeConfig.detrend_window_s": pos(DAY_S),
    "CharacterizeConfig.welch_segment_s": pos(DAY_S),
    "CharacterizeConfig.allan_per_decade": between(1, 1000),
    "CharacterizeConfig.min_duration_s": nonneg(DAY_S),
    "CharacterizeConfig.agreement_tolerance": pos(),
    "CharacterizeConfig.num_lags": between(1, 10_000),
    "CharacterizeConfig.seed": SEED,
    # simulator
    "SimulatorConfig.duration_s": pos(3600),
    "SimulatorConfig.seed": SEED,
    "SimulatorConfig.start_time_ns": between(0, 2**62),
    "MotionConfig.start_s": nonneg(DAY_S),
    "MotionConfig.smoothing_s": nonneg(60),
    "ImuSimConfig.rate_hz": pos(10_000),
    "CameraSimConfig.rate_hz": pos(1000),
    "CameraSimConfig.width": between(16, 8192),
    "CameraSimConfig.height": between(16, 8192),
    "CameraSimConfig.intrinsics": between(-1e5, 1e5),
    "CameraSimConfig.distortion_coeffs": between(-10, 10),
    "CameraSimConfig.body_from_cam": between(-1e3, 1e3),
    "CameraSimConfig.body_from_cam1": between(-1e3, 1e3),
    "CameraSimConfig.baseline_m": pos(100),
    "CameraSimConfig.time_offset_s": between(-1, 1),
    "SceneConfig.room_size_m": pos(1000),
    "SceneConfig.num_boxes": between(0, 1000),
    "SceneConfig.texel_m": pos(1),
    "SceneConfig.ambient": UNIT,
    "SceneConfig.image_noise_sigma": nonneg(255),
    "HandheldConfig.center_m": between(-1e3, 1e3),
    "HandheldConfig.amplitude_m": nonneg(100),
    "HandheldConfig.target_distance_m": pos(1000),
    "HandheldConfig.target_amplitude_m": nonneg(1000),
    "HandheldConfig.frequency_range_hz": pos(100),
    "HandheldConfig.num_components": between(1, 50),
    "HandheldConfig.tremor_amplitude_m": nonneg(1),
    "HandheldConfig.roll_amplitude_deg": nonneg(90),
    "HandheldConfig.static_start_s": nonneg(3600),
    "HandheldConfig.ramp_s": nonneg(3600),
    "CameraEffectsConfig.readout_s": nonneg(1),
    "CameraEffectsConfig.exposure_s": nonneg(1),
    "CameraEffectsConfig.blur_samples": between(1, 100),
    "CameraEffectsConfig.td_s": between(-1, 1),
    "CameraEffectsConfig.intrinsics_error": nonneg(1),
    "CameraEffectsConfig.extrinsics_rotation_error_deg": ANGLE,
    "CameraEffectsConfig.extrinsics_translation_error_m": nonneg(10),
    "AutoExposureConfig.gain_amplitude": Range(0.0, 1.0),
    "AutoExposureConfig.period_s": pos(3600),
    "AutoExposureConfig.step_rate_hz": nonneg(1000),
    "AutoExposureConfig.step_size": nonneg(10),
    "AutoExposureConfig.offset_amplitude": nonneg(255),
    "HandheldConfig.sample_rate_hz": pos(10_000),
    "HandheldConfig.translation_delay_s": nonneg(3600),
    # mobivio imu consistency (backend/evaluation/consistency.py)
    "ConsistencyConfig.windows_s": pos(DAY_S),
    "ConsistencyConfig.spacing_s": pos(DAY_S),
    "ConsistencyConfig.flight_speed_m_s": nonneg(1000),
    "ConsistencyConfig.margin_s": nonneg(DAY_S),
    "ConsistencyConfig.substeps": between(1, 1000),
    "ConsistencyConfig.short_window_s": pos(DAY_S),
    "ConsistencyConfig.gt_position_sigma_m": nonneg(1000),
    "ConsistencyConfig.gt_velocity_sigma_m_s": nonneg(1000),
    "ConsistencyConfig.gt_attitude_sigma_rad": nonneg(10),
    "ConsistencyConfig.gt_gyro_bias_sigma_rad_s": nonneg(10),
    "ConsistencyConfig.gt_accel_bias_sigma_m_s2": nonneg(100),
}

LENGTHS: dict[str, tuple[int, ...]] = {
    "CameraSimConfig.intrinsics": (4,),
    "SceneConfig.room_size_m": (3,),
    "HandheldConfig.center_m": (3,),
    "HandheldConfig.amplitude_m": (3,),
    "HandheldConfig.target_amplitude_m": (3,),
    "HandheldConfig.frequency_range_hz": (2,),
    "ConsistencyConfig.windows_s": tuple(range(1, 65)),
}
"""Allowed numbers of items of tuple fields (`ClassName.field`)."""

INCREASING = {"HandheldConfig.frequency_range_hz"}
"""Tuple fields whose items must not decrease (a (low, high) range)."""

ORDERED: tuple[tuple[str, str, str], ...] = (
    ("KeyframeConfig", "min_interval_s", "max_interval_s"),
    ("AlignmentConfig", "min_window_s", "max_window_s"),
    ("VisionConfig", "min_depth_m", "max_depth_m"),
    ("StereoConfig", "min_depth_m", "max_depth_m"),
)
"""(class, smaller, larger) pairs: `smaller` must not exceed `larger`."""


def check_value(cls_name: str, name: str, value: Any, where: str) -> None:
    """InputError if a numeric `value` is not finite or outside its range, or a tuple
    has the wrong number of items or (a range) decreases."""
    key = f"{cls_name}.{name}"
    if isinstance(value, tuple) and key in LENGTHS and len(value) not in LENGTHS[key]:
        n = LENGTHS[key]
        want = f"{n[0]}" if len(n) == 1 else f"{n[0]} to {n[-1]}"
        raise InputError(f"{where}: {len(value)} values given; it takes {want}")
    if isinstance(value, tuple) and key in INCREASING and list(value) != sorted(value):
        raise InputError(
            f"{where}: {list(value)} decreases; give the range from low to high"
        )
    items = value if isinstance(value, tuple) else (value,)
    for x in items:
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            continue
        if not math.isfinite(x):
            raise InputError(f"{where}: {x} is not a finite number")
        rng = RANGES.get(f"{cls_name}.{name}")
        if rng is not None and not rng.holds(x):
            raise InputError(
                f"{where}: {x:g} is out of range; use a value {rng.text()}"
            )


def check_order(cls_name: str, values: dict[str, Any], where: str) -> None:
    """InputError if a (min, max) pair of one config is reversed."""
    for owner, small, large in ORDERED:
        a, b = values.get(small), values.get(large)
        if owner == cls_name and a is not None and b is not None and a > b:
            raise InputError(
                f"{where}: {small} = {a:g} exceeds {large} = {b:g}; swap or fix them"
            )
