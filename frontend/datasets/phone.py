"""Phone recordings -> ASL folder: OpenCamera-Sensors exports and a generic layout.

OpenCamera-Sensors (Android; files as its `RawSensorInfo`/`VideoFrameInfo` write
them, no header): `<video>gyro.csv` and `<video>accel.csv` (the app passes "gyro"
and "accel" as the suffix of `StorageUtils.createMediaFilename`, so there is no
underscore: `VID_20240101_120000gyro.csv`; its README writes `<video>_gyro.csv`, and
both spellings are read) with rows `x,y,z,timestamp_ns` (the values as Java's
`Float.toString` writes them, e.g. `-1.2207031E-4`; rad/s; m/s^2 with gravity,
Android's TYPE_GYROSCOPE and TYPE_ACCELEROMETER), `<video>_imu_timestamps.csv`
(older versions: `<video>_timestamps.csv`) with one frame stamp (ns) per line, all
in a folder named for the recording's date, and the video `<video>.mp4` in that
folder or its parent (where the app saves it). Frame i of the video has stamp i.

Generic layout (documented in the README), a folder with:
- `imu.csv` (`t, gx, gy, gz, ax, ay, az`), or `gyro.csv` and `accel.csv` (`t, x, y,
  z` each, own clocks); rad/s and m/s^2 (raw specific force, gravity included);
- `frames.csv`: `t` or `t, filename` per frame;
- `images/` (the filenames of `frames.csv`) or one video `video.*` (frame i = row i).
Every CSV has a header whose first column names the time unit: `t_ns` (integer
nanoseconds) or `t_s` (seconds).

Gyro and accelerometer with their own clocks are brought to one: the gyro's stamps,
the accelerometer interpolated linearly at them (gyro samples outside the
accelerometer's span are dropped). Low and irregular rates are kept as they are.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..errors import InputError, MissingInputError
from ..paths import checked_name, inside
from .asl_stream import AslStats, AslStreamWriter
from .csvio import open_text
from .kalibr import read_camchain, read_kalibr_imu
from .video_frames import video_frames

logger = logging.getLogger(__name__)

VIDEO_SUFFIXES = (".mp4", ".mov", ".avi", ".mkv", ".3gp", ".webm")


@dataclass(frozen=True)
class PhoneImport:
    """What an import wrote."""

    source: Path
    layout: str  # "opencamera" or "generic"
    stats: AslStats
    num_frames_unmatched: int  # video frames without a stamp, or stamps without one


def _prefix(folder: Path) -> tuple[str, str] | None:
    """(video name, separator) of the one OpenCamera Sensors gyro file in `folder`:
    `VID_1gyro.csv` (as the app writes it) -> ("VID_1", ""), `VID_1_gyro.csv` (as
    its README spells it) -> ("VID_1", "_"). A video name never ends in "_" (date
    and counter), so the two cannot be confused. The generic `gyro.csv` is not one."""
    found = []
    for path in folder.glob("*gyro.csv"):
        stem = path.name[: -len("gyro.csv")]
        sep = "_" if stem.endswith("_") else ""
        name = stem[: len(stem) - len(sep)]
        if name and (folder / f"{name}{sep}accel.csv").is_file():
            found.append((name, sep))
    return found[0] if len(found) == 1 else None


def phone_layout(path: Path) -> str | None:
    """'opencamera', 'generic' or None (looks at names only)."""
    path = Path(path)
    if not path.is_dir():
        return None
    if _prefix(path) is not None:
        return "opencamera"
    has_imu = (path / "imu.csv").is_file() or (path / "gyro.csv").is_file()
    return "generic" if has_imu and (path / "frames.csv").is_file() else None


def _rows(path: Path, cols: int, time_col: int, unit: str | None) -> tuple:
    """(stamps ns int64, values (N, cols - 1)); `unit` None: read from the header."""
    stamps, values = [], []
    with open_text(path) as f:
        for lineno, line in enumerate(f, start=1):
            text = line.strip()
            fields = [x.strip() for x in text.split(",")]
            if text and unit is None:  # the header (maybe `#t_ns,...`) names the unit
                unit = _unit(path, fields[0])
                continue
            if not text or text.startswith("#"):
                continue
            if len(fields) < cols:
                raise InputError(
                    f"{path}: line {lineno} has {len(fields)} columns, expected {cols}"
                )
            try:
                t = fields[time_col]
                ns = int(t) if unit == "ns" else round(float(t) * 1e9)
                row = [float(x) for i, x in enumerate(fields[:cols]) if i != time_col]
            except (ValueError, OverflowError):
                raise InputError(
                    f"{path}: line {lineno}: {text[:60]!r} is not {cols} numbers"
                    f" (time in {unit}); fix or remove that row"
                ) from None
            if not 0 <= ns < 2**63:
                raise InputError(
                    f"{path}: line {lineno}: time {fields[time_col]} {unit} is out of"
                    f" range; is the time column really in {unit}?"
                )
            if not np.all(np.isfinite(row)):
                raise InputError(f"{path}: line {lineno}: NaN or infinite value")
            stamps.append(ns)
            values.append(row)
    if len(stamps) < 2:
        raise InputError(f"{path}: {len(stamps)} data rows; the stream is empty")
    return np.array(stamps, dtype=np.int64), np.array(values, dtype=float)


def _unit(path: Path, name: str) -> str:
    low = name.lower().lstrip("#").strip()
    if re.search(r"(\bns\b|_ns\b|\[ns\]|nanosec)", low):
        return "ns"
    if re.search(r"(\[s\]|_s\b|\bsec)", low):
        return "s"
    raise InputError(
        f"{path}: the header's first column {name!r} does not name the time unit;"
        " call it t_ns (integer nanoseconds) or t_s (seconds)"
    )


MAX_JUMP_S = 60.0
"""A stream whose consecutive stamps (sorted) jump by more than this is refused: a
stamp in the wrong unit or from another clock, not a pause of the phone."""


def _sorted(path: Path, ns: np.ndarray, values: np.ndarray) -> tuple:
    """Sorted by time (with a warning when rows were out of order), repeated stamps
    dropped (phones log some twice); InputError if the stamps jump."""
    back = int((np.diff(ns) < 0).sum())
    if back:
        logger.warning("%s: %d rows out of time order, sorted", path, back)
    order = np.argsort(ns, kind="stable")
    ns, values = ns[order], values[order]
    jump = np.diff(ns) > MAX_JUMP_S * 1e9
    if jump.any():
        k = int(np.flatnonzero(jump)[0])
        raise InputError(
            f"{path}: the stamps jump from {ns[k]} to {ns[k + 1]} ns"
            f" ({(ns[k + 1] - ns[k]) * 1e-9:.3g} s): fix or remove a stray row, or"
            " check the time unit the header names"
        )
    keep = np.r_[True, np.diff(ns) > 0]
    if (~keep).any():
        logger.warning("%s: %d repeated stamps dropped", path, int((~keep).sum()))
    return ns[keep], values[keep]


def _stream(path: Path, cols: int, time_col: int, unit: str | None) -> tuple:
    """One CSV stream read (`_rows`) and put in time order (`_sorted`)."""
    return _sorted(path, *_rows(path, cols, time_col, unit))


def one_clock(gyro: tuple, accel: tuple, where: str) -> tuple:
    """(ns, gyro, accel) on the gyro's stamps, accel interpolated (see module doc)."""
    g_ns, g = gyro
    a_ns, a = accel
    keep = (g_ns >= a_ns[0]) & (g_ns <= a_ns[-1])
    if keep.sum() < 2:
        raise InputError(
            f"{where}: the gyro ({g_ns[0]} to {g_ns[-1]} ns) and accelerometer"
            f" ({a_ns[0]} to {a_ns[-1]} ns) do not overlap; they must share a clock"
        )
    g_ns, g = g_ns[keep], g[keep]
    t, ta = (g_ns - g_ns[0]) * 1e-9, (a_ns - g_ns[0]) * 1e-9
    acc = np.column_stack([np.interp(t, ta, a[:, i]) for i in range(3)])
    return g_ns, g, acc


def _video_frames(path: Path) -> Iterator[np.ndarray]:
    return (grey for _, grey in video_frames(path))


def _image_frames(folder: Path, names: list[str], where: str) -> Iterator[np.ndarray]:
    import cv2

    for name in names:
        path = inside(folder / name, folder, where)
        if not path.is_file():  # (cv2.imread would print a warning of its own first)
            raise InputError(f"{path}: image not found (named in {where})")
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise InputError(f"{path}: cannot read image (missing or corrupt file)")
        if image.ndim == 3:
            image = cv2.cvtColor(image[:, :, :3], cv2.COLOR_BGR2GRAY)
        yield image


def _opencamera(folder: Path) -> tuple:
    found = _prefix(folder)
    assert found is not None
    prefix, sep = found
    gyro = _stream(folder / f"{prefix}{sep}gyro.csv", 4, 3, "ns")
    accel = _stream(folder / f"{prefix}{sep}accel.csv", 4, 3, "ns")
    stamps_path = next(
        (
            folder / f"{prefix}{s}"
            for s in ("_imu_timestamps.csv", "_timestamps.csv")
            if (folder / f"{prefix}{s}").is_file()
        ),
        None,
    )
    if stamps_path is None:
        raise MissingInputError(
            f"{folder}: no {prefix}_imu_timestamps.csv (frame stamps); enable frame"
            " timestamps in OpenCamera Sensors and record again"
        )
    frame_ns = _frame_stamps(stamps_path, "ns")
    video = next(
        (
            d / f"{prefix}{s}"
            for d in (folder, folder.parent)
            for s in VIDEO_SUFFIXES
            if (d / f"{prefix}{s}").is_file()
        ),
        None,
    )
    videos = sorted(p for p in folder.iterdir() if p.suffix.lower() in VIDEO_SUFFIXES)
    video = video or (videos[0] if len(videos) == 1 else None)
    if video is None:
        raise MissingInputError(
            f"{folder}: no video {prefix}.mp4 here or in {folder.parent}; copy it"
            " beside the CSV files"
        )
    return gyro, accel, frame_ns, _video_frames(video), video


def _frame_stamps(path: Path, unit: str | None) -> np.ndarray:
    ns, _ = _rows(path, 1, 0, unit)
    if np.any(np.diff(ns) <= 0):
        i = int(np.flatnonzero(np.diff(ns) <= 0)[0]) + 1
        raise InputError(
            f"{path}: frame stamp {i} ({ns[i]} ns) does not increase; frame i must"
            " have the i-th stamp"
        )
    return ns


def _frames_csv(path: Path) -> tuple[np.ndarray, list[str]]:
    """`frames.csv`: (stamps ns, filenames or [] when the rows have none)."""
    unit, ns, names = None, [], []
    with open_text(path) as f:
        for lineno, line in enumerate(f, start=1):
            fields = [x.strip() for x in line.strip().split(",")]
            if not fields[0] or fields[0].startswith("#") and unit is not None:
                continue
            if unit is None:
                unit = _unit(path, fields[0])
                continue
            try:
                t = fields[0]
                ns.append(int(t) if unit == "ns" else round(float(t) * 1e9))
            except ValueError:
                raise InputError(
                    f"{path}: line {lineno}: {fields[0]!r} is not a time in {unit}"
                ) from None
            if len(fields) > 1:
                names.append(checked_name(fields[1], f"{path}: line {lineno}"))
    if len(ns) < 2:
        raise InputError(f"{path}: {len(ns)} frames; a sequence needs frames")
    if names and len(names) != len(ns):
        raise InputError(f"{path}: some rows have a filename and some not; give all")
    stamps = np.array(ns, dtype=np.int64)
    if np.any(np.diff(stamps) <= 0):
        i = int(np.flatnonzero(np.diff(stamps) <= 0)[0]) + 1
        raise InputError(f"{path}: frame {i}: stamp does not increase; sort the rows")
    return stamps, names


def _generic(folder: Path) -> tuple:
    if (folder / "imu.csv").is_file():
        ns, v = _stream(folder / "imu.csv", 7, 0, None)
        gyro, accel = (ns, v[:, 0:3]), (ns, v[:, 3:6])
    else:
        gyro = _stream(folder / "gyro.csv", 4, 0, None)
        accel = _stream(folder / "accel.csv", 4, 0, None)
    frame_ns, names = _frames_csv(folder / "frames.csv")
    if names:
        images = _image_frames(folder / "images", names, str(folder / "frames.csv"))
        return gyro, accel, frame_ns, images, None
    videos = sorted(folder.glob("video.*"))
    if len(videos) != 1:
        raise MissingInputError(
            f"{folder}: frames.csv names no image files, so one video.* (mp4, ...) is"
            f" needed; found {len(videos)}"
        )
    return gyro, accel, frame_ns, _video_frames(videos[0]), videos[0]


def import_phone(
    source: Path,
    dest_root: Path,
    calib_path: Path | None,
    imu_calib_path: Path | None = None,
) -> PhoneImport:
    """Write a phone recording (see the module doc) as an ASL folder into
    `dest_root` (an empty folder: the caller makes it atomic)."""
    source = Path(source)
    layout = phone_layout(source)
    if layout is None:
        raise MissingInputError(
            f"{source}: not a phone recording (one OpenCamera Sensors <video>gyro.csv"
            " + <video>accel.csv, with or without an underscore, or imu.csv +"
            " frames.csv)"
        )
    if calib_path is None:
        raise InputError(
            f"{source}: a phone recording has no camera calibration; pass --calib"
            " CAMCHAIN_YAML (Kalibr camchain-imucam.yaml of the phone's camera)"
        )
    chain = read_camchain(calib_path)
    noise = read_kalibr_imu(imu_calib_path)[0] if imu_calib_path else None
    read = _opencamera if layout == "opencamera" else _generic
    gyro, accel, frame_ns, frames, video = read(source)
    ns, g, a = one_clock(gyro, accel, str(source))
    where = str(video or source)
    n, count = len(frame_ns), 0
    with AslStreamWriter(dest_root, 1) as writer:
        for i in range(len(ns)):
            writer.imu(int(ns[i]), g[i], a[i], f"{source}: IMU sample {i}")
        for image in tqdm(frames, total=n, desc="import", unit="frame", disable=None):
            if count == n:  # more frames than stamps: the rest are not imported
                count += 1
                break
            writer.image(0, int(frame_ns[count]), image, f"{where}: frame {count}")
            count += 1
        stats = writer.finish(chain.cameras[:1], noise, chain.td_s, str(chain.path))
    if count != n:
        logger.warning(
            "%s: %s frames than the %d stamps; frame i is matched to stamp i and the"
            " rest dropped",
            where,
            "more" if count > n else f"{count}, fewer",
            n,
        )
    return PhoneImport(source, layout, stats, abs(count - n))
