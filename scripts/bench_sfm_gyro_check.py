"""Does the COLMAP baseline agree with the gyro? (issue #40 item 4)

Simulates (into --work, reused when present) the --presets for each seed, runs the
COLMAP baseline on every --frame-step-th frame (reused when its folder is there) and
prints, per reconstruction, the gyro check of `backend.baselines.gyro_check`: the
rotation error of consecutive registered pairs and of --span-s spans against the
integrated gyro, the fraction over their bound, the accumulated drift, and whether
it is flagged. Simulated sequences agree with their gyro by construction (the IMU is
the motion's analytic derivative plus the device's noise): a flag there is a false
alarm. `--extra NAME=SEQUENCE` adds recorded sequences (e.g. the GoPro clip after
`mobivio import`), their COLMAP model in --work/sfm_NAME (reused).
`--gt-as-reconstruction MAV0` checks a real IMU against its own ground truth (EuRoC
EuRoC/ASL sequence with IMU and ground truth, e.g. V1_02_imu_gt) taken as
the reconstruction at 20 Hz: real gyro noise and bias, no COLMAP.

    .venv/bin/python scripts/bench_sfm_gyro_check.py [--presets tablet phone]
        [--seeds 0 1] [--frame-step 3] [--extra karma=out/karma]
        [--gt-as-reconstruction ../shared/data/euroc/V1_02_imu_gt]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np

from backend.baselines.compare import gyro_check_of
from frontend.datasets import is_sequence, load_sequence


def _sfm(cli: list[str], seq: Path, out: Path, frame_step: int) -> str | None:
    """COLMAP unless its folder is there; the error's last line if it failed."""
    if (out / "sfm.json").is_file():
        return None
    argv = [*cli, "sfm", str(seq), "--out", str(out), "--overwrite"]
    argv += ["--set", f"frame_step={frame_step}"]
    done = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    if done.returncode == 0:
        return None
    lines = done.stderr.decode(errors="replace").strip().splitlines()
    return lines[-1] if lines else f"exit {done.returncode}"


def _ground_truth_check(seq_dir: Path):  # -> GyroCheck | None
    """The IMU of a sequence against its own ground truth, every 10th pose."""
    from backend.baselines.gyro_check import GyroCheckConfig, check_rotations
    from frontend.types import Trajectory

    seq = load_sequence(seq_dir)
    gt = seq.ground_truth
    if gt is None:
        raise SystemExit(f"{seq_dir}: no ground truth")
    t = gt.timestamps
    keep = np.flatnonzero((t >= seq.imu.timestamps[0]) & (t <= seq.imu.timestamps[-1]))
    keep = keep[::10]
    traj = Trajectory(t[keep], gt.world_from_body[keep])
    return check_rotations(GyroCheckConfig(), traj, seq.imu, np.eye(4))


def _row(name: str, seq_dir: Path | None, sfm_dir: Path | None, check=None) -> str:
    if check is None and seq_dir is not None and sfm_dir is not None:
        check = gyro_check_of(sfm_dir, load_sequence(seq_dir), 0)
    if check is None:
        return f"| {name} | not checked (too few images in the IMU's span) |"
    s = check.summary()
    p, sp = s["pair_error_deg"], s["span_error_deg"]
    return (
        f"| {name} | {s['num_images']} | {s['gyro_bias']['how']} |"
        f" {p['median']:.3f} | {p['p90']:.3f} | {s['pair_bound_deg']['p90']:.2f} |"
        f" {100 * s['pair_fraction_over']:.1f} | {sp['median']:.3f} |"
        f" {sp['p90']:.3f} | {s['span_bound_deg']['p90']:.2f} |"
        f" {100 * s['span_fraction_over']:.1f} | {s['drift_max_deg']:.2f} |"
        f" {s['gyro_rotation_max_deg']:.1f} | {s['colmap_rotation_max_deg']:.1f} |"
        f" {'**yes**' if check.flagged else 'no'} |"
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--presets", nargs="*", default=["tablet", "phone"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--duration", type=float, default=None, help="simulated, s")
    parser.add_argument("--frame-step", type=int, default=3)
    parser.add_argument("--extra", nargs="*", default=[], metavar="NAME=SEQUENCE")
    parser.add_argument("--gt-as-reconstruction", type=Path, metavar="MAV0")
    parser.add_argument("--work", type=Path, default=Path("out/bench_sfm_gyro"))
    args = parser.parse_args()
    cli = [sys.executable, "-m", "backend.cli"]
    cases: list[tuple[str, Path]] = []
    for preset in args.presets:
        for seed in args.seeds:
            seq = args.work / f"{preset}_s{seed}"
            if not is_sequence(seq):
                argv = [*cli, "simulate", str(seq), "--preset", preset]
                argv += ["--seed", str(seed), "--overwrite"]
                if args.duration:
                    argv += ["--set", f"duration_s={args.duration}"]
                subprocess.run(argv, check=True, stdout=subprocess.DEVNULL)
            cases.append((f"{preset} seed {seed}", seq))
    for item in args.extra:
        name, _, path = item.partition("=")
        if not path:
            parser.error(f"--extra {item!r}: give NAME=SEQUENCE")
        cases.append((name, Path(path)))
    print(
        "| sequence | images | bias | pair median deg | pair p90 deg | pair bound p90"
        " | pairs over % | span median deg | span p90 deg | span bound p90 |"
        " spans over % | drift max deg | gyro rotation max deg | COLMAP rotation"
        " max deg | flagged |"
    )
    print("| --- " * 15 + "|")
    if args.gt_as_reconstruction:
        gt_check = _ground_truth_check(args.gt_as_reconstruction)
        name = f"{args.gt_as_reconstruction.parent.name} (ground truth, no COLMAP)"
        print(_row(name, None, None, gt_check), flush=True)
    for name, seq in cases:
        sfm_dir = args.work / f"sfm_{name.replace(' ', '_')}"
        failed = _sfm(cli, seq, sfm_dir, args.frame_step)
        if failed:
            print(f"| {name} | COLMAP failed: {failed} |")
            continue
        print(_row(name, seq, sfm_dir), flush=True)


if __name__ == "__main__":
    main()
