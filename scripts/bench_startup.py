"""Start-up stress benchmark (issue #11): hand-held starts of many kinds, mono and
stereo, and rigs with long lever arms.

Simulates (into --work, reused when present) short hand-held sequences that start
while moving: ordinary moving starts, rotation-first starts (the device turns in
place before it translates), slow starts, rest that ends within 0.5 s, and fast
shakes; each for several seeds, with the mono tablet (48.53 Hz IMU, 30 Hz camera)
and a stereo rig (200 Hz IMU, 20 Hz). Lever-arm rigs (0.1 m and 0.3 m camera offset,
mono) are also run from the ground truth, for the ratio. Prints one row per run
(start-up latency, how it started, segments, ATE per segment as % of path) and the
summary against the issue's targets.

    .venv/bin/python scripts/bench_startup.py [--seeds 0 1 2 3] [--duration 8]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

from frontend.datasets import is_sequence

KINDS = {
    "moving": ["motion.handheld.static_start_s=0", "motion.handheld.ramp_s=0.5"],
    "rotation_first": [
        "motion.handheld.static_start_s=0",
        "motion.handheld.ramp_s=0.5",
        "motion.handheld.translation_delay_s=1.0",
        "motion.handheld.target_amplitude_m=[2.0,2.0,0.6]",
    ],
    "slow": ["motion.handheld.static_start_s=0", "motion.handheld.ramp_s=3.0"],
    "rest_0.3s": ["motion.handheld.static_start_s=0.3", "motion.handheld.ramp_s=0.5"],
    "shake": [
        "motion.handheld.static_start_s=0",
        "motion.handheld.ramp_s=0.3",
        "motion.handheld.frequency_range_hz=[0.2,0.8]",
        "motion.handheld.tremor_amplitude_m=0.008",
    ],
}
RIGS = {
    "mono": [],
    "stereo": [
        "camera.stereo=true",
        "camera.rate_hz=20",
        "imu.device=euroc_adis16448",
    ],
}
# tablet camera (TABLET_BODY_FROM_CAM) moved away from the IMU
LEVERS = {"lever_0.1m": (0.06, 0.06, 0.05), "lever_0.3m": (0.18, 0.17, 0.15)}
LIMIT_PERCENT = {"mono": 1.0, "stereo": 0.3}


def _lever_set(t: tuple[float, float, float]) -> list[str]:
    pose = [1.0, 0, 0, t[0], 0, -1.0, 0, t[1], 0, 0, -1.0, t[2], 0, 0, 0, 1.0]
    return [f"camera.body_from_cam=[{','.join(str(x) for x in pose)}]"]


def _simulate(cli: list[str], seq: Path, seed: int, duration: float, sets) -> None:
    if is_sequence(seq):
        return
    cmd = [*cli, "simulate", str(seq), "--preset", "tablet", "--seed", str(seed)]
    for item in [f"duration_s={duration}", *sets]:
        cmd += ["--set", item]
    subprocess.run(cmd + ["--overwrite"], check=True, capture_output=True)


def _run(cli: list[str], seq: Path, out: Path, sets: list[str]) -> dict:
    if not (out / "metrics.json").is_file():
        cmd = [*cli, "run", str(seq), "--out", str(out), "--overwrite"]
        for item in sets:
            cmd += ["--set", item]
        subprocess.run(cmd, check=True, capture_output=True)
    return json.loads((out / "metrics.json").read_text())


def _row(name: str, rig: str, m: dict, gt: dict | None) -> dict:
    segs = m["ate_segments"]
    worst = max((s.get("rmse_percent_of_path") or 0.0 for s in segs), default=0.0)
    return {
        "name": name,
        "rig": rig,
        "init": m["init_method"],
        "latency_s": m["startup_latency_s"],
        "segments": m["num_segments"],
        "ends": ",".join(s["end_reason"] for s in m["segments"]),
        "ate_cm": 100 * m["ate"]["rmse_m"],
        "percent": m["ate"]["rmse_percent_of_path"],
        "worst_segment_percent": worst,
        "gt_ate_cm": None if gt is None else 100 * gt["ate"]["rmse_m"],
        "approximate": any(
            s["init_method"] == "moving_approximate" for s in m["segments"]
        ),
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    parser.add_argument("--duration", type=float, default=8.0)
    parser.add_argument("--work", type=Path, default=Path("out/bench_startup"))
    parser.add_argument("--kinds", nargs="+", default=list(KINDS))
    parser.add_argument("--rigs", nargs="+", default=list(RIGS))
    parser.add_argument("--lever-seeds", type=int, nargs="*", default=[0, 1, 2])
    args = parser.parse_args()
    cli = [sys.executable, "-m", "backend.cli"]
    rows = []
    for rig in args.rigs:
        for kind in args.kinds:
            for seed in args.seeds:
                name = f"{rig}_{kind}_s{seed}"
                seq = args.work / name
                _simulate(cli, seq, seed, args.duration, KINDS[kind] + RIGS[rig])
                m = _run(cli, seq, args.work / f"run_{name}", [])
                rows.append(_row(f"{kind} s{seed}", rig, m, None))
                print(_format(rows[-1]), flush=True)
    for lever, t in LEVERS.items():
        for seed in args.lever_seeds:
            name = f"{lever}_s{seed}"
            seq = args.work / name
            _simulate(cli, seq, seed, args.duration, KINDS["moving"] + _lever_set(t))
            m = _run(cli, seq, args.work / f"run_{name}", [])
            gt = _run(
                cli, seq, args.work / f"run_{name}_gt", ["init.mode=ground_truth"]
            )
            rows.append(_row(f"{lever} s{seed}", "mono", m, gt))
            print(_format(rows[-1]), flush=True)
    _summary(rows)


def _format(r: dict) -> str:
    gt = "" if r["gt_ate_cm"] is None else f" gt-start {r['gt_ate_cm']:.2f} cm"
    return (
        f"{r['rig']:6} {r['name']:22} {r['init']:18} latency {r['latency_s']:5.2f} s"
        f"  segments {r['segments']} ({r['ends']})  ATE {r['ate_cm']:6.2f} cm"
        f" {r['percent']:6.3f} % (worst segment {r['worst_segment_percent']:.3f} %)"
        + gt
    )


def _summary(rows: list[dict]) -> None:
    n = len(rows)
    aligned = sum(not r["approximate"] for r in rows)
    within = [r for r in rows if r["worst_segment_percent"] <= LIMIT_PERCENT[r["rig"]]]
    lat = statistics.median(r["latency_s"] for r in rows)
    print(f"\nruns: {n}; aligned without the approximate start: {aligned}/{n}")
    print(f"median start-up latency: {lat:.2f} s")
    print(
        f"within the ATE limit (mono 1 %, stereo 0.3 %, every segment): "
        f"{len(within)}/{n}"
    )
    for r in rows:
        if r["gt_ate_cm"]:
            ratio = r["ate_cm"] / r["gt_ate_cm"]
            print(f"{r['name']}: ATE / ground-truth-start ATE = {ratio:.2f}")


if __name__ == "__main__":
    main()
