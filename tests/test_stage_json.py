"""The typed results write today's JSON: metrics.json and comparison.json.

`tests/data/stage_json/` holds files written by the dict-building code of a53e09c,
before these records existed (a tiny run; one with covariance and calibration
refinement; a 6 s run with batch smoothing and a defined 1 m RPE; a static run whose
ATEs are undefined; the three comparisons: with ground truth, COLMAP as the
reference, COLMAP rejected by the gyro). Each is read into its record, strictly
(an unknown or a missing key fails), and written back: the text must be the same
byte for byte. The records are also built afresh here (a run, the three
comparisons) and must have the old files' layout. (On a53e09c's sequences the new
code's files equalled the old ones key for key and value for value, timings
aside: docs/log/2026-12-25-typed-stage-results.md.)
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from backend.baselines.compare_numbers import SfmNumbers, TruthNumbers
from backend.evaluation.records import from_json, optional, to_json
from backend.evaluation.run_metrics import RunMetrics
from frontend.datasets.atomic import json_text

DATA = Path(__file__).parent / "data" / "stage_json"

# metrics.json's keys at a53e09c with ground truth and smoother.covariance, in order
METRICS_KEYS = [
    "sequence", "sequence_path", "init_method", "lag_s", "num_frames",
    "num_keyframes", "num_landmarks", "tracked_frames", "dropped_frames",
    "frames_without_imu", "frontend_resets", "recoveries", "num_recoveries",
    "zupt_keyframes", "first_frame_t", "num_segments", "num_reinitializations",
    "startup_latency_s", "time_initializing_s", "time_lost_s", "frames_tracking",
    "frames_not_tracking", "segments", "camera_timing", "calibration", "timing",
    "pose_covariance", "ate", "ate_segments", "ate_posyaw", "rpe", "ate_keyframes",
]  # fmt: skip
COMPARISON_KEYS = {
    "gt": ["sequence", "vio", "colmap", "path_length_m",
           "run_time_ratio_colmap_over_vio", "point_clouds"],
    "colmap": ["sequence", "reference", "reference_note", "vio_vs_colmap", "vio",
               "colmap", "point_clouds"],
    "rejected": ["sequence", "reference", "reference_rejected", "reference_note",
                 "vio", "colmap"],
}  # fmt: skip


def layout(value: object, path: str = "") -> list[str]:
    """Every key path of a JSON value with the JSON kind of its value (list items
    by index)."""
    if isinstance(value, dict):
        return [p for k, v in value.items() for p in layout(v, f"{path}/{k}")]
    if isinstance(value, list):
        return [p for i, v in enumerate(value) for p in layout(v, f"{path}[{i}]")]
    kind = "number" if isinstance(value, (int, float)) else type(value).__name__
    return [f"{path}: {'bool' if isinstance(value, bool) else kind}"]


@pytest.mark.parametrize(
    "name",
    [
        "metrics.json",
        "metrics_covariance_calibration.json",
        "metrics_batch_rpe.json",
        "metrics_static_undefined.json",
    ],
)
def test_metrics_json_round_trips(name):
    text = (DATA / name).read_text()
    metrics = RunMetrics.from_json(json.loads(text))
    assert json_text(metrics.to_json()) == text


@pytest.mark.parametrize("case", ["gt", "colmap", "rejected"])
def test_comparison_json_round_trips(case):
    text = (DATA / f"comparison_{case}.json").read_text()
    data = json.loads(text)
    assert list(data) == COMPARISON_KEYS[case]
    record = from_json(TruthNumbers if case == "gt" else SfmNumbers, data)
    assert json_text(to_json(record)) == text


def test_the_old_files_cover_the_optional_keys():
    """The fixtures hold each layout the records know: covariance and calibration,
    batch and a defined RPE, undefined ATEs with their reasons."""
    full = json.loads((DATA / "metrics_covariance_calibration.json").read_text())
    assert list(full) == METRICS_KEYS
    assert "intrinsics" in full["calibration"]
    assert "covariance_ms_p50" in full["timing"]
    batch = json.loads((DATA / "metrics_batch_rpe.json").read_text())
    assert "batch" in batch["ate_keyframes"] and batch["rpe"]["1m"] is not None
    static = json.loads((DATA / "metrics_static_undefined.json").read_text())
    assert static["ate"]["rmse_m"] is None and static["ate"]["undefined_reason"]
    assert static["ate_posyaw"]["undefined_reason"]
    assert static["ate_segments"][0]["undefined_reason"]


def test_reading_is_strict():
    """A key the record does not know, or one it needs that is missing, fails: a
    layout drift cannot pass silently."""
    data = json.loads((DATA / "metrics.json").read_text())
    with pytest.raises(ValueError, match="unknown keys"):
        RunMetrics.from_json({**data, "extra": 1})
    del data["camera_timing"]
    with pytest.raises(ValueError, match="missing key 'camera_timing'"):
        RunMetrics.from_json(data)
    old = json.loads((DATA / "comparison_gt.json").read_text())
    old["colmap"]["gyro_check"]["bogus"] = 0.0
    with pytest.raises(ValueError, match="unknown keys"):
        from_json(TruthNumbers, old)


def test_experiment_metric_names_know_every_metrics_field():
    """`experiments.METRIC_KEYS` (what an experiment file may ask for) names every
    top-level field of `RunMetrics`, and the fixed second levels of its blocks."""
    from dataclasses import fields

    from backend.evaluation.run_metrics import AteMetrics, PoseCovarianceMetrics
    from backend.experiments.spec import METRIC_KEYS

    assert {f.name for f in fields(RunMetrics)} <= set(METRIC_KEYS)
    for key, record in (
        ("ate", AteMetrics), ("pose_covariance", PoseCovarianceMetrics)
    ):  # fmt: skip
        assert METRIC_KEYS[key] == {f.name for f in fields(record)}, key


def test_optional_fields_and_nan():
    """An optional field is left out while None; json_text's null for a non-finite
    float reads back as NaN."""
    from dataclasses import dataclass

    @dataclass(frozen=True, kw_only=True)
    class R:
        x: float
        why: str | None = optional()

    assert to_json(R(x=1.0)) == {"x": 1.0}
    assert to_json(R(x=1.0, why="w")) == {"x": 1.0, "why": "w"}
    back = from_json(R, json.loads(json_text(to_json(R(x=float("nan"))))))
    assert back.x != back.x


def test_a_fresh_run_writes_the_old_layout(tiny_seq, tmp_path):
    """metrics.json of a run made now (ground truth, covariance on) has the keys of
    the a53e09c file, in order (and `noise`, which came later), and reads back into
    its record."""
    from backend import run_sequence

    run = run_sequence(tiny_seq, overrides=["smoother.covariance=true"])
    run.write(tmp_path / "run")
    written = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert list(written) == [*METRICS_KEYS, "noise"]  # noise: added after a53e09c
    assert written == run.metrics.to_json()
    assert RunMetrics.from_json(written) == run.metrics
    old = json.loads((DATA / "metrics_covariance_calibration.json").read_text())
    for block in ("camera_timing", "timing", "pose_covariance", "ate", "ate_posyaw"):
        assert list(written[block]) == list(old[block]), block


@pytest.mark.parametrize("case", ["gt", "colmap", "rejected"])
def test_fresh_comparisons_write_the_old_layout(tiny_seq, tmp_path, case):
    """The three comparisons on synthetic run and SfM folders of the tiny sequence:
    the key paths and kinds of each comparison.json equal the a53e09c file's."""
    from backend import compare_runs

    from .synthetic_run import write_run, write_sfm

    seq_dir = tiny_seq
    if case != "gt":
        seq_dir = tmp_path / "no_gt"
        shutil.copytree(
            tiny_seq,
            seq_dir,
            ignore=shutil.ignore_patterns("state_groundtruth_estimate0"),
        )
    write_sfm(
        tiny_seq, tmp_path / "sfm", scale=0.5, turn_deg=30.0 * (case == "rejected")
    )
    write_run(tiny_seq, tmp_path / "run")
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    metrics["sequence_path"] = str(seq_dir)
    (tmp_path / "run" / "metrics.json").write_text(json.dumps(metrics))
    comparison = compare_runs(tmp_path / "run", tmp_path / "sfm")
    comparison.write(tmp_path / "report")
    written = json.loads((tmp_path / "report" / "comparison.json").read_text())
    old = json.loads((DATA / f"comparison_{case}.json").read_text())
    assert layout(written) == layout(old)
    assert written == comparison.numbers
