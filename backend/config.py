"""Pipeline configuration: nested frozen dataclasses, loaded from YAML with strict
keys."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from frontend.config import from_dict, load_yaml, merge, parse_overrides
from frontend.errors import InputError
from frontend.tracking import FrontendConfig

from .health import RecoveryConfig
from .initialization import InitConfig
from .noise_model import NoiseConfig
from .smoother import SmootherConfig, VisionConfig, ZuptConfig
from .timing import TimingConfig


@dataclass(frozen=True, kw_only=True)
class PipelineConfig:
    frontend: FrontendConfig = field(default_factory=FrontendConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    smoother: SmootherConfig = field(default_factory=SmootherConfig)
    vision: VisionConfig = field(default_factory=VisionConfig)
    init: InitConfig = field(default_factory=InitConfig)
    zupt: ZuptConfig = field(default_factory=ZuptConfig)
    recovery: RecoveryConfig = field(default_factory=RecoveryConfig)
    timing: TimingConfig = field(default_factory=TimingConfig)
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
    """Defaults <- each YAML file in order <- `extra` <- `--set` overrides.

    Each layer is checked on its own first (every key is optional), so an error names
    the file or the --set that holds the bad key.
    """
    layers: list[tuple[str, dict[str, Any]]] = [(f"{p}", load_yaml(p)) for p in files]
    if extra:
        layers.append(("pipeline config", extra))
    if overrides:
        layers.append(("--set", parse_overrides(overrides)))
    data: dict[str, Any] = {}
    for where, layer in layers:
        try:
            from_dict(PipelineConfig, layer, where=where)
        except InputError as exc:  # "FILE.a.b: msg" -> "FILE: a.b: msg"
            text = str(exc)
            if text.startswith(where + "."):
                text = f"{where}: {text[len(where) + 1 :]}"
            raise InputError(text) from None
        data = merge(data, layer)
    return from_dict(PipelineConfig, data, where="pipeline config")
