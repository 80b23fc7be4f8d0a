"""`mobivio info SEQUENCE`: load a sequence folder and print what it holds."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from frontend.datasets import load_sequence
from frontend.types import Sequence


def add_info(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help="load a sequence folder and print a summary")
    p.add_argument("sequence", type=Path, metavar="SEQUENCE", help="EuRoC ASL folder")
    p.add_argument("--check-images", action="store_true", help="read every image once")
    p.set_defaults(func=run_info)


def summarize(seq: Sequence) -> str:
    imu = seq.imu
    lines = [
        f"sequence {seq.name} ({seq.root})",
        f"  imu0: {len(imu)} samples, {imu.duration_s:.1f} s at {imu.rate_hz:.2f} Hz, "
        f"mean |accel| {np.linalg.norm(imu.accel, axis=1).mean():.3f} m/s^2",
    ]
    for cam, stream in zip(seq.cameras, seq.images, strict=True):
        m = cam.model
        span = stream.timestamps[-1] - stream.timestamps[0] if len(stream) else 0.0
        lines.append(
            f"  {cam.name}: {len(stream)} frames over {span:.1f} s,"
            f" {m.width}x{m.height}, "
            f"f=({m.K[0, 0]:.1f}, {m.K[1, 1]:.1f}), {m.distortion_model.value}, "
            f"lever arm {np.linalg.norm(cam.body_from_cam[:3, 3]) * 100:.1f} cm"
        )
    gt = seq.ground_truth
    if gt is None:
        lines.append("  ground truth: none")
    else:
        extra = [
            n
            for n in ("velocity", "gyro_bias", "accel_bias")
            if getattr(gt, n) is not None
        ]
        lines.append(
            f"  ground truth: {len(gt)} poses over"
            f" {gt.timestamps[-1] - gt.timestamps[0]:.1f} s, "
            f"path {gt.path_length_m:.2f} m"
            + (f", with {', '.join(extra)}" if extra else "")
        )
    return "\n".join(lines)


def run_info(args: argparse.Namespace) -> int:
    seq = load_sequence(args.sequence)
    if args.check_images:
        for stream in seq.images:
            for i in range(len(stream)):
                stream.load(i)
    print(summarize(seq))
    return 0
