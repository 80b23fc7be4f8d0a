"""Static IMU recordings in the formats people have: EuRoC, plain CSV, MPU-6050 counts.

Every reader returns SI units (rad/s, m/s^2) and float64 seconds. Exact duplicate
timestamps are dropped and counted; timestamps that go backwards are an error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import StrEnum
from ..config_ranges import pos, ranged
from ..errors import InputError
from ..types import ImuSamples
from .bag_import import read_bag_imu
from .csvio import line_of_data_row, open_text, read_numeric_csv
from .rosbag import is_bag

STANDARD_GRAVITY = 9.80665  # m/s^2 per g (the unit; not the local gravity)


class LogFormat(StrEnum):
    AUTO = "auto"
    EUROC = "euroc"
    CSV = "csv"
    MPU6050 = "mpu6050"
    BAG = "bag"


class GyroUnit(StrEnum):
    AUTO = "auto"
    RAD_S = "rad/s"
    DEG_S = "deg/s"


class AccelUnit(StrEnum):
    AUTO = "auto"
    M_S2 = "m/s^2"
    G = "g"


@dataclass(frozen=True, kw_only=True)
class LogConfig:
    """How to read a static IMU log."""

    format: LogFormat = LogFormat.AUTO
    """File layout: euroc (ns, gyro, accel), csv (header; t in s + 6 columns),
    mpu6050."""
    rate_hz: float | None = ranged(None, pos(1e6))
    """Sample rate for logs without usable timestamps, Hz (overrides the file's)."""
    gyro_unit: GyroUnit = GyroUnit.AUTO
    """Unit of gyro columns in a plain CSV (auto: from the header, else rad/s)."""
    accel_unit: AccelUnit = AccelUnit.AUTO
    """Unit of accel columns in a plain CSV (auto: from the header, else m/s^2)."""
    accel_lsb_per_g: float = ranged(16384.0, pos())
    """MPU-6050 accelerometer scale, counts per g (±2 g range)."""
    gyro_lsb_per_dps: float = ranged(131.0, pos())
    """MPU-6050 gyroscope scale, counts per deg/s (±250 deg/s range)."""
    imu_topic: str | None = None
    """ROS bags: the `sensor_msgs/Imu` topic (None: the bag's only one)."""


@dataclass(frozen=True)
class ImuLog:
    """A recording in SI units plus what the reader had to do to it."""

    path: Path
    samples: ImuSamples
    format: LogFormat
    units: str  # human-readable description of the conversion applied
    num_duplicates_dropped: int = 0
    timestamps_synthesized: bool = (
        False  # True when the file had none (t = index / rate)
    )
    notes: tuple[str, ...] = field(default=())
    topic: str | None = None  # the ROS topic the samples came from (bags only)


def _sniff(path: Path) -> tuple[LogFormat, list[str]]:
    try:
        with open_text(path) as f:
            head = [f.readline() for _ in range(8)]
    except UnicodeDecodeError:
        raise InputError(
            f"{path}: not a text file; expected a CSV log or a ROS bag"
        ) from None
    head = [h.strip() for h in head if h.strip()]
    if not head:
        raise InputError(f"{path}: empty file")
    if head[0].lower().startswith("fs,"):
        return LogFormat.MPU6050, head
    first_data = next((h for h in head if h[0].isdigit() or h[0] in "+-."), "")
    token = first_data.split(",")[0]
    if token.isdigit() and len(token) >= 16:  # integer nanoseconds
        return LogFormat.EUROC, head
    return LogFormat.CSV, head


def _header_units(header: str, conf: LogConfig) -> tuple[float, float, str]:
    h = header.lower()
    gyro_unit = conf.gyro_unit
    if gyro_unit is GyroUnit.AUTO:
        gyro_unit = GyroUnit.DEG_S if ("deg" in h or "dps" in h) else GyroUnit.RAD_S
    accel_unit = conf.accel_unit
    if accel_unit is AccelUnit.AUTO:
        accel_names = [
            c for c in h.split(",") if "acc" in c or c.strip().startswith("a")
        ]
        in_g = any(
            c.endswith(("_g", "[g]", "(g)", " g"))
            for c in (s.strip() for s in accel_names)
        )
        accel_unit = AccelUnit.G if in_g else AccelUnit.M_S2
    gyro_scale = math.pi / 180 if gyro_unit is GyroUnit.DEG_S else 1.0
    accel_scale = STANDARD_GRAVITY if accel_unit is AccelUnit.G else 1.0
    return gyro_scale, accel_scale, f"gyro {gyro_unit.value}, accel {accel_unit.value}"


def _column_order(path: Path, header: str) -> tuple[list[int], list[int]]:
    """Indices of gyro and accel columns among the 6 data columns (default: gyro
    first)."""
    names = [c.strip().lower() for c in header.lstrip("#").split(",")][1:]
    if len(names) != 6:
        return [0, 1, 2], [3, 4, 5]
    gyro = [i for i, n in enumerate(names) if "gyr" in n or n.startswith(("w", "g"))]
    accel = [i for i, n in enumerate(names) if "acc" in n or n.startswith("a")]
    if len(gyro) == 3 and len(accel) == 3:
        return gyro, accel
    return [0, 1, 2], [3, 4, 5]


def _finish(
    path, t, gyro, accel, fmt, units, synthesized, notes, skip_rows=0
) -> ImuLog:
    dt = np.diff(t)
    back = np.flatnonzero(dt < 0)
    if back.size:
        i = int(back[0]) + 1
        line = line_of_data_row(path, i, skip_rows)
        raise InputError(
            f"{path}: line {line}: timestamp goes backwards ({t[i - 1]:.9f} then"
            f" {t[i]:.9f});"
            " sort the log by time"
        )
    dup = np.concatenate([[False], dt == 0])
    if dup.any():
        keep = ~dup
        t, gyro, accel = t[keep], gyro[keep], accel[keep]
        notes = notes + (
            f"{int(dup.sum())} samples with a duplicate timestamp were dropped",
        )
    if len(t) < 2:
        raise InputError(f"{path}: fewer than 2 samples")
    return ImuLog(
        path, ImuSamples(t, gyro, accel), fmt, units, int(dup.sum()), synthesized, notes
    )


def read_imu_log(path: Path, conf: LogConfig = LogConfig()) -> ImuLog:
    """Read a static log (plain or .gz) into SI units."""
    path = Path(path)
    if conf.format is LogFormat.BAG or (conf.format is LogFormat.AUTO and is_bag(path)):
        return _read_bag(path, conf)
    fmt, head = _sniff(path)
    if conf.format is not LogFormat.AUTO:
        fmt = conf.format
    notes: tuple[str, ...] = ()
    skip = 0  # header lines before the data
    if fmt is LogFormat.MPU6050:
        return _read_mpu6050(path, head, conf)
    if fmt is LogFormat.EUROC:
        ns, values = read_numeric_csv(path, 7, int_first_column=True)
        t = (ns - ns[0]) * 1e-9
        gyro, accel = values[:, 0:3], values[:, 3:6]
        units = "EuRoC: ns, rad/s, m/s^2"
    else:
        header = next((h for h in head if not (h[0].isdigit() or h[0] in "+-.")), "")
        skip = 1 if header and not header.startswith("#") else 0
        t, values = read_numeric_csv(path, 7, skip_rows=skip)
        gyro_i, accel_i = _column_order(path, header)
        gyro_scale, accel_scale, units = _header_units(header, conf)
        gyro, accel = values[:, gyro_i] * gyro_scale, values[:, accel_i] * accel_scale
        t = t - t[0]
        if t[-1] > 1e6:  # looks like nanoseconds or microseconds
            raise InputError(
                f"{path}: first column spans {t[-1]:.3g}; a plain CSV needs time in"
                " seconds"
                " (use --format euroc for nanoseconds)"
            )
    synthesized = False
    if conf.rate_hz is not None:
        t = np.arange(len(t)) / conf.rate_hz
        synthesized = True
        notes += (f"timestamps replaced by index / {conf.rate_hz:g} Hz (--rate)",)
    return _finish(path, t, gyro, accel, fmt, units, synthesized, notes, skip)


def _read_mpu6050(path: Path, head: list[str], conf: LogConfig) -> ImuLog:
    header_lines = 0
    rate = conf.rate_hz
    with open_text(path) as f:
        for line in f:
            if line.strip() and (line.strip()[0].isdigit() or line.strip()[0] in "+-"):
                break
            header_lines += 1
            key, _, value = line.strip().partition(",")
            if key.lower() == "fs" and rate is None:
                try:
                    rate = float(value)
                except ValueError:
                    raise InputError(
                        f"{path}: header 'Fs,{value}' is not a rate in Hz"
                    ) from None
    if rate is None or rate <= 0:
        raise InputError(
            f"{path}: no sample rate in the header ('Fs,100'); pass --rate HZ"
        )
    first, rest = read_numeric_csv(path, 6, skip_rows=header_lines)
    counts = np.column_stack([first, rest])  # ax, ay, az, gx, gy, gz
    accel = counts[:, 0:3] / conf.accel_lsb_per_g * STANDARD_GRAVITY
    gyro = counts[:, 3:6] / conf.gyro_lsb_per_dps * math.pi / 180
    t = np.arange(len(counts)) / rate
    units = (
        f"MPU-6050 counts: accel / {conf.accel_lsb_per_g:g} LSB/g, "
        f"gyro / {conf.gyro_lsb_per_dps:g} LSB/(deg/s)"
    )
    notes = (f"no timestamps in the file: t = index / {rate:g} Hz",)
    return _finish(path, t, gyro, accel, LogFormat.MPU6050, units, True, notes)


def _read_bag(path: Path, conf: LogConfig) -> ImuLog:
    samples, topic, repeats = read_bag_imu(path, conf.imu_topic)
    notes: tuple[str, ...] = (f"ROS bag topic {topic}, header stamps",)
    if repeats:
        notes += (f"{repeats} samples with a repeated stamp were dropped",)
    synthesized = conf.rate_hz is not None
    if synthesized:
        assert conf.rate_hz is not None
        t = np.arange(len(samples)) / conf.rate_hz
        samples = ImuSamples(t, samples.gyro, samples.accel)
        notes += (f"timestamps replaced by index / {conf.rate_hz:g} Hz (--rate)",)
    units = "sensor_msgs/Imu: rad/s, m/s^2"
    return ImuLog(
        path, samples, LogFormat.BAG, units, repeats, synthesized, notes, topic
    )
