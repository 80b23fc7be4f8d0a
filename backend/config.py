"""Pipeline configuration: nested frozen dataclasses, loaded from YAML with strict
keys."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from frontend.config import from_dict, load_yaml, merge, parse_overrides
from frontend.tracking import FrontendConfig

from .initialization import InitConfig
from .noise_model import NoiseConfig
from .smoother import SmootherConfig, VisionConfig, ZuptConfig


@dataclass(frozen=True, kw_only=True)
class PipelineConfig:
    frontend: FrontendConfig = field(default_factory=FrontendConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    smoother: SmootherConfig = field(default_factory=SmootherConfig)
    vision: VisionConfig = field(default_factory=VisionConfig)
    init: InitConfig = field(default_factory=InitConfig)
    zupt: ZuptConfig = field(default_factory=ZuptConfig)
    start_s: float = 0.0
    """Skip this many seconds from the first image (e.g. to start while moving)."""
    max_duration_s: float | None = None
    """Process only this many seconds from the start (None: all)."""
    parallel_frontend: bool = True
    """Run the frontend in its own process, streaming frames to the smoother (2
    cores)."""


def load_pipeline_config(
    files: list[Path],
    overrides: list[str] | None = None,
    extra: dict[str, Any] | None = None,
) -> PipelineConfig:
    """Defaults <- each YAML file in order <- `extra` <- `--set` overrides."""
    data: dict[str, Any] = {}
    where = "pipeline config"
    for path in files:
        data = merge(data, load_yaml(path))
        where = f"{path}"
    if extra:
        data = merge(data, extra)
    if overrides:
        data = merge(data, parse_overrides(overrides))
    return from_dict(PipelineConfig, data, where=where)
