"""The stages, written once: simulate -> sequence folder, sequence -> run, sequence ->
SfM, run + SfM -> comparison, IMU log -> noise characterization, sequence -> feature
tracks, run folders -> export, sequence -> IMU noise consistency, two trajectories ->
ATE/RPE.

Each stage returns a typed result (frozen dataclasses all the way down, checked by
tests/test_stage_results.py) that holds its numbers and writes its folder with
`write(out_dir)` (atomically); the numbers written as JSON are records
(`evaluation.run_metrics`, `baselines.compare_numbers`) serialised field by field by
`evaluation.records`. The CLI commands, the experiment runner and Python users
(`from backend import run_sequence`) all call these; nothing here parses arguments.
A `config` is a config object, a YAML file, or None (the code's defaults, which are
the shipped defaults); `overrides` are `--set`-style `key.sub=value` strings.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import shutil
import tempfile
import time
from collections.abc import Sequence as Seq
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from frontend.clock import prior_td
from frontend.config import (
    Layer,
    StrEnum,
    absolutize,
    dump_yaml,
    layered,
    load_yaml,
    to_dict,
)
from frontend.contracts import FrontendStats
from frontend.datasets import load_sequence
from frontend.datasets.atomic import atomic_dir, json_text, write_text_atomic
from frontend.datasets.csvio import read_numeric_csv
from frontend.datasets.device import load_device
from frontend.datasets.euroc import read_ground_truth
from frontend.datasets.imu_log import LogConfig, read_imu_log
from frontend.datasets.tum import format_tum, read_tum
from frontend.errors import InputError, MissingInputError
from frontend.noise import ImuNoiseModel
from frontend.tracking.overlay import draw_tracks
from frontend.tracking.tracker import FrontendConfig, run_frontend
from frontend.types import Sequence, Tracks, Trajectory

from .baselines.colmap_export import ColmapModel, build_reconstruction
from .baselines.gyro_check import (
    GyroCheck,
    GyroSummary,
    check_reconstruction,
    plot_gyro_check,
)
from .baselines.sfm import SfmConfig, SfmResult, run_sfm
from .config import PipelineConfig
from .evaluation import exports
from .evaluation.export_files import KittiFiles, RpgFiles, TrajectoryFile
from .evaluation.exports import STATES_COLUMNS, read_states
from .evaluation.records import from_json
from .evaluation.run_metrics import NoiseMetrics, RunMetrics
from .resources import CONFIGS_DIR, device_path, pipeline_path, sim_preset_path
from .vio.noise_model import NoiseConfig, adapted_model, preintegration_params
from .vio.pipeline import RunResult, run

if TYPE_CHECKING:  # evo and scipy are imported by the stages that use them
    from frontend.datasets.imu_log import ImuLog
    from frontend.imu_noise.characterize import (
        CharacterizeConfig,
        NoiseCharacterization,
    )
    from frontend.sim import SimulatorConfig

    from .baselines.compare import Comparison
    from .evaluation.consistency import ConsistencyRunConfig, WindowNees
    from .evaluation.metrics import Alignment, AteResult
    from .evaluation.motion_characterize import MotionCharacterization

logger = logging.getLogger(__name__)


def __getattr__(name: str) -> Any:
    """`Comparison` moved to `baselines.compare` (matplotlib: imported when asked)."""
    if name == "Comparison":
        from .baselines.compare import Comparison

        return Comparison
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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
) -> SimulatorConfig:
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
            absolutize(
                load_yaml(preset_file),
                {"trajectory_path", "recording_path"},
                preset_file.parent,
            ),
        )
    sets = [*overrides, *([f"seed={seed}"] if seed is not None else [])]
    conf = layered(
        SimulatorConfig,
        layers,
        sets,
        {"trajectory_path", "recording_path"},
        f"simulator ({preset})",
    )
    return conf


@dataclass(frozen=True, kw_only=True)
class Simulated:
    """What `simulate_sequence` wrote (the sequence folder is written by the call)."""

    out_dir: Path
    """The ASL sequence folder."""
    duration_s: float
    """Simulated time, seconds."""
    num_imu_samples: int
    """IMU samples written."""
    imu_rate_hz: float
    """IMU rate, Hz."""
    num_frames: int
    """Frames per camera."""
    num_cameras: int
    """Cameras (1 mono, 2 stereo)."""
    camera_rate_hz: float
    """Camera rate, Hz."""
    path_length_m: float
    """Ground-truth path length, metres."""
    render_s: float
    """Wall time of the rendering, seconds."""
    elapsed_s: float
    """Wall time of the whole simulation, seconds."""


def simulate_sequence(
    out_dir: Path,
    preset: str = "tablet",
    config: ConfigSource = None,
    overrides: Seq[str] = (),
    seed: int | None = None,
) -> Simulated:
    """Write a synthetic ASL sequence with ground truth; returns its numbers."""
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
    return Simulated(
        out_dir=Path(out_dir),
        duration_s=conf.duration_s,
        num_imu_samples=len(sim.imu.samples),
        imu_rate_hz=sim.imu.samples.rate_hz,
        num_frames=len(sim.frame_t),
        num_cameras=len(sim.cameras),
        camera_rate_hz=conf.camera.rate_hz,
        path_length_m=sim.ground_truth.path_length_m,
        render_s=stats["render_s"],
        elapsed_s=time.perf_counter() - start,
    )


# --- sequence -> run -----------------------------------------------------------------


@dataclass(frozen=True)
class Run:
    """One VIO run: the estimate, its metrics, and the means to write its folder."""

    config: PipelineConfig
    sequence: Sequence
    result: RunResult  # tracks stay in its temporary folder
    metrics: RunMetrics  # metrics.json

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

    seq = as_sequence(sequence)
    check_runnable(seq)
    conf = resolve_timing(pipeline_config(config, overrides), seq)
    noise, noise_info = run_noise(conf, seq)
    result = run(conf, seq, noise, work_dir=work_dir)
    metrics = dataclasses.replace(compute_metrics(result, seq), noise=noise_info)
    return Run(conf, seq, result, metrics)


def run_noise(
    conf: PipelineConfig, seq: Sequence
) -> tuple[ImuNoiseModel, NoiseMetrics]:
    """The IMU noise a run uses (`resolve_noise`, then `noise.adapt`) and what
    metrics.json's `noise` says about it: its source and densities."""
    noise = resolve_noise(conf, seq)
    t0 = seq.images[0].timestamps[0] + conf.start_s
    t1 = np.inf if conf.max_duration_s is None else t0 + conf.max_duration_s
    noise, info = adapted_model(conf.noise, noise, seq.imu, (t0, t1))
    source = (
        f"device file {device_path(conf.noise.device)}"
        if conf.noise.device
        else "the sequence's stated IMU noise (imu0/sensor.yaml, Kalibr imu.yaml)"
    )
    info = {"source": source, **info}
    if info["adapted"]:
        info["source"] = (
            f"white noise estimated from the recording; walks from {source}"
        )
    return noise, from_json(NoiseMetrics, info, "noise")


# --- sequence -> SfM -----------------------------------------------------------------


@dataclass(frozen=True)
class Sfm:
    """The COLMAP baseline on one sequence's images."""

    config: SfmConfig
    sequence: Sequence
    result: SfmResult  # its model in `work_dir`
    work_dir: tempfile.TemporaryDirectory = field(repr=False)
    gyro_check: GyroCheck | None = None  # None: not checked

    @property
    def gyro_summary(self) -> GyroSummary:
        """The gyro check's numbers, or why there are none."""
        if self.gyro_check is not None:
            return self.gyro_check.record()
        why = (
            "gyro_check.enabled is false"
            if not self.config.gyro_check.enabled
            else "fewer than 3 registered images within the IMU's span"
        )
        return GyroSummary(flagged=None, reason=f"not checked ({why})")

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
            "gyro_check": self.gyro_summary.to_json(),
        }

    def write(self, out_dir: Path) -> Path:
        """sparse/ (COLMAP model), camera_trajectory.txt, points.ply, sfm.json."""
        from .evaluation.run_io import write_ply

        with atomic_dir(Path(out_dir)) as tmp:
            shutil.copytree(self.result.model_dir, tmp / "sparse")
            trajectory = format_tum(self.result.camera_trajectory)
            write_text_atomic(tmp / "camera_trajectory.txt", trajectory)
            write_ply(tmp / "points.ply", self.result.points)
            write_text_atomic(tmp / "config.yaml", dump_yaml(self.config))
            write_text_atomic(tmp / "sfm.json", json.dumps(self.info, indent=1))
            if self.gyro_check is not None:
                (tmp / "figures").mkdir()
                plot_gyro_check(tmp / "figures" / "gyro_check.png", self.gyro_check)
        return Path(out_dir)


def sfm_config_of(
    config: ConfigSource = None, overrides: Seq[str] = (), set_name: str = "--set"
) -> SfmConfig:
    """The SfM config: defaults <- `config` <- `overrides` (named `set_name` in
    messages)."""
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


def compare_runs(
    run_dir: Path, sfm_dir: Path, sequence: Sequence | str | Path | None = None
) -> Comparison:
    """Compare a run folder and an SfM folder (the sequence: from the run's metrics)."""
    from .baselines.compare import compare

    seq = None if sequence is None else as_sequence(sequence)
    return compare(Path(run_dir), Path(sfm_dir), seq)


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

    config: CharacterizeConfig
    log: ImuLog
    result: NoiseCharacterization
    name: str  # the device's name in its files

    def write(self, out_dir: Path) -> Path:
        """device.yaml, Kalibr imu.yaml, report.md, numbers, figures/."""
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
    log_config: LogConfig | None = None,
    name: str | None = None,
) -> Characterization:
    """Read a static IMU log (`LogConfig`: format, units, rate) and analyse it."""
    from frontend.imu_noise.characterize import CharacterizeConfig, characterize

    conf = layered(
        CharacterizeConfig, config_layers(config), overrides, where="characterize"
    )
    log = read_imu_log(Path(log_path), log_config or LogConfig())
    stem = Path(log_path).name.split(".")[0]
    return Characterization(conf, log, characterize(conf, log), name or stem)


# --- sequence -> feature tracks (the frontend alone) ---------------------------------


@dataclass(frozen=True)
class Tracking:
    """The visual frontend alone on one sequence: its tracks and statistics."""

    config: FrontendConfig
    sequence: Sequence
    tracks: Tracks
    stats: FrontendStats
    elapsed_s: float  # wall time of the frontend

    def write(self, out_dir: Path) -> Path:
        """tracks.npz, frontend_stats.json, config.yaml, overlay.png (middle frame)."""
        stats_json = json.dumps(dataclasses.asdict(self.stats), indent=1)
        with atomic_dir(Path(out_dir)) as tmp:
            self.tracks.save(tmp / "tracks.npz")
            write_text_atomic(tmp / "frontend_stats.json", stats_json)
            write_text_atomic(tmp / "config.yaml", dump_yaml(self.config))
            status = self.tracks.frame_status
            ok = [] if status is None else [i for i, s in enumerate(status) if s == 0]
            if ok:
                overlay = draw_tracks(self.sequence, self.tracks, ok[len(ok) // 2])
                cv2.imwrite(str(tmp / "overlay.png"), overlay)
        return Path(out_dir)


def track_sequence(
    sequence: Sequence | str | Path,
    config: ConfigSource = None,
    overrides: Seq[str] = (),
) -> Tracking:
    """KLT tracks through cam0 (and stereo matches into cam1) with `FrontendConfig`
    (the tracker's defaults, not the pipeline's)."""
    conf = layered(
        FrontendConfig, config_layers(config), overrides, where="frontend config"
    )
    seq = as_sequence(sequence)
    start = time.perf_counter()
    tracks, stats = run_frontend(conf, seq)
    assert tracks is not None  # in memory: no tracks_file given
    return Tracking(conf, seq, tracks, stats, time.perf_counter() - start)


# --- two trajectories -> ATE / RPE ---------------------------------------------------


@dataclass(frozen=True)
class Evaluation:
    """ATE and RPE of an estimate against a reference, as evo computes them."""

    alignment: Alignment
    ate: AteResult
    rpe_m: dict[str, dict[str, float] | None]  # segment length "1m" -> stats or None

    @property
    def numbers(self) -> dict[str, Any]:
        """What `mobivio eval --json` writes."""
        return {
            "alignment": self.alignment.value,
            "num_pairs": self.ate.num_pairs,
            "scale": self.ate.scale,
            "ate_translation_m": self.ate.trans_stats,
            "ate_rotation_deg": self.ate.rot_stats,
            "rpe_translation_m": self.rpe_m,
        }

    def write_json(self, path: Path) -> Path:
        write_text_atomic(Path(path), json_text(self.numbers))
        return Path(path)


def evaluate_trajectories(
    gt_path: Path,
    est_path: Path,
    alignment: Alignment | str = "se3",
    max_diff_s: float = 0.01,
    interpolate_gt: bool = False,
    deltas_m: Seq[float] = (1.0, 2.0, 5.0, 10.0),
) -> Evaluation:
    """Read both (TUM, KITTI, EuRoC CSV, sequence, run or SfM folder) and compare
    them; `interpolate_gt` reads the reference with our strict reader and
    interpolates it at the estimate's stamps."""
    from .evaluation.metrics import Alignment, ate, rpe
    from .evaluation.trajectory_io import load_for_evaluation, load_trajectory

    align = Alignment(alignment)
    # interpolating needs increasing stamps: the ground truth then goes through our
    # reader (a sequence's keeps its prism point, as in the run's own metrics)
    load_gt = load_trajectory if interpolate_gt else load_for_evaluation
    gt, est = load_gt(Path(gt_path)), load_for_evaluation(Path(est_path))
    a = ate(gt, est, align, max_diff_s, interpolate_gt)
    rpe_m = {f"{d:g}m": rpe(gt, est, d, max_diff_s, interpolate_gt) for d in deltas_m}
    return Evaluation(align, a, rpe_m)


# --- run folders -> another tool's trajectory format --------------------------------


class ExportFormat(StrEnum):
    """What `export_run` writes (docs/exports.md)."""

    TUM = "tum"  # body poses, TUM text
    EUROC = "euroc"  # body poses, EuRoC CSV with ns stamps (states.csv: 17 columns)
    KITTI = "kitti"  # cam0 poses relative to the first, times, ground truth beside
    RPG = "rpg"  # rpg_trajectory_evaluation folder; several runs are trials
    COLMAP = "colmap"  # COLMAP text model of the camera poses and its database


ExportContent = TrajectoryFile | KittiFiles | RpgFiles | ColmapModel


@dataclass(frozen=True)
class Export:
    """A run's trajectory in another tool's format, ready to write."""

    format: ExportFormat
    content: ExportContent  # the files, one record per format
    inputs: tuple[Path, ...]  # what the outputs must not be or hold

    @property
    def folder(self) -> bool:
        """Whether the output is a folder (rpg, colmap) or files (tum, euroc, kitti:
        OUT and the files named after it)."""
        return self.content.folder

    def outputs(self, out: Path) -> list[Path]:
        """The paths `write(out)` writes (a folder, or the files)."""
        return self.content.outputs(Path(out))

    def write(self, out: Path) -> Path:
        """Write the files (atomically each) or the folder (atomically)."""
        self.content.write(Path(out))
        return Path(out)

    def summary(self, out: Path) -> str:
        """What was written, in one line (`mobivio export` prints it)."""
        return self.content.summary(Path(out))


def export_run(
    run_dirs: Seq[Path],
    format: ExportFormat | str,
    trajectory: str = "trajectory.txt",
    sequence: Path | None = None,
    align: str = "posyaw",
    points: bool = False,
) -> Export:
    """Read run folders (several only for rpg: trials of one sequence) and build
    the export of their `trajectory` file; `sequence` replaces the sequence named
    in metrics.json (rpg and kitti ground truth, kitti and COLMAP cameras), `align`
    is rpg's align_type, `points` adds landmarks.ply to the COLMAP model."""
    fmt = ExportFormat(format)
    if not run_dirs:
        raise InputError("export takes RUN_DIR [RUN_DIR ...] OUT")
    if len(run_dirs) > 1 and fmt is not ExportFormat.RPG:
        raise InputError(
            f"--format {fmt} takes one RUN_DIR; several are trials of --format rpg"
        )
    runs = [exports.read_run(Path(d), trajectory) for d in run_dirs]
    run, traj = runs[0], runs[0].trajectory
    inputs = tuple(Path(d) for d in run_dirs)
    content: ExportContent
    if fmt in (ExportFormat.TUM, ExportFormat.EUROC):
        text = format_tum(traj) if fmt is ExportFormat.TUM else exports.euroc_csv(traj)
        content = TrajectoryFile(format=str(fmt), text=text, num_poses=len(traj))
        return Export(fmt, content, (*inputs, *([sequence] if sequence else [])))
    seq = exports.run_sequence_of(run, sequence)
    if fmt is ExportFormat.KITTI:
        content = KittiFiles(kitti=exports.kitti_export(traj, seq))
        return Export(fmt, content, (*inputs, *([sequence] if sequence else [])))
    if fmt is ExportFormat.RPG:
        content = RpgFiles(rpg=exports.rpg_folder(runs, seq, align))
    else:
        landmarks = exports.read_landmarks(run.path) if points else None
        rec, info = build_reconstruction(
            traj, seq, landmarks, run.pose_td(traj.timestamps)
        )
        content = ColmapModel(
            reconstruction=rec,
            info=info,
            run_path=run.path,
            trajectory_name=run.trajectory_name,
        )
    return Export(fmt, content, (*inputs, Path(seq.root)))


# --- sequence with ground truth -> IMU noise consistency (NEES) ----------------------


@dataclass(frozen=True)
class Consistency:
    """NEES of preintegration windows against the noise model."""

    config: ConsistencyRunConfig  # as used: unusable window lengths left out
    windows: list[WindowNees]  # one per window length
    starts: np.ndarray  # (K,) window start times, seconds
    recommended_inflation: float  # factor on every IMU sigma centring the NEES
    sequence_name: str
    device_name: str  # the noise model's name

    @property
    def numbers(self) -> dict[str, Any]:
        """consistency.json's mapping."""
        from .evaluation.consistency_report import consistency_numbers

        c = self.config.consistency
        meta = {
            "sequence": self.sequence_name,
            "device": self.device_name,
            "inflation": self.config.noise.inflation,
            "spacing_s": c.spacing_s,
            "substeps": c.substeps,
            "window_starts_s": [float(t) for t in self.starts],
            "config": to_dict(self.config),
        }
        return consistency_numbers(self.windows, c, self.recommended_inflation, meta)

    def write(self, out_dir: Path) -> Path:
        """consistency.json, report.md, figures/consistency.png."""
        from .evaluation.consistency_report import write_consistency

        with atomic_dir(Path(out_dir)) as tmp:
            write_consistency(tmp, self.windows, self.numbers)
        return Path(out_dir)


def imu_consistency(
    sequence: Sequence | str | Path,
    config: ConfigSource = None,
    overrides: Seq[str] = (),
    device: str | None = None,
    windows_s: tuple[float, ...] | None = None,
) -> Consistency:
    """Preintegrate windows of a sequence from its ground-truth states and compare
    their errors with the preintegration covariance (`ConsistencyRunConfig`;
    `device` and `windows_s` replace `noise.device` and `consistency.windows_s`)."""
    from .evaluation.consistency import (
        ConsistencyRunConfig,
        recommended_inflation,
        usable_windows,
        window_nees,
        window_starts,
    )

    conf = layered(
        ConsistencyRunConfig,
        config_layers(config),
        overrides,
        where="consistency config",
    )
    if device:
        conf = dataclasses.replace(
            conf, noise=dataclasses.replace(conf.noise, device=device)
        )
    if windows_s:
        c = dataclasses.replace(conf.consistency, windows_s=windows_s)
        conf = dataclasses.replace(conf, consistency=c)
    seq = as_sequence(sequence)
    if seq.ground_truth is None:
        raise InputError(
            f"{sequence}: the sequence has no ground truth to test against"
        )
    noise = resolve_noise(PipelineConfig(noise=conf.noise), seq)
    params = preintegration_params(conf.noise, noise)
    c = conf.consistency
    lengths = usable_windows(seq.ground_truth, c)
    if lengths != tuple(sorted(c.windows_s)):
        left = sorted(set(c.windows_s) - set(lengths))
        logger.warning(
            "%s: windows of %s s leave fewer than 3 windows in the ground truth;"
            " left out",
            sequence,
            ", ".join(f"{x:g}" for x in left),
        )
        c = dataclasses.replace(c, windows_s=lengths)
        conf = dataclasses.replace(conf, consistency=c)
    starts = window_starts(seq.ground_truth, c)
    windows = [window_nees(c, params, seq, L, starts) for L in c.windows_s]
    recommended = recommended_inflation(windows, c.short_window_s, conf.noise.inflation)
    return Consistency(conf, windows, starts, recommended, seq.name, noise.name)


# --- moving sequence with a trajectory -> noise characterization ---------------------


@dataclass(frozen=True)
class MotionCharacterizationRun:
    """Noise from a moving recording (`evaluation.motion_characterize`)."""

    found: MotionCharacterization

    def write(self, out_dir: Path) -> Path:
        """device.yaml, device_rest.yaml, imu.yaml, characterization.json, report.md,
        figures/."""
        from .evaluation.motion_report import write_motion

        return write_motion(self.found, Path(out_dir))


def longest_segment(states_path: Path, traj: Trajectory) -> Trajectory:
    """The keyframes of the run's longest tracking segment (states.csv's segment
    column): a window across a re-initialization would compare unrelated states."""
    _, v = read_numeric_csv(states_path, STATES_COLUMNS, skip_rows=1)
    segment = v[:, -2].astype(int)
    ids, counts = np.unique(segment, return_counts=True)
    if len(ids) == 1:
        return traj
    keep = segment == ids[np.argmax(counts)]
    logger.warning(
        "%s: %d tracking segments; the longest (%d of %d keyframes) is used",
        states_path,
        len(ids),
        int(keep.sum()),
        len(keep),
    )
    return Trajectory(
        traj.timestamps[keep],
        traj.world_from_body[keep],
        *(
            None if x is None else x[keep]
            for x in (traj.velocity, traj.gyro_bias, traj.accel_bias)
        ),
    )


def characterize_sequence(
    sequence: Sequence | str | Path,
    config: ConfigSource = None,
    overrides: Seq[str] = (),
    device: str | None = None,
    trajectory_run: str | Path | None = None,
    reference: str | None = None,
    name: str | None = None,
) -> MotionCharacterizationRun:
    """The IMU noise of a moving sequence along its ground truth, or along a run's
    own estimate (`trajectory_run`: a run folder's states.csv); `device` is the
    start of the fit (default the noise the sequence states), `reference` a device
    file to compare with."""
    from .evaluation.motion_characterize import (
        MotionCharacterizeConfig,
        characterize_motion,
    )

    conf = layered(
        MotionCharacterizeConfig,
        config_layers(config),
        overrides,
        where="characterize (sequence)",
    )
    seq = as_sequence(sequence)
    base = resolve_noise(PipelineConfig(noise=NoiseConfig(device=device or "")), seq)
    trajectory = None
    source = "ground truth"
    if trajectory_run is not None:
        states = Path(trajectory_run) / "states.csv"
        if not states.is_file():
            raise MissingInputError(
                f"{states}: not found; --trajectory takes a mobivio run folder"
            )
        trajectory = longest_segment(states, read_states(states))
        source = f"the VIO's estimate ({states})"
    elif seq.ground_truth is None:
        raise InputError(
            f"{seq.root}: no ground truth; pass --trajectory RUN_DIR (a mobivio run"
            " of this sequence) to use the VIO's own estimate"
        )
    ref = load_device(device_path(reference)) if reference else None
    found = characterize_motion(
        conf, seq, base, trajectory, source, ref, name or seq.name
    )
    return MotionCharacterizationRun(found)
