"""A recorded IMU replayed on its recorded motion (`imu.source: recorded`).

The images are rendered along a spline through the ground truth, while the IMU
written is the recording itself, sample for sample, at its own stamps moved onto the
sequence's clock by the same offset as the ground truth (`motion.start_s`). The
spline cannot carry what the recording holds above its knot rate (rotor vibration,
white noise) nor what the ground truth got wrong: `fit_loss` measures that.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.ndimage import uniform_filter1d

from ..datasets import euroc
from ..datasets.csvio import check_increasing, read_numeric_csv
from ..errors import InputError
from ..noise import ImuNoiseModel
from ..types import ImuSamples, Trajectory
from .motion import SplineMotion

MAX_GAP_INTERVALS = 10
"""A recording with a gap longer than this many median intervals inside the span is
refused (the replay would hide a dropout behind a smooth ground truth)."""


@dataclass(frozen=True)
class Recording:
    """An EuRoC `imu0/data.csv` with the datasheet noise of its `sensor.yaml`."""

    path: Path
    ns: np.ndarray  # (N,) int64, recorded stamps
    gyro: np.ndarray  # (N, 3) rad/s, IMU frame
    accel: np.ndarray  # (N, 3) m/s^2, IMU frame
    noise: ImuNoiseModel  # what the recording's sensor.yaml states


@dataclass(frozen=True)
class Replay:
    """The recorded samples inside the sequence's span, on its clock."""

    samples: ImuSamples  # seconds after the sequence's start
    rel_ns: np.ndarray  # (N,) int64, nanoseconds after the sequence's start
    gyro_bias: np.ndarray | None  # (N, 3) rad/s, the ground truth's, interpolated
    accel_bias: np.ndarray | None  # (N, 3) m/s^2


def read_recording(path: Path) -> Recording:
    """Read `imu0/data.csv` and the noise of the `sensor.yaml` beside it."""
    path = Path(path)
    if not path.is_file():
        raise InputError(
            f"{path}: no such IMU recording; set imu.recording_path to an EuRoC"
            " imu0/data.csv"
        )
    ns, values = read_numeric_csv(path, 7, int_first_column=True)
    check_increasing(path, ns)
    yaml_path = path.parent / "sensor.yaml"
    data = euroc.read_sensor_yaml(yaml_path) if yaml_path.is_file() else {}
    if not any(k in data for k in euroc.SENSOR_NOISE_KEYS):
        raise InputError(
            f"{yaml_path}: no IMU noise stated for the recording {path}; add the"
            " device's datasheet values (rate_hz, gyroscope_noise_density, ...)"
            " as an EuRoC imu0/sensor.yaml beside it"
        )
    euroc.check_imu_is_body(path.parent)
    noise = euroc.sensor_yaml_noise(yaml_path, data, f"{path.parent.name} recorded")
    return Recording(path, ns.astype(np.int64), values[:, :3], values[:, 3:6], noise)


def check_orientation(trajectory: Trajectory, where: str) -> None:
    """A recorded gyro needs the ground truth's rotations: refuse a trajectory
    without them (positions only, or every rotation the identity)."""
    rotations = trajectory.world_from_body[:, :3, :3]
    if trajectory.position_only or np.allclose(rotations, np.eye(3), atol=1e-12):
        raise InputError(
            f"{where}: the trajectory has no orientation (every rotation is the"
            " identity); a recorded IMU needs the ground truth's rotations: use a"
            " full-pose file (EuRoC state_groundtruth_estimate0, TUM with"
            " quaternions) or imu.source=simulated"
        )


def replay(
    rec: Recording, trajectory: Trajectory, start_s: float, duration_s: float
) -> Replay:
    """The samples of `rec` over `start_s .. start_s + duration_s` of the
    trajectory's clock (seconds after its first stamp), as the sequence's stamps."""
    t_first = trajectory.timestamps[0]
    origin_ns = int(round(t_first * 1e9)) + int(round(start_s * 1e9))
    end_ns = origin_ns + int(round(duration_s * 1e9))
    period_ns = int(np.median(np.diff(rec.ns)))
    covered = rec.ns[0] <= origin_ns + period_ns and rec.ns[-1] >= end_ns - period_ns
    keep = (rec.ns >= origin_ns) & (rec.ns <= end_ns)
    gaps = np.diff(rec.ns[keep]) if keep.sum() > 1 else np.array([])
    if not covered or keep.sum() < 2 or gaps.max() > MAX_GAP_INTERVALS * period_ns:
        lo, hi = (rec.ns[[0, -1]] - origin_ns) * 1e-9 + start_s
        why = f"spans {lo:.2f}..{hi:.2f} s of the trajectory's clock"
        if covered and len(gaps):
            why += f" with a {gaps.max() * 1e-9:.2f} s gap"
        raise InputError(
            f"{rec.path}: the recording {why} but the sequence needs"
            f" {start_s:.2f}..{start_s + duration_s:.2f} s; change motion.start_s or"
            " duration_s"
        )
    rel_ns = rec.ns[keep] - origin_ns
    samples = ImuSamples(rel_ns * 1e-9, rec.gyro[keep], rec.accel[keep])
    biases: list[np.ndarray | None] = [None, None]
    if trajectory.gyro_bias is not None and trajectory.accel_bias is not None:
        t_gt = trajectory.timestamps - t_first
        t = start_s + rel_ns * 1e-9
        biases = [
            np.stack([np.interp(t, t_gt, b[:, i]) for i in range(3)], axis=1)
            for b in (trajectory.gyro_bias, trajectory.accel_bias)
        ]
    return Replay(samples, rel_ns, biases[0], biases[1])


def _rms(values: np.ndarray) -> list[float]:
    return [float(x) for x in np.sqrt(np.mean(values**2, axis=0))]


def fit_loss(motion: SplineMotion, rep: Replay, mean_s: float = 0.1) -> dict:
    """What the spline through the ground truth does not carry: per-axis RMS of
    recorded gyro minus the ground truth's gyro bias minus the spline's angular
    velocity (rad/s), and the same for the specific force (m/s^2), at the full rate
    over `mean_s` moving means (below the rotor vibration), and the mean over the
    span (what the ground truth's biases or gravity direction leave)."""
    state = motion.state(rep.samples.timestamps)
    zero = np.zeros_like(rep.samples.gyro)
    bg = rep.gyro_bias if rep.gyro_bias is not None else zero
    ba = rep.accel_bias if rep.accel_bias is not None else zero
    d_gyro = rep.samples.gyro - bg - state.gyro
    d_accel = rep.samples.accel - ba - state.specific_force
    size = max(1, int(round(mean_s * rep.samples.rate_hz)))
    return {
        "biases_from_ground_truth": rep.gyro_bias is not None,
        "gyro_rms_rad_s": _rms(d_gyro),
        "accel_rms_m_s2": _rms(d_accel),
        "mean_s": mean_s,
        "gyro_rms_of_means_rad_s": _rms(uniform_filter1d(d_gyro, size, axis=0)),
        "accel_rms_of_means_m_s2": _rms(uniform_filter1d(d_accel, size, axis=0)),
        "gyro_mean_rad_s": [float(x) for x in d_gyro.mean(axis=0)],
        "accel_mean_m_s2": [float(x) for x in d_accel.mean(axis=0)],
        "gyro_signal_rms_rad_s": _rms(state.gyro),
        "accel_signal_std_m_s2": [float(x) for x in state.specific_force.std(axis=0)],
    }
