"""Phone-camera benchmark (issue #14): the `phone` preset (rolling shutter, blur, auto
exposure, late stamps, intrinsics 0.4 % off) for several seeds, run with each
compensation switched on in turn, to show what each part buys. `--preset
phone_uncalibrated` adds the extrinsics' error.

Variants: `default` (no settings: the code's defaults with what the sequence
states, e.g. its rolling-shutter readout), and the others stating every switch, so
they do not change with the defaults: `off` (td 0 and not estimated, global-shutter
model, raw tracking images: no exposure compensation), `td` (td estimated online from
a prior of 0), `td_readout` (and the readout the simulator used, as the sequence's
calibration states it), `known` (the readout and the true td given, not estimated),
`all` (`td_readout` plus local z-score tracking images). Only `default` compensates
auto exposure (`frontend.exposure`). `refine_ext` and `refine_all` are the defaults
with cam0's written calibration refined online (`calibration.refine`: extrinsics,
or extrinsics and intrinsics). Prints ATE
(SE(3), % of path), segments, the start, the final td and the largest td error from
5 s on, and the error of the extrinsic rotation the run ended with (degrees).

    .venv/bin/python scripts/bench_phone.py [--seeds 0 1 2 3 4] [--duration 20]
        [--preset phone] [--variants default off ...] [--set KEY=VALUE --tag NAME]

`--set` adds a pipeline override to every variant, for an A/B of a change against
the same sequences; `--tag` keeps those runs apart (`run_..._VARIANT_TAG`).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml

from frontend.datasets import is_sequence, load_sequence
from frontend.geometry import log_so3

RAW = ["frontend.photometric_sigma_px=0", "frontend.exposure.enabled=false"]
VARIANTS = {
    "default": [],
    "off": ["timing.estimate_td=off", "timing.readout_s=0", *RAW],
    "td": ["timing.estimate_td=on", "timing.readout_s=0", *RAW],
    "td_readout": ["__readout__", "timing.estimate_td=on", *RAW],
    "known": ["__timing__", "timing.estimate_td=off", *RAW],
    "all": [
        "__readout__",
        "timing.estimate_td=on",
        "frontend.photometric_sigma_px=3",
    ],
    "refine_ext": ["calibration.refine=extrinsics"],
    "refine_all": ["calibration.refine=all"],
}


def _td_error_after(run: Path, truth: float, after_s: float) -> float:
    """Largest |td - truth| over the keyframes from after_s on, ms."""
    rows = np.loadtxt(run / "states.csv", delimiter=",", skiprows=1, ndmin=2)
    t, td = rows[:, 0], rows[:, -1]
    late = td[t - t[0] >= after_s]
    return float(1e3 * np.abs(late - truth).max()) if len(late) else float("nan")


def _timing_sets(seq: Path) -> list[str]:
    """The readout and td the simulator used (a user would take them from a
    calibration, e.g. Kalibr's timeshift_cam_imu)."""
    sim = yaml.safe_load((seq / "simulation.yaml").read_text())
    effects = sim["camera"]["effects"]
    return [
        f"timing.readout_s={effects['readout_s']}",
        f"timing.td_s={effects['td_s']}",
    ]


def _extrinsic_error_deg(seq: Path, metrics: dict) -> float:
    """Angle between the true body_from_cam0 rotation (what the simulator rendered
    with) and the run's: the refined one, else the written one."""
    sim = yaml.safe_load((seq / "simulation.yaml").read_text())
    truth = np.asarray(sim["camera"]["body_from_cam"], float).reshape(4, 4)[:3, :3]
    calib = metrics.get("calibration")
    if calib:
        used = np.asarray(calib["body_from_cam0"])[:3, :3]
    else:
        used = load_sequence(seq).cameras[0].body_from_cam[:3, :3]
    return float(np.degrees(np.linalg.norm(log_so3(truth.T @ used))))


def _truth_td(seq: Path) -> float:
    sim = yaml.safe_load((seq / "simulation.yaml").read_text())
    return float(sim["camera"]["effects"]["td_s"])


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--work", type=Path, default=Path("out/bench_phone"))
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS))
    parser.add_argument("--preset", default="phone", help="simulator preset")
    parser.add_argument(
        "--set", action="append", default=[], help="override added to every variant"
    )
    parser.add_argument("--tag", default="", help="suffix of the run folders")
    args = parser.parse_args()
    if args.set and not args.tag:
        parser.error("--set needs --tag (else the runs without it would be reused)")
    cli = [sys.executable, "-m", "backend.cli"]
    print(
        f"{'seed':>4} {'variant':12} {'path m':>7} {'ATE cm':>7} {'% path':>7} seg"
        " init td(end) |td err| from 5 s, extrinsic rotation error"
    )
    for seed in args.seeds:
        seq = args.work / f"{args.preset}_s{seed}"
        if not is_sequence(seq):
            subprocess.run(
                [*cli, "simulate", str(seq), "--preset", args.preset,
                 "--seed", str(seed), "--set", f"duration_s={args.duration}",
                 "--overwrite"],
                check=True, capture_output=True,
            )  # fmt: skip
        for variant in args.variants:
            sets = []
            for item in VARIANTS[variant]:
                if item == "__timing__":
                    sets += _timing_sets(seq)
                elif item == "__readout__":
                    sets += _timing_sets(seq)[:1]
                else:
                    sets.append(item)
            sets += args.set
            tag = f"_{args.tag}" if args.tag else ""
            out = args.work / f"run_{args.preset}_s{seed}_{variant}{tag}"
            if not (out / "metrics.json").is_file():
                cmd = [*cli, "run", str(seq), "--out", str(out), "--overwrite"]
                for item in sets:
                    cmd += ["--set", item]
                subprocess.run(cmd, check=True, capture_output=True)
            m = json.loads((out / "metrics.json").read_text())
            a = m["ate"]
            truth = _truth_td(seq)
            late = _td_error_after(out, truth, 5.0)
            print(
                f"{seed:4d} {variant:12} {a['path_length_m']:7.1f}"
                f" {100 * a['rmse_m']:7.2f} {a['rmse_percent_of_path']:7.3f}"
                f" {m['num_segments']:3d} {m['init_method']}"
                f" {1e3 * m['camera_timing']['td_s']:6.1f} ms {late:5.2f} ms"
                f" {_extrinsic_error_deg(seq, m):5.2f} deg",
                flush=True,
            )


if __name__ == "__main__":
    main()
