"""`mobivio export RUN_DIR... OUT --format F` (trajectories, rpg folder, COLMAP model)
and `mobivio export-noise DEVICE OUT --format F` (IMU noise for other VIOs)."""

from __future__ import annotations

import argparse
from pathlib import Path

from frontend.errors import InputError

from .common import check_output_dir, claim_file

TRAJECTORY_FORMATS = ("tum", "euroc", "kitti", "rpg", "colmap")
NOISE_FORMATS = ("kalibr", "openvins", "vins", "orbslam3", "basalt")


def add_export(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export",
        help="a run's trajectory as TUM/EuRoC/KITTI, an rpg folder, a COLMAP model",
        description="tum, euroc (CSV with ns stamps, evo's `euroc` reader): OUT is a"
        " file of body poses. kitti: OUT is a file of cam0 poses relative to the"
        " first frame (3x4 rows), with OUT_times.txt and, when the sequence has"
        " ground truth, OUT_gt.txt on the same frames (evo_ape kitti OUT_gt.txt"
        " OUT). rpg: OUT is an"
        " rpg_trajectory_evaluation result folder (stamped_groundtruth.txt,"
        " stamped_traj_estimate[i].txt, eval_cfg.yaml); several RUN_DIRs of one"
        " sequence become trials 0..N-1. colmap: OUT is a COLMAP text model of the"
        " camera poses (seed for point_triangulator). See docs/exports.md.",
    )
    p.add_argument("paths", type=Path, nargs="+", metavar="RUN_DIR... OUT")
    p.add_argument("--format", required=True, choices=TRAJECTORY_FORMATS)
    p.add_argument(
        "--trajectory",
        default="trajectory.txt",
        metavar="NAME",
        help="file of the run folder to export, e.g. keyframes_fixed_lag.txt"
        " [trajectory.txt]",
    )
    p.add_argument(
        "--sequence",
        type=Path,
        help="the run's sequence (rpg and kitti ground truth, kitti and COLMAP"
        " cameras) [from metrics.json]",
    )
    p.add_argument(
        "--align",
        choices=("posyaw", "se3", "sim3", "none"),
        default="posyaw",
        help="rpg eval_cfg.yaml align_type [posyaw: 4-DoF, the VIO convention]",
    )
    p.add_argument(
        "--points", action="store_true", help="colmap: add landmarks.ply as points"
    )
    p.add_argument("--overwrite", action="store_true", help="replace OUT if it exists")
    p.set_defaults(func=run_export)


def add_export_noise(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export-noise",
        help="a device file's IMU noise for Kalibr, OpenVINS, VINS-Fusion, ORB-SLAM3,"
        " Basalt",
        description="Converts the per-sample sigmas and random walks of a device"
        " file (or the continuous values of a Kalibr imu.yaml / ASL sensor.yaml) into"
        " each tool's units and discretization (table: docs/exports.md).",
    )
    p.add_argument(
        "device",
        metavar="DEVICE",
        help="device file or name in configs/devices, a Kalibr imu.yaml, or an ASL"
        " imu0/sensor.yaml",
    )
    p.add_argument("out", type=Path, metavar="OUT", help="file to write")
    p.add_argument("--format", required=True, choices=NOISE_FORMATS)
    p.add_argument(
        "--inflate",
        type=float,
        default=1.0,
        metavar="K",
        help="multiply every sigma (white noise and random walk) by K [1]",
    )
    p.add_argument(
        "--convention",
        choices=("integration", "continuous"),
        help="vins only: integration = discrete values for VINS-Fusion's midpoint"
        " propagation (sqrt(2) sigma_d, sigma_w sqrt(f)); continuous = Kalibr's"
        " values as is [integration]. Neither is VINS-Fusion's hand-tuned preset"
        " (docs/exports.md)",
    )
    p.add_argument(
        "--rate",
        type=float,
        metavar="HZ",
        help="the rate the tool will see, if not the device file's (same densities)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace OUT if it exists")
    p.set_defaults(func=run_export_noise)


def run_export(args: argparse.Namespace) -> int:
    from ..stages import export_run

    if len(args.paths) < 2:
        raise InputError("export takes RUN_DIR [RUN_DIR ...] OUT")
    *run_dirs, out = args.paths
    export = export_run(
        run_dirs, args.format, args.trajectory, args.sequence, args.align, args.points
    )
    if export.folder:
        check_output_dir(out, args.overwrite, export.inputs)
    else:
        for path in export.outputs(out):
            claim_file(path, args.overwrite, export.inputs)
    export.write(out)
    print(export.summary(out))
    return 0


def run_export_noise(args: argparse.Namespace) -> int:
    from frontend.datasets.atomic import write_text_atomic
    from frontend.datasets.noise_file import load_noise_file
    from frontend.imu_noise.export_vio import (
        NoiseFormat,
        VinsConvention,
        export_noise,
        with_rate,
    )

    from ..resources import device_path

    path = device_path(args.device)
    noise = with_rate(load_noise_file(path), args.rate)
    conv = VinsConvention(args.convention) if args.convention else None
    text = export_noise(noise, NoiseFormat(args.format), args.inflate, str(path), conv)
    write_text_atomic(claim_file(args.out, args.overwrite, [args.device]), text)
    print(f"wrote {args.out}: {args.format} IMU noise of {noise.name}")
    return 0
