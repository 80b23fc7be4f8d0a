"""Runs that must keep their results: a metric that cannot be computed is null with
its reason (issue 42, "Reliability"), and what a run cannot use is refused up front."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from .conftest import cli, run_cli

STATIC = "static"


@pytest.fixture(scope="module")
def static_seq(tmp_path_factory) -> Path:
    """2 s of a tablet lying still, rendered (15 Hz, 320x240): every alignment of its
    trajectory is degenerate, whatever the estimator does."""
    out = tmp_path_factory.mktemp("static") / "seq"
    code, _, err = cli(
        [
            "simulate",
            str(out),
            "--preset",
            "tablet_static",
            "--set",
            "duration_s=2",
            "--set",
            "camera.rate_hz=15",
            "--set",
            "camera.render=true",
            "--set",
            "camera.width=320",
            "--set",
            "camera.height=240",
            "--set",
            "camera.intrinsics=[250, 250, 159.5, 119.5]",
        ],
        out.parent,
    )
    assert code == 0, err
    return out


def test_static_run_is_written_with_undefined_metrics(static_seq, tmp_path):
    """A run whose ground truth does not move: the run folder is written, the ATE
    (SE(3), 4-DoF, per segment, per keyframe estimate) is null with the reason in
    metrics.json and report.md, and an experiment over it collects the nulls.

    Fails before: `mobivio run` exits 2 with "se3 alignment is degenerate: the
    reference or the estimate does not move (static); use --align none" and writes
    no run folder (evo's Umeyama raises on a degenerate covariance rank; evo 1.38
    `evo/core/geometry.py` `umeyama_alignment`).
    """
    out = tmp_path / "run"
    result = run_cli("run", str(static_seq), "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "ATE undefined" in result.stdout
    m = json.loads((out / "metrics.json").read_text())
    assert (out / "trajectory.txt").is_file() and (out / "report.md").is_file()
    assert m["ate"]["rmse_m"] is None and m["ate"]["num_pairs"] == 0
    assert STATIC in m["ate"]["undefined_reason"]
    assert m["ate_posyaw"]["rmse_m"] is None
    assert "posyaw" in m["ate_posyaw"]["undefined_reason"]
    (seg,) = m["ate_segments"]
    assert seg["rmse_m"] is None and STATIC in seg["undefined_reason"]
    for kf in m["ate_keyframes"].values():
        assert kf["rmse_m"] is None and STATIC in kf["undefined_reason"]
    assert all(v is None for v in m["rpe"].values())
    report = (out / "report.md").read_text()
    assert "ATE undefined" in report and "does not move" in report
    # experiments read these keys (METRIC_KEYS): a null is an empty cell, not a
    # failed run
    exp = tmp_path / "exp.yaml"
    exp.write_text(
        f"name: static\nsequences:\n  - path: {static_seq}\n"
        "grid:\n  smoother.lag_s: [3]\n"
        "metrics: [ate.rmse_m, ate.undefined_reason, num_keyframes]\n"
        "plots:\n  - {x: smoother.lag_s, y: ate.rmse_m}\n"
    )
    result = run_cli("experiment", str(exp), "--out", str(tmp_path / "exp"))
    assert result.returncode == 0, result.stderr
    with open(tmp_path / "exp" / "results.csv") as f:
        (row,) = list(csv.DictReader(f))
    assert row["status"] == "done" and row["ate.rmse_m"] == ""
    assert STATIC in row["ate.undefined_reason"]


def test_lost_static_start_keeps_the_run(tmp_path):
    """The issue's case: a 4 s tablet sequence at 15 Hz run with a 1 s window. It
    loses track at 0.94 s, still inside its static start (segment 0: ground-truth
    path 1e-13 m), re-initializes, and the run used to exit 2 on that segment's
    degenerate ATE with no run folder. Now the folder is written and each segment's
    ATE is a number or null with its reason (measured: segment 0 null, static;
    segment 1 1.8 mm; overall 1.7 mm).

    Whether the 1 s window still loses track here is the estimator's business; the
    test only needs the run written and every segment accounted for.
    """
    seq, out = tmp_path / "seq", tmp_path / "run"
    sim = [
        "simulate",
        str(seq),
        "--preset",
        "tablet",
        "--set",
        "duration_s=4",
        "--set",
        "camera.rate_hz=15",
    ]
    code, _, err = cli(sim, tmp_path)
    assert code == 0, err
    result = run_cli("run", str(seq), "--out", str(out), "--set", "smoother.lag_s=1")
    assert result.returncode == 0, result.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert len(m["ate_segments"]) == m["num_segments"]
    for seg in m["ate_segments"]:
        if seg["rmse_m"] is None:
            assert seg["undefined_reason"], seg
        else:
            assert seg["rmse_m"] < 0.01, seg  # measured 1.8 mm
    assert m["ate"]["rmse_m"] < 0.01  # measured 1.7 mm


@pytest.mark.parametrize("via", ["run", "experiment"])
def test_imu_only_sequence_is_refused_in_one_line(via, tmp_path):
    """A sequence with IMU and ground truth but no cam0 (what `mobivio import
    --imu-only` writes): `mobivio run` says in one line that the VIO needs a camera
    (exit 2), before the estimator starts, and writes nothing. The bag is written by
    the project's own `BagWriter` (rosbags).

    Fails before: `IndexError: tuple index out of range` (estimator.py,
    `seq.cameras[0]`), a traceback.
    """
    from .test_formats_in_bad import bag

    src = bag(tmp_path, pose_topics=("/groundtruth/pose",))
    seq = tmp_path / "imu_only"
    code, _, err = cli(["import", str(src), str(seq), "--imu-only"], tmp_path)
    assert code == 0, err
    assert not (seq / "mav0" / "cam0").exists()
    out = tmp_path / "out"
    if via == "run":
        argv = ["run", str(seq), "--out", str(out), "--set", "noise.device=asus_tf201"]
    else:
        exp = tmp_path / "exp.yaml"
        exp.write_text(
            f"name: x\nsequences:\n  - path: {seq}\n"
            "base: {noise: {device: asus_tf201}}\nmetrics: [ate.rmse_m]\n"
        )
        argv = ["experiment", str(exp), "--out", str(out)]
    result = run_cli(*argv)
    assert "Traceback" not in result.stderr, result.stderr
    errors = [ln for ln in result.stderr.splitlines() if ": error: " in ln]
    if via == "run":
        assert result.returncode == 2, result.stderr
        assert len(errors) == 1, result.stderr
        assert str(seq) in errors[0] and "needs a camera" in errors[0], errors[0]
        assert not out.exists()
    else:  # the experiment records the failed run with the same one line
        assert result.returncode == 1, result.stderr
        assert "needs a camera" in result.stderr, result.stderr
        assert '"error": "InputError' in _errors(out)


def _errors(out: Path) -> str:
    return "".join(p.read_text() for p in out.glob("**/error.json"))
