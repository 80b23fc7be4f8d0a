"""`mobivio simulate OUT_DIR`: write a synthetic ASL sequence with ground truth."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from frontend.errors import InputError

from ..resources import sim_preset_path, sim_presets
from .common import add_config_options, check_output_dir

logger = logging.getLogger("mobivio")


def add_simulate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="write a synthetic ASL sequence with ground truth",
        description="Simulate a sequence: smooth motion, IMU with a device's noise, "
        "ray-cast images of a textured room, ground truth at IMU rate.",
    )
    p.add_argument(
        "out_dir", type=Path, metavar="OUT_DIR", help="sequence folder to write"
    )
    p.add_argument(
        "--preset",
        default="tablet",
        help=f"preset in configs/sim ({', '.join(sim_presets())}) "
        "or a YAML path [tablet]",
    )
    add_config_options(
        p,
        "SimulatorConfig",
        "duration_s=5",
        overwrite_help=None,
        config_help="YAML with SimulatorConfig keys over the preset",
    )
    p.add_argument("--seed", type=int, help="random seed (motion, scene, noise)")
    p.add_argument(
        "--overwrite", action="store_true", help="replace OUT_DIR if it exists"
    )
    p.set_defaults(func=run_simulate)


def run_simulate(args: argparse.Namespace) -> int:
    from ..stages import simulate_sequence

    if args.seed is not None and not 0 <= args.seed < 2**32:
        raise InputError(f"--seed {args.seed}: must be >= 0 and < 2^32")
    preset = sim_preset_path(args.preset)  # a shipped preset or the user's file
    check_output_dir(args.out_dir, args.overwrite, [args.config, preset])
    n = simulate_sequence(args.out_dir, args.preset, args.config, args.set, args.seed)
    print(
        f"wrote {args.out_dir}: {n.duration_s:g} s, {n.num_imu_samples} IMU"
        f" samples at {n.imu_rate_hz:.2f} Hz, {n.num_frames} frames x"
        f" {n.num_cameras} camera(s) at {n.camera_rate_hz:g} Hz, path"
        f" {n.path_length_m:.2f} m ({n.elapsed_s:.1f} s, rendering"
        f" {n.render_s:.1f} s)"
    )
    return 0
