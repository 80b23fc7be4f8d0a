"""Far scenes and rotation-dominant motion (issue 40 item 3): how the estimator
starts and keeps going when everything is 20-500 m away.

Simulates the far presets (drone_cruise, walk_facade: translating; pan, tripod_turn,
hover: rotation-dominant; all mono with a rolling shutter) for each seed into
--work (reused when present), runs `mobivio run` on each and prints per preset and
seed: the motion onset (the first IMU sample with |w| > 0.2 rad/s or |a - g| > 0.5
m/s^2, from the simulated IMU less the true biases, rotated by the true attitude),
the start-up latency from the onset (first keyframe output - onset), segments, the
approximate-start flag, what ended each segment, ATE as % of path (SE(3); the
target for translating presets), the attitude error RMS over the run after one yaw
alignment (the target for rotation-dominant ones; beside it, for reference, the
gyro alone integrated from the rest at the start), the estimated path length over
the true one (a scale the run invented shows here) and whether the run reports its
scale as unknown. The run's log lines about the moving start are counted too
("no two-view pair with enough parallax").

--inject adds failures to a copy of each sequence (the simulator has no such effect;
this is tests/test_recovery.py's file-level injection): `black` (2 s of black
frames from 6 s), `frozen_imu` (the IMU repeats its last sample for 2 s from 6 s,
a stuck driver), and prints whether a segment ended there and a new one started.

    .venv/bin/python scripts/bench_far_scenes.py [--seeds 0 1 2 3 4]
        [--presets drone_cruise pan] [--inject black frozen_imu] [--work DIR]
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from frontend.datasets import is_sequence
from frontend.datasets.euroc import asl_dir, read_ground_truth
from frontend.datasets.tum import read_tum
from frontend.geometry import gravity_aligned_rotation

TRANSLATING = ["drone_cruise", "walk_facade"]
ROTATING = ["pan", "tripod_turn", "hover"]
GRAVITY_W = np.array([0.0, 0.0, -9.81])
FAIL_S = (6.0, 8.0)  # injected failures, seconds after the first frame


def _simulate(cli: list[str], preset: str, seed: int, seq: Path, sets) -> None:
    if is_sequence(seq):
        return
    cmd = [*cli, "simulate", str(seq), "--preset", preset, "--seed", str(seed)]
    for item in sets:
        cmd += ["--set", item]
    subprocess.run(cmd + ["--overwrite"], check=True, capture_output=True)


def _run(cli: list[str], seq: Path, out: Path, sets: list[str]) -> dict | str:
    """The run's metrics, or the last line of its error when it crashed (kept in
    OUT.log, so a crash is not re-run)."""
    log = out.with_suffix(".log")
    if not (out / "metrics.json").is_file():
        if log.is_file() and "Traceback" in log.read_text():
            errors = [x for x in log.read_text().splitlines() if "Error" in x]
            return (errors or ["crashed"])[-1]
        cmd = [*cli, "run", str(seq), "--out", str(out), "--overwrite"]
        for item in sets:
            cmd += ["--set", item]
        done = subprocess.run(cmd, capture_output=True, text=True)
        log.write_text(done.stdout + done.stderr)
        if done.returncode:
            errors = [x for x in done.stderr.splitlines() if "Error" in x]
            return (errors or done.stderr.strip().splitlines())[-1]
    return json.loads((out / "metrics.json").read_text())


def _imu(seq: Path) -> np.ndarray:
    return np.loadtxt(asl_dir(seq) / "imu0/data.csv", delimiter=",", comments="#")


def motion_onset(seq: Path) -> float:
    """The first IMU sample (absolute s) with |w| > 0.2 rad/s or |a - g| > 0.5 m/s^2
    (IMU less the true biases; a rotated to the world by the true attitude)."""
    imu = _imu(seq)
    gt = read_ground_truth(asl_dir(seq) / "state_groundtruth_estimate0/data.csv")
    t = imu[:, 0] * 1e-9
    if not np.allclose(t, gt.timestamps):
        raise RuntimeError(f"{seq}: ground truth not at the IMU stamps")
    gyro = imu[:, 1:4] - gt.gyro_bias
    accel = np.einsum(
        "nij,nj->ni", gt.world_from_body[:, :3, :3], imu[:, 4:7] - gt.accel_bias
    )
    moving = (np.linalg.norm(gyro, axis=1) > 0.2) | (
        np.linalg.norm(accel + GRAVITY_W, axis=1) > 0.5
    )
    return float(t[np.argmax(moving)]) if moving.any() else float("nan")


def yaw_aligned_rms_deg(est_r: Rotation, gt_r: Rotation) -> float:
    """RMS angle (degrees) between two attitude series after the one yaw (about
    world z) that fits best: gravity is observable, yaw is not."""

    def rms(yaw: float) -> float:
        d = (Rotation.from_euler("z", yaw) * est_r).inv() * gt_r
        return float(np.sqrt(np.mean(d.magnitude() ** 2)))

    grid = np.radians(np.arange(-180, 180, 1.0))
    best = grid[np.argmin([rms(y) for y in grid])]
    return float(
        np.degrees(min(rms(y) for y in best + np.radians(np.linspace(-1, 1, 201))))
    )


def gyro_only_attitude_deg(seq: Path, t_first: float, rest_s: float = 0.4) -> float:
    """Reference: the attitude error RMS (degrees, one yaw aligned) of the gyro alone
    from the first frame on, integrated from the tilt of the accelerometer's mean
    over the first `rest_s` (the presets rest 0.5 s) with the gyro's mean there as
    its bias: what attitude tracking without vision, started at rest, gets."""
    imu = _imu(seq)
    gt = read_ground_truth(asl_dir(seq) / "state_groundtruth_estimate0/data.csv")
    t = imu[:, 0] * 1e-9
    rest = t < t[0] + rest_s
    R = Rotation.from_matrix(gravity_aligned_rotation(imu[rest, 4:7].mean(0)))
    steps = Rotation.from_rotvec(
        (imu[:-1, 1:4] - imu[rest, 1:4].mean(0)) * np.diff(t)[:, None]
    )
    quats = [R.as_quat()]
    for step in steps:
        R = R * step
        quats.append(R.as_quat())
    keep = t >= t_first
    est_r = Rotation.from_quat(np.asarray(quats)[keep])
    return yaw_aligned_rms_deg(
        est_r, Rotation.from_matrix(gt.world_from_body[keep, :3, :3])
    )


def attitude_error(seq: Path, run: Path, td_s: float) -> tuple[float, float]:
    """(attitude error RMS in degrees over the run after one yaw alignment, estimated
    path length / true path length at the same times). trajectory.txt is stamped
    with the camera's stamps and each pose is the state at stamp + td (the run's
    td): the truth is taken there (at 0.4 rad/s a 15 ms offset is 0.35 deg)."""
    est = read_tum(run / "trajectory.txt")
    gt = read_ground_truth(asl_dir(seq) / "state_groundtruth_estimate0/data.csv")
    t_all = est.timestamps + td_s
    keep = (t_all >= gt.timestamps[0]) & (t_all <= gt.timestamps[-1])
    t = t_all[keep]
    est_r = Rotation.from_matrix(est.world_from_body[keep, :3, :3])
    gt_r = Slerp(gt.timestamps, Rotation.from_matrix(gt.world_from_body[:, :3, :3]))(t)

    err = yaw_aligned_rms_deg(est_r, gt_r)
    p_est = est.positions[keep]
    p_gt = np.stack(
        [np.interp(t, gt.timestamps, gt.positions[:, i]) for i in range(3)], 1
    )
    ratio = np.linalg.norm(np.diff(p_est, axis=0), axis=1).sum() / max(
        np.linalg.norm(np.diff(p_gt, axis=0), axis=1).sum(), 1e-9
    )
    return err, float(ratio)


def _statuses(run: Path) -> dict[str, int]:
    rows = (run / "frame_status.csv").read_text().splitlines()[1:]
    out: dict[str, int] = {}
    for row in rows:
        status = row.split(",")[2]
        out[status] = out.get(status, 0) + 1
    return out


def _row(preset: str, seed: int, seq: Path, run: Path, m: dict) -> dict:
    onset = motion_onset(seq)
    ready = m["first_frame_t"] + m["startup_latency_s"]
    att, ratio = attitude_error(seq, run, m["camera_timing"]["td_s"])
    log = (
        run.with_suffix(".log").read_text() if run.with_suffix(".log").is_file() else ""
    )
    return {
        "preset": preset,
        "seed": seed,
        "onset_s": onset - m["first_frame_t"],
        "latency_s": ready - onset,
        "segments": m["num_segments"],
        "approximate": any(
            s["init_method"] == "moving_approximate" for s in m["segments"]
        ),
        "ends": [s["end_reason"] for s in m["segments"]],
        "inits": [s["init_method"] for s in m["segments"]],
        "seg_starts": [
            round(s["start_t"] - m["first_frame_t"], 2) for s in m["segments"]
        ],
        "ate_percent": m["ate"]["rmse_percent_of_path"],
        "path_m": m["ate"]["path_length_m"],
        "attitude_deg": att,
        "gyro_only_deg": gyro_only_attitude_deg(seq, m["first_frame_t"]),
        "path_ratio": ratio,
        "scale_unknown": bool(m.get("scale_unknown", False)),
        "waits_parallax": log.count("no two-view pair with enough parallax"),
        "statuses": _statuses(run),
        "recoveries": m["recoveries"],
    }


def _format(r: dict) -> str:
    kind = "T" if r["preset"] in TRANSLATING else "R"
    return (
        f"{r['preset']:12} {kind} s{r['seed']}  onset {r['onset_s']:4.2f} s"
        f"  latency {r['latency_s']:5.2f} s  segments {r['segments']}"
        f"  approx {'yes' if r['approximate'] else 'no ':3}"
        f"  ATE {r['ate_percent']:7.2f} % of {r['path_m']:5.1f} m"
        f"  attitude {r['attitude_deg']:6.2f} deg (gyro alone {r['gyro_only_deg']:.2f})"
        f"  path est/true {r['path_ratio']:7.2f}"
        f"  scale unknown {'yes' if r['scale_unknown'] else 'no'}"
        f"  parallax waits {r['waits_parallax']:3}\n"
        f"    ends {','.join(r['ends'])} (starts {r['seg_starts']};"
        f" {','.join(r['inits'])})"
        f"  frames {r['statuses']}  recoveries {r['recoveries']}"
    )


def _inject(seq: Path, dst: Path, kind: str) -> Path:
    """A copy of `seq` with the failure `kind` over FAIL_S."""
    if is_sequence(dst):
        return dst
    tmp = dst.with_name(dst.name + ".part")
    shutil.rmtree(tmp, ignore_errors=True)
    shutil.copytree(seq, tmp)
    lines = (asl_dir(tmp) / "cam0/data.csv").read_text().splitlines()
    t0 = int(lines[1].split(",")[0])
    lo, hi = (t0 + int(x * 1e9) for x in FAIL_S)
    if kind == "black":
        for line in lines[1:]:
            stamp, name = line.split(",")
            if lo <= int(stamp) < hi:
                path = asl_dir(tmp) / "cam0/data" / name
                image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
                cv2.imwrite(str(path), np.zeros_like(image))
    else:
        text = (asl_dir(tmp) / "imu0/data.csv").read_text().splitlines()
        header, rows = text[:1], [r.split(",") for r in text[1:]]
        stamps = np.array([int(r[0]) for r in rows])
        inside = np.flatnonzero((stamps >= lo) & (stamps < hi))
        for i in inside:
            rows[i] = [rows[i][0], *rows[inside[0] - 1][1:]]
        body = "\n".join(header + [",".join(r) for r in rows]) + "\n"
        (asl_dir(tmp) / "imu0/data.csv").write_text(body)
    tmp.rename(dst)
    return dst


def _inject_row(preset: str, seed: int, kind: str, m: dict | str) -> str:
    if isinstance(m, str):
        return f"{preset:12} s{seed} {kind:10}  mobivio run CRASHED: {m}"
    first = m["first_frame_t"]
    ended = [
        s
        for s in m["segments"][:-1]
        if FAIL_S[0] - 0.5 <= s["end_t"] - first <= FAIL_S[1] + 2.0
    ]
    after = [s for s in m["segments"] if s["start_t"] - first >= FAIL_S[0]]
    tracking = any(
        s["start_t"] - first + s["latency_s"] <= FAIL_S[0]
        and s["end_t"] - first >= FAIL_S[0] - 0.5
        for s in m["segments"]
    )
    declared = ", ".join(
        f"{s['end_reason']} at {s['end_t'] - first:.2f} s" for s in ended
    )
    again = ", ".join(
        f"{s['init_method']} at {s['start_t'] - first:.2f} s" for s in after
    )
    return (
        f"{preset:12} s{seed} {kind:10}  tracking at {FAIL_S[0]:.0f} s:"
        f" {'yes' if tracking else 'no '}  declared: {declared or 'no'}"
        f"  re-initialized: {'yes' if after else 'no'} ({again})"
        f"  segments {m['num_segments']}"
        f" ends {','.join(s['end_reason'] for s in m['segments'])}"
    )


def _summary(rows: list[dict]) -> None:
    print(
        "\nper preset (issue 40's targets: translating one segment, no approximate"
        " start, latency <= 2 s, ATE <= 1 %; rotating attitude <= 1 deg RMS, no lost"
        " track, scale reported unknown):"
    )
    for preset in dict.fromkeys(r["preset"] for r in rows):
        rs = [r for r in rows if r["preset"] == preset]
        n = len(rs)
        one = sum(r["segments"] == 1 for r in rs)
        if preset in TRANSLATING:
            ok = sum(
                r["segments"] == 1
                and not r["approximate"]
                and r["latency_s"] <= 2.0
                and r["ate_percent"] <= 1.0
                for r in rs
            )
        else:
            ok = sum(
                r["segments"] == 1 and r["attitude_deg"] <= 1.0 and r["scale_unknown"]
                for r in rs
            )
        lat = np.median([r["latency_s"] for r in rs])
        att = np.median([r["attitude_deg"] for r in rs])
        ate = np.median([r["ate_percent"] for r in rs])
        print(
            f"  {preset:12} runs {n}  meeting the target {ok}/{n}"
            f"  one segment {one}/{n}"
            f"  median latency {lat:.2f} s  median ATE {ate:.2f} %"
            f"  median attitude {att:.2f} deg"
        )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--presets", nargs="+", default=TRANSLATING + ROTATING)
    parser.add_argument("--work", type=Path, default=Path("out/bench_far_scenes"))
    parser.add_argument(
        "--set", dest="sets", action="append", default=[],
        help="simulator override for every preset (e.g. duration_s=10)",
    )  # fmt: skip
    parser.add_argument(
        "--run-set", dest="run_sets", action="append", default=[],
        help="pipeline override for every run",
    )  # fmt: skip
    parser.add_argument(
        "--inject", nargs="*", default=[], choices=["black", "frozen_imu"],
        help="also run with these failures injected (first seed only)",
    )  # fmt: skip
    args = parser.parse_args()
    cli = [sys.executable, "-m", "backend.cli"]
    args.work.mkdir(parents=True, exist_ok=True)
    rows, injected = [], []
    for preset in args.presets:
        for seed in args.seeds:
            name = f"{preset}_s{seed}"
            seq = args.work / name
            _simulate(cli, preset, seed, seq, args.sets)
            run = args.work / f"run_{name}"
            m = _run(cli, seq, run, args.run_sets)
            if isinstance(m, str):
                print(f"{preset:12} s{seed}  mobivio run CRASHED: {m}", flush=True)
                continue
            rows.append(_row(preset, seed, seq, run, m))
            print(_format(rows[-1]), flush=True)
        for kind in args.inject:
            name = f"{preset}_s{args.seeds[0]}"
            seq = _inject(args.work / name, args.work / f"{name}_{kind}", kind)
            m = _run(cli, seq, args.work / f"run_{name}_{kind}", args.run_sets)
            injected.append(_inject_row(preset, args.seeds[0], kind, m))
            print(injected[-1], flush=True)
    _summary(rows)
    if injected:
        print(f"\ninjected failures over {FAIL_S[0]:.0f}-{FAIL_S[1]:.0f} s:")
        print("\n".join(injected))


if __name__ == "__main__":
    main()
