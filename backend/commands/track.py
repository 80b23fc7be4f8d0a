"""`mobivio track SEQUENCE`: run the visual frontend alone and write the tracks."""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import cv2

from frontend.config import dump_yaml, layered
from frontend.datasets import load_sequence
from frontend.datasets.atomic import atomic_dir, write_text_atomic
from frontend.tracking.overlay import draw_tracks
from frontend.tracking.tracker import FrontendConfig, run_frontend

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
    out_dir = args.out or args.sequence.with_name(args.sequence.name + "_tracks")
    check_output_dir(out_dir, args.overwrite, [args.sequence, config_file(args)])
    files = [f] if (f := config_file(args)) else []
    conf = layered(FrontendConfig, files, args.set, where="frontend config")
    seq = load_sequence(args.sequence)
    start = time.perf_counter()
    tracks, stats = run_frontend(conf, seq)
    assert tracks is not None  # in memory: no tracks_file given
    elapsed = time.perf_counter() - start
    with atomic_dir(out_dir) as tmp:
        tracks.save(tmp / "tracks.npz")
        write_text_atomic(
            tmp / "frontend_stats.json", json.dumps(dataclasses.asdict(stats), indent=1)
        )
        write_text_atomic(tmp / "config.yaml", dump_yaml(conf))
        status = tracks.frame_status
        ok_frames = (
            [] if status is None else [i for i, s in enumerate(status) if s == 0]
        )
        if ok_frames:
            cv2.imwrite(
                str(tmp / "overlay.png"),
                draw_tracks(seq, tracks, ok_frames[len(ok_frames) // 2]),
            )
    print(
        f"wrote {out_dir}: {stats.num_frames} frames,"
        f" {stats.mean_features_per_frame:.0f}"
        " features/frame, "
        f"{stats.mean_stereo_matches_per_frame:.0f} stereo matches/frame, median track "
        f"{stats.median_track_length:.0f} frames, {stats.num_keyframes} keyframes, "
        f"{stats.ms_per_frame:.1f} ms/frame ({elapsed:.1f} s)"
    )
    return 0
