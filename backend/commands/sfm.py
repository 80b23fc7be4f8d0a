"""`mobivio sfm SEQUENCE`: the COLMAP baseline on the same images."""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

from frontend.config import dump_yaml, from_dict
from frontend.datasets import load_sequence
from frontend.datasets.atomic import atomic_dir, write_text_atomic
from frontend.datasets.tum import format_tum

from ..sfm import SfmConfig, run_sfm
from .common import add_config_options, check_output_dir, layered_config


def add_sfm(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sfm",
        help="COLMAP baseline on the same images (pycolmap)",
        description="SIFT on CPU, sequential matching, incremental mapping with the "
        "calibration's intrinsics (fixed). Writes the COLMAP model (sparse/), "
        "camera_trajectory.txt (TUM, world_from_cam, COLMAP scale), points.ply,"
        " sfm.json.",
    )
    p.add_argument("sequence", type=Path, metavar="SEQUENCE", help="EuRoC ASL folder")
    p.add_argument("--out", type=Path, help="output folder [<SEQUENCE>_sfm]")
    add_config_options(p, "SfmConfig", "max_num_features=4096")
    p.set_defaults(func=run_sfm_command)


def sfm_to_folder(conf: SfmConfig, seq_dir: Path, out_dir: Path) -> dict:
    from ..run_io import write_ply

    seq = load_sequence(seq_dir)
    with atomic_dir(out_dir) as tmp:
        result = run_sfm(conf, seq, tmp / "colmap")
        shutil.copytree(result.model_dir, tmp / "sparse")
        shutil.rmtree(tmp / "colmap")
        write_text_atomic(
            tmp / "camera_trajectory.txt", format_tum(result.camera_trajectory)
        )
        write_ply(tmp / "points.ply", result.points)
        write_text_atomic(tmp / "config.yaml", dump_yaml(conf))
        info = {
            "sequence": str(Path(seq_dir).resolve()),
            "camera": conf.camera,
            "num_images": result.num_images,
            "num_registered": len(result.registered),
            "lost_images": result.lost,
            "num_points": int(len(result.points)),
            "timings_s": result.timings_s,
        }
        write_text_atomic(tmp / "sfm.json", json.dumps(info, indent=1))
    return info


def run_sfm_command(args: argparse.Namespace) -> int:
    out_dir = args.out or args.sequence.with_name(args.sequence.name + "_sfm")
    check_output_dir(out_dir, args.overwrite)
    conf = from_dict(
        SfmConfig,
        layered_config([args.config] if args.config else [], args.set, set()),
        where="sfm config",
    )
    info = sfm_to_folder(conf, args.sequence, out_dir)
    print(
        f"wrote {out_dir}: {info['num_registered']}/{info['num_images']} images"
        " registered, "
        f"{info['num_points']} points, {info['timings_s']['total_s']:.1f} s"
    )
    return 0
