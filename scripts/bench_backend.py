"""The smoother alone, replayed on the same frontend output (issue #17).

Runs the frontend once per sequence (and per set of `frontend.*` overrides), caches
its frames in --cache, then feeds them to the estimator for each variant and prints
one Markdown row per run: backend seconds and real-time factor, ms per keyframe,
the keyframe update p50/p95, keyframes, the ATE of the causal trajectory (SE(3),
against the sequence's ground truth) and an md5 of its poses rounded to 1e-9 (the
same hash: the same output). Backend changes are compared on identical
input this way, free of the frontend's timing noise and of its influence on which
tracks survive.

    .venv/bin/python scripts/bench_backend.py SEQ [SEQ ...] \\
        [--variant before:vision.stereo_min_keyframes=1,smoother.extra_iterations=1] \\
        [--variant after] [--profile [tottime|cumtime]]

A variant is `name` (the defaults) or `name:key=value,key=value`; `frontend.*` keys
make a frontend run of their own.
"""

from __future__ import annotations

import argparse
import cProfile
import hashlib
import pickle
import pstats
import time
from pathlib import Path

import numpy as np
from bench_speed import parse_variant  # scripts/ is on the path when run as a script

from backend.evaluation.metrics import ate
from backend.stages import pipeline_config, resolve_noise, resolve_timing
from backend.vio.estimator import Estimator
from backend.vio.noise_model import preintegration_params
from backend.vio.pipeline import _stack
from frontend.contracts import FrameResult
from frontend.datasets import load_sequence
from frontend.tracking.tracker import run_frontend
from frontend.types import FrameStatus


def frames_of(
    seq, conf, sets: list[str], cache: Path
) -> tuple[list[FrameResult], float]:
    """The frontend's frames (and its ms per frame), cached by sequence and
    frontend overrides."""
    key = sorted(s for s in sets if s.startswith("frontend."))
    digest = hashlib.md5(f"{Path(seq.root).resolve()}{key}".encode()).hexdigest()[:10]
    path = cache / f"frames_{Path(seq.root).name}_{digest}.pkl"
    if path.is_file():
        cached, ms = pickle.loads(path.read_bytes())
        return cached, ms
    frames: list[FrameResult] = []
    _, stats = run_frontend(conf.frontend, seq, frames.append)
    cache.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_bytes(pickle.dumps((frames, stats.ms_per_frame)))
    tmp.replace(path)
    return frames, stats.ms_per_frame


def replay(seq_dir: Path, name: str, sets: list[str], cache: Path, profile: str | None):
    seq = load_sequence(seq_dir)
    conf = resolve_timing(pipeline_config(None, sets), seq)
    frames, fe_ms = frames_of(seq, conf, sets, cache)
    noise = resolve_noise(conf, seq)
    lag = conf.smoother.lag_s or noise.suggested_lag_s or 3.0
    est = Estimator(conf, seq, noise, preintegration_params(conf.noise, noise), lag)
    prof = cProfile.Profile() if profile else None
    if prof is not None:
        prof.enable()
    start = time.perf_counter()
    for f in frames:
        if f.status == int(FrameStatus.OK):
            est.feed(f)
    est.finish()
    wall = time.perf_counter() - start
    if prof is not None:
        prof.disable()
    updates = np.concatenate([w.smoother.stats.update_ms for w in est.finished])
    span = frames[-1].timestamp - frames[0].timestamp
    poses = np.round(np.stack([s[0] for s in est.out_states]), 9)
    digest = hashlib.md5(poses.tobytes()).hexdigest()[:10]
    rmse = float("nan")
    if seq.ground_truth is not None:
        traj = _stack(est.out_t, est.out_states)
        rmse = ate(seq.ground_truth, traj, interpolate_reference=True).trans_stats[
            "rmse"
        ]
    print(
        f"| {seq_dir.name} | {name} | {wall:.1f} | {span / wall:.2f} |"
        f" {1e3 * wall / max(len(est.kf_t), 1):.0f} |"
        f" {np.percentile(updates, 50):.0f} / {np.percentile(updates, 95):.0f} |"
        f" {len(est.kf_t)} | {len(est.segments)} | {100 * rmse:.3f} | {fe_ms:.1f} |"
        f" {digest} |",
        flush=True,
    )
    if prof is not None:
        pstats.Stats(prof).sort_stats(profile).print_stats(25)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("sequences", type=Path, nargs="+")
    parser.add_argument("--variant", action="append", default=[])
    parser.add_argument("--cache", type=Path, default=Path("out/bench_backend"))
    parser.add_argument(
        "--profile",
        nargs="?",
        const="tottime",
        choices=["tottime", "cumtime"],
        help="cProfile each replay; print its top 25 by this (default tottime)",
    )
    args = parser.parse_args()
    variants = [parse_variant(v) for v in (args.variant or ["default"])]
    print(
        "| sequence | variant | backend s | RTF (backend) | ms/keyframe |"
        " update p50 / p95 ms | keyframes | segments | ATE cm | frontend ms/frame |"
        " poses md5 |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for seq_dir in args.sequences:
        for name, sets in variants:
            replay(seq_dir, name, sets, args.cache, args.profile)


if __name__ == "__main__":
    main()
