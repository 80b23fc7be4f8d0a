"""End-to-end speed and accuracy of `mobivio run` per configuration (issue #17).

Runs each sequence with each variant (a name and `--set` overrides), in a fresh
process tree, one run at a time, and prints one Markdown row per run: real-time
factor, frontend ms per frame (in its own process, beside the smoother), the
smoother's keyframe update p50/p95, the CPU seconds of both processes per second
of data (2 / it bounds the real-time factor on two cores), ATE (cm and % of path),
keyframes, the seconds the command spent outside the pipeline (start-up, loading,
writing the run folder), and the machine's state: the 1-minute load average before
the run and a CPU reference (a 10^6-step Python loop, ms; compare it across tables
before comparing speeds).

    .venv/bin/python scripts/bench_speed.py SEQ [SEQ ...] \\
        [--variant base] [--variant fast:smoother.extra_iterations=0] \\
        [--repeat 3] [--work out/bench_speed]

A variant is `name` (the defaults) or `name:key=value,key=value`. With --repeat the
variants are interleaved (the machine's drift hits all alike) and each row shows
the median run (by real-time factor) with the spread; with two variants or more, a
second table gives each one's real-time factor over the first variant's, round by
round (paired: the drift between rounds cancels), and their geometric mean with a
90 % bootstrap interval over every sequence and round.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path


def cpu_reference_ms() -> float:
    """Milliseconds for a 10^6-step Python loop (best of 3): the machine's speed."""
    best = float("inf")
    for _ in range(3):
        start = time.perf_counter()
        s = 0
        for i in range(1_000_000):
            s += i
        best = min(best, time.perf_counter() - start)
    return 1e3 * best


Run = tuple[dict, float, float]
"""One run: its metrics, the load average before it and the CPU reference, ms."""


def parse_variant(text: str) -> tuple[str, list[str]]:
    name, _, sets = text.partition(":")
    return name, [s for s in sets.split(",") if s]


def run_once(seq: Path, out: Path, sets: list[str]) -> dict:
    """The run's metrics.json, with the whole command's wall time beside it
    (`command_s`: start-up, loading and writing the run folder included)."""
    cmd = [sys.executable, "-m", "backend.cli", "run", str(seq), "--out", str(out)]
    cmd += ["--overwrite"]
    for s in sets:
        cmd += ["--set", s]
    start = time.perf_counter()
    done = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        tail = done.stderr.decode(errors="replace").strip().splitlines()[-1:]
        raise SystemExit(f"run failed ({done.returncode}): {' '.join(cmd)}: {tail}")
    return {**json.loads((out / "metrics.json").read_text()), "command_s": wall}


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("sequences", type=Path, nargs="+")
    parser.add_argument("--variant", action="append", default=[])
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--work", type=Path, default=Path("out/bench_speed"))
    args = parser.parse_args()
    variants = [parse_variant(v) for v in (args.variant or ["default"])]
    print(
        "| sequence | variant | RTF | frontend ms/frame | update p50 / p95 ms |"
        " CPU s per s of data | ATE cm | % path | keyframes | outside s |"
        " load 1 min | CPU ref ms |"
    )
    print("| --- " * 12 + "|")
    first = variants[0][0]
    paired: list[tuple[str, str, list[float]]] = []
    for seq in args.sequences:
        runs: dict[str, list[Run]] = {n: [] for n, _ in variants}
        for r in range(args.repeat):  # variants interleaved: drift hits all alike
            for name, sets in variants:
                load, ref = os.getloadavg()[0], cpu_reference_ms()
                out = args.work / f"{seq.name}_{name}_{r}"
                runs[name].append((run_once(seq, out, sets), load, ref))
        for name, _ in variants:
            done = sorted(runs[name], key=lambda x: x[0]["timing"]["real_time_factor"])
            m, load, _ = done[len(done) // 2]
            t, a = m["timing"], m["ate"]
            rtf = [x[0]["timing"]["real_time_factor"] for x in done]
            spread = f" ({min(rtf):.2f}-{max(rtf):.2f})" if len(done) > 1 else ""
            print(
                f"| {seq.name} | {name} | {t['real_time_factor']:.2f}{spread} |"
                f" {t['frontend_ms_per_frame']:.1f} |"
                f" {t['update_ms_p50']:.0f} / {t['update_ms_p95']:.0f} |"
                f" {t['cpu_per_sequence_s']:.2f} |"
                f" {100 * a['rmse_m']:.2f} | {a['rmse_percent_of_path']:.3f} |"
                f" {m['num_keyframes']} | {m['command_s'] - t['total_s']:.1f} |"
                f" {load:.2f} |"
                f" {statistics.median(x[2] for x in done):.0f} |",
                flush=True,
            )
        for name, _ in variants[1:]:
            paired.append((seq.name, name, rtf_ratios(runs[name], runs[first])))
    if paired and args.repeat > 1:
        print_paired(paired, first)


def rtf_ratios(runs: list[Run], base: list[Run]) -> list[float]:
    """Real-time factor over the first variant's, round by round (a round's runs
    follow each other, so the machine's drift between rounds cancels)."""
    return [
        b[0]["timing"]["real_time_factor"] / a[0]["timing"]["real_time_factor"]
        for b, a in zip(runs, base, strict=True)
    ]


def print_paired(paired: list[tuple[str, str, list[float]]], first: str) -> None:
    """Each variant's paired ratios per sequence, then their geometric mean over
    every sequence and round with a 90 % bootstrap interval."""
    import numpy as np

    print(f"\n| sequence | variant | RTF / {first}'s, round by round | median |")
    print("| --- " * 4 + "|")
    for seq, name, ratios in paired:
        each = ", ".join(f"{r:.3f}" for r in ratios)
        print(f"| {seq} | {name} | {each} | {statistics.median(ratios):.3f} |")
    for name in dict.fromkeys(n for _, n, _ in paired):
        logs = np.log([r for _, n, rs in paired if n == name for r in rs])
        boot = np.random.default_rng(0).choice(logs, (10_000, len(logs))).mean(1)
        lo, hi = np.exp(np.percentile(boot, [5, 95]))
        print(
            f"{name} / {first}: geometric mean {np.exp(logs.mean()):.3f}"
            f" (90 % interval {lo:.3f}-{hi:.3f}) over {len(logs)} paired runs"
        )


if __name__ == "__main__":
    main()
