"""Rolling-shutter timing benchmark (issue #42): is td right whatever a camera's
stamp names?

Simulates (into --work, reused when present) the `phone` preset's camera (mono 30 Hz,
blur, auto exposure, intrinsics 0.4 % off) with stamps 10 ms late (td = -0.010 s)
and a rolling shutter stated in cam0's sensor.yaml, for each motion, seed and stamp
convention: first_row (Android) and middle_row. The readout alternates with the
seed between --readouts (default 10 and 30 ms). Runs the defaults and prints, per
sequence, the segments, the start, the final td and the largest |td - truth| from
--after seconds on (start-up excluded), and the ATE (SE(3), % of path).

Motions: `handheld` (the preset's procedural hand-held motion), `room1` (TUM-VI
room1's recorded hand-held trajectory) and `mav` (EuRoC V1_02's flight), the last
two from ../shared/data/groundtruth.

    .venv/bin/python scripts/bench_rolling_shutter.py [--seeds 0 1]
        [--motions handheld room1 mav] [--duration 12] [--after 4]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from frontend.datasets import is_sequence

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "groundtruth"
MOTIONS = {
    "handheld": [],
    "room1": [
        "motion.source=file",
        f"motion.trajectory_path={DATA / 'tum_vi' / 'dataset-room1_512_16.txt'}",
        "motion.start_s=5",
    ],
    "mav": [
        "motion.source=file",
        f"motion.trajectory_path={DATA / 'euroc' / 'V1_02_medium.txt'}",
        "motion.start_s=3",
    ],
}
TD_S = -0.010


def _td_error_ms(run: Path, after_s: float) -> tuple[float, float]:
    """(final td, largest |td - truth| over the keyframes from after_s on), ms."""
    rows = np.loadtxt(run / "states.csv", delimiter=",", skiprows=1, ndmin=2)
    t, td = rows[:, 0], rows[:, -1]
    late = td[t - t[0] >= after_s]
    worst = float(1e3 * np.abs(late - TD_S).max()) if len(late) else float("nan")
    return 1e3 * float(td[-1]), worst


def _sets(values: list[str]) -> list[str]:
    return [arg for v in values for arg in ("--set", v)]


def _simulate(cli: list[str], seq: Path, seed: int, sim: list[str]) -> None:
    argv = [*cli, "simulate", str(seq), "--preset", "phone", "--seed", str(seed)]
    subprocess.run(
        [*argv, "--overwrite", *_sets(sim)], check=True, stdout=subprocess.DEVNULL
    )


def _run(cli: list[str], seq: Path, run: Path, sets: list[str]) -> str | None:
    """Run the VIO unless its folder is there; the error's last line if it failed."""
    if (run / "metrics.json").is_file():
        return None
    argv = [*cli, "run", str(seq), "--out", str(run), "--overwrite", *_sets(sets)]
    done = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    if done.returncode == 0:
        return None
    lines = done.stderr.decode(errors="replace").strip().splitlines()
    return lines[-1] if lines else f"exit {done.returncode}"


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--motions", nargs="+", default=list(MOTIONS))
    parser.add_argument("--stamps", nargs="+", default=["first_row", "middle_row"])
    parser.add_argument("--readouts", type=float, nargs="+", default=[0.010, 0.030])
    parser.add_argument("--duration", type=float, default=12.0)
    parser.add_argument("--after", type=float, default=4.0, help="start-up, s")
    parser.add_argument("--work", type=Path, default=Path("out/bench_rs"))
    parser.add_argument("--set", action="append", default=[], help="run override")
    parser.add_argument("--tag", default="", help="suffix of the run folders")
    args = parser.parse_args()
    unknown = set(args.motions) - set(MOTIONS)
    if unknown:
        parser.error(f"unknown motions {sorted(unknown)}; choose from {list(MOTIONS)}")
    cli = [sys.executable, "-m", "backend.cli"]
    print(
        "| motion | seed | stamp | readout ms | segments | start | td ms (truth -10)"
        " | max td error ms | ATE % |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    worst_all = 0.0
    for motion in args.motions:
        for seed in args.seeds:
            readout = args.readouts[seed % len(args.readouts)]
            for stamp in args.stamps:
                name = f"{motion}_s{seed}_{stamp}"
                seq = args.work / name
                if not is_sequence(seq):
                    sim = [
                        f"duration_s={args.duration}",
                        f"camera.effects.readout_s={readout}",
                        f"camera.effects.stamp={stamp}",
                        f"camera.effects.td_s={TD_S}",
                        *MOTIONS[motion],
                    ]
                    _simulate(cli, seq, seed, sim)
                run = args.work / f"run_{name}{'_' + args.tag if args.tag else ''}"
                failed = _run(cli, seq, run, args.set)
                if failed:
                    print(f"| {motion} | {seed} | {stamp} | failed: {failed} |")
                    continue
                m = json.loads((run / "metrics.json").read_text())
                td, worst = _td_error_ms(run, args.after)
                worst_all = max(worst_all, worst)
                ate = m.get("ate") or {}
                percent = ate.get("rmse_percent_of_path", float("nan"))
                print(
                    f"| {motion} | {seed} | {stamp} | {1e3 * readout:.0f} |"
                    f" {m['num_segments']} | {m['segments'][0]['init_method']} |"
                    f" {td:.2f} | {worst:.2f} | {percent:.3f} |"
                )
    print(f"\nlargest td error after {args.after:g} s: {worst_all:.2f} ms")


if __name__ == "__main__":
    main()
