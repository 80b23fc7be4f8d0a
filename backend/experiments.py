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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from frontend.config import dump_yaml, from_dict, layered, load_yaml, merge
from frontend.datasets import is_sequence
from frontend.errors import InputError

from .config import PipelineConfig
from .resources import sim_preset_path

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
    seed: int = 0
    """Random seed of the simulation."""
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
        if item.path is not None:
            p = (path.parent / item.path).resolve()
            if not is_sequence(p):
                raise InputError(
                    f"{path}: sequences[{i}].path {p} is not a sequence folder in a"
                    " known format (e.g. EuRoC ASL)"
                )
            out.append(SequenceSpec(item.label or p.name, path=p))
            continue
        sim = item.simulate
        assert sim is not None  # SequenceEntry checks one of the two is given
        try:
            sim_preset_path(sim.preset)
        except InputError as exc:
            raise InputError(f"{path}: sequences[{i}].simulate.preset: {exc}") from None
        label = item.label or f"{sim.preset}_s{sim.seed}"
        out.append(SequenceSpec(label, None, sim.preset, sim.seed, dict(sim.set)))
    return tuple(out)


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
    from .sfm import SfmConfig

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
    metrics = spec.metrics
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
    name = spec.name or path.stem
    return Experiment(name, path, sequences, tuple(runs), swept, metrics, plots)
