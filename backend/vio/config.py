"""The pipeline's configuration: nested frozen dataclasses, one per stage of the
estimator. The code's defaults are the pipeline's defaults: `PipelineConfig()` is what
`mobivio run` uses when given no --config and no --set. Loading it from YAML (strict
keys, layered files and `--set`) is `backend/config.py`'s `load_pipeline_config`."""

from __future__ import annotations

from dataclasses import dataclass, field

from frontend.config_ranges import DAY_S, between, nonneg, pos, ranged
from frontend.tracking.detect import DetectorConfig
from frontend.tracking.stereo import StereoConfig
from frontend.tracking.tracker import FrontendConfig

from .calibration import CalibrationConfig
from .health import RecoveryConfig
from .initialization import InitConfig
from .landmarks import VisionConfig
from .noise_model import NoiseConfig
from .smoother import SmootherConfig, ZuptConfig
from .timing import TimingConfig


def _pipeline_frontend() -> FrontendConfig:
    # 250 features (the tracker's own default) cost ~25 % more time for no accuracy in
    # the smoother, which also uses stereo matches at keyframes only
    return FrontendConfig(
        detector=DetectorConfig(max_features=180),
        stereo=StereoConfig(keyframes_only=True),
    )


@dataclass(frozen=True, kw_only=True)
class PipelineConfig:
    frontend: FrontendConfig = field(default_factory=_pipeline_frontend)
    """Tracking; the pipeline's defaults differ from the tracker's (180 features,
    stereo at keyframes only)."""
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    smoother: SmootherConfig = field(default_factory=SmootherConfig)
    vision: VisionConfig = field(default_factory=VisionConfig)
    init: InitConfig = field(default_factory=InitConfig)
    zupt: ZuptConfig = field(default_factory=ZuptConfig)
    recovery: RecoveryConfig = field(default_factory=RecoveryConfig)
    timing: TimingConfig = field(default_factory=TimingConfig)
    calibration: CalibrationConfig = field(default_factory=CalibrationConfig)
    """Online refinement of cam0's calibration (off by default)."""
    start_s: float = ranged(0.0, nonneg(DAY_S))
    """Skip this many seconds from the first image (e.g. to start while moving)."""
    max_duration_s: float | None = ranged(None, pos(DAY_S))
    """Process only this many seconds from the start (None: all)."""
    parallel_frontend: bool = True
    """Run the frontend in its own process, streaming frames to the smoother (2
    cores)."""
    frontend_threads: int = ranged(1, between(0, 1024))
    """OpenCV's threads in the frontend's own process (0: OpenCV's default, one per
    core; without `parallel_frontend` OpenCV keeps its default). Its pool sleeps
    between jobs (`frontend.process.OPENCV_POOL_ENV`), so a second thread makes the
    frontend alone 12-18 % faster for the same tracks and 0-8 % more CPU; 2 pays
    where a core is free beside the smoother's. On two cores it does not: with
    the smoother's keyframe updates on the other core it read -5 to +19 % end to end,
    and the update p50 rose 1-3 ms (scripts/bench_speed.py, paired; docs/results.md,
    "Speed", "More cores")."""
