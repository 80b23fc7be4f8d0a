"""Frontend speed (per-stage ms per frame) on real EuRoC images, and accuracy on
simulated sequences against the renderer's ground truth.

    .venv/bin/python scripts/bench_frontend.py [--sequence DIR] [--sim-dir DIR ...]

--sim-dir takes folders written by `mobivio simulate` (e.g. the euroc and tablet
presets); each is tracked and scored with frontend.sim.oracle.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import time
from pathlib import Path

from frontend.datasets import load_sequence
from frontend.geometry import StereoRig
from frontend.tracking.stereo import StereoConfig
from frontend.tracking.tracker import FrontendConfig, run_frontend

DEFAULT = Path(__file__).resolve().parents[2] / "shared/data/euroc/V1_01_micro"


def speed(seq_dir: Path) -> None:
    seq = load_sequence(seq_dir)
    for name, conf in (
        ("mono", FrontendConfig(stereo=StereoConfig(enabled=False))),
        ("stereo", FrontendConfig()),
    ):
        run_frontend(conf, seq)  # warm-up: caches, page cache
        start = time.perf_counter()
        tracks, stats = run_frontend(conf, seq)
        wall = (time.perf_counter() - start) * 1e3 / stats.num_frames
        stages = " ".join(f"{k} {v:.2f}" for k, v in sorted(stats.timing_ms.items()))
        print(
            f"{seq.name} {name}: {wall:.1f} ms/frame wall (incl. PNG decoding) |"
            " stages ms:"
            f" {stages}"
        )
        print(
            f"  {stats.mean_features_per_frame:.0f} features/frame,"
            f" {stats.mean_stereo_matches_per_frame:.0f}"
            f" stereo matches/frame, median track {stats.median_track_length:.0f}"
            " frames"
        )


def accuracy(seq_dir: Path) -> None:
    from frontend.sim.oracle import (
        SimulationOracle,
        stereo_depth_accuracy,
        track_accuracy,
    )

    seq = load_sequence(seq_dir)
    tracks, stats = run_frontend(FrontendConfig(), seq)
    oracle = SimulationOracle(seq_dir)
    acc = track_accuracy(oracle, tracks)
    rate = 1.0 / float(seq.images[0].timestamps[1] - seq.images[0].timestamps[0])
    print(
        f"{seq_dir.name} ({rate:.0f} Hz, {'stereo' if seq.is_stereo else 'mono'}): "
        f"{stats.mean_features_per_frame:.0f} features/frame, median track length"
        f" {acc.median_track_length:.0f} frames, "
        f"observations > 2 px off: {100 * acc.fraction_observations_off:.2f} %, tracks"
        " ever > 2 px"
        " off: "
        f"{100 * acc.fraction_tracks_off:.1f} %, median error"
        f" {acc.median_error_px:.3f} px"
    )
    if seq.is_stereo:
        st = stereo_depth_accuracy(
            oracle, tracks, StereoRig.from_calibrations(seq.cameras[0], seq.cameras[1])
        )
        print(
            f"  stereo depth at 2.5-3.5 m ({st.num_near} matches): median error"
            f" {100 * st.median_relative_error:.2f} %,"
            f" p95 {100 * st.p95_relative_error:.1f} %, within 5 %:"
            f" {100 * st.fraction_within_5pct:.1f} %"
        )
    print(
        "  "
        + str(
            {
                k: v
                for k, v in dataclasses.asdict(stats).items()
                if k in ("dropped", "essential")
            }
        )
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--sequence", type=Path, default=DEFAULT)
    parser.add_argument("--sim-dir", type=Path, action="append", default=[])
    args = parser.parse_args()
    logging.basicConfig(level=logging.ERROR)
    if args.sequence.exists():
        speed(args.sequence)
    for d in args.sim_dir:
        accuracy(d)


if __name__ == "__main__":
    main()
