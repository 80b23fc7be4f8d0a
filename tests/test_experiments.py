import csv
import os
import signal
import subprocess
import sys
import time

import pytest

from backend.experiments.spec import load_experiment
from frontend.errors import InputError

from .conftest import ROOT, run_cli

TINY_SIM = (
    "{duration_s: 2.0, camera.rate_hz: 15, motion.handheld.static_start_s: 0.5,"
    " scene.num_boxes: 4}"
)
TIMING = ("timing.real_time_factor",)


def write_grid(
    path, seeds=(0, 1), grid="smoother.lag_s: [1, 2, 4]\n  noise.inflation: [1, 3]"
):
    seqs = "\n".join(
        f"  - simulate: {{preset: tablet, seed: {s}, set: {TINY_SIM}}}" for s in seeds
    )
    # base: detect the 0.5 s of rest (static start, bit-repeatable). A moving start on
    # these 2 s clips is borderline for the alignment, and last-bit differences between
    # processes (OpenCV SIMD, GTSAM's threads) could flip its accept decision.
    path.write_text(
        f"name: tiny\nsequences:\n{seqs}\nbase: {{init: {{window_s: 0.4}}}}\n"
        f"grid:\n  {grid}\n"
        "metrics: [ate.rmse_m, num_keyframes, timing.real_time_factor]\n"
    )
    return path


def table(out):
    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    return sorted(
        ({k: v for k, v in r.items() if k not in TIMING} for r in rows),
        key=lambda r: r["run_id"],
    )


def assert_same_tables(a: list[dict], b: list[dict]) -> None:
    """Equal, numbers to 1e-9 relative: GTSAM's multithreaded (TBB) sums in the
    moving-start bundle adjustment vary in their last bits from run to run."""
    assert [r.keys() for r in a] == [r.keys() for r in b]
    for ra, rb in zip(a, b, strict=True):
        for k in ra:
            try:
                x, y = float(ra[k]), float(rb[k])
            except ValueError:
                assert ra[k] == rb[k], (k, ra, rb)
                continue
            assert x == pytest.approx(y, rel=1e-9, abs=1e-15), (k, ra, rb)


@pytest.mark.parametrize(
    "text, message",
    [
        ("name: x\nsequence: []\n", "unknown key 'sequence'"),
        (
            "sequences:\n  - simulate: {preset: tablet}\ngrid:\n  smoother.lagg_s:"
            " [1]\n",
            "unknown key 'lagg_s'",
        ),
        ("sequences:\n  - path: nowhere\n", "not a sequence folder"),
        ("sequences:\n  - simulate: {preset: tablett}\n", "tablett"),
        (
            "sequences:\n  - simulate: {preset: tablet}\ngrid:\n  noise.inflation: 3\n",
            "non-empty list",
        ),
    ],
)
def test_malformed_experiment_rejected_before_running(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(InputError, match=message):
        load_experiment(path)
    result = run_cli("experiment", str(path), "--out", str(tmp_path / "out"))
    assert (
        result.returncode == 2
        and "bad.yaml" in result.stderr
        and message in result.stderr
    )
    assert not (tmp_path / "out").exists()


def test_grid_runs_and_refuses_to_rerun(tmp_path):
    """Every grid combination runs once per sequence, the table and figures appear,
    and a second run into the same folder needs --resume. (The Ray executor is
    checked against this local executor in tests/test_ray_cluster.py.)"""
    exp = write_grid(
        tmp_path / "grid.yaml",
        seeds=(0, 1),
        grid="smoother.lag_s: [1, 3]\n  noise.inflation: [1, 3]",
    )
    local = run_cli(
        "experiment", str(exp), "--out", str(tmp_path / "local"), "--jobs", "2"
    )
    assert local.returncode == 0, local.stderr
    rows = table(tmp_path / "local")
    assert len(rows) == 8 and all(r["status"] == "done" for r in rows)
    combos = {(r["sequence"], r["smoother.lag_s"], r["noise.inflation"]) for r in rows}
    assert len(combos) == 8
    assert (tmp_path / "local" / "results.md").is_file() and (
        tmp_path / "local" / "metadata.json"
    ).is_file()
    assert list((tmp_path / "local" / "figures").glob("*.png"))
    again = run_cli("experiment", str(exp), "--out", str(tmp_path / "local"))
    assert again.returncode == 2 and "--resume" in again.stderr


def test_kill_and_resume(tmp_path):
    exp = write_grid(
        tmp_path / "grid.yaml", seeds=(0,), grid="smoother.lag_s: [1, 2, 3, 4]"
    )
    out = tmp_path / "out"
    cmd = [
        sys.executable,
        "-m",
        "backend.cli",
        "experiment",
        str(exp),
        "--out",
        str(out),
    ]
    proc = subprocess.Popen(
        cmd,
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.time() + 300
    while time.time() < deadline and len(list(out.glob("runs/*/result.json"))) < 1:
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)  # a real kill, mid-grid
    proc.wait()
    finished = {
        p.parent.name: p.stat().st_mtime_ns for p in out.glob("runs/*/result.json")
    }
    assert 1 <= len(finished) < 4
    result = run_cli("experiment", str(exp), "--out", str(out), "--resume")
    assert result.returncode == 0, result.stderr
    rows = table(out)
    assert len(rows) == 4 and all(r["status"] == "done" for r in rows)
    for run_id, mtime in finished.items():  # finished runs were not redone
        assert (out / "runs" / run_id / "result.json").stat().st_mtime_ns == mtime
    assert not list(out.glob("runs/.*tmp*"))


@pytest.mark.parametrize("name", ["window_length", "noise_model", "vio_vs_colmap"])
def test_shipped_experiments_validate_and_run_quick(name, tmp_path):
    path = ROOT / "configs" / "experiments" / f"{name}.yaml"
    full = load_experiment(path)
    quick = load_experiment(path, quick=True)
    assert len(full.runs) > len(quick.runs) or len(full.sequences) > len(
        quick.sequences
    )
    result = run_cli(
        "experiment", str(path), "--quick", "--out", str(tmp_path / name), "--jobs", "2"
    )
    assert result.returncode == 0, result.stderr
    rows = table(tmp_path / name)
    assert rows and all(r["status"] == "done" for r in rows)
    assert list((tmp_path / name / "figures").glob("*.png"))
