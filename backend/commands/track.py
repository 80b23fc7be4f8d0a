"""`mobivio track SEQUENCE`: run the visual frontend alone and write the tracks."""

from __future__ import annotations

import argparse
from pathlib import Path

from .common import add_config_options, check_output_dir, config_file


def add_track(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "track",
        help="visual frontend only: feature tracks, statistics, overlay",
        description="Track features through cam0 (KLT, anchor refinement,"
        " essential-matrix "
        "checks) and match them into cam1. Writes tracks.npz (see"
        " frontend.types.Tracks), "
        "frontend_stats.json, config.yaml and overlay.png.",
    )
    p.add_argument("sequence", type=Path, metavar="SEQUENCE", help="EuRoC ASL folder")
    p.add_argument("--out", type=Path, help="output folder [<SEQUENCE>_tracks]")
    add_config_options(p, "FrontendConfig", "detector.max_features=300")
    p.set_defaults(func=run_track)


def run_track(args: argparse.Namespace) -> int:
    from ..stages import track_sequence

    out_dir = args.out or args.sequence.with_name(args.sequence.name + "_tracks")
    check_output_dir(out_dir, args.overwrite, [args.sequence, config_file(args)])
    tracking = track_sequence(args.sequence, config_file(args), args.set)
    tracking.write(out_dir)
    stats = tracking.stats
    print(
        f"wrote {out_dir}: {stats.num_frames} frames,"
        f" {stats.mean_features_per_frame:.0f}"
        " features/frame, "
        f"{stats.mean_stereo_matches_per_frame:.0f} stereo matches/frame, median track "
        f"{stats.median_track_length:.0f} frames, {stats.num_keyframes} keyframes, "
        f"{stats.ms_per_frame:.1f} ms/frame ({tracking.elapsed_s:.1f} s)"
    )
    return 0
