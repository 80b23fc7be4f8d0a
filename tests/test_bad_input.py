"""A corpus of bad (and borderline) inputs over every command, run in-process.

Each case either succeeds (and its output is checked) or ends with exactly one line
`mobivio CMD: error: ...` naming the file or field, exit code 2, no traceback, and
nothing new on disk. The inputs are built here from one tiny simulated sequence
(2 s, 320x240), the shared real data and small generated files.

Verified by disabling each check once: without `checked_name` on labels a
`label: ../../evil` simulates outside the experiment (exp-label-dotdot fails), without
the bottom-row check a T_BS ending [0 0 1 1] loads (tbs-bottom-row exits 0), without
the range table `smoother.lag_s=-1` starts a run (lag-negative fails).
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from .conftest import cli, shared

BOMB = "\n".join(
    ["a0: &a0 {x: 1, y: 2}"]
    + [
        f"a{i}: &a{i} {{" + ", ".join(f"k{j}: *a{i - 1}" for j in range(9)) + "}"
        for i in range(1, 10)
    ]
    + ["smoother: *a9"]
)


def copy_seq(src: Path, dst: Path) -> Path:
    """A copy whose files can be edited; image folders are symlinked (read only)."""
    for path in src.rglob("*"):
        rel = path.relative_to(src)
        if path.is_dir():
            if path.name == "data" and path.parent.name.startswith("cam"):
                (dst / rel).parent.mkdir(parents=True, exist_ok=True)
                (dst / rel).symlink_to(path)
            continue
        if any(
            p.name == "data" and p.parent.name.startswith("cam") for p in rel.parents
        ):
            continue
        (dst / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, dst / rel)
    return dst


def edit(path: Path, fn: Callable[[str], str]) -> None:
    path.write_text(fn(path.read_text()))


def rows(path: Path, fn: Callable[[list[str]], list[str]]) -> None:
    lines = path.read_text().splitlines()
    head = [ln for ln in lines if ln.startswith("#")]
    data = [ln for ln in lines if not ln.startswith("#")]
    path.write_text("\n".join(head + fn(data)) + "\n")


def set_col(col: int, value: str, row: int | None = None):
    def fn(data: list[str]) -> list[str]:
        out = []
        for i, ln in enumerate(data):
            f = ln.split(",")
            if row is None or i == row:
                f[col] = value
            out.append(",".join(f))
        return out

    return fn


IMU = "mav0/imu0/data.csv"
GT = "mav0/state_groundtruth_estimate0/data.csv"
CAM = "mav0/cam0/sensor.yaml"
CAMCSV = "mav0/cam0/data.csv"
STATIC_LOG = "imu_static/mpu6050/static_100s_100Hz.csv"


@dataclass(frozen=True)
class Case:
    id: str
    build: Callable[[Path, Path], list[str]]  # (tiny sequence, case folder) -> argv
    expect: str | None  # substring of the one-line error; None: must succeed


def seq_case(id_: str, mutate: Callable[[Path], None], expect: str, cmd="info"):
    """A mutated copy of the tiny sequence given to `cmd` (info loads and checks)."""

    def build(src: Path, d: Path) -> list[str]:
        seq = copy_seq(src, d / "seq")
        mutate(seq)
        if cmd == "run":
            return ["run", str(seq), "--out", str(d / "out")]
        return [cmd, str(seq)]

    return Case(id_, build, expect)


def run_set(id_: str, expect: str, *sets: str) -> Case:
    def build(src: Path, d: Path) -> list[str]:
        args = ["run", str(src), "--out", str(d / "out")]
        for s in sets:
            args += ["--set", s]
        return args

    return Case(id_, build, expect)


def sim_set(id_: str, expect: str, *args: str) -> Case:
    return Case(id_, lambda src, d: ["simulate", str(d / "out"), *args], expect)


def with_file(name: str, text: str | bytes, argv: Callable[[Path, Path, Path], list]):
    def build(src: Path, d: Path) -> list[str]:
        f = d / name
        if isinstance(text, bytes):
            f.write_bytes(text)
        else:
            f.write_text(text)
        return [str(a) for a in argv(src, d, f)]

    return build


def experiment(id_: str, text: str, expect: str, *extra: str) -> Case:
    def argv(src, d, f):
        return ["experiment", f, "--out", d / "out", *extra]

    return Case(id_, with_file("exp.yaml", text.replace("SEQ", "{SEQ}"), argv), expect)


def tum_of(src: Path, path: Path, fn=None) -> Path:
    """The tiny sequence's ground truth as a TUM file (optionally edited)."""
    data = np.loadtxt(src / GT, delimiter=",", comments="#")
    t = data[:, 0] * 1e-9
    rows_ = np.column_stack([t, data[:, 1:4], data[:, [5, 6, 7, 4]]])
    if fn is not None:
        rows_ = fn(rows_)
    np.savetxt(path, rows_, fmt="%.9f")
    return path


def eval_case(id_: str, expect: str | None, fn=None, *extra: str) -> Case:
    def build(src: Path, d: Path) -> list[str]:
        est = tum_of(src, d / "est.txt", fn)
        return ["eval", str(src / GT), str(est), *extra]

    return Case(id_, build, expect)


def log_case(id_: str, content: bytes | None, expect: str, *extra: str) -> Case:
    def build(src: Path, d: Path) -> list[str]:
        if content is None:
            log = shared(STATIC_LOG)  # skips, or fails under CI=true
        else:
            log = d / "log.csv.gz"
            log.write_bytes(content)
        return ["imu", "characterize", str(log), "--out", str(d / "out"), *extra]

    return Case(id_, build, expect)


def _gz_truncated() -> bytes:
    import gzip

    text = "".join(f"{i * 10**7},0,0,0,0,0,9.81\n" for i in range(2000))
    return gzip.compress(text.encode())[:300]


def _remove_device(seq: Path) -> None:
    (seq / "device.yaml").unlink()


def _cam_edit(old: str, new: str) -> Callable[[Path], None]:
    """Replace `old` by `new` in cam0/sensor.yaml (which must hold `old`)."""

    def mutate(q: Path) -> None:
        text = (q / CAM).read_text()
        assert old in text, old
        (q / CAM).write_text(text.replace(old, new))

    return mutate


CASES: list[Case] = [
    # --- sequence folders, checked at load (`info` loads like `run` does)
    Case("missing-folder", lambda s, d: ["info", str(d / "nope")], "not found"),
    seq_case("no-imu0", lambda q: shutil.rmtree(q / "mav0/imu0"), "mav0/imu0"),
    seq_case(
        "imu-binary", lambda q: (q / IMU).write_bytes(b"\x00\xff" * 99), "data.csv"
    ),
    seq_case(
        "imu-short-row", lambda q: rows(q / IMU, lambda r: r[:5] + ["1,2"]), "line"
    ),
    seq_case("imu-nan", lambda q: rows(q / IMU, set_col(4, "nan", 3)), "NaN"),
    seq_case("imu-1e300", lambda q: rows(q / IMU, set_col(4, "1e300", 3)), "accel"),
    seq_case("imu-inf", lambda q: rows(q / IMU, set_col(1, "inf", 3)), "infinite"),
    seq_case(
        "imu-negative-t",
        lambda q: rows(q / IMU, lambda r: ["-5" + r[0][r[0].index(",") :]] + r[1:]),
        "negative",
    ),
    seq_case(
        "imu-unsorted",
        lambda q: rows(q / IMU, lambda r: [r[1], r[0], *r[2:]]),
        "not increasing",
    ),
    seq_case("imu-one-sample", lambda q: rows(q / IMU, lambda r: r[:1]), "1 sample"),
    seq_case(
        "imu-after-images",
        lambda q: rows(
            q / IMU,
            lambda r: [
                str(int(x.split(",")[0]) + 10**10) + x[x.index(",") :] for x in r
            ],
        ),
        "covers 0",
    ),
    seq_case(
        "imu-all-zero",
        lambda q: rows(
            q / IMU, lambda r: [x.split(",")[0] + ",0,0,0,0,0,0" for x in r]
        ),
        "zero",
    ),
    seq_case("imu-empty", lambda q: rows(q / IMU, lambda r: []), "no data rows"),
    seq_case(
        "tbs-bottom-row",
        lambda q: edit(q / CAM, lambda t: t.replace("0, 0, 0, 1]", "0, 0, 1, 1]")),
        "bottom row",
    ),
    seq_case(
        "tbs-nan",
        lambda q: edit(q / CAM, lambda t: t.replace("data: [1,", "data: [.nan,")),
        "T_BS",
    ),
    seq_case(
        "tbs-15-numbers",
        lambda q: edit(q / CAM, lambda t: t.replace("data: [1, ", "data: [")),
        "16 numbers",
    ),
    seq_case(
        "tbs-not-rotation",
        lambda q: edit(q / CAM, lambda t: t.replace("data: [1, ", "data: [2, ")),
        "rotation",
    ),
    seq_case(
        "resolution-wrong",
        lambda q: edit(q / CAM, lambda t: t.replace("[320, 240]", "[640, 480]")),
        "resolution",
    ),
    seq_case(
        "intrinsics-nan",
        lambda q: edit(
            q / CAM, lambda t: t.replace("intrinsics: [250", "intrinsics: [.nan")
        ),
        "finite",
    ),
    seq_case(
        "focal-negative",
        lambda q: edit(
            q / CAM, lambda t: t.replace("intrinsics: [250", "intrinsics: [-250")
        ),
        "focal",
    ),
    seq_case(
        "no-intrinsics",
        lambda q: edit(q / CAM, lambda t: t.replace("intrinsics:", "intrinsix:")),
        "intrinsics",
    ),
    seq_case("sensor-yaml-bomb", lambda q: (q / CAM).write_text(BOMB), "aliases"),
    seq_case(
        "sensor-yaml-binary",
        lambda q: (q / CAM).write_bytes(b"\x89PNG\x00\xff\xfe"),
        "sensor.yaml",
    ),
    seq_case(
        "sensor-yaml-broken",
        lambda q: edit(q / CAM, lambda t: t + "\nresolution: [1, 2\n"),
        "line",
    ),
    seq_case(
        "image-name-dotdot",
        lambda q: rows(
            q / CAMCSV, lambda r: [r[0].split(",")[0] + ",../../evil.png", *r[1:]]
        ),
        "line",
    ),
    seq_case(
        "image-name-absolute",
        lambda q: rows(
            q / CAMCSV, lambda r: [r[0].split(",")[0] + ",/etc/passwd", *r[1:]]
        ),
        "plain",
    ),
    seq_case(
        "image-csv-3-columns",
        lambda q: rows(q / CAMCSV, lambda r: [r[0] + ",x", *r[1:]]),
        "timestamp_ns,filename",
    ),
    seq_case(
        "gt-zero-quaternion",
        lambda q: rows(
            q / GT,
            set_col(4, "0", 2)
            if False
            else (
                lambda r: [
                    ",".join(
                        f if not 4 <= i <= 7 else "0"
                        for i, f in enumerate(x.split(","))
                    )
                    if k == 2
                    else x
                    for k, x in enumerate(r)
                ]
            ),
        ),
        "quaternion",
    ),
    seq_case(
        "gt-5-columns",
        lambda q: rows(q / GT, lambda r: [",".join(x.split(",")[:5]) for x in r]),
        "columns",
    ),
    seq_case("gt-nan", lambda q: rows(q / GT, set_col(2, "nan", 4)), "NaN"),
    # --- run: configuration
    run_set("lag-negative", "lag_s", "smoother.lag_s=-1"),
    run_set("lag-nan", "lag_s", "smoother.lag_s=.nan"),
    run_set("lag-string", "lag_s", "smoother.lag_s=abc"),
    run_set("block-size-0", "block_size", "frontend.detector.block_size=0"),
    run_set(
        "max-features-1e12",
        "max_features",
        "frontend.detector.max_features=1000000000000",
    ),
    run_set(
        "max-features-float", "max_features", "frontend.detector.max_features=1.0e12"
    ),
    run_set("set-conflict", "smoother", "smoother=3", "smoother.lag_s=1"),
    run_set("set-conflict-reversed", "smoother", "smoother.lag_s=1", "smoother=3"),
    run_set("set-unknown-key", "smootherr", "smootherr.lag_s=1"),
    run_set("set-no-equals", "KEY=VALUE", "smoother.lag_s"),
    run_set("set-empty-part", "empty part", "smoother..lag_s=1"),
    run_set("set-bomb-value", "not valid YAML", "smoother.lag_s=[1, 2"),
    run_set("unknown-device", "device", "noise.device=no_such_device"),
    run_set("inflation-zero", "inflation", "noise.inflation=0"),
    run_set(
        "min-over-max",
        "min_interval_s",
        "frontend.keyframes.min_interval_s=2",
        "frontend.keyframes.max_interval_s=1",
    ),
    run_set("confidence-1", "confidence", "frontend.outliers.confidence=1"),
    run_set("start-after-end", "start_s", "start_s=100"),
    Case(
        "config-bomb",
        with_file(
            "c.yaml",
            BOMB,
            lambda s, d, f: ["run", s, "--config", f, "--out", d / "out"],
        ),
        "aliases",
    ),
    Case(
        "config-binary",
        with_file(
            "c.yaml",
            b"\x00\x01\xff" * 50,
            lambda s, d, f: ["run", s, "--config", f, "--out", d / "out"],
        ),
        "c.yaml",
    ),
    Case(
        "config-list",
        with_file(
            "c.yaml",
            "- 1\n- 2\n",
            lambda s, d, f: ["run", s, "--config", f, "--out", d / "out"],
        ),
        "mapping",
    ),
    Case(
        "config-missing",
        lambda s, d: [
            "run",
            str(s),
            "--config",
            str(d / "no.yaml"),
            "--out",
            str(d / "out"),
        ],
        "not found",
    ),
    Case(
        "config-multiline-error",
        with_file(
            "c.yaml",
            "smoother:\n  lag_s: [1,\n",
            lambda s, d, f: ["run", s, "--config", f, "--out", d / "out"],
        ),
        "line",
    ),
    seq_case(
        "imu-sensor-yaml-noise-text",
        lambda q: (
            _remove_device(q),
            edit(
                q / "mav0/imu0/sensor.yaml",
                lambda t: t.replace(
                    "gyroscope_noise_density: ", "gyroscope_noise_density: abc #"
                ),
            ),
        )[-1],
        "gyroscope_noise_density",
        cmd="run",
    ),
    seq_case(
        "imu-sensor-yaml-noise-missing",
        lambda q: (
            _remove_device(q),
            edit(
                q / "mav0/imu0/sensor.yaml",
                lambda t: t.replace("gyroscope_random_walk", "gyro_rw"),
            ),
        )[-1],
        "gyroscope_random_walk",
        cmd="run",
    ),
    seq_case(
        "run-resolution-wrong",
        lambda q: edit(q / CAM, lambda t: t.replace("[320, 240]", "[640, 480]")),
        "resolution",
        cmd="run",
    ),
    Case(
        "run-same-names",
        lambda s, d: [
            "run",
            str(s),
            str(copy_seq(s, d / "x" / s.name)),
            "--out",
            str(d / "out"),
        ],
        "same name",
    ),
    Case(
        "run-second-bad",
        lambda s, d: ["run", str(s), str(d / "nope"), "--out", str(d / "out")],
        "not found",
    ),
    # --- simulate
    sim_set("sim-duration-negative", "duration_s", "--set", "duration_s=-4"),
    sim_set("sim-rate-zero", "rate_hz", "--set", "camera.rate_hz=0"),
    sim_set("sim-seed-negative", "seed", "--seed", "-1"),
    sim_set("sim-imu-rate-nan", "rate_hz", "--set", "imu.rate_hz=.nan"),
    sim_set("sim-width-huge", "width", "--set", "camera.width=100000"),
    sim_set("sim-ambient", "ambient", "--set", "scene.ambient=2"),
    sim_set("sim-unknown-key", "durationn_s", "--set", "durationn_s=3"),
    sim_set("sim-unknown-preset", "preset", "--preset", "no_such_preset"),
    sim_set("sim-conflict", "motion", "--set", "motion=3", "--set", "motion.start_s=1"),
    Case(
        "sim-config-bomb",
        with_file(
            "c.yaml",
            BOMB.replace("smoother", "scene"),
            lambda s, d, f: ["simulate", d / "out", "--config", f],
        ),
        "aliases",
    ),
    Case("sim-out-exists", lambda s, d: ["simulate", str(s)], "already exists"),
    # --- eval
    eval_case("eval-identity", None),
    eval_case(
        "eval-no-overlap",
        "no time stamps match",
        lambda r: np.column_stack([r[:, 0] + 1e4, r[:, 1:]]),
    ),
    eval_case(
        "eval-static",
        "static",
        lambda r: np.column_stack([r[:, :1], np.zeros_like(r[:, 1:4]), r[:, 4:]]),
    ),
    eval_case(
        "eval-zero-quaternion",
        "quaternion",
        lambda r: np.where(
            np.arange(len(r))[:, None] == 3, np.r_[r[3, :4], 0, 0, 0, 0], r
        ),
    ),
    eval_case("eval-delta-negative", "--delta", None, "--delta", "-1"),
    eval_case("eval-delta-zero", "--delta", None, "--delta", "0"),
    eval_case("eval-max-diff-negative", "--max-diff", None, "--max-diff", "-1"),
    Case(
        "eval-missing",
        lambda s, d: ["eval", str(d / "gt.txt"), str(d / "est.txt")],
        "not found",
    ),
    # --- imu characterize
    log_case("log-gz-binary", b"\x1f\x8b\x08\x00garbage" * 10, "log.csv.gz"),
    log_case("log-gz-truncated", _gz_truncated(), "log.csv.gz"),
    log_case("log-block-size-0", None, "block_size", "--set", "block_size=0"),
    log_case("log-rate-zero", None, "--rate", "--rate", "0"),
    log_case("log-lsb-negative", None, "--accel-lsb-per-g", "--accel-lsb-per-g", "-1"),
    Case(
        "log-missing",
        lambda s, d: [
            "imu",
            "characterize",
            str(d / "no.csv"),
            "--out",
            str(d / "out"),
        ],
        "not found",
    ),
    # --- track, sfm, compare
    Case(
        "track-bad-window",
        lambda s, d: [
            "track",
            str(s),
            "--out",
            str(d / "out"),
            "--set",
            "klt.window_px=1",
        ],
        "window_px",
    ),
    Case(
        "track-missing",
        lambda s, d: ["track", str(d / "nope"), "--out", str(d / "out")],
        "not found",
    ),
    Case(
        "sfm-camera-5",
        lambda s, d: ["sfm", str(s), "--out", str(d / "out"), "--set", "camera=5"],
        "camera",
    ),
    Case(
        "sfm-missing",
        lambda s, d: ["sfm", str(d / "nope"), "--out", str(d / "out")],
        "not found",
    ),
    Case(
        "compare-missing",
        lambda s, d: ["compare", str(d / "a"), str(d / "b"), "--out", str(d / "out")],
        "a",
    ),
    # --- experiment: names from the file stay inside the output folder
    experiment(
        "exp-name-dotdot",
        "name: ../../evil\nsequences: [{path: SEQ}]\n",
        "name",
        "--overwrite",
    ),
    Case(
        "exp-name-absolute",
        with_file(
            "exp.yaml",
            "name: /tmp/evil\nsequences: [{path: SEQ}]\n",
            lambda s, d, f: ["experiment", f],
        ),
        "name",
    ),
    experiment(
        "exp-label-dotdot",
        "sequences: [{simulate: {preset: tablet}, label: ../../evil}]\n",
        "label",
    ),
    experiment(
        "exp-label-slash",
        "sequences: [{simulate: {preset: tablet}, label: a/b}]\n",
        "label",
    ),
    experiment(
        "exp-label-absolute",
        "sequences: [{simulate: {preset: tablet}, label: /tmp/x}]\n",
        "label",
    ),
    experiment(
        "exp-sim-set-unknown",
        "sequences: [{simulate: {preset: tablet, set: {durationn_s: 2}}}]\n",
        "durationn_s",
    ),
    experiment(
        "exp-sim-set-range",
        "sequences: [{simulate: {preset: tablet, set: {duration_s: -1}}}]\n",
        "duration_s",
    ),
    experiment(
        "exp-sim-seed", "sequences: [{simulate: {preset: tablet, seed: -1}}]\n", "seed"
    ),
    experiment(
        "exp-metric-unknown",
        "sequences: [{simulate: {preset: tablet}}]\nmetrics: [ate.rmse]\n",
        "ate.rmse",
    ),
    experiment(
        "exp-metric-path",
        "sequences: [{simulate: {preset: tablet}}]\nmetrics: [rpe.1m/../../x]\n",
        "dotted name",
    ),
    experiment(
        "exp-metric-root",
        "sequences: [{simulate: {preset: tablet}}]\nmetrics: [atee.rmse_m]\n",
        "atee",
    ),
    experiment(
        "exp-grid-range",
        "sequences: [{simulate: {preset: tablet}}]\ngrid: {smoother.lag_s: [1, -1]}\n",
        "lag_s",
    ),
    experiment("exp-bomb", BOMB.replace("smoother", "base"), "aliases"),
    experiment(
        "exp-jobs-0",
        "sequences: [{simulate: {preset: tablet}}]\n",
        "--jobs",
        "--jobs",
        "0",
    ),
    experiment("exp-not-mapping", "- 1\n", "mapping"),
    Case("exp-resume-other", lambda s, d: _resume_other(d), "holds experiment 'other'"),
    experiment(
        "exp-resume-and-overwrite",
        "sequences: [{simulate: {preset: tablet}}]\n",
        "choose one",
        "--resume",
        "--overwrite",
    ),
    experiment(
        "exp-address-local",
        "sequences: [{simulate: {preset: tablet}}]\n",
        "only with --executor ray",
        "--address",
        "127.0.0.1:6379",
    ),
    Case(
        "compare-sfm-set-unknown",  # refused before the VIO runs (nothing written)
        lambda s, d: [
            "compare",
            str(s),
            "--out",
            str(d / "out"),
            "--sfm-set",
            "nosuch=1",
        ],
        "--sfm-set: unknown key 'nosuch'",
    ),  # fmt: skip
    sim_set(
        "sim-file-no-path", "trajectory_path is not set", "--set", "motion.source=file"
    ),  # fmt: skip
    # --- paths written in files stay inside the file's folder
    experiment("exp-path-dotdot", "sequences: [{path: ../../x}]\n", "leads outside"),
    experiment(
        "exp-preset-dotdot",
        "sequences: [{simulate: {preset: ../../../../etc/hostname}}]\n",
        "simulate.preset '../../../../etc/hostname' leads outside",
    ),
    Case(
        "sim-config-trajectory-dotdot",
        with_file(
            "sim.yaml",
            "motion: {source: file, trajectory_path: ../../../etc/hostname}\n",
            lambda src, d, f: ["simulate", d / "out", "--config", f],
        ),
        "motion.trajectory_path '../../../etc/hostname' leads outside",
    ),
    Case(
        "sim-config-device-dotdot",
        with_file(
            "sim.yaml",
            "imu: {device: ../dev.yaml}\n",
            lambda src, d, f: ["simulate", d / "out", "--config", f],
        ),
        "imu.device '../dev.yaml' leads outside",
    ),
    # --- outputs that are, or hold, the input (--overwrite would delete it)
    Case("out-is-input", lambda s, d: _onto_input(s, d, "run", "seq"), "is the input"),
    Case("out-holds-input", lambda s, d: _onto_input(s, d, "run", "."), "holds the"),
    Case("track-onto-input", lambda s, d: _onto_input(s, d, "track", "seq"), "is the"),
    Case(
        "out-unwritable",
        lambda s, d: ["run", str(s), "--out", "/proc/mobivio-out"],
        "cannot write there",
    ),
    Case(
        "export-noise-unwritable",
        lambda s, d: [
            "export-noise",
            "asus_tf201",
            "/proc/x.yaml",
            "--format",
            "kalibr",
        ],
        "cannot write there",
    ),  # fmt: skip
    Case(
        "eval-json-onto-input",
        lambda s, d: [
            "eval",
            str(s / GT),
            str(tum_of(s, d / "e.txt")),
            "--json",
            str(d / "e.txt"),
        ],
        "would replace the input",
    ),  # fmt: skip
    Case(
        "eval-json-in-run-folder",
        lambda s, d: _json_into(s, d, "metrics.json"),
        "would replace a file of",
    ),
    Case(
        "eval-json-again-in-run-folder",  # an earlier result is replaced: allowed
        lambda s, d: _json_into(s, d, "ate.json"),
        None,
    ),
    Case(
        "export-onto-run-file",
        lambda s, d: _export_onto_run_file(s, d),
        "would replace a file of",
    ),
    Case(
        "export-noise-folder",
        lambda s, d: ["export-noise", str(d), str(d / "x.yaml"), "--format", "kalibr"],
        "is a folder; give a devices YAML file",
    ),
    Case(
        "export-noise-onto-device",
        lambda s, d: [
            "export-noise",
            str(_device_copy(d)),
            str(_device_copy(d)),
            "--format",
            "kalibr",
            "--overwrite",
        ],
        "would replace the input",
    ),  # fmt: skip
    Case(
        "eval-json-folder",
        lambda s, d: [
            "eval",
            str(s / GT),
            str(tum_of(s, d / "e.txt")),
            "--json",
            str(d),
        ],
        "is a folder",
    ),  # fmt: skip
    Case(
        "compare-set-with-run-dirs",
        lambda s, d: ["compare", str(d), str(d), "--set", "smoother.lag_s=5"],
        "only used when compare runs",
    ),
    # --- simulator lists of the wrong length or order
    sim_set("sim-intrinsics-short", "takes 4", "--set", "camera.intrinsics=[500,500]"),
    sim_set("sim-center-short", "takes 3", "--set", "motion.handheld.center_m=[0,0]"),
    sim_set(
        "sim-frequencies-reversed",
        "decreases",
        "--set",
        "motion.handheld.frequency_range_hz=[0.5,0.1]",
    ),
    # --- imu consistency numbers
    Case(
        "consistency-windows-nan",
        lambda s, d: [
            "imu",
            "consistency",
            str(s),
            "--windows",
            "nan",
            "--out",
            str(d / "out"),
        ],
        "finite and > 0",
    ),  # fmt: skip
    Case(
        "consistency-spacing-0",
        lambda s, d: [
            "imu",
            "consistency",
            str(s),
            "--set",
            "consistency.spacing_s=0",
            "--out",
            str(d / "out"),
        ],
        "spacing_s",
    ),  # fmt: skip
    Case(
        "consistency-gt-sigma-negative",
        lambda s, d: [
            "imu",
            "consistency",
            str(s),
            "--set",
            "consistency.gt_position_sigma_m=-1",
            "--out",
            str(d / "out"),
        ],
        "gt_position_sigma_m",
    ),  # fmt: skip
    # --- camera models the ASL reader does not read (were taken as pinhole)
    seq_case(
        "camera-model-omni",
        _cam_edit("camera_model: pinhole", "camera_model: omni"),
        "camera_model 'omni' is not supported",
    ),  # fmt: skip
    seq_case(
        "intrinsics-short",
        _cam_edit("intrinsics: [250", "intrinsics: [250]  #"),
        "intrinsics [fu, fv, cu, cv] must hold 4",
    ),  # fmt: skip
    seq_case(
        "distortion-model-unknown",
        _cam_edit("distortion_model: radial-tangential", "distortion_model: weird"),
        "use one of none, radial-tangential",
    ),  # fmt: skip
]


def _export_onto_run_file(src: Path, d: Path) -> list[str]:
    run = d / "run"
    run.mkdir()
    tum_of(src, run / "trajectory.txt")
    (run / "metrics.json").write_text("{}")
    out = str(run / "trajectory.txt")
    return ["export", str(run), out, "--format", "euroc", "--overwrite"]


def _device_copy(d: Path) -> Path:
    from backend.resources import device_path

    path = d / "dev.yaml"
    if not path.exists():
        shutil.copyfile(device_path("asus_tf201"), path)
    return path


def _resume_other(d: Path) -> list[str]:
    """--resume into a folder that holds another experiment's tables."""
    exp = d / "exp.yaml"
    exp.write_text("name: mine\nsequences: [{simulate: {preset: tablet}}]\n")
    (d / "out").mkdir()
    (d / "out" / "metadata.json").write_text('{"experiment": "other"}')
    return ["experiment", str(exp), "--out", str(d / "out"), "--resume"]


def _onto_input(src: Path, d: Path, cmd: str, out: str) -> list[str]:
    """`cmd` on a copy of the sequence in d/seq, its output d/out, --overwrite."""
    seq = copy_seq(src, d / "seq")
    if cmd == "track":
        return ["track", str(seq), "--out", str(d / out), "--overwrite"]
    return ["run", str(seq), "--out", str(d / out), "--overwrite"]


def _json_into(src: Path, d: Path, name: str) -> list[str]:
    """eval whose --json names a file that exists in the estimate's run folder."""
    run = d / "run"
    run.mkdir()
    tum_of(src, run / "trajectory.txt")
    (run / name).write_text("{}")
    return ["eval", str(src / GT), str(run), "--json", str(run / name)]


def _snapshot(d: Path) -> set[str]:
    return {str(p.relative_to(d)) for p in d.rglob("*")}


def _fill(case: Case, src: Path, d: Path) -> list[str]:
    argv = case.build(src, d)
    return [a.replace("{SEQ}", str(src)) for a in argv]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case: Case, tiny_seq: Path, tmp_path: Path) -> None:
    """One line naming the field, exit 2, no traceback, nothing left behind."""
    exp_file = tmp_path / "exp.yaml"
    argv = _fill(case, tiny_seq, tmp_path)
    if exp_file.exists():
        exp_file.write_text(exp_file.read_text().replace("{SEQ}", str(tiny_seq)))
    before = _snapshot(tmp_path)
    seq_before = _snapshot(tiny_seq)
    code, out, err = cli(argv, tmp_path)
    assert "Traceback" not in err
    if case.expect is None:
        assert code == 0, err
        return
    errors = [ln for ln in err.splitlines() if ": error: " in ln]
    assert code == 2, (code, err)
    assert len(errors) == 1 and err.strip().splitlines()[-1] == errors[0], err
    assert case.expect in errors[0], errors[0]
    assert _snapshot(tmp_path) == before, "left files behind"
    assert _snapshot(tiny_seq) == seq_before
    assert not (tmp_path.parent / "evil").exists()


def test_imu_ending_early_drops_frames(tiny_seq: Path, tmp_path: Path) -> None:
    """An IMU that stops 0.5 s before the last image: those frames are dropped at
    load with a warning and counted in metrics.json; the run stays accurate.

    Fails when the frames are kept (they were integrated over a missing IMU: the
    error grew to metres) or when the drop is not counted.
    """
    import json

    seq = copy_seq(tiny_seq, tmp_path / "seq")
    t_last = int((seq / CAMCSV).read_text().splitlines()[-1].split(",")[0])
    rows(
        seq / IMU, lambda r: [x for x in r if int(x.split(",")[0]) < t_last - 5 * 10**8]
    )
    code, _, err = cli(["run", str(seq), "--out", str(tmp_path / "out")], tmp_path)
    assert code == 0, err
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert 13 <= metrics["frames_without_imu"] <= 17  # 0.5 s at 30 Hz
    assert metrics["ate"]["rmse_m"] < 0.05
    # experiments validate metric names against this table: it must know them all
    from backend.experiments.spec import METRIC_KEYS

    assert set(metrics) <= set(METRIC_KEYS), set(metrics) - set(METRIC_KEYS)
    for key, sub in METRIC_KEYS.items():
        if sub and key in metrics:
            assert set(metrics[key]) <= sub, (key, set(metrics[key]) - sub)
