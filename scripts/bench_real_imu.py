"""Real-IMU benchmark (issue 41 item 5): EuRoC's recorded ADIS16448 in flight, with
images rendered along its ground truth, run with fixed noise models.

Builds (into --work, reused when present) windows of V1_01 (whole IMU, 20 Hz
vicon2gt ground truth with biases) and V1_02 (first 40 s of IMU, 200 Hz ETH ground
truth) with `mobivio simulate --preset euroc --set imu.source=recorded` (stereo
752x480 at 20 Hz; `motion.smoothing_s=0`), then runs `mobivio run` on each, mono
(`frontend.stereo.enabled=false`) and stereo, with the noise models

- `datasheet`: no setting: the sequence's `sensor.yaml`, the recorded device's
  datasheet values (what a user gets by default),
- `x3`, `x10`: `noise.inflation=3`, `=10` (the folklore inflation),
- `rotors`: `noise.device=euroc_mav_rotors` (measured at rest with the rotors on),

plus every `--mode NAME:KEY=VALUE[,KEY=VALUE...]` (e.g. `--mode
adapt:noise.adapt=true`). Prints what the spline fit of the ground truth loses per
window (`recorded_imu.yaml`), then per window and camera set the ATE (SE(3), % of
path) of each model with its segment count (`*`: an approximate start), the best
fixed model and the default's ratio to it; `--seeds` renders each window in other
scenes (the ATE of one seed is chaotic, NOTES.md), with the same recorded IMU.
`--simulated-imu` is the control: the same windows with an IMU simulated from the
spline with the datasheet noise (where the datasheet is the truth).

    flock /work/heavy.lock .venv/bin/python scripts/bench_real_imu.py
        [--windows v101_10 ...] [--cams mono stereo] [--models datasheet x3 ...]
        [--mode NAME:KEY=VALUE,...] [--duration 18] [--seeds 0 1 2]
        [--work out/bench_real_imu] [--simulate-only]

The data come from ../shared/data/euroc (see its README.md); nothing is copied.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml

from frontend.datasets import is_sequence
from frontend.datasets.euroc import asl_dir

ROOT = Path(__file__).resolve().parent.parent
EUROC = ROOT.parent / "shared" / "data" / "euroc"
# name: (recording folder, seconds after the ground truth's first stamp). V1_01
# leaves the floor at ~5 s; V1_02's IMU ends 39 s after its ground truth starts.
WINDOWS = {
    "v101_10": ("V1_01_micro", 10.0),
    "v101_40": ("V1_01_micro", 40.0),
    "v101_70": ("V1_01_micro", 70.0),
    "v101_100": ("V1_01_micro", 100.0),
    "v102_10": ("V1_02_imu_gt", 10.0),
}
FIXED = {
    "datasheet": [],
    "x3": ["noise.inflation=3"],
    "x10": ["noise.inflation=10"],
    "rotors": ["noise.device=euroc_mav_rotors"],
}
CAMS = {"mono": ["frontend.stereo.enabled=false"], "stereo": []}
CLI = [sys.executable, "-m", "backend.cli"]


def parse_mode(text: str) -> tuple[str, list[str]]:
    """`NAME:KEY=VALUE,KEY=VALUE` -> (NAME, [KEY=VALUE, ...]); a comma inside a
    value (a list) is kept."""
    name, sep, sets = text.partition(":")
    if not sep or not name or not sets:
        raise argparse.ArgumentTypeError(f"--mode {text!r}: expected NAME:KEY=VALUE")
    return name, re.split(r",(?=[\w.]+=)", sets)


def simulate(
    work: Path, name: str, duration_s: float, seed: int, recorded: bool = True
) -> Path:
    """The window's sequence (the scene, its textures and image noise from `seed`;
    the IMU is the recording's whatever the seed). `recorded=False`: the control, an
    IMU simulated on the same motion with the datasheet noise (the preset's device)
    and seeded biases."""
    folder, start_s = WINDOWS[name]
    kind = "" if recorded else "_simimu"
    seq = work / f"{name}_{duration_s:g}s{kind}{_seed_tag(seed)}"
    if is_sequence(seq):
        return seq
    asl = asl_dir(EUROC / folder)
    sets = [
        "motion.source=file",
        f"motion.trajectory_path={asl / 'state_groundtruth_estimate0' / 'data.csv'}",
        f"motion.start_s={start_s}",
        "motion.smoothing_s=0",
        f"duration_s={duration_s}",
    ]
    if recorded:
        sets += [
            "imu.source=recorded",
            f"imu.recording_path={asl / 'imu0' / 'data.csv'}",
        ]
    cmd = [*CLI, "simulate", str(seq), "--preset", "euroc", "--overwrite"]
    cmd += ["--seed", str(seed)]
    subprocess.run(cmd + sum((["--set", s] for s in sets), []), check=True)
    return seq


def _seed_tag(seed: int) -> str:
    return "" if seed == 0 else f"_s{seed}"


def run(seq: Path, out: Path, sets: list[str]) -> dict | None:
    """The run's metrics.json (reused when present); None when the run failed."""
    if not (out / "metrics.json").is_file():
        cmd = [*CLI, "run", str(seq), "--out", str(out), "--overwrite"]
        done = subprocess.run(cmd + sum((["--set", s] for s in sets), []))
        if done.returncode != 0:
            return None
    return json.loads((out / "metrics.json").read_text())


def cell(m: dict | None) -> str:
    if m is None:
        return "failed"
    approx = any("approximate" in g["init_method"] for g in m["segments"])
    pct = m["ate"]["rmse_percent_of_path"]
    return f"{pct:.3f} ({m['num_segments']}){'*' if approx else ' '}"


def print_fit_loss(seqs: dict[str, Path]) -> None:
    print(
        "\nWhat the spline through the ground truth loses (recorded minus GT bias"
        " minus spline; per-axis RMS x y z)"
    )
    print(
        f"{'window':9} {'gyro rad/s':>20} {'0.1 s means':>20}"
        f" {'accel m/s^2':>17} {'0.1 s means':>17}"
    )
    for name, seq in seqs.items():
        loss = yaml.safe_load((seq / "recorded_imu.yaml").read_text())

        def axes(key: str, fmt: str, loss: dict = loss) -> str:
            return " ".join(format(x, fmt) for x in loss[key])

        print(
            f"{name:9} {axes('gyro_rms_rad_s', '6.4f'):>20}"
            f" {axes('gyro_rms_of_means_rad_s', '6.4f'):>20}"
            f" {axes('accel_rms_m_s2', '5.3f'):>17}"
            f" {axes('accel_rms_of_means_m_s2', '5.3f'):>17}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--windows", nargs="+", default=list(WINDOWS), choices=WINDOWS)
    parser.add_argument("--cams", nargs="+", default=list(CAMS), choices=CAMS)
    parser.add_argument("--models", nargs="+", default=list(FIXED), choices=FIXED)
    parser.add_argument("--mode", type=parse_mode, action="append", default=[])
    parser.add_argument("--duration", type=float, default=18.0)
    parser.add_argument(
        "--seeds", type=int, nargs="+", default=[0], help="scene seeds per window"
    )
    parser.add_argument("--work", type=Path, default=Path("out/bench_real_imu"))
    parser.add_argument("--simulate-only", action="store_true")
    parser.add_argument(
        "--simulated-imu",
        action="store_true",
        help="control: an IMU simulated with the datasheet noise on the same motion",
    )
    args = parser.parse_args()
    if not EUROC.is_dir():
        sys.exit(f"{EUROC}: the shared EuRoC data is absent (../shared/data/README.md)")
    seqs = {
        (name, seed): simulate(
            args.work, name, args.duration, seed, not args.simulated_imu
        )
        for name in args.windows
        for seed in args.seeds
    }
    if not args.simulated_imu:
        print_fit_loss({n: seq for (n, seed), seq in seqs.items() if seed == 0})
    if args.simulate_only:
        return
    models = {name: FIXED[name] for name in args.models} | dict(args.mode)
    print(
        "\nATE, % of path (SE(3)); (segments); *: approximate start. best: of the"
        " fixed models; ratio: datasheet / best"
    )
    print(
        f"{'window':9} {'seed':>4} {'cams':6} {'path m':>6} "
        + " ".join(f"{name:>13}" for name in models)
        + "  best       ratio"
    )
    ratios: dict[str, list[float]] = {cams: [] for cams in args.cams}
    to_best: dict[str, dict[str, list[float]]] = {c: {} for c in args.cams}
    for (name, seed), seq in seqs.items():
        for cams in args.cams:
            kind = "_simimu" if args.simulated_imu else ""
            tag = f"{cams}_{{}}{kind}{_seed_tag(seed)}"
            metrics = {
                model: run(
                    seq,
                    args.work / f"run_{name}_{tag.format(model)}",
                    CAMS[cams] + sets,
                )
                for model, sets in models.items()
            }
            fixed = {
                k: m["ate"]["rmse_m"]
                for k, m in metrics.items()
                if k in FIXED and m is not None
            }
            best = min(fixed, key=fixed.__getitem__) if fixed else "-"
            ratio = "-"
            if "datasheet" in fixed:
                ratios[cams].append(fixed["datasheet"] / fixed[best])
                ratio = f"{ratios[cams][-1]:.2f}"
            for model, m in metrics.items():
                if fixed and m is not None:
                    value = m["ate"]["rmse_m"] / fixed[best]
                    to_best[cams].setdefault(model, []).append(value)
            done = [m for m in metrics.values() if m is not None]
            path = done[0]["ate"]["path_length_m"] if done else float("nan")
            print(
                f"{name:9} {seed:4d} {cams:6} {path:6.1f} "
                + " ".join(f"{cell(m):>13}" for m in metrics.values())
                + f"  {best:10} {ratio}"
            )
    for cams, values in ratios.items():
        if values:
            gmean = np.exp(np.log(values).mean())
            print(
                f"{cams}: datasheet / best fixed: geometric mean {gmean:.2f}, range"
                f" {min(values):.2f}-{max(values):.2f}, within 10 % on"
                f" {sum(r <= 1.1 for r in values)} of {len(values)}"
            )
            print(
                f"{cams}: ATE / best fixed, geometric mean per model: "
                + ", ".join(
                    f"{model} {np.exp(np.log(v).mean()):.2f} ({len(v)})"
                    for model, v in to_best[cams].items()
                )
            )


if __name__ == "__main__":
    main()
