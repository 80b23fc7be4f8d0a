"""The stages, written once: simulate -> sequence folder, sequence -> run, sequence ->
SfM, run + SfM -> comparison, IMU log -> noise characterization.

Each stage returns a result that holds its numbers and writes its folder with
`write(out_dir)` (atomically). The CLI commands, the experiment runner and Python users
(`from backend import run_sequence`) all call these; nothing here parses arguments.
A `config` is a config object, a YAML file, or None (the code's defaults, which are
the shipped defaults); `overrides` are `--set`-style `key.sub=value` strings.
"""

from __future__ import annotations

import json
import logging
import shutil
import tempfile
from collections.abc import Sequence as Seq
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from frontend.clock import prior_td
from frontend.config import Layer, absolutize, dump_yaml, layered, load_yaml, to_dict
from frontend.datasets import load_sequence
from frontend.datasets.atomic import atomic_dir, write_text_atomic
from frontend.errors import InputError
from frontend.noise import ImuNoiseModel
from frontend.types import Sequence, Trajectory

from .config import PipelineConfig
from .resources import CONFIGS_DIR, device_path, pipeline_path, sim_preset_path

logger = logging.getLogger(__name__)

ConfigSource = Any  # a config dataclass instance, a YAML path, a mapping, or None


def config_layers(config: ConfigSource) -> list[Layer]:
    """The layers a `config` argument stands for (none, one file, one object)."""
    if config is None:
        return []
    if isinstance(config, (str, Path)):
        return [Path(config)]
    if isinstance(config, (dict, tuple)):  # a mapping, or (name for messages, mapping)
        return [config]
    return [("given config", to_dict(config))]


def as_sequence(sequence: Sequence | str | Path) -> Sequence:
    return sequence if isinstance(sequence, Sequence) else load_sequence(Path(sequence))


def resolve_noise(conf: PipelineConfig, seq: Sequence) -> ImuNoiseModel:
    """The device file named in the config, else the noise the sequence states."""
    from frontend.datasets.device import load_device

    if conf.noise.device:
        return load_device(device_path(conf.noise.device))
    if seq.noise is None:
        raise InputError(
            f"{seq.root}: the sequence states no IMU noise; pass --set"
            " noise.device=NAME (a file in configs/devices or a path)"
        )
    return seq.noise


def check_runnable(seq: Sequence) -> None:
    """What the VIO needs beyond a readable sequence: a camera with images (checked
    before the estimator, which takes cam0 for granted)."""
    if not seq.cameras:
        raise InputError(
            f"{seq.root}: no cam0 (an IMU-only sequence): the VIO needs a camera;"
            " import the bag with --calib CAMCHAIN_YAML and without --imu-only, or"
            " use `mobivio imu characterize` / `imu consistency` for the IMU alone"
        )
    if len(seq.images[0].timestamps) == 0:
        raise InputError(
            f"{seq.root}: cam0 has no images: the VIO needs a camera's images"
        )


def resolve_timing(conf: PipelineConfig, seq: Sequence) -> PipelineConfig:
    """The camera-IMU offset prior: `timing.td_s` when set (0 included), else the one
    the sequence states (Kalibr's `timeshift_cam_imu`, same sign: t_imu = t_cam +
    td); the rolling-shutter readout: `timing.readout_s` when set (0: global
    shutter), else the sequence's `rolling_shutter_readout_s`. The run's saved
    config holds the values used."""
    import dataclasses

    timing = conf.timing
    if timing.td_s is None:
        td = prior_td(timing.td_s, seq.td_s)
        if seq.td_s is not None:
            logger.info(
                "%s: camera-IMU offset td = %.6f s (from the sequence)", seq.root, td
            )
        timing = dataclasses.replace(timing, td_s=td)
    shutter = seq.cameras[0].shutter if seq.cameras else None
    if shutter is not None and timing.rolling_shutter_stamp is None:
        timing = dataclasses.replace(timing, rolling_shutter_stamp=shutter.stamp)
    if shutter is not None and shutter.exposure_s and timing.exposure_s is None:
        timing = dataclasses.replace(timing, exposure_s=shutter.exposure_s)
    if seq.readout_s and timing.readout_s is None:
        logger.info(
            "%s: rolling-shutter readout %.4f s (from the sequence)",
            seq.root,
            seq.readout_s,
        )
        timing = dataclasses.replace(timing, readout_s=seq.readout_s)
    return conf if timing is conf.timing else dataclasses.replace(conf, timing=timing)


# --- simulate -> sequence folder -----------------------------------------------------


def simulator_config(
    preset: str = "tablet",
    config: ConfigSource = None,
    overrides: Seq[str] = (),
    seed: int | None = None,
) -> Any:  # frontend.sim.SimulatorConfig
    """The simulator config: the preset <- `config` <- `overrides` <- `seed`."""
    from frontend.sim import SimulatorConfig

    preset_file = sim_preset_path(preset)
    layers: list[Layer] = [preset_file, *config_layers(config)]
    if preset_file.resolve().is_relative_to(CONFIGS_DIR.resolve()):
        # a shipped preset may name the project's data beside the repository (euroc:
        # ../shared/data); the rule that paths stay inside the file's folder is for
        # the files users bring
        layers[0] = (
            f"preset {preset}",
            absolutize(load_yaml(preset_file), {"trajectory_path"}, preset_file.parent),
        )
    sets = [*overrides, *([f"seed={seed}"] if seed is not None else [])]
    conf = layered(
        SimulatorConfig, layers, sets, {"trajectory_path"}, f"simulator ({preset})"
    )
    return conf


def simulate_sequence(
    out_dir: Path,
    preset: str = "tablet",
    config: ConfigSource = None,
    overrides: Seq[str] = (),
    seed: int | None = None,
) -> dict[str, Any]:
    """Write a synthetic ASL sequence with ground truth; returns its numbers."""
    import time

    from frontend.datasets.device import load_device
    from frontend.datasets.euroc import read_ground_truth
    from frontend.datasets.tum import read_tum
    from frontend.sim import simulate, write_sequence
    from frontend.sim.simulate import MotionSource

    conf = simulator_config(preset, config, overrides, seed)
    noise = load_device(device_path(conf.imu.device))
    trajectory = None
    if conf.motion.source is MotionSource.FILE:
        if not conf.motion.trajectory_path:
            raise InputError(
                "motion.source is 'file' but motion.trajectory_path is not set; pass"
                " --set motion.trajectory_path=FILE (TUM, or a EuRoC ground-truth CSV)"
            )
        path = Path(conf.motion.trajectory_path)
        trajectory = (
            read_ground_truth(path) if path.suffix == ".csv" else read_tum(path)
        )
    start = time.perf_counter()
    sim = simulate(conf, noise, trajectory)
    stats = write_sequence(Path(out_dir), conf, sim, noise)
    return {
        **stats,
        "duration_s": conf.duration_s,
        "num_imu_samples": len(sim.imu.samples),
        "imu_rate_hz": sim.imu.samples.rate_hz,
        "num_frames": len(sim.frame_t),
        "num_cameras": len(sim.cameras),
        "camera_rate_hz": conf.camera.rate_hz,
        "path_length_m": sim.ground_truth.path_length_m,
        "elapsed_s": time.perf_counter() - start,
    }


# --- sequence -> run -----------------------------------------------------------------


@dataclass(frozen=True)
class Run:
    """One VIO run: the estimate, its metrics, and the means to write its folder."""

    config: PipelineConfig
    sequence: Sequence
    result: Any  # pipeline.RunResult (tracks stay in its temporary folder)
    metrics: dict[str, Any]

    @property
    def trajectory(self) -> Trajectory:
        """Causal body-in-world estimate at every processed frame."""
        return self.result.trajectory

    def write(self, out_dir: Path) -> Path:
        """Write the run folder (trajectory.txt, states.csv, metrics.json, ...)."""
        from .evaluation.run_io import write_run

        write_run(Path(out_dir), self.config, self.sequence, self.result, self.metrics)
        return Path(out_dir)


def pipeline_config(config: ConfigSource = None, overrides: Seq[str] = ()):
    """Defaults <- `config` (object, YAML file or a shipped name such as `phone`)
    <- overrides, as `mobivio run` does."""
    if isinstance(config, (str, Path)):
        config = pipeline_path(str(config))
    return layered(
        PipelineConfig, config_layers(config), overrides, where="pipeline config"
    )


def run_sequence(
    sequence: Sequence | str | Path,
    config: PipelineConfig | str | Path | None = None,
    overrides: Seq[str] = (),
    work_dir: Path | None = None,
) -> Run:
    """VIO on one sequence: `run_sequence("seq").write("runs/seq")`. Temporaries (the
    track table) go to `work_dir`, else to the system's temporary folder."""
    from .evaluation.run_io import compute_metrics
    from .vio.pipeline import run

    seq = as_sequence(sequence)
    check_runnable(seq)
    conf = resolve_timing(pipeline_config(config, overrides), seq)
    result = run(conf, seq, resolve_noise(conf, seq), work_dir=work_dir)
    return Run(conf, seq, result, compute_metrics(result, seq))


# --- sequence -> SfM -----------------------------------------------------------------


@dataclass(frozen=True)
class Sfm:
    """The COLMAP baseline on one sequence's images."""

    config: Any  # sfm.SfmConfig
    sequence: Sequence
    result: Any  # sfm.SfmResult, its model in `work_dir`
    work_dir: tempfile.TemporaryDirectory = field(repr=False)
    gyro_check: Any = None  # gyro_check.GyroCheck; None: not checked

    @property
    def gyro_summary(self) -> dict[str, Any]:
        """The gyro check's numbers, or why there are none."""
        if self.gyro_check is not None:
            return self.gyro_check.summary()
        why = (
            "gyro_check.enabled is false"
            if not self.config.gyro_check.enabled
            else "fewer than 3 registered images within the IMU's span"
        )
        return {"flagged": None, "reason": f"not checked ({why})"}

    @property
    def info(self) -> dict[str, Any]:
        r = self.result
        return {
            "sequence": str(Path(self.sequence.root).resolve()),
            "camera": self.config.camera,
            "num_images": r.num_images,
            "num_registered": len(r.registered),
            "lost_images": r.lost,
            "num_points": int(len(r.points)),
            "timings_s": r.timings_s,
            "gyro_check": self.gyro_summary,
        }

    def write(self, out_dir: Path) -> Path:
        """sparse/ (COLMAP model), camera_trajectory.txt, points.ply, sfm.json."""
        from frontend.datasets.tum import format_tum

        from .evaluation.run_io import write_ply

        with atomic_dir(Path(out_dir)) as tmp:
            shutil.copytree(self.result.model_dir, tmp / "sparse")
            trajectory = format_tum(self.result.camera_trajectory)
            write_text_atomic(tmp / "camera_trajectory.txt", trajectory)
            write_ply(tmp / "points.ply", self.result.points)
            write_text_atomic(tmp / "config.yaml", dump_yaml(self.config))
            write_text_atomic(tmp / "sfm.json", json.dumps(self.info, indent=1))
            if self.gyro_check is not None:
                from .baselines.gyro_check import plot_gyro_check

                (tmp / "figures").mkdir()
                plot_gyro_check(tmp / "figures" / "gyro_check.png", self.gyro_check)
        return Path(out_dir)


def sfm_config_of(
    config: ConfigSource = None, overrides: Seq[str] = (), set_name: str = "--set"
) -> Any:  # baselines.sfm.SfmConfig
    """The SfM config: defaults <- `config` <- `overrides` (named `set_name` in
    messages)."""
    from .baselines.sfm import SfmConfig

    return layered(
        SfmConfig, config_layers(config), overrides, where="sfm config",
        set_name=set_name,
    )  # fmt: skip


def sfm_sequence(
    sequence: Sequence | str | Path,
    config: ConfigSource = None,
    overrides: Seq[str] = (),
    work_dir: Path | None = None,
) -> Sfm:
    """SIFT, sequential matching and incremental mapping with pycolmap (database and
    model in `work_dir`, else in the system's temporary folder)."""
    from .baselines.gyro_check import check_reconstruction
    from .baselines.sfm import run_sfm

    conf = sfm_config_of(config, overrides)
    seq = as_sequence(sequence)
    work = tempfile.TemporaryDirectory(prefix="mobivio-sfm-", dir=work_dir)
    result = run_sfm(conf, seq, Path(work.name) / "colmap")
    check = None
    if conf.gyro_check.enabled:
        check = check_reconstruction(
            conf.gyro_check, result.camera_trajectory, seq, conf.camera
        )
    return Sfm(conf, seq, result, work, check)


# --- run + SfM -> comparison ---------------------------------------------------------


@dataclass(frozen=True)
class Comparison:
    """VIO vs COLMAP vs ground truth."""

    numbers: dict[str, Any]
    arrays: dict[str, Any] = field(repr=False)

    def write(self, out_dir: Path) -> Path:
        """comparison.json, report.md, figures/."""
        from .baselines.compare import write_comparison

        write_comparison(Path(out_dir), self.numbers, self.arrays)
        return Path(out_dir)


def compare_runs(
    run_dir: Path, sfm_dir: Path, sequence: Sequence | str | Path | None = None
) -> Comparison:
    """Compare a run folder and an SfM folder (the sequence: from the run's metrics)."""
    from .baselines.compare import compare

    seq = None if sequence is None else as_sequence(sequence)
    return Comparison(*compare(Path(run_dir), Path(sfm_dir), seq))


def run_and_compare(
    sequence: Sequence | str | Path,
    out_dir: Path,
    config: PipelineConfig | str | Path | None = None,
    sfm_config: ConfigSource = None,
    overrides: Seq[str] = (),
    sfm_overrides: Seq[str] = (),
    work_dir: Path | None = None,
) -> tuple[Run, Sfm, Comparison]:
    """The whole chain into `out_dir`/run, /sfm and /report (temporaries in
    `work_dir`, else in the system's temporary folder)."""
    out_dir = Path(out_dir)
    sfm_config_of(sfm_config, sfm_overrides, "--sfm-set")  # checked before the VIO runs
    seq = as_sequence(sequence)
    run = run_sequence(seq, config, overrides, work_dir)
    run.write(out_dir / "run")
    sfm = sfm_sequence(seq, sfm_config, sfm_overrides, work_dir)
    sfm.write(out_dir / "sfm")
    comparison = compare_runs(out_dir / "run", out_dir / "sfm", seq)
    comparison.write(out_dir / "report")
    return run, sfm, comparison


# --- static IMU log -> noise characterization ----------------------------------------


@dataclass(frozen=True)
class Characterization:
    """Noise analysis of an IMU at rest (the device file's A and Omega, Allan fits)."""

    config: Any  # imu_noise.characterize.CharacterizeConfig
    log: Any  # datasets.imu_log.ImuLog
    result: Any  # imu_noise.characterize.NoiseCharacterization
    name: str

    def write(self, out_dir: Path) -> Path:
        """device.yaml, Kalibr imu.yaml, report.md, numbers, figures/."""
        import numpy as np

        from frontend.imu_noise.export import write_outputs
        from frontend.imu_noise.figures import write_figures

        a, b = self.result.segment
        signals = np.hstack([self.log.samples.gyro, self.log.samples.accel])[a:b]
        with atomic_dir(Path(out_dir)) as tmp:
            numbers = write_figures(
                self.result, signals, self.config.block_size, tmp / "figures"
            )
            write_outputs(tmp, self.log, self.result, numbers, self.name)
        return Path(out_dir)


def characterize_imu(
    log_path: str | Path,
    config: ConfigSource = None,
    overrides: Seq[str] = (),
    log_config: Any = None,
    name: str | None = None,
) -> Characterization:
    """Read a static IMU log (`LogConfig`: format, units, rate) and analyse it."""
    from frontend.datasets.imu_log import LogConfig, read_imu_log
    from frontend.imu_noise.characterize import CharacterizeConfig, characterize

    conf = layered(
        CharacterizeConfig, config_layers(config), overrides, where="characterize"
    )
    log = read_imu_log(Path(log_path), log_config or LogConfig())
    stem = Path(log_path).name.split(".")[0]
    return Characterization(conf, log, characterize(conf, log), name or stem)
