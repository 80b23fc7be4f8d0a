"""`imu.source: recorded`: EuRoC's recorded ADIS16448 replayed on its ground truth.

The written IMU must be the recording sample for sample, on the sequence's clock; the
written ground truth (the spline through the recorded one, with its biases) must
agree with it well enough that the recorded IMU integrates from one ground-truth
state to the next; and what cannot be replayed is refused in one line.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from frontend.datasets import load_sequence
from frontend.datasets.csvio import read_numeric_csv
from frontend.datasets.euroc import asl_dir, read_ground_truth, read_imu_noise

from .conftest import cli, shared

V1_01 = "euroc/V1_01_micro/mav0"
START_S, DURATION_S = 40.0, 6.0
START_NS = 1_700_000_000_000_000_000  # the simulator's default start_time_ns
GRAVITY_W = np.array([0.0, 0.0, -9.81])


def _args(out: Path, gt: Path, imu: Path, *extra: str) -> list[str]:
    sets = [
        "motion.source=file",
        f"motion.trajectory_path={gt}",
        "motion.smoothing_s=0",
        f"motion.start_s={START_S}",
        f"duration_s={DURATION_S}",
        "imu.source=recorded",
        f"imu.recording_path={imu}",
        "camera.render=false",
        *extra,
    ]
    return [
        "simulate",
        str(out),
        "--preset",
        "euroc",
        *sum((["--set", s] for s in sets), []),
    ]


@pytest.fixture(scope="module")
def replayed(tmp_path_factory) -> tuple[Path, Path, Path]:
    """6 s of V1_01's flight (40-46 s after the ground truth's first stamp)."""
    root = shared(V1_01)
    gt, imu = (
        root / "state_groundtruth_estimate0" / "data.csv",
        root / "imu0" / "data.csv",
    )
    out = tmp_path_factory.mktemp("recorded") / "seq"
    code, _, err = cli(_args(out, gt, imu), Path.cwd())
    assert code == 0, err
    return out, gt, imu


def test_written_imu_is_the_recording_over_the_span(replayed):
    out, gt_path, imu_path = replayed
    rec_ns, rec = read_numeric_csv(imu_path, 7, int_first_column=True)
    ns, values = read_numeric_csv(
        asl_dir(out) / "imu0" / "data.csv", 7, int_first_column=True
    )
    gt_ns, _ = read_numeric_csv(gt_path, 17, int_first_column=True)
    origin = int(gt_ns[0]) + int(START_S * 1e9)  # sequence time 0, recorded clock
    first = origin + int(ns[0] - START_NS)
    k = int(np.searchsorted(rec_ns, first - 1000))
    assert abs(int(rec_ns[k]) - first) < 1000  # 1 us: the float seconds' rounding
    np.testing.assert_array_equal(values, rec[k : k + len(ns)])  # bit for bit
    np.testing.assert_array_equal(np.diff(ns), np.diff(rec_ns[k : k + len(ns)]))
    # the whole span: no recorded sample left out at either end
    assert rec_ns[k - 1] < origin + 1000 and ns[0] - START_NS < 5_001_000
    end = origin + int(DURATION_S * 1e9)
    assert rec_ns[k + len(ns)] > end - 1000 and len(ns) in (1200, 1201)
    # sensor.yaml states the recording's datasheet values; no device.yaml overrides
    assert not (out / "device.yaml").exists()
    stated, datasheet = (
        read_imu_noise(out),
        read_imu_noise(imu_path.parent.parent.parent),
    )
    assert stated is not None and datasheet is not None
    np.testing.assert_allclose(stated.gyro_density, datasheet.gyro_density, rtol=1e-9)
    np.testing.assert_allclose(stated.accel_random_walk, datasheet.accel_random_walk)


def test_written_ground_truth_follows_the_recorded_one(replayed):
    """At the recorded ground truth's stamps (20 Hz, the spline's knots) the written
    one has its rotations and displacements (the room moves it by a constant) and its
    biases. Measured (115 stamps): 5.6e-7 rad, 1.8e-7 m, 2e-11 rad/s, 1.2e-8 m/s^2
    (bounds ~3x); with the stamps 50 ms off the rotations differ by 0.031 rad."""
    out, gt_path, _ = replayed
    seq, source = load_sequence(out), read_ground_truth(gt_path)
    truth = seq.ground_truth
    assert truth is not None and truth.gyro_bias is not None
    t = truth.timestamps - START_NS * 1e-9 + START_S  # seconds on the source's clock
    ts = source.timestamps - source.timestamps[0]
    for shift, should_agree in ((0.0, True), (0.05, False)):
        inside = (ts >= t[0] + 0.1 + shift) & (ts <= t[-1] - 0.1 + shift)
        idx = np.searchsorted(t, ts[inside] - shift - 1e-5)
        near = np.abs(t[idx] - (ts[inside] - shift)) < 1e-5  # an IMU stamp there
        src = np.flatnonzero(inside)[near]
        rot = Rotation.from_matrix(
            np.swapaxes(truth.world_from_body[idx[near], :3, :3], 1, 2)
            @ source.world_from_body[src, :3, :3]
        ).magnitude()
        if should_agree:
            assert len(src) > 100 and rot.max() < 2e-6
            moved = truth.positions[idx[near]] - source.positions[src]
            assert np.abs(moved - moved[0]).max() < 6e-7
            for ours, theirs in (
                (truth.gyro_bias, source.gyro_bias),
                (truth.accel_bias, source.accel_bias),
            ):
                assert np.abs(ours[idx[near]] - theirs[src]).max() < 4e-8
        else:
            assert rot.max() > 0.01


def _integrate(t, gyro, accel, world_from_body0, velocity0, bg, ba):
    """Strapdown integration of samples held over each interval (independent of the
    simulator's spline): returns (rotation (3, 3), position (3,))."""
    R, v, p = world_from_body0[:3, :3].copy(), velocity0.copy(), world_from_body0[:3, 3]
    for k in range(len(t) - 1):
        dt = t[k + 1] - t[k]
        a = R @ (accel[k] - ba) + GRAVITY_W
        p = p + v * dt + 0.5 * a * dt * dt
        v = v + a * dt
        R = R @ Rotation.from_rotvec((gyro[k] - bg) * dt).as_matrix()
    return R, p


def _integration_errors(seq, shift: int = 0, zero: bool = False):
    """Rotation (deg) and position (m) errors of 0.5 s windows every 0.5 s, from the
    ground-truth state with its biases, against the ground truth at the window end."""
    imu, truth = seq.imu, seq.ground_truth
    rot, pos = [], []
    for i in range(0, len(imu.timestamps) - 120, 100):
        j, s = i + 100, slice(i + shift, i + 101 + shift)
        gyro, accel = imu.gyro[s], imu.accel[s]
        if zero:
            gyro, accel = np.zeros_like(gyro), np.zeros_like(accel)
        R, p = _integrate(
            imu.timestamps[i : j + 1],
            gyro,
            accel,
            truth.world_from_body[i],
            truth.velocity[i],
            truth.gyro_bias[i],
            truth.accel_bias[i],
        )
        rot.append(
            Rotation.from_matrix(R.T @ truth.world_from_body[j, :3, :3]).magnitude()
        )
        pos.append(np.linalg.norm(p - truth.positions[j]))
    return np.degrees(rot), np.array(pos)


def test_recorded_imu_integrates_along_the_written_ground_truth(replayed):
    """Measured on these 11 windows: rotation max 0.140 deg (median 0.077), position
    max 1.16 cm; bounds 3x: 0.42 deg, 0.23 deg median, 3.5 cm. The IMU 50 ms late (10
    samples) gives a rotation median of 1.14 deg, a zero IMU >= 1.2 m."""
    seq = load_sequence(replayed[0])
    assert np.allclose(seq.ground_truth.timestamps, seq.imu.timestamps)
    rot, pos = _integration_errors(seq)
    assert len(rot) >= 10
    assert rot.max() < 0.42 and np.median(rot) < 0.23 and pos.max() < 0.035
    late, _ = _integration_errors(seq, shift=10)
    assert np.median(late) > 0.23
    _, still = _integration_errors(seq, zero=True)
    assert still.min() > 0.035


def test_refusals_are_one_line(tmp_path):
    """What cannot be replayed: a span the recording does not cover, a ground truth
    without orientation, a motion that is not a file, a recording without its
    datasheet noise."""
    root = shared("euroc/V1_02_imu_gt/mav0")  # its IMU holds only the first 40 s
    gt, imu = (
        root / "state_groundtruth_estimate0" / "data.csv",
        root / "imu0" / "data.csv",
    )
    cases = []
    cases.append(
        (_args(tmp_path / "a", gt, imu, "motion.start_s=36"), "change motion.start_s")
    )
    source = read_ground_truth(gt)
    rows = [
        f"{t:.9f} {x:.6f} {y:.6f} {z:.6f} 0 0 0 1"
        for t, (x, y, z) in zip(source.timestamps, source.positions, strict=True)
    ]
    flat = tmp_path / "positions_only.txt"
    flat.write_text("\n".join(rows) + "\n")
    cases.append((_args(tmp_path / "b", flat, imu), "no orientation"))
    cases.append(
        (_args(tmp_path / "c", gt, imu, "motion.source=handheld"), "motion.source=file")
    )
    lonely = tmp_path / "imu0" / "data.csv"
    lonely.parent.mkdir()
    lonely.write_text("".join(imu.read_text().splitlines(True)[:4000]))
    cases.append((_args(tmp_path / "d", gt, lonely), "datasheet"))
    for argv, fix in cases:
        code, _, err = cli(argv, tmp_path)
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and fix in lines[0], err
        assert not (tmp_path / argv[1]).exists()
