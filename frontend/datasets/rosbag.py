"""ROS bags without ROS (the pure-Python `rosbags`): ROS 1 `.bag` files and ROS 2 bag
folders (`metadata.yaml` with sqlite3 `.db3` or `.mcap` storage).

Messages: `sensor_msgs/Imu`, `sensor_msgs/Image` (mono8, mono16, rgb8, bgr8, rgba8,
bgra8; 8UC1, 16UC1), `sensor_msgs/CompressedImage` (anything OpenCV decodes), and
ground truth as `geometry_msgs/PoseStamped`, `TransformStamped`,
`PoseWithCovarianceStamped` or `nav_msgs/Odometry` (taken as the pose of the body,
i.e. the IMU, in the world). Times are the messages' header stamps (the sensor
clock), not the recorder's receive times.
"""

from __future__ import annotations

import contextlib
import heapq
import itertools
import sqlite3
import struct
from collections.abc import Iterator
from collections.abc import Sequence as Seq
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError, MissingInputError
from ..safe_yaml import read_yaml_file

IMU = "sensor_msgs/msg/Imu"
IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
POSES = (
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/TransformStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "nav_msgs/msg/Odometry",
)
_ENCODINGS = {  # encoding -> (channels, dtype, OpenCV code to gray or None)
    "mono8": (1, np.uint8, None),
    "8uc1": (1, np.uint8, None),
    "mono16": (1, np.uint16, None),
    "16uc1": (1, np.uint16, None),
    "rgb8": (3, np.uint8, "COLOR_RGB2GRAY"),
    "bgr8": (3, np.uint8, "COLOR_BGR2GRAY"),
    "rgba8": (4, np.uint8, "COLOR_RGBA2GRAY"),
    "bgra8": (4, np.uint8, "COLOR_BGRA2GRAY"),
}
REORDER_WINDOW_NS = 500_000_000
"""Messages are sorted by header stamp within this window of receive order."""


def bag_root(path: Path) -> Path | None:
    """The bag at `path` (a `.bag` file or any file starting `#ROSBAG V2.0`, a ROS 2
    bag folder, or a `.db3`/`.mcap` file inside one), or None."""
    path = Path(path)
    if path.is_file() and (path.suffix == ".bag" or _ros1_magic(path)):
        return path
    if path.is_dir() and (path / "metadata.yaml").is_file():
        return path
    if path.is_file() and path.suffix in (".mcap", ".db3"):
        return path.parent if (path.parent / "metadata.yaml").is_file() else path
    return None


def _ros1_magic(path: Path) -> bool:
    try:
        with open(path, "rb") as f:
            return f.read(13) == b"#ROSBAG V2.0\n"
    except OSError:
        return False


def is_bag(path: Path) -> bool:
    """True for what `bag_root` recognizes (names, and a ROS 1 file's first line)."""
    return bag_root(Path(path)) is not None


def bags_in_folder(folder: Path) -> list[Path]:
    """The bags directly inside `folder` (a recording split over several: `rosbag
    record --split`'s `NAME_0.bag`, `NAME_1.bag`, ..., or ROS 2 bag folders), by
    name; [] when it holds none or is itself a bag."""
    folder = Path(folder)
    if not folder.is_dir() or bag_root(folder) is not None:
        return []
    return sorted(
        p
        for p in folder.iterdir()
        if (p.is_file() and p.suffix == ".bag") or (p / "metadata.yaml").is_file()
    )


def bags_label(paths: Seq[Path]) -> Path:
    """How errors name one bag, or several read as one recording."""
    if len(paths) == 1:
        return Path(paths[0])
    return Path(f"{paths[0]} (+{len(paths) - 1} more bags)")


@contextlib.contextmanager
def open_bag(path: Path | Seq[Path]) -> Iterator[Any]:
    """An opened `rosbags` AnyReader; InputError for an unreadable bag. Several
    bags (all ROS 1 or all ROS 2) are read as one recording: rosbags merges their
    topics and their messages in time order."""
    paths = [Path(path)] if isinstance(path, (str, Path)) else [Path(p) for p in path]
    roots = [_checked_root(p) for p in paths]
    if len({r.suffix == ".bag" for r in roots}) > 1:
        raise InputError(
            f"{bags_label(roots)}: ROS 1 and ROS 2 bags mixed; one recording's bags"
            " are all of one kind (convert with `rosbags-convert`)"
        )
    if len({r.resolve() for r in roots}) < len(roots):
        raise InputError(f"{bags_label(roots)}: a bag is named twice")
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    label = bags_label(roots)
    errors: tuple[type[BaseException], ...] = (*_read_errors(), OSError)
    try:
        reader = AnyReader(roots, default_typestore=get_typestore(Stores.LATEST))
        reader.open()
    except errors as exc:
        raise InputError(
            f"{label}: not a readable ROS bag ({_short(exc)}); re-copy it, or reindex"
            " it (rosbag reindex / ros2 bag reindex)"
        ) from None
    try:
        yield reader
    finally:
        reader.close()


def _checked_root(path: Path) -> Path:
    """The bag at `path`, checked as far as can be before rosbags opens it."""
    root = bag_root(path)
    if root is None:
        raise MissingInputError(
            f"{path}: not a ROS bag (a .bag file, or a ROS 2 folder with metadata.yaml)"
        )
    if root.suffix in (".mcap", ".db3"):
        raise InputError(
            f"{root}: a ROS 2 storage file without its metadata.yaml; run"
            " `ros2 bag reindex` on its folder or copy metadata.yaml beside it"
        )
    if root.is_file() and root.suffix != ".bag":  # rosbags tells ROS 1 by the name
        raise InputError(
            f"{root}: a ROS 1 bag without the .bag suffix; rename it to {root.name}.bag"
        )
    if root.is_dir():  # rosbags parses it with ruamel: check size and aliases first
        read_yaml_file(root / "metadata.yaml")
    return root


def _short(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text[:200]


def topic_types(reader: Any) -> dict[str, tuple[str, int]]:
    """Topic -> (message type, message count)."""
    return {
        name: (info.msgtype or "?", int(info.msgcount))
        for name, info in reader.topics.items()
    }


def stamp_ns(msg: Any) -> int:
    """The header stamp in nanoseconds (ROS 1 and ROS 2 both read `sec`/`nanosec`)."""
    stamp = msg.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _vec(v: Any) -> np.ndarray:
    return np.array([v.x, v.y, v.z], dtype=float)


def imu_values(msg: Any) -> tuple[np.ndarray, np.ndarray]:
    """(gyro rad/s, accel m/s^2) of a `sensor_msgs/Imu`."""
    return _vec(msg.angular_velocity), _vec(msg.linear_acceleration)


def pose_values(msg: Any, msgtype: str) -> tuple[np.ndarray, np.ndarray]:
    """(position m, quaternion wxyz) of one of `POSES`."""
    if msgtype.endswith("TransformStamped"):
        t, q = msg.transform.translation, msg.transform.rotation
    elif msgtype.endswith("PoseStamped"):
        t, q = msg.pose.position, msg.pose.orientation
    else:  # Odometry, PoseWithCovarianceStamped: a pose with covariance
        t, q = msg.pose.pose.position, msg.pose.pose.orientation
    return _vec(t), np.array([q.w, q.x, q.y, q.z], dtype=float)


def image_array(msg: Any, msgtype: str, where: str) -> np.ndarray:
    """(H, W) uint8 or uint16 grayscale of an Image or CompressedImage message."""
    import cv2

    if msgtype == COMPRESSED:
        raw = np.asarray(msg.data, dtype=np.uint8)
        image = cv2.imdecode(raw, cv2.IMREAD_UNCHANGED) if raw.size else None
        if image is None:
            raise InputError(
                f"{where}: compressed image ({msg.format!r}) cannot be decoded;"
                " the message is damaged or its format unsupported"
            )
        if image.ndim == 3:
            code = cv2.COLOR_BGRA2GRAY if image.shape[2] == 4 else cv2.COLOR_BGR2GRAY
            image = cv2.cvtColor(image, code)
        return image
    encoding = str(msg.encoding).lower()
    if encoding not in _ENCODINGS:
        raise InputError(
            f"{where}: image encoding {msg.encoding!r} is not supported (mono8, mono16,"
            " rgb8, bgr8, rgba8, bgra8); convert the topic first"
        )
    channels, dtype, to_gray = _ENCODINGS[encoding]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8)
    row_bytes = w * channels * np.dtype(dtype).itemsize
    if h <= 0 or w <= 0 or step < row_bytes or data.size < h * step:
        raise InputError(
            f"{where}: image data has {data.size} bytes for {w}x{h} {encoding} with"
            f" step {step}; the message is truncated or its fields are wrong"
        )
    rows = data[: h * step].reshape(h, step)[:, :row_bytes]
    stored = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    image = np.ascontiguousarray(rows).view(stored)
    image = image.reshape(h, w, channels).astype(dtype)
    if to_gray is not None:
        return cv2.cvtColor(image, getattr(cv2, to_gray))
    return image[:, :, 0]


@dataclass(frozen=True)
class BagMessage:
    """One decoded message, in the order of its header stamp."""

    topic: str
    msgtype: str
    index: int  # 0-based count of this topic's messages
    stamp_ns: int
    msg: Any
    stamped: bool = True  # False: the header stamp was 0, the receive time is used


def _read_errors() -> tuple[type[BaseException], ...]:
    """What rosbags and its storage libraries raise on damaged data."""
    import apsw  # rosbags' sqlite3 storage
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error

    return (
        AnyReaderError,
        Reader1Error,
        Reader2Error,
        sqlite3.DatabaseError,
        apsw.Error,
        struct.error,
        EOFError,
        ValueError,
        KeyError,
        IndexError,
    )


def _raw(reader: Any, conns: list, where: Path) -> Iterator[tuple]:
    """`reader.messages`, with a damaged bag turned into one InputError."""
    errors = _read_errors()
    stream = iter(reader.messages(connections=conns))
    count = 0
    while True:
        try:
            item = next(stream)
        except StopIteration:
            return
        except errors as exc:
            raise InputError(
                f"{where}: damaged after {count} messages ({_short(exc)}); re-copy the"
                " bag, or reindex it (rosbag reindex / ros2 bag reindex)"
            ) from None
        count += 1
        yield item


def messages(reader: Any, topics: list[str], where: Path) -> Iterator[BagMessage]:
    """The messages of `topics`, decoded, each topic in header-stamp order (sorted
    within `REORDER_WINDOW_NS` of receive time; memory bounded by that window)."""
    errors = _read_errors()
    conns = [c for c in reader.connections if c.topic in topics]
    counter = itertools.count()
    seen: dict[str, int] = dict.fromkeys(topics, 0)
    heap: list[tuple[int, int, BagMessage]] = []
    newest = -(2**63)
    for conn, log_ns, raw in _raw(reader, conns, where):
        i = seen[conn.topic]
        seen[conn.topic] += 1
        try:
            msg = reader.deserialize(raw, conn.msgtype)
        except errors as exc:
            raise InputError(
                f"{where}: topic {conn.topic} message {i}: cannot be decoded as"
                f" {conn.msgtype} ({_short(exc)}); the bag is damaged"
            ) from None
        stamp = stamp_ns(msg) if hasattr(msg, "header") else 0
        stamped = stamp > 0
        stamp = stamp if stamped else int(log_ns)  # drivers that leave it unset
        item = BagMessage(conn.topic, conn.msgtype, i, stamp, msg, stamped)
        heapq.heappush(heap, (stamp, next(counter), item))
        newest = max(newest, stamp)
        while heap and heap[0][0] < newest - REORDER_WINDOW_NS:
            yield heapq.heappop(heap)[2]
    while heap:
        yield heapq.heappop(heap)[2]
