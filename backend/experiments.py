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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from frontend.config import dump_yaml, from_dict, load_yaml, merge
from frontend.errors import InputError
from frontend.paths import checked_name

from .config import PipelineConfig
from .resources import DEFAULT_PIPELINE, sim_preset_path

logger = logging.getLogger(__name__)

TOP_KEYS = {
    "name",
    "description",
    "sequences",
    "base",
    "grid",
    "runs",
    "metrics",
    "plots",
    "sfm",
    "sfm_config",
    "quick",
}
DEFAULT_METRICS = (
    "ate.rmse_m",
    "ate.rmse_percent_of_path",
    "timing.real_time_factor",
    "num_recoveries",
)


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


def _sequences(path: Path, items: Any) -> tuple[SequenceSpec, ...]:
    if not isinstance(items, list) or not items:
        raise InputError(f"{path}: 'sequences' must be a non-empty list")
    out = []
    for i, item in enumerate(items):
        where = f"sequences[{i}]"
        if not isinstance(item, dict):
            raise InputError(
                f"{path}: sequences[{i}] must be a mapping with 'path' or 'simulate'"
            )
        unknown = set(item) - {"path", "simulate", "label"}
        if unknown:
            raise InputError(
                f"{path}: unknown key sequences[{i}].{sorted(unknown)[0]}; use path,"
                " simulate,"
                " label"
            )
        if "path" in item:
            p = (path.parent / item["path"]).resolve()
            if not (p / "mav0").is_dir():
                raise InputError(
                    f"{path}: sequences[{i}].path {p} is not an ASL sequence folder"
                    " (no mav0/)"
                )
            label = checked_name(item.get("label", p.name), f"{path}: {where}.label")
            out.append(SequenceSpec(label, path=p))
        elif "simulate" in item:
            sim = item["simulate"]
            if not isinstance(sim, dict) or "preset" not in sim:
                raise InputError(
                    f"{path}: sequences[{i}].simulate needs a preset (e.g. tablet)"
                )
            bad = set(sim) - {"preset", "seed", "set"}
            if bad:
                raise InputError(
                    f"{path}: unknown key sequences[{i}].simulate.{sorted(bad)[0]};"
                    " use preset,"
                    " seed, set"
                )
            try:
                sim_preset_path(str(sim["preset"]))
            except InputError as exc:
                raise InputError(
                    f"{path}: sequences[{i}].simulate.preset: {exc}"
                ) from None
            label = checked_name(
                item.get("label", f"{sim['preset']}_s{sim.get('seed', 0)}"),
                f"{path}: {where}.label",
            )
            _check_simulate(path, where, sim)
            out.append(
                SequenceSpec(
                    label,
                    preset=str(sim["preset"]),
                    seed=int(sim.get("seed", 0)),
                    overrides=dict(sim.get("set", {})),
                )
            )
        else:
            raise InputError(f"{path}: sequences[{i}] needs 'path' or 'simulate'")
    return tuple(out)


def _check_simulate(path: Path, where: str, sim: dict[str, Any]) -> None:
    """The simulator keys and seed of one simulated sequence, before any folder."""
    from frontend.sim import SimulatorConfig

    seed, overrides = sim.get("seed", 0), sim.get("set", {})
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"{path}: {where}.simulate.seed must be an integer >= 0")
    if not isinstance(overrides, dict):
        raise InputError(f"{path}: {where}.simulate.set must map simulator keys")
    if any(not isinstance(k, str) for k in overrides):
        raise InputError(f"{path}: {where}.simulate.set keys must be strings")
    from_dict(
        SimulatorConfig,
        dotted_to_nested(overrides),
        where=f"{path}: {where}.simulate.set",
    )


METRIC_KEYS: dict[str, set[str] | None] = {
    "sequence": set(),
    "sequence_path": set(),
    "init_method": set(),
    "lag_s": set(),
    "num_frames": set(),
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
    },
    "rpe": None,
    "ate_keyframes": None,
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


def _override_sets(path: Path, data: dict[str, Any]) -> list[dict[str, Any]]:
    grid = data.get("grid") or {}
    runs = data.get("runs") or []
    if not isinstance(grid, dict) or not isinstance(runs, list):
        raise InputError(
            f"{path}: 'grid' must map dotted keys to lists; 'runs' must be a list of"
            " mappings"
        )
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise InputError(f"{path}: grid.{key} must be a non-empty list of values")
    keys = list(grid)
    combos = [
        dict(zip(keys, vals, strict=True))
        for vals in itertools.product(*(grid[k] for k in keys))
    ] or [{}]
    if runs:
        combos = [merge(c, r) for c in combos for r in runs]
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
    unknown = set(data) - TOP_KEYS
    if unknown:
        raise InputError(
            f"{path}: unknown key {sorted(unknown)[0]!r}; allowed:"
            f" {', '.join(sorted(TOP_KEYS))}"
        )
    if quick and isinstance(data.get("quick"), dict):
        data = {**data, **data["quick"]}
    sequences = _sequences(path, data.get("sequences"))
    base = data.get("base") or {}
    if not isinstance(base, dict):
        raise InputError(f"{path}: 'base' must be a mapping of pipeline config keys")
    with_sfm = bool(data.get("sfm", False))
    sfm_config = data.get("sfm_config") or {}
    from .sfm import SfmConfig

    from_dict(SfmConfig, sfm_config, where=f"{path}: sfm_config")
    runs = []
    preset = load_yaml(DEFAULT_PIPELINE)  # what `mobivio run` uses, then base
    for overrides in _override_sets(path, data):
        nested = merge(merge(preset, base), dotted_to_nested(overrides))
        try:
            conf = from_dict(
                PipelineConfig, nested, where=f"{path} (overrides {overrides})"
            )
        except InputError as exc:
            raise InputError(str(exc)) from None
        resolved = yaml.safe_load(dump_yaml(conf))
        for seq in sequences:
            rid = run_id(seq, {**resolved, "sfm_config": sfm_config}, with_sfm)
            runs.append(RunSpec(seq, overrides, resolved, rid, with_sfm, sfm_config))
    swept = tuple(dict.fromkeys(k for r in runs for k in r.overrides))
    metrics = _check_metrics(path, list(data.get("metrics") or DEFAULT_METRICS))
    plots = tuple(data.get("plots") or [{"x": k, "y": metrics[0]} for k in swept])
    for plot in plots:
        if not isinstance(plot, dict) or "x" not in plot or "y" not in plot:
            raise InputError(
                f"{path}: each plot needs 'x' (a swept key) and 'y' (a metric)"
            )
        if plot["x"] not in swept and plot["x"] != "sequence":
            raise InputError(
                f"{path}: plot x {plot['x']!r} is not a swept key ({', '.join(swept)})"
            )
    return Experiment(
        checked_name(str(data.get("name", path.stem)), f"{path}: name"),
        path,
        sequences,
        tuple(runs),
        swept,
        metrics,
        plots,
    )
