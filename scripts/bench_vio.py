"""VIO accuracy and speed on simulated sequences (issue #5's figures).

Simulates (into --work, reused when present) the stereo `euroc` preset (60 s) and the
mono `tablet` preset (30 s) for several seeds, runs the fixed-lag smoother (and the
batch solution on the same tracks) and prints ATE (SE(3), evo) of the causal per-frame
trajectory as % of path length, keyframe ATE as first estimated (causal), as smoothed
by the fixed-lag window and by batch smoothing, the fixed-lag/batch ratio, real-time
factor, update p50/p95 and recoveries.

    .venv/bin/python scripts/bench_vio.py [--seeds 0 1 2 3 4] [--presets euroc tablet]

With `--against SUFFIX` it also prints each sequence's ATE against the runs of that
suffix (`--against=` : the untagged runs) and their geometric mean with a 90 %
bootstrap interval over the sequences. Judge a change that alters the tracks by
that mean, not by single seeds: a round-off change (`--set
frontend.klt.epsilon=0.00999`) moved single seeds' ATE by -6 to +32 % (docs/results.md,
"Speed", "How speed changes are judged"; the runs are in
docs/log/2026-12-24-speed-sessions-7-21.md).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from frontend.datasets import is_sequence

DURATION = {"euroc": 60.0, "tablet": 30.0}


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--presets", nargs="+", default=["euroc", "tablet"])
    parser.add_argument("--work", type=Path, default=Path("out/bench_vio"))
    parser.add_argument(
        "--tag", default="", help="suffix of the run folders (e.g. for --set variants)"
    )
    parser.add_argument("--set", action="append", default=[], help="pipeline override")
    parser.add_argument(
        "--reuse-runs",
        action="store_true",
        help="only tabulate run folders that already have metrics.json",
    )
    parser.add_argument(
        "--against",
        default=None,
        metavar="SUFFIX",
        help="compare each run's ATE with the run folder of this suffix",
    )
    args = parser.parse_args()
    cli = [sys.executable, "-m", "backend.cli"]
    rows = []
    for preset in args.presets:
        for seed in args.seeds:
            seq = args.work / f"{preset}_s{seed}"
            if not is_sequence(seq):
                subprocess.run(
                    [
                        *cli,
                        "simulate",
                        str(seq),
                        "--preset",
                        preset,
                        "--seed",
                        str(seed),
                        "--set",
                        f"duration_s={DURATION[preset]}",
                        "--overwrite",
                    ],
                    check=True,
                )
            run_dir = args.work / f"run_{preset}_s{seed}{args.tag}"
            if args.reuse_runs and (run_dir / "metrics.json").is_file():
                rows.append(
                    (preset, seed, json.loads((run_dir / "metrics.json").read_text()))
                )
                continue
            cmd = [
                *cli,
                "run",
                str(seq),
                "--out",
                str(run_dir),
                "--overwrite",
                "--set",
                "smoother.also_batch=true",
            ]
            for item in args.set:
                cmd += ["--set", item]
            subprocess.run(cmd, check=True)
            m = json.loads((run_dir / "metrics.json").read_text())
            rows.append((preset, seed, m))
    print(
        f"\n{'preset':8} {'seed':>4} {'path m':>7} {'ATE cm':>7} {'% path':>7} "
        f"{'kf causal':>9} {'kf FL':>7} {'kf batch':>8} {'FL/batch':>8}"
        f" {'causal/b':>8} "
        f"{'RTF':>5} {'upd p50':>7} {'upd p95':>7} {'recov':>5} init"
    )
    for preset, seed, m in rows:
        a, kf, t = m["ate"], m["ate_keyframes"], m["timing"]
        c, f, b = (100 * kf[k]["rmse_m"] for k in ("causal", "fixed_lag", "batch"))
        print(
            f"{preset:8} {seed:4d} {a['path_length_m']:7.1f} {100 * a['rmse_m']:7.2f} "
            f"{a['rmse_percent_of_path']:7.3f} {c:9.2f} {f:7.2f} {b:8.2f} "
            f"{f / max(b, 1e-9):8.2f} {c / max(b, 1e-9):8.2f} "
            f"{t['real_time_factor']:5.2f} {t['update_ms_p50']:7.1f} "
            f"{t['update_ms_p95']:7.1f} {m['num_recoveries']:5d} {m['init_method']}"
        )
    if args.against is not None:
        compare(args.work, rows, args.against, args.tag)


def compare(work: Path, rows: list, against: str, tag: str) -> None:
    """Per-sequence ATE ratio against the runs with suffix `against`, and the
    geometric mean with a 90 % bootstrap interval over the sequences."""
    ratios = []
    print(f"\nATE against run_*{against or ''} (ratio > 1: worse)")
    for preset, seed, m in rows:
        ref = work / f"run_{preset}_s{seed}{against}" / "metrics.json"
        if not ref.is_file():
            print(f"{preset:8} {seed:4d}  (no {ref.parent.name})")
            continue
        base = json.loads(ref.read_text())["ate"]["rmse_m"]
        ratios.append(m["ate"]["rmse_m"] / base)
        now = 100 * m["ate"]["rmse_m"]
        change = 100 * (ratios[-1] - 1)
        print(
            f"{preset:8} {seed:4d} {100 * base:7.3f} -> {now:.3f} cm {change:+6.1f} %"
        )
    if len(ratios) < 2:
        return
    logs = np.log(ratios)
    boot = np.random.default_rng(0).choice(logs, (10_000, len(logs))).mean(axis=1)
    lo, hi = np.exp(np.percentile(boot, [5, 95]))
    print(
        f"geometric mean {np.exp(logs.mean()):.3f} (90 % interval {lo:.3f}-{hi:.3f})"
        f" over {len(ratios)} sequences, range {min(ratios):.3f}-{max(ratios):.3f}"
        f" ({tag or 'untagged'} against {against or 'untagged'})"
    )


if __name__ == "__main__":
    main()
