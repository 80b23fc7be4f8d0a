"""Auto-exposure benchmark (issue #14): does tracking survive gain swings?

For each seed, simulates the same motion and scene twice, with a constant exposure and
with auto exposure (a smooth gain swing of +-`--amplitude`, and sudden 25 % steps at
`--step-rate` per second: none by default, the simulator's default is 0.2), runs the
frontend with each variant's settings on both and prints the median track length with
auto exposure as a fraction of the one without (the issue's floor: 0.8), the tracks
lost to each check, and the ATE of a full run when `--ate` is given.

    .venv/bin/python scripts/bench_exposure.py [--preset tablet] [--seeds 0 1 2 3 4] \\
        [--amplitude 0.4] [--step-rate 0] [--duration 10] \\
        [--variant raw:frontend.exposure.enabled=false]

A variant is `name` (the defaults) or `name:key=value,key=value` (pipeline keys, e.g.
`frontend.photometric_sigma_px=3`).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from bench_speed import parse_variant  # scripts/ is on the path when run as a script

from backend.stages import pipeline_config
from frontend.datasets import is_sequence, load_sequence
from frontend.tracking.tracker import run_frontend


def _simulate(seq: Path, preset: str, seed: int, duration: float, sets: list[str]):
    if is_sequence(seq):
        return
    cmd = [sys.executable, "-m", "backend.cli", "simulate", str(seq), "--preset",
           preset, "--seed", str(seed), "--set", f"duration_s={duration}",
           "--overwrite"]  # fmt: skip
    for item in sets:
        cmd += ["--set", item]
    subprocess.run(cmd, check=True, capture_output=True)


def _ate_cm(seq: Path, out: Path, sets: list[str]) -> float:
    if not (out / "metrics.json").is_file():
        cmd = [sys.executable, "-m", "backend.cli", "run", str(seq), "--out", str(out),
               "--overwrite"]  # fmt: skip
        for item in sets:
            cmd += ["--set", item]
        subprocess.run(cmd, check=True, capture_output=True)
    m = json.loads((out / "metrics.json").read_text())
    return 100 * float(m["ate"]["rmse_m"])


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--preset", default="tablet")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--amplitude", type=float, default=0.4)
    parser.add_argument("--step-rate", type=float, default=0.0)
    parser.add_argument("--work", type=Path, default=Path("out/bench_exposure"))
    parser.add_argument("--variant", action="append", default=[])
    parser.add_argument("--ate", action="store_true", help="also run the full VIO")
    args = parser.parse_args()
    variants = [parse_variant(v) for v in (args.variant or ["default"])]
    ae = [
        "camera.effects.auto_exposure.enabled=true",
        f"camera.effects.auto_exposure.gain_amplitude={args.amplitude}",
        f"camera.effects.auto_exposure.step_rate_hz={args.step_rate}",
    ]
    print(
        "| seed | variant | median track, constant / auto exposure (frames) | ratio |"
        " lost to klt / anchor / essential, auto exposure | ATE cm, constant / auto |"
    )
    print("| --- | --- | --- | --- | --- | --- |")
    ratios: dict[str, list[float]] = {name: [] for name, _ in variants}
    for seed in args.seeds:
        plain = args.work / f"{args.preset}_s{seed}"
        swing = (
            args.work
            / f"{args.preset}_ae{args.amplitude:g}_steps{args.step_rate:g}_s{seed}"
        )
        _simulate(plain, args.preset, seed, args.duration, [])
        _simulate(swing, args.preset, seed, args.duration, ae)
        for name, sets in variants:
            conf = pipeline_config(None, sets).frontend
            medians, lost = [], {}
            for seq_dir in (plain, swing):
                _, stats = run_frontend(conf, load_sequence(seq_dir))
                medians.append(stats.median_track_length)
                lost = stats.dropped
            ratio = medians[1] / max(medians[0], 1e-9)
            ratios[name].append(ratio)
            ate = ""
            if args.ate:
                a = [
                    _ate_cm(s, args.work / f"run_{s.name}_{name}", sets)
                    for s in (plain, swing)
                ]
                ate = f"{a[0]:.2f} / {a[1]:.2f}"
            print(
                f"| {seed} | {name} | {medians[0]:.0f} / {medians[1]:.0f} |"
                f" {ratio:.2f} | {lost.get('klt', 0)} / {lost.get('anchor', 0)} /"
                f" {lost.get('essential', 0) + lost.get('keyframe_essential', 0)} |"
                f" {ate} |",
                flush=True,
            )
    for name, r in ratios.items():
        print(f"{name}: ratio min {min(r):.2f}, median {np.median(r):.2f}")


if __name__ == "__main__":
    main()
