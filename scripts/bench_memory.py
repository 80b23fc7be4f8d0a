"""Peak memory of `mobivio run` on a long sequence against a short one (issue #5).

Simulates (into --work, reused when present) one `tablet` sequence of --long seconds,
then runs the VIO on its first --short seconds and on all of it, each in a fresh
process tree. Prints, per run, the peak resident memory of the largest process (from
wait4, what `/usr/bin/time -v` reports) and the peak of the whole tree's summed RSS
(sampled every 50 ms from /proc: the estimator and the frontend process together),
the smoother's update p50/p95 and the real-time factor, then the long/short ratios.

    .venv/bin/python scripts/bench_memory.py [--preset tablet] [--short 30] [--long 120]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

from frontend.datasets import is_sequence


def _tree(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        try:
            for task in os.listdir(f"/proc/{p}/task"):
                with open(f"/proc/{p}/task/{task}/children") as f:
                    todo += [int(c) for c in f.read().split()]
        except OSError:
            pass
    return out


def _rss_mb(pid: int) -> float:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return 0.0


def measure(cmd: list[str]) -> tuple[float, float]:
    """(peak RSS of the largest process, peak summed RSS of the tree), MB."""
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
    peak_sum = 0.0
    done = threading.Event()

    def sample() -> None:
        nonlocal peak_sum
        while not done.is_set():
            peak_sum = max(peak_sum, sum(_rss_mb(p) for p in _tree(proc.pid)))
            time.sleep(0.05)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    _, status, usage = os.wait4(proc.pid, 0)
    done.set()
    sampler.join()
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"command failed ({proc.returncode}): {' '.join(cmd)}")
    return usage.ru_maxrss / 1024, peak_sum


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--preset", default="tablet")
    parser.add_argument("--short", type=float, default=30.0)
    parser.add_argument("--long", type=float, default=120.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--work", type=Path, default=Path("out/bench_memory"))
    parser.add_argument("--set", action="append", default=[], help="pipeline override")
    args = parser.parse_args()
    cli = [sys.executable, "-m", "backend.cli"]
    seq = args.work / f"{args.preset}{args.long:g}_s{args.seed}"
    if not is_sequence(seq):
        subprocess.run(
            [
                *cli,
                "simulate",
                str(seq),
                "--preset",
                args.preset,
                "--seed",
                str(args.seed),
                "--set",
                f"duration_s={args.long}",
                "--overwrite",
            ],
            check=True,
        )
    rows = []
    for duration in (args.short, args.long):
        out = args.work / f"run_{duration:g}s"
        cmd = [*cli, "run", str(seq), "--out", str(out), "--overwrite"]
        cmd += ["--set", f"max_duration_s={duration}"]
        for item in args.set:
            cmd += ["--set", item]
        largest, tree = measure(cmd)
        m = json.loads((out / "metrics.json").read_text())
        rows.append((duration, largest, tree, m))
    print(
        f"\n{'seconds':>7} {'largest MB':>10} {'tree MB':>8} {'upd p50':>7} "
        f"{'upd p95':>7} {'RTF':>5} {'ATE cm':>6}"
    )
    for duration, largest, tree, m in rows:
        t = m["timing"]
        print(
            f"{duration:7g} {largest:10.0f} {tree:8.0f} {t['update_ms_p50']:7.1f} "
            f"{t['update_ms_p95']:7.1f} {t['real_time_factor']:5.2f} "
            f"{100 * m['ate']['rmse_m']:6.2f}"
        )
    (_, l0, t0, _), (_, l1, t1, _) = rows
    print(
        f"long/short: largest process {100 * (l1 / l0 - 1):+.1f} %, "
        f"whole tree {100 * (t1 / t0 - 1):+.1f} % (target: within 15 %)"
    )


if __name__ == "__main__":
    main()
