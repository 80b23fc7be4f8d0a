"""Frontend tracks against the renderer's truth, per configuration (issue #17).

Runs the frontend (the pipeline's defaults plus each variant's `--set` overrides) on
simulated sequences and compares every cam0 observation with the true image motion
of the point its track started on (`frontend.sim.oracle.track_accuracy`). Prints one
Markdown row per sequence and variant: tracks, observations, median track length,
the share of tracks and of observations more than 2 px off, median and p99 error,
and the last three over the observations at keyframes only (all the smoother sees).

Far less noisy than the smoother's ATE, which reacts chaotically to which tracks
survive (docs/results.md, "Speed", "How speed changes are judged"). Add a no-op
control variant (e.g. `ctl:frontend.klt.epsilon=0.00999`): its distance from the
defaults is the noise.

    .venv/bin/python scripts/bench_tracks.py SEQ [SEQ ...] \\
        [--variant base] [--variant bl3:frontend.klt.backward_levels=null]

A variant is `name` (the defaults) or `name:key=value,key=value`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bench_speed import parse_variant  # scripts/ is on the path when run as a script

from backend.stages import pipeline_config, resolve_timing
from frontend.datasets import load_sequence
from frontend.errors import InputError
from frontend.sim.oracle import SimulationOracle, track_accuracy
from frontend.tracking.tracker import run_frontend


def fail(message: str) -> None:
    print(f"bench_tracks: {message}", file=sys.stderr)
    sys.exit(2)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("sequences", type=Path, nargs="+")
    parser.add_argument("--variant", action="append", default=[])
    args = parser.parse_args()
    variants = [parse_variant(v) for v in (args.variant or ["default"])]
    for name, sets in variants:  # every variant checked before any long work
        try:
            pipeline_config(None, sets)
        except InputError as exc:
            fail(f"variant {name}: {exc}")
    print(
        "| sequence | variant | tracks | observations | median track |"
        " tracks > 2 px off | observations > 2 px off | median px | p99 px |"
        " at keyframes: > 2 px off | median px | p99 px |"
    )
    print("| --- " * 12 + "|")
    for seq_dir in args.sequences:
        try:
            seq = load_sequence(seq_dir)
            oracle = SimulationOracle(seq_dir)
        except InputError as exc:
            fail(str(exc))
        for name, sets in variants:
            conf = resolve_timing(pipeline_config(None, sets), seq)
            tracks, _ = run_frontend(conf.frontend, seq)
            assert tracks is not None
            a = track_accuracy(oracle, tracks)
            print(
                f"| {seq_dir.name} | {name} | {a.num_tracks} | {a.num_observations} |"
                f" {a.median_track_length:.0f} | {100 * a.fraction_tracks_off:.2f} % |"
                f" {100 * a.fraction_observations_off:.2f} % |"
                f" {a.median_error_px:.3f} | {a.p99_error_px:.2f} |"
                f" {100 * a.keyframe_fraction_observations_off:.2f} % |"
                f" {a.keyframe_median_error_px:.3f} | {a.keyframe_p99_error_px:.2f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
