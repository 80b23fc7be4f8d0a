"""`mobivio run SEQUENCE`: VIO on one sequence (or several) -> run folder(s)."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import numpy as np

from frontend.datasets import load_sequence
from frontend.datasets.device import load_device
from frontend.datasets.euroc import read_sensor_yaml
from frontend.errors import InputError
from frontend.noise import ImuNoiseModel, sigma_from_density

from ..config import PipelineConfig, load_pipeline_config
from ..resources import DEFAULT_PIPELINE, device_path
from .common import check_output_dir

logger = logging.getLogger("mobivio")


def add_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="VIO on a sequence (or several) -> run folder",
        description="Frontend, initialization and the GTSAM fixed-lag smoother on"
        " EuRoC ASL "
        "folders; writes trajectory.txt (TUM), states.csv, landmarks.ply,"
        " metrics.json, "
        "report.md and figures/ per sequence.",
    )
    p.add_argument(
        "sequences",
        type=Path,
        nargs="+",
        metavar="SEQUENCE",
        help="EuRoC ASL folder(s)",
    )
    p.add_argument(
        "--config",
        type=Path,
        help=f"pipeline YAML applied over the preset {DEFAULT_PIPELINE.name}",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override, e.g. --set smoother.lag_s=3 --set noise.device=asus_tf201",
    )
    p.add_argument(
        "--out",
        type=Path,
        help="run folder (one sequence) or parent folder (several) [runs/]",
    )
    p.add_argument(
        "--overwrite", action="store_true", help="replace existing run folders"
    )
    p.set_defaults(func=run_run)


def resolve_noise(conf: PipelineConfig, seq_root: Path) -> ImuNoiseModel:
    """The device file named in the config, else the sequence's own noise values."""
    if conf.noise.device:
        return load_device(device_path(conf.noise.device))
    if (seq_root / "device.yaml").is_file():  # written by mobivio simulate
        return load_device(seq_root / "device.yaml")
    path = seq_root / "mav0" / "imu0" / "sensor.yaml"
    data = read_sensor_yaml(path)
    try:
        rate = float(data["rate_hz"])
        return ImuNoiseModel(
            name=f"{seq_root.name} imu0",
            rate_hz=rate,
            accel_sigma=sigma_from_density(
                float(data["accelerometer_noise_density"]), rate
            ),
            gyro_sigma=sigma_from_density(float(data["gyroscope_noise_density"]), rate),
            accel_random_walk=np.full(3, float(data["accelerometer_random_walk"])),
            gyro_random_walk=np.full(3, float(data["gyroscope_random_walk"])),
        )
    except KeyError as exc:
        raise InputError(
            f"{path}: missing {exc.args[0]}; or pass --set noise.device=NAME"
        ) from None
    except (TypeError, ValueError) as exc:  # a non-numeric or out-of-range value
        key = next(
            (k for k in _NOISE_KEYS if not _is_number(data.get(k))), "a noise value"
        )
        raise InputError(
            f"{path}: {key} must be a positive number ({exc}); or pass"
            " --set noise.device=NAME"
        ) from None


_NOISE_KEYS = (
    "rate_hz",
    "accelerometer_noise_density",
    "gyroscope_noise_density",
    "accelerometer_random_walk",
    "gyroscope_random_walk",
)


def _is_number(value: object) -> bool:
    try:
        return float(value) > 0  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return False


def run_run(args: argparse.Namespace) -> int:
    from ..pipeline import run
    from ..run_io import write_run

    files = [DEFAULT_PIPELINE] + ([args.config] if args.config else [])
    conf = load_pipeline_config(files, args.set)
    many = len(args.sequences) > 1
    base = args.out or Path("runs")
    outs = [base / s.name if many or args.out is None else base for s in args.sequences]
    if len(set(outs)) < len(outs):
        raise InputError(
            "two SEQUENCE folders have the same name and would share a run folder;"
            " run them separately with --out"
        )
    claims = [check_output_dir(out, args.overwrite) for out in outs]
    inputs = []  # every sequence is loaded and checked before the first run starts
    for seq_dir in args.sequences:
        seq = load_sequence(seq_dir)
        inputs.append((seq, resolve_noise(conf, seq_dir)))
    for (seq, noise), out, claim in zip(inputs, outs, claims, strict=True):
        result = run(conf, seq, noise, work_dir=claim.work_dir)
        metrics = write_run(out, conf, seq, result)
        ate_text = ""
        if "ate" in metrics:
            a = metrics["ate"]
            ate_text = (
                f", ATE {a['rmse_m'] * 100:.2f} cm "
                f"({a['rmse_percent_of_path']:.2f} % of {a['path_length_m']:.1f} m)"
            )
        print(
            f"wrote {out}: {metrics['num_keyframes']} keyframes, init"
            f" {metrics['init_method']}{ate_text}, "
            f"real-time factor {metrics['timing']['real_time_factor']:.2f}, recoveries"
            f" {metrics['num_recoveries']}"
        )
    return 0
