"""`mobivio calibrate SEQUENCE`: camera-IMU rotation, time offset and gyro bias
from the recording itself (no target) -> Kalibr camchain, report, figure."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from .common import add_config_options, check_output_dir, config_file


def add_calibrate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate",
        help="camera-IMU rotation, td and gyro bias without a target -> camchain",
        description="Fit frame-to-frame camera rotations (from tracked features) to"
        " the integrated gyro: td by cross-correlating angular speeds, then R_bc, td"
        " and the gyro bias by least squares. Reports which axes the motion excited"
        " and refuses what it did not (an axis the camera never turned about leaves"
        " the rotation about it unobservable). Writes camchain-imucam.yaml (Kalibr;"
        " `mobivio import VIDEO OUT --calib` reads it), calibration.json, report.md"
        " and figures/calibration.png. Turn the camera about all three axes.",
    )
    p.add_argument("sequence", type=Path, metavar="SEQUENCE", help="ASL folder")
    p.add_argument(
        "--lens",
        type=Path,
        metavar="PROFILE_JSON",
        help="gyroflow lens profile (scaled to the images) [the sequence's cam0]",
    )
    p.add_argument("--out", type=Path, help="output folder [<SEQUENCE>_calib]")
    add_config_options(p, "SelfCalConfig", "unobservable=prior")
    p.set_defaults(func=run_calibrate)


def run_calibrate(args: argparse.Namespace) -> int:
    from frontend.config import layered
    from frontend.datasets import load_sequence
    from frontend.datasets.atomic import atomic_dir
    from frontend.datasets.video_imu import lens_profile_camera
    from frontend.selfcal import SelfCalConfig, calibrate

    from ..evaluation.calibration_report import write_outputs

    out = args.out or args.sequence.with_name(args.sequence.name + "_calib")
    check_output_dir(out, args.overwrite, [args.sequence, args.lens, config_file(args)])
    files = [c] if (c := config_file(args)) else []
    conf = layered(SelfCalConfig, files, args.set, where="calibrate config")
    seq = load_sequence(args.sequence)
    cam = seq.cameras[0].model
    source = f"cam0/sensor.yaml of {args.sequence}"
    if args.lens is not None:
        cam, name = lens_profile_camera(args.lens, cam.width, cam.height)
        source = f"lens profile {name} ({args.lens}) scaled to {cam.width}x{cam.height}"
    result = calibrate(conf, seq, cam, intrinsics_source=source)
    command = " ".join(["mobivio", *map(shlex.quote, sys.argv[1:])])
    with atomic_dir(out) as tmp:
        written, note = write_outputs(tmp, result, conf, seq, command)
    fit = result.fit
    axes = ", ".join(
        f"{a} {'estimated' if o else 'UNOBSERVABLE'}"
        for a, o in zip("xyz", fit.observable, strict=True)
    )
    print(
        f"wrote {out}: td {fit.td_s * 1e3:.2f} ms (sigma {fit.td_sigma_s * 1e3:.2f}"
        f"{'' if fit.td_observable else ', UNOBSERVABLE'}),"
        f" rotation about camera {axes}, residual {fit.residual_rms_deg:.4f} deg per"
        f" pair (written calibration {result.reference_residual_deg[0]:.4f});"
        f" camchain-imucam.yaml {note}"
    )
    return 0
