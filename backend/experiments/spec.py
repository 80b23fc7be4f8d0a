"""Config-driven experiments: a grid of pipeline overrides over several sequences.

Each run gets its own folder named by a stable hash of its sequence and resolved
config; a run is finished when its `metrics.json` exists (written last, atomically),
so `--resume` skips finished runs and redoes the rest. Results: results.csv,
results.md, one plot per swept parameter, metadata.json.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import logging
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from frontend.config import dump_yaml, from_dict, layered, load_yaml, merge
from frontend.config_ranges import SEED, ranged
from frontend.datasets import is_sequence
from frontend.errors import InputError
from frontend.paths import checked_name, looks_like_path, path_in_file
from frontend.sim import SimulatorConfig

from ..baselines.sfm import SfmConfig
from ..config import PipelineConfig
from ..resources import sim_preset_path

logger = logging.getLogger(__name__)

DEFAULT_METRICS = (
    "ate.rmse_m",
    "ate.rmse_percent_of_path",
    "timing.real_time_factor",
    "num_recoveries",
)


@dataclass(frozen=True, kw_only=True)
class SimulateEntry:
    """`sequences[i].simulate`: generate the sequence with the simulator."""

    preset: str = ""
    """Simulator preset (a name in configs/sim, or a YAML path)."""
    seed: int = ranged(0, SEED)
    """Random seed of the simulation (the simulator's `seed`)."""
    set: dict[str, Any] = field(default_factory=dict)
    """Simulator overrides, dotted keys (e.g. `camera.rate_hz: 15`)."""

    def __post_init__(self) -> None:
        if not self.preset:
            raise ValueError("needs a preset (e.g. tablet)")


@dataclass(frozen=True, kw_only=True)
class SequenceEntry:
    """One item of `sequences`: a folder, or a simulation."""

    path: str | None = None
    """Sequence folder, relative to the experiment file."""
    simulate: SimulateEntry | None = None
    """Simulate the sequence instead."""
    label: str | None = None
    """Name in tables and plots [folder name, or preset_sSEED]."""

    def __post_init__(self) -> None:
        if (self.path is None) == (self.simulate is None):
            raise ValueError("needs exactly one of 'path' or 'simulate'")


@dataclass(frozen=True, kw_only=True)
class ExperimentFile:
    """The experiment YAML, as written (built by the typed config machinery)."""

    name: str | None = None
    """Experiment name [file name]."""
    description: str = ""
    """Free text."""
    sequences: tuple[SequenceEntry, ...] = ()
    """The sequences every run is repeated on."""
    base: dict[str, Any] = field(default_factory=dict)
    """Pipeline config keys shared by all runs (over the defaults)."""
    grid: dict[str, Any] = field(default_factory=dict)
    """Dotted pipeline key -> list of values; every combination is run."""
    runs: tuple[dict[str, Any], ...] = ()
    """Explicit override sets (dotted keys), crossed with the grid."""
    metrics: tuple[str, ...] = DEFAULT_METRICS
    """Dotted metrics.json keys tabulated."""
    plots: tuple[dict[str, Any], ...] = ()
    """`{x: swept key or sequence, y: metric}` per plot [one per swept key]."""
    sfm: bool = False
    """Also run the COLMAP baseline and the comparison for each run."""
    sfm_config: dict[str, Any] = field(default_factory=dict)
    """SfmConfig keys."""
    quick: dict[str, Any] = field(default_factory=dict)
    """Top-level keys that replace the above with --quick (reduced size)."""

    def __post_init__(self) -> None:
        if not self.sequences:
            raise ValueError("'sequences' must be a non-empty list")
        for key, values in self.grid.items():
            if not isinstance(values, list) or not values:
                raise ValueError(f"grid.{key} must be a non-empty list of values")


@dataclass(frozen=True)
class SequenceSpec:
    """A sequence folder, or a simulator preset + seed + overrides to generate one."""

    label: str
    path: Path | None = None
    preset: str | None = None
    seed: int = 0
    overrides: dict[str, Any] = field(default_factory=dict)

    def key(self) -> str:
        if self.path is not None:
            return str(self.path.resolve())
        return json.dumps(
            {"preset": self.preset, "seed": self.seed, "set": self.overrides},
            sort_keys=True,
        )


@dataclass(frozen=True)
class RunSpec:
    sequence: SequenceSpec
    overrides: dict[str, Any]  # dotted key -> value (what varies)
    config: dict[str, Any]  # resolved pipeline config (plain YAML types)
    run_id: str
    with_sfm: bool = False
    sfm_config: dict[str, Any] = field(default_factory=dict)  # SfmConfig keys


@dataclass(frozen=True)
class Experiment:
    name: str
    path: Path
    sequences: tuple[SequenceSpec, ...]
    runs: tuple[RunSpec, ...]
    swept: tuple[str, ...]  # dotted keys that vary
    metrics: tuple[str, ...]
    plots: tuple[dict[str, str], ...]


def dotted_to_nested(overrides: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in overrides.items():
        node = out
        *parents, leaf = key.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    return out


def _sequences(path: Path, items: tuple[SequenceEntry, ...]):
    out = []
    for i, item in enumerate(items):
        where = f"sequences[{i}]"
        if item.path is not None:
            p = path_in_file(item.path, path.parent, f"{path}: {where}.path")
            if not is_sequence(p):
                raise InputError(
                    f"{path}: sequences[{i}].path {p} is not a sequence folder in a"
                    " known format (e.g. EuRoC ASL)"
                )
            label = checked_name(item.label or p.name, f"{path}: {where}.label")
            out.append(SequenceSpec(label, path=p))
            continue
        sim = item.simulate
        assert sim is not None  # SequenceEntry checks one of the two is given
        if looks_like_path(sim.preset):
            # a preset file: from the experiment file's folder, wherever mobivio runs
            preset = path_in_file(
                sim.preset, path.parent, f"{path}: {where}.simulate.preset"
            )
            sim = replace(sim, preset=str(preset))
        try:
            sim_preset_path(sim.preset)
        except InputError as exc:
            raise InputError(f"{path}: sequences[{i}].simulate.preset: {exc}") from None
        label = item.label or f"{Path(sim.preset).stem}_s{sim.seed}"
        label = checked_name(label, f"{path}: {where}.label")
        _check_simulate(path, where, sim)
        out.append(SequenceSpec(label, None, sim.preset, sim.seed, dict(sim.set)))
    return tuple(out)


def _check_simulate(path: Path, where: str, sim: SimulateEntry) -> None:
    """The simulator keys of one simulated sequence, before any folder is made."""
    if any(not isinstance(k, str) for k in sim.set):
        raise InputError(f"{path}: {where}.simulate.set keys must be strings")
    from_dict(
        SimulatorConfig,
        dotted_to_nested(sim.set),
        where=f"{path}: {where}.simulate.set",
    )


METRIC_KEYS: dict[str, set[str] | None] = {
    "sequence": set(),
    "sequence_path": set(),
    "init_method": set(),
    "lag_s": set(),
    "num_frames": set(),
    "tracked_frames": set(),
    "num_keyframes": set(),
    "num_landmarks": set(),
    "dropped_frames": None,
    "frames_without_imu": set(),
    "frontend_resets": set(),
    "recoveries": None,
    "num_recoveries": set(),
    "zupt_keyframes": set(),
    "first_frame_t": set(),
    "num_segments": set(),
    "num_reinitializations": set(),
    "startup_latency_s": set(),
    "time_initializing_s": set(),
    "time_lost_s": set(),
    "frames_tracking": set(),
    "frames_not_tracking": set(),
    "segments": None,
    "ate_segments": None,
    "camera_timing": None,
    "calibration": None,
    "timing": None,
    "ate": {
        "alignment",
        "reference",
        "rmse_m",
        "mean_m",
        "median_m",
        "max_m",
        "rot_rmse_deg",
        "num_pairs",
        "path_length_m",
        "rmse_percent_of_path",
        "undefined_reason",  # only when the numbers are null (static, too short)
    },
    "ate_posyaw": {
        "alignment",
        "rmse_m",
        "max_m",
        "rot_rmse_deg",
        "rmse_percent_of_path",
        "undefined_reason",
    },
    "rpe": None,
    "ate_keyframes": None,
    "pose_covariance": {"position_sigma_m_p50", "num_indeterminate"},
    "noise": None,
    "wall_s": set(),
    "colmap": {"ate_rmse_m", "sim3_scale", "registered_percent", "run_time_s"},
    "vio_vs_colmap": {"vio_ate_rmse_m", "vio_scale_error_percent", "time_ratio"},
}
"""Metric names of `metrics.json` (and the experiment runner's additions): the
second level is listed where it is fixed (None: free, set(): a leaf)."""


def _check_metrics(path: Path, metrics: Any) -> tuple[str, ...]:
    if not isinstance(metrics, list) or not all(isinstance(m, str) for m in metrics):
        raise InputError(f"{path}: 'metrics' must be a list of dotted metric names")
    for m in metrics:
        if not re.fullmatch(r"[A-Za-z0-9_]+(\.[A-Za-z0-9_]+)*", m):
            raise InputError(
                f"{path}: metrics: {m!r} is not a dotted name (letters, digits, _)"
            )
        root, _, rest = m.partition(".")
        if root not in METRIC_KEYS:
            raise InputError(
                f"{path}: metrics: unknown metric {m!r}; known:"
                f" {', '.join(sorted(METRIC_KEYS))}"
            )
        sub = METRIC_KEYS[root]
        if sub is not None and (
            (not sub and rest) or (sub and rest.split(".")[0] not in sub)
        ):
            known = ", ".join(f"{root}.{k}" for k in sorted(sub)) or root
            raise InputError(f"{path}: metrics: unknown metric {m!r}; known: {known}")
    return tuple(metrics)


def _override_sets(spec: ExperimentFile) -> list[dict[str, Any]]:
    keys = list(spec.grid)
    combos = [
        dict(zip(keys, vals, strict=True))
        for vals in itertools.product(*(spec.grid[k] for k in keys))
    ] or [{}]
    if spec.runs:
        combos = [merge(c, r) for c in combos for r in spec.runs]
    return combos


def run_id(seq: SequenceSpec, config: dict[str, Any], with_sfm: bool) -> str:
    blob = json.dumps(
        {"sequence": seq.key(), "config": config, "sfm": with_sfm},
        sort_keys=True,
        default=str,
    )
    return hashlib.sha1(blob.encode()).hexdigest()[:12]


def load_experiment(path: Path, quick: bool = False) -> Experiment:
    """Parse and fully validate an experiment file before anything runs."""
    path = Path(path)
    data = load_yaml(path)
    spec = from_dict(ExperimentFile, data, where=str(path))
    if quick and spec.quick:
        spec = from_dict(ExperimentFile, {**data, **spec.quick}, where=str(path))
    sequences = _sequences(path, spec.sequences)
    from_dict(SfmConfig, spec.sfm_config, where=f"{path}: sfm_config")
    runs = []
    for overrides in _override_sets(spec):
        conf = layered(
            PipelineConfig,
            [
                (f"{path}: base", spec.base),
                (f"{path} (overrides {overrides})", dotted_to_nested(overrides)),
            ],
        )
        resolved = yaml.safe_load(dump_yaml(conf))
        for seq in sequences:
            sfm = spec.sfm_config
            rid = run_id(seq, {**resolved, "sfm_config": sfm}, spec.sfm)
            runs.append(RunSpec(seq, overrides, resolved, rid, spec.sfm, sfm))
    swept = tuple(dict.fromkeys(k for r in runs for k in r.overrides))
    metrics = _check_metrics(path, list(spec.metrics))
    plots = spec.plots or tuple({"x": k, "y": metrics[0]} for k in swept)
    for plot in plots:
        if "x" not in plot or "y" not in plot:
            raise InputError(
                f"{path}: each plot needs 'x' (a swept key) and 'y' (a metric)"
            )
        if plot["x"] not in swept and plot["x"] != "sequence":
            raise InputError(
                f"{path}: plot x {plot['x']!r} is not a swept key ({', '.join(swept)})"
            )
    name = checked_name(spec.name or path.stem, f"{path}: name")
    return Experiment(name, path, sequences, tuple(runs), swept, metrics, plots)
