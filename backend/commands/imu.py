"""`mobivio imu characterize LOG`: static-recording noise analysis."""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

from frontend.datasets.imu_log import (
    AccelUnit,
    GyroUnit,
    LogConfig,
    LogFormat,
)
from frontend.errors import InputError

from .common import add_config_options, check_output_dir
from .imu_consistency import add_consistency

logger = logging.getLogger(__name__)


def add_imu(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "imu", help="IMU tools (characterize a static recording, check consistency)"
    )
    imu_sub = p.add_subparsers(dest="imu_command", metavar="IMU_COMMAND", required=True)
    c = imu_sub.add_parser(
        "characterize",
        help="static log or moving sequence -> device YAML, Kalibr imu.yaml, report,"
        " figures",
        description="Noise analysis of an IMU at rest: rate and timing, bias blocks, "
        "histograms, Table 1 sigmas (A, Omega), Welch PSD, overlapping Allan deviation "
        "with N/B/K fits, normality/whiteness tests, quantization. Given a SEQUENCE "
        "folder (moving, with ground truth or --trajectory RUN_DIR): per-axis white "
        "noise and bias random walks from preintegration windows along the trajectory "
        "with 95 %% intervals, checked by NEES on held-out windows, and the static "
        "procedure on the rest the recording holds (--set keys: motion.*, static.*, "
        "rest_*).",
    )
    c.add_argument(
        "log",
        type=Path,
        metavar="LOG",
        help="EuRoC imu0/data.csv, CSV with header (t [s] + 6 columns), "
        "MPU-6050 counts (.gz accepted), or a ROS bag (.bag, ROS 2 folder)",
    )
    c.add_argument("--out", type=Path, help="output folder [imu_noise_<LOG name>]")
    c.add_argument(
        "--rate",
        type=float,
        metavar="HZ",
        help="sample rate for logs without usable timestamps (replaces them)",
    )
    c.add_argument("--format", choices=[f.value for f in LogFormat], default="auto")
    c.add_argument(
        "--gyro-unit",
        choices=[u.value for u in GyroUnit],
        default="auto",
        help="gyro columns of a plain CSV [auto: from the header]",
    )
    c.add_argument(
        "--accel-unit",
        choices=[u.value for u in AccelUnit],
        default="auto",
        help="accel columns of a plain CSV [auto: from the header]",
    )
    c.add_argument(
        "--accel-lsb-per-g", type=float, default=16384.0, help="MPU-6050 [16384]"
    )
    c.add_argument(
        "--gyro-lsb-per-dps", type=float, default=131.0, help="MPU-6050 [131]"
    )
    c.add_argument("--imu-topic", metavar="T", help="ROS bags: the IMU topic")
    c.add_argument("--name", help="device name in the YAML [LOG name]")
    c.add_argument(
        "--trajectory",
        type=Path,
        metavar="RUN_DIR",
        help="SEQUENCE only: estimate along this run's states.csv (the VIO's own"
        " estimate) instead of the ground truth",
    )
    c.add_argument(
        "--device",
        metavar="NAME|FILE",
        help="SEQUENCE only: start of the fit [the sequence's imu0/sensor.yaml]",
    )
    c.add_argument(
        "--reference",
        metavar="NAME|FILE",
        help="SEQUENCE only: a device file to compare the estimate with",
    )
    add_config_options(c, "CharacterizeConfig", "block_size=500")
    c.set_defaults(func=run_characterize)
    add_consistency(imu_sub)


def run_characterize(args: argparse.Namespace) -> int:
    import numpy as np

    from frontend.datasets import is_sequence
    from frontend.datasets.rosbag import is_bag

    from ..stages import characterize_imu

    # a bag is read as an IMU log (its IMU topic); to characterize a moving bag along
    # its ground truth, `mobivio import` it first
    if args.log.is_dir() and not is_bag(args.log) and is_sequence(args.log):
        return run_characterize_sequence(args)
    for flag, value in (
        ("--trajectory", args.trajectory),
        ("--device", args.device),
        ("--reference", args.reference),
    ):
        if value is not None:
            raise InputError(
                f"{flag}: only for a SEQUENCE folder; {args.log} is a static log"
            )

    for flag, value in (
        ("--rate", args.rate),
        ("--accel-lsb-per-g", args.accel_lsb_per_g),
        ("--gyro-lsb-per-dps", args.gyro_lsb_per_dps),
    ):
        if value is not None and not 0 < value < float("inf"):
            raise InputError(f"{flag} {value:g}: must be a positive number")
    stem = args.log.name.split(".")[0]
    out_dir = args.out or Path(f"imu_noise_{stem}")
    check_output_dir(out_dir, args.overwrite, [args.log, args.config])
    log_conf = LogConfig(
        format=LogFormat(args.format),
        rate_hz=args.rate,
        gyro_unit=GyroUnit(args.gyro_unit),
        accel_unit=AccelUnit(args.accel_unit),
        accel_lsb_per_g=args.accel_lsb_per_g,
        gyro_lsb_per_dps=args.gyro_lsb_per_dps,
        imu_topic=args.imu_topic,
    )
    start = time.perf_counter()
    found = characterize_imu(args.log, args.config, args.set, log_conf, args.name)
    found.write(out_dir)
    result = found.result
    sig = result.white_sigma()
    print(
        f"wrote {out_dir}: {result.timing.num_samples} samples at {result.rate_hz:.4f}"
        " Hz; "
        f"accel sigma {np.array2string(sig[3:], precision=4)} m/s^2, gyro sigma "
        f"{np.array2string(sig[:3], precision=4)} rad/s"
        + (
            f", suggested window {result.suggested_lag_s():.3g} s"
            if result.allan_fits
            else ""
        )
        + f" ({time.perf_counter() - start:.1f} s)"
    )
    return 0


def run_characterize_sequence(args: argparse.Namespace) -> int:
    """`imu characterize SEQUENCE`: noise from motion (and the rest it holds)."""
    import numpy as np

    from ..stages import characterize_sequence

    out_dir = args.out or Path(f"imu_noise_{args.log.resolve().name}")
    check_output_dir(out_dir, args.overwrite, [args.log, args.config, args.trajectory])
    start = time.perf_counter()
    found = characterize_sequence(
        args.log,
        args.config,
        args.set,
        device=args.device,
        trajectory_run=args.trajectory,
        reference=args.reference,
        name=args.name,
    )
    found.write(out_dir)
    est = found.found.estimate
    if args.trajectory is not None:
        logger.warning(
            "along the VIO's own estimate the densities are biased low (the smoother"
            " fused this IMU; see report.md): read them as lower bounds"
        )
    trusted = ", ".join(f"{x:g}" for x in est.trusted_windows_s) or "none"
    print(
        f"wrote {out_dir}: white-noise density accel"
        f" {np.array2string(est.white.density[:3], precision=4)} m/s^2/sqrt(Hz), gyro"
        f" {np.array2string(est.white.density[3:], precision=4)} rad/s/sqrt(Hz)"
        f" (95 % CI in report.md); trusted windows {trusted} s"
        + ("" if found.found.rest is None else "; rest segment analysed")
        + f" ({time.perf_counter() - start:.1f} s)"
    )
    return 0
