"""`mobivio simulate OUT_DIR`: write a synthetic ASL sequence with ground truth."""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

from frontend.config import from_dict
from frontend.datasets.device import load_device
from frontend.datasets.euroc import read_ground_truth
from frontend.datasets.tum import read_tum
from frontend.sim import SimulatorConfig, simulate, write_sequence
from frontend.sim.simulate import MotionSource

from ..resources import device_path, sim_preset_path, sim_presets
from .common import check_output_dir, layered_config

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
    p.add_argument(
        "--config", type=Path, help="YAML with SimulatorConfig keys over the preset"
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one key, e.g. --set duration_s=5 (repeatable)",
    )
    p.add_argument("--seed", type=int, help="random seed (motion, scene, noise)")
    p.add_argument(
        "--overwrite", action="store_true", help="replace OUT_DIR if it exists"
    )
    p.set_defaults(func=run_simulate)


def run_simulate(args: argparse.Namespace) -> int:
    check_output_dir(args.out_dir, args.overwrite)
    files = [sim_preset_path(args.preset)] + ([args.config] if args.config else [])
    overrides = args.set + ([f"seed={args.seed}"] if args.seed is not None else [])
    data = layered_config(files, overrides, {"trajectory_path"})
    conf = from_dict(SimulatorConfig, data, where=f"simulator config ({args.preset})")
    noise = load_device(device_path(conf.imu.device))
    trajectory = None
    if conf.motion.source is MotionSource.FILE:
        path = Path(conf.motion.trajectory_path)
        trajectory = (
            read_ground_truth(path) if path.suffix == ".csv" else read_tum(path)
        )
    start = time.perf_counter()
    sim = simulate(conf, noise, trajectory)
    stats = write_sequence(args.out_dir, conf, sim, noise)
    elapsed = time.perf_counter() - start
    print(
        f"wrote {args.out_dir}: {conf.duration_s:g} s, {len(sim.imu.samples)} IMU"
        " samples at "
        f"{sim.imu.samples.rate_hz:.2f} Hz, {len(sim.frame_t)} frames x"
        f" {len(sim.cameras)} "
        f"camera(s) at {conf.camera.rate_hz:g} Hz, path"
        f" {sim.ground_truth.path_length_m:.2f} m "
        f"({elapsed:.1f} s, rendering {stats['render_s']:.1f} s)"
    )
    return 0
