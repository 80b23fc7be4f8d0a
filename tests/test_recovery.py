"""Failures the simulator does not make by default, injected into a recorded sequence:
black frames with a corrupted IMU (a wrong velocity), and IMU gaps. A run must say
it lost track (a new segment, statuses) and stay accurate per segment."""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from backend.config import load_pipeline_config
from backend.evaluation.run_io import compute_metrics
from backend.vio.pipeline import run
from frontend.datasets import load_sequence
from frontend.datasets.device import load_device

from .conftest import run_cli

T_FAIL = (3.0, 5.0)  # seconds after the first frame


@pytest.fixture(scope="module")
def mono_seq(tmp_path_factory) -> Path:
    """An 8 s hand-held mono tablet sequence (48.53 Hz IMU, 30 Hz camera)."""
    out = tmp_path_factory.mktemp("recovery") / "tablet"
    result = run_cli(
        "simulate", str(out), "--preset", "tablet", "--seed", "2",
        "--set", "duration_s=8.0",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return out


def _copy(seq: Path, dst: Path) -> Path:
    shutil.copytree(seq, dst)
    return dst


def _imu_rows(seq: Path) -> tuple[list[str], np.ndarray]:
    lines = (seq / "mav0/imu0/data.csv").read_text().splitlines()
    data = np.array([[float(x) for x in line.split(",")] for line in lines[1:]])
    return lines[:1], data


def _write_imu(seq: Path, header: list[str], data: np.ndarray) -> None:
    rows = [f"{int(r[0])}," + ",".join(f"{x:.17g}" for x in r[1:]) for r in data]
    (seq / "mav0/imu0/data.csv").write_text("\n".join(header + rows) + "\n")


def _t0_ns(seq: Path) -> int:
    line = (seq / "mav0/cam0/data.csv").read_text().splitlines()[1]
    return int(line.split(",")[0])


def _run(seq: Path, *overrides: str):
    s = load_sequence(seq)
    conf = load_pipeline_config([], list(overrides))
    res = run(conf, s, load_device(seq / "device.yaml"))
    return res, compute_metrics(res, s).to_json()


def test_black_frames_and_wrong_velocity_start_a_new_segment(mono_seq, tmp_path):
    """2 s of black frames while the accelerometer reads 3 m/s^2 too much (dead
    reckoning picks up a 6 m/s velocity error): the run ends the segment
    (`vision_gap`), re-initializes by alignment, marks the frames, and each segment
    is accurate on its own. With recovery off the same input gives one segment and an
    error over 10x larger: the detection is what saves the run (it fails if the gap
    were bridged silently)."""
    seq = _copy(mono_seq, tmp_path / "black")
    t0 = _t0_ns(seq)
    lo, hi = (t0 + int(x * 1e9) for x in T_FAIL)
    black = None
    for line in (seq / "mav0/cam0/data.csv").read_text().splitlines()[1:]:
        stamp, name = line.split(",")
        if lo <= int(stamp) < hi:
            path = seq / "mav0/cam0/data" / name
            if black is None:
                black = np.zeros_like(cv2.imread(str(path), cv2.IMREAD_UNCHANGED))
            cv2.imwrite(str(path), black)
    header, imu = _imu_rows(seq)
    inside = (imu[:, 0] >= lo) & (imu[:, 0] < hi)
    imu[inside, 4] += 3.0
    _write_imu(seq, header, imu)

    res, m = _run(seq)
    assert m["num_segments"] >= 2
    assert m["segments"][0]["end_reason"] == "vision_gap"
    assert m["segments"][1]["init_method"] == "visual_inertial"
    statuses = {s for _, _, s in res.frame_log}
    assert {"tracking", "no_image"} <= statuses
    # the new segment starts after the gap, once its alignment window is full
    assert m["segments"][1]["start_t"] - m["first_frame_t"] >= T_FAIL[1] - 0.05
    assert m["segments"][1]["latency_s"] >= 0.9
    # no pose is output while the images are black
    rel = res.trajectory.timestamps - res.frame_log[0][0]
    assert not np.any((rel > T_FAIL[0] + 0.05) & (rel < T_FAIL[1] - 0.05))
    assert m["time_lost_s"] >= 1.9  # the 2 s of black frames
    # measured: 0.25 cm (static start) and 1.5 cm (a 1 s alignment after the gap, 3.6
    # % scale error that the following 3 s only partly correct) on 0.26 / 1.5 m
    for seg in m["ate_segments"]:
        assert seg["rmse_m"] < 0.045, seg

    res_off, m_off = _run(seq, "recovery.enabled=false")
    assert m_off["num_segments"] == 1
    worst = max(s.get("rmse_m") or 0.0 for s in m["ate_segments"])
    assert m_off["ate"]["rmse_m"] > 10 * worst


@pytest.mark.parametrize("gap_s", [0.2, 1.0])
def test_imu_gap(mono_seq, tmp_path, gap_s):
    """IMU samples removed for `gap_s` in the middle: 0.2 s is bridged (counted, the
    interval's noise inflated) in the same segment; 1 s ends the segment (`imu_gap`,
    once 5 keyframe intervals long: unnoticed before) and re-initializes. Error stays
    bounded per segment either way."""
    seq = _copy(mono_seq, tmp_path / f"gap{gap_s}")
    t0 = _t0_ns(seq)
    header, imu = _imu_rows(seq)
    lo = t0 + int(4.0e9)
    keep = (imu[:, 0] < lo) | (imu[:, 0] >= lo + int(gap_s * 1e9))
    _write_imu(seq, header, imu[keep])
    res, m = _run(seq)
    print(m["segments"], m["ate_segments"], m["recoveries"])
    if gap_s < 0.25:
        assert m["num_segments"] == 1
        assert m["recoveries"].get("imu_gap_bridged", 0) >= 1
        assert m["ate"]["rmse_m"] < 0.025  # measured 0.84 cm (0.30 cm without the gap)
    else:
        assert m["num_segments"] >= 2
        assert m["segments"][0]["end_reason"] == "imu_gap"
        for seg in m["ate_segments"]:
            assert seg["rmse_m"] < 0.045, seg


def test_a_frozen_imu_is_declared(mono_seq, tmp_path):
    """The IMU keeps delivering samples from 4 s on, all a copy of one (a stalled
    driver): the segment ends `imu_frozen` (before: nothing noticed it, and a frozen
    IMU even read as rest; scripts/bench_far_scenes.py --inject frozen_imu)."""
    seq = _copy(mono_seq, tmp_path / "frozen")
    t0 = _t0_ns(seq)
    header, imu = _imu_rows(seq)
    stuck = imu[:, 0] >= t0 + int(4.0e9)
    imu[stuck, 1:] = imu[np.argmax(stuck), 1:]
    _write_imu(seq, header, imu)
    _, m = _run(seq)
    assert m["segments"][0]["end_reason"] == "imu_frozen", m["segments"]
    freeze_s = (t0 + int(4.0e9)) * 1e-9  # declared within a second of the freeze
    assert freeze_s - 0.05 <= m["segments"][0]["end_t"] <= freeze_s + 1.0


class _FailingOnce:
    """An IncrementalFixedLagSmoother whose update applies and then raises GTSAM's
    indeterminant-system error once, as the real one does when its Cholesky loses a
    pivot (the failed smoother holds the update's factors, values and times)."""

    def __init__(self, real):
        self.real = real

    def update(self, *args):
        self.real.update(*args)
        raise RuntimeError(
            "\nIndeterminant linear system detected while working near variable"
            " 8646911284551352330 (Symbol: x10).\n"
        )

    def __getattr__(self, name):
        return getattr(self.real, name)


def test_failed_cholesky_is_solved_again_without_a_reset(mono_seq, monkeypatch):
    """iSAM2's Cholesky failing at one keyframe update (the euroc_s3 failure,
    injected): the window is solved again with QR, the next update returns to
    Cholesky, the run says so (`indeterminate_resolved`) and stays close to a run
    without the failure. Measured ATE: 3.2 mm without the failure, 4.5 mm solved
    again, 7.6 mm when the window is reset instead (the behaviour before)."""
    from backend.vio.smoother import VioSmoother

    _, m_clean = _run(mono_seq, "parallel_frontend=false")
    real_update = VioSmoother._update
    calls = {"n": 0}

    def update(self, delta):
        calls["n"] += 1
        if calls["n"] == 18:  # mid-run, the window full
            self.smoother = _FailingOnce(self.smoother)
        return real_update(self, delta)

    monkeypatch.setattr(VioSmoother, "_update", update)
    _, m = _run(mono_seq, "parallel_frontend=false")
    assert calls["n"] > 25
    assert m["recoveries"] == {"indeterminate_resolved": 1}, m["recoveries"]
    assert m["num_segments"] == 1
    assert m["ate"]["rmse_m"] < 1.8 * m_clean["ate"]["rmse_m"]
