"""How many times faster the VIO is than the COLMAP baseline (issue #17: >= 50x on
the demo's images), measured round by round.

Each round runs `mobivio run` and `mobivio sfm` on the same sequence, one after the
other as `mobivio compare` does, each in a fresh process (COLMAP with the demo's
`--sfm-set`: every 3rd frame), and prints the two run times, COLMAP's stages, their
ratio, and the ratio's bound from the VIO's CPU time: COLMAP's time over the VIO's
CPU seconds (both processes) spread perfectly over the cores. No scheduling of the
VIO's two processes can beat that bound without less work a frame.

On this project's hosts the speed drifts by 2x within minutes (the CPU reference, a
10^6-step Python loop, read 18-127 ms in one session), and both tools slow alike; a
single demo's ratio read 24.8-30.4x across sessions. The median over rounds is the
figure to quote.

    .venv/bin/python scripts/bench_vs_colmap.py SEQ [--rounds 3] [--sfm-set KEY=VALUE]
        [--set KEY=VALUE] [--work out/bench_vs_colmap]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

from bench_speed import cpu_reference_ms  # scripts/ is on the path when run as a script

from frontend.datasets import is_sequence

DEMO_SFM = ["frame_step=3"]  # scripts/demo.sh's


def _command(args: list[str], sets: list[str]) -> None:
    """`mobivio ARGS --set S ... --overwrite`; a failure exits with its code."""
    cmd = [sys.executable, "-m", "backend.cli", *args, "--overwrite"]
    cmd += [a for s in sets for a in ("--set", s)]
    done = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    if done.returncode != 0:
        tail = done.stderr.decode(errors="replace").strip().splitlines()[-1:]
        print(f"failed ({done.returncode}): {' '.join(cmd)}: {tail}", file=sys.stderr)
        raise SystemExit(done.returncode)  # 2: the user's mistake, as mobivio's


def vio_once(seq: Path, out: Path, sets: list[str]) -> dict:
    """The run's timing (metrics.json)."""
    _command(["run", str(seq), "--out", str(out)], sets)
    return json.loads((out / "metrics.json").read_text())["timing"]


def sfm_once(seq: Path, out: Path, sets: list[str]) -> dict:
    """COLMAP's stage times and registered images (sfm.json)."""
    _command(["sfm", str(seq), "--out", str(out)], sets)
    info = json.loads((out / "sfm.json").read_text())
    return {**info["timings_s"], "registered": info["num_registered"],
            "images": info["num_images"]}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("sequence", type=Path)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--set", action="append", default=[], help="VIO override")
    parser.add_argument(
        "--sfm-set",
        action="append",
        default=None,
        help=f"COLMAP override (default: the demo's, {' '.join(DEMO_SFM)})",
    )
    parser.add_argument("--work", type=Path, default=Path("out/bench_vs_colmap"))
    args = parser.parse_args()
    if args.rounds < 1:
        parser.error(f"--rounds {args.rounds}: give 1 or more")
    if not is_sequence(args.sequence):
        parser.error(
            f"{args.sequence}: not a sequence mobivio reads (see mobivio run --help)"
        )
    sfm_sets = DEMO_SFM if args.sfm_set is None else args.sfm_set
    cores = len(os.sched_getaffinity(0))
    print(f"{args.sequence}: {cores} cores; COLMAP with {' '.join(sfm_sets) or '-'}")
    print(
        "\n| round | CPU ref ms | load | VIO s | VIO RTF | VIO CPU s | COLMAP s"
        " (extract / match / map) | registered | COLMAP / VIO | bound from VIO CPU |"
    )
    print("| --- " * 10 + "|")
    ratios, bounds = [], []
    for r in range(args.rounds):
        ref, load = cpu_reference_ms(), os.getloadavg()[0]
        vio = vio_once(args.sequence, args.work / "run", args.set)
        col = sfm_once(args.sequence, args.work / "sfm", sfm_sets)
        cpu = vio["frontend_cpu_s"] + vio["estimator_cpu_s"]
        ratio = col["total_s"] / vio["total_s"]
        bound = col["total_s"] / (cpu / cores)
        ratios.append(ratio)
        bounds.append(bound)
        print(
            f"| {r + 1} | {ref:.0f} | {load:.2f} | {vio['total_s']:.2f} |"
            f" {vio['real_time_factor']:.2f} | {cpu:.2f} | {col['total_s']:.1f}"
            f" ({col['extract_s']:.1f} / {col['match_s']:.1f} / {col['map_s']:.1f}) |"
            f" {col['registered']}/{col['images']} | **{ratio:.1f}x** | {bound:.1f}x |",
            flush=True,
        )
    print(
        f"\nCOLMAP / VIO: median {statistics.median(ratios):.1f}x"
        f" (range {min(ratios):.1f}-{max(ratios):.1f}) over {len(ratios)} rounds;"
        f" bound from the VIO's CPU time {statistics.median(bounds):.1f}x"
    )


if __name__ == "__main__":
    main()
