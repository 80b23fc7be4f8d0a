"""Target-free calibration (`mobivio calibrate`) on simulated cameras turned in
place (`frontend/sim/turning.py`): rotation and td errors against the simulator's
truth, per seed, for a motion about all axes and a pan about one. Prints the table
of docs/log/2026-12-25-calibrate.md. CPU: ~10 s per sequence (not timed)."""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np
import yaml

from backend.cli import main
from backend.stages import simulate_sequence
from frontend.datasets.kalibr import read_camchain
from frontend.geometry import log_so3
from frontend.sim.turning import TABLET_ROT, turning_in_place, turning_simulation

TD_S = -0.015


def one(
    work: Path, kind: str, seed: int, lever_m: float, about_body: bool, sets: list
) -> str:
    work.mkdir(parents=True, exist_ok=True)
    turning_in_place(work / "motion.txt", kind, lever_m, about_body=about_body)
    conf = turning_simulation("motion.txt", TD_S)
    (work / "sim.yaml").write_text(yaml.safe_dump(conf))
    seq = work / "seq"
    simulate_sequence(seq, "tablet", work / "sim.yaml", seed=seed)
    out = work / "calib"
    argv = ["calibrate", str(seq), "--out", str(out), "--overwrite"]
    for item in ["unobservable=prior", *sets]:
        argv += ["--set", item]
    code = main(argv)
    assert code == 0
    info = json.loads((out / "calibration.json").read_text())
    got = read_camchain(out / "camchain-imucam.yaml").cameras[0].body_from_cam
    err = np.degrees(log_so3(TABLET_ROT.T @ got[:3, :3]))
    axes = "".join(
        a for a, o in zip("xyz", info["fit"]["observable_xyz_cam"], strict=True) if o
    )
    return (
        f"| {kind} | {seed} | ({err[0]:.3f}, {err[1]:.3f}, {err[2]:.3f}) |"
        f" {(info['fit']['td_s'] - TD_S) * 1e3:+.3f} | {axes} |"
    )


def main_bench() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--motions", nargs="+", default=["all", "pan"])
    p.add_argument("--lever-m", type=float, default=0.01)
    p.add_argument(
        "--about-body",
        action="store_true",
        help="turn about the body origin (the camera 5.8 cm off it) instead",
    )
    p.add_argument("--set", action="append", default=[], help="SelfCalConfig override")
    p.add_argument("--work", type=Path, help="folder for the sequences [a temp dir]")
    args = p.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="bench_calibrate_"))
    print(
        "| motion | seed | rotation error x, y, z (deg) | td error (ms) | estimated |"
    )
    print("|---|---|---|---|---|")
    for seed in args.seeds:
        for kind in args.motions:
            row = one(
                work / f"{kind}_{seed}",
                kind,
                seed,
                args.lever_m,
                args.about_body,
                args.set,
            )
            print(row, flush=True)


if __name__ == "__main__":
    main_bench()
