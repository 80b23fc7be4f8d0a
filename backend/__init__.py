"""mobivio backend: measurements -> trajectory (GTSAM), evaluation, baselines, CLI.

The Python API (imported lazily, so `mobivio --help` stays fast)::

    from backend import run_sequence
    run = run_sequence("V1_01_easy", overrides=["smoother.lag_s=3"])
    print(run.metrics.ate.rmse_m)  # typed: backend.evaluation.run_metrics
    run.write("runs/V1_01_easy")

Likewise `simulate_sequence`, `sfm_sequence`, `compare_runs`, `run_and_compare`,
`characterize_imu`, `characterize_sequence`, `track_sequence`, `export_run`,
`imu_consistency` and `evaluate_trajectories` (see `backend.stages`; each returns a
typed result), and `PipelineConfig` (its defaults are the CLI's defaults).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .config import PipelineConfig
    from .stages import (
        characterize_imu,
        characterize_sequence,
        compare_runs,
        evaluate_trajectories,
        export_run,
        imu_consistency,
        run_and_compare,
        run_sequence,
        sfm_sequence,
        simulate_sequence,
        track_sequence,
    )

_EXPORTS = {
    "PipelineConfig": "config",
    "characterize_imu": "stages",
    "characterize_sequence": "stages",
    "compare_runs": "stages",
    "evaluate_trajectories": "stages",
    "export_run": "stages",
    "imu_consistency": "stages",
    "run_and_compare": "stages",
    "run_sequence": "stages",
    "sfm_sequence": "stages",
    "simulate_sequence": "stages",
    "track_sequence": "stages",
}
__all__ = [
    "PipelineConfig",
    "characterize_imu",
    "characterize_sequence",
    "compare_runs",
    "evaluate_trajectories",
    "export_run",
    "imu_consistency",
    "run_and_compare",
    "run_sequence",
    "sfm_sequence",
    "simulate_sequence",
    "track_sequence",
]


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'backend' has no attribute {name!r}")
    return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
