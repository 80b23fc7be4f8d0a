"""`mobivio sfm SEQUENCE`: the COLMAP baseline on the same images."""

from __future__ import annotations

import argparse
from pathlib import Path

from .common import add_config_options, check_output_dir


def add_sfm(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sfm",
        help="COLMAP baseline on the same images (pycolmap)",
        description="SIFT on CPU, sequential matching, incremental mapping with the "
        "calibration's intrinsics (fixed). Writes the COLMAP model (sparse/), "
        "camera_trajectory.txt (TUM, world_from_cam, COLMAP scale), points.ply,"
        " sfm.json; its relative rotations checked against the integrated gyro"
        " (sfm.json's gyro_check, figures/gyro_check.png).",
    )
    p.add_argument(
        "sequence", type=Path, metavar="SEQUENCE", help="sequence folder or ROS bag"
    )
    p.add_argument("--out", type=Path, help="output folder [<SEQUENCE>_sfm]")
    add_config_options(p, "SfmConfig", "max_num_features=4096")
    p.set_defaults(func=run_sfm_command)


def run_sfm_command(args: argparse.Namespace) -> int:
    from ..stages import sfm_sequence

    out_dir = args.out or args.sequence.with_name(args.sequence.name + "_sfm")
    check_output_dir(out_dir, args.overwrite, [args.sequence, args.config])
    sfm = sfm_sequence(args.sequence, args.config, args.set)
    sfm.write(out_dir)
    info = sfm.info
    print(
        f"wrote {out_dir}: {info['num_registered']}/{info['num_images']} images"
        " registered, "
        f"{info['num_points']} points, {info['timings_s']['total_s']:.1f} s"
    )
    check = sfm.gyro_check
    print(check.report_line() if check else f"gyro: {info['gyro_check']['reason']}")
    return 0
