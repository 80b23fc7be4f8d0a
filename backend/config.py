"""Loading the pipeline configuration (`PipelineConfig`, defined beside the estimator
in `backend/vio/config.py`) from YAML with strict keys: files, then mappings, then
`--set`."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from frontend.config import Layer, layered, to_dict

from .vio.config import PipelineConfig

__all__ = ["PipelineConfig", "load_pipeline_config"]


def load_pipeline_config(
    files: Sequence[Path | PipelineConfig] = (),
    overrides: Sequence[str] = (),
    extra: dict[str, Any] | None = None,
) -> PipelineConfig:
    """Defaults <- each YAML file (or config) in order <- `extra` <- `--set`."""
    layers: list[Layer] = [
        ("given config", to_dict(f)) if isinstance(f, PipelineConfig) else Path(f)
        for f in files
    ]
    if extra:
        layers.append(("pipeline config", extra))
    return layered(PipelineConfig, layers, overrides, where="pipeline config")
