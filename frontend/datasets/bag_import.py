"""ROS bag -> ASL folder, streamed (constant memory, progress bar), for `mobivio
import` and for `load_sequence(bag)`, which imports once into a cache folder.

Topics are found by type when that is unambiguous: the IMU topic is the one
`sensor_msgs/Imu` topic (or the `rostopic` of the Kalibr `imu.yaml`), the cameras are
the camchain's `rostopic`s (or the one image topic of a one-camera camchain; without a
camchain, the image topics that have a `sensor_msgs/CameraInfo`, calibrated from it
and `/tf_static`: `camera_info.py`), ground truth the one pose topic; otherwise options
choose (`--imu-topic`, `--cam-topic`, `--gt-topic`).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence as Seq
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..errors import InputError
from ..types import CameraCalibration, ImuSamples
from .asl_stream import AslStats, AslStreamWriter
from .camera_info import CAMERA_INFO, bag_cameras, info_topic_for
from .kalibr import Camchain, read_camchain, read_kalibr_imu
from .rosbag import (
    COMPRESSED,
    IMAGE,
    IMU,
    POSES,
    bag_root,
    bags_label,
    image_array,
    imu_values,
    messages,
    open_bag,
    pose_values,
    topic_types,
)

logger = logging.getLogger(__name__)


@dataclass(frozen=True, kw_only=True)
class BagImportConfig:
    """What to take from a bag."""

    calib_path: Path | None = None
    """Kalibr `camchain-imucam.yaml` of the cameras (None: no cameras, IMU only)."""
    imu_calib_path: Path | None = None
    """Kalibr `imu.yaml` (noise densities, random walks) -> `device.yaml`."""
    imu_topic: str | None = None
    """`sensor_msgs/Imu` topic (None: found by type or from `imu.yaml`)."""
    cam_topics: tuple[str, ...] = ()
    """Image topics of cam0, cam1, ... (empty: the camchain's `rostopic`s)."""
    gt_topic: str | None = None
    """Ground-truth pose topic (None: the one pose topic, if any)."""
    imu_only: bool = False
    """Import the IMU (and ground truth) only, even when the bag has images."""


@dataclass(frozen=True)
class BagTopics:
    """The topics an import reads."""

    imu: str
    cameras: tuple[str, ...]
    ground_truth: str | None


@dataclass(frozen=True)
class BagImport:
    """What an import wrote."""

    source: Path
    topics: BagTopics
    stats: AslStats
    num_unstamped: int  # messages whose header stamp was 0 (receive time used)


def _listing(types: dict[str, tuple[str, int]], kinds: tuple[str, ...]) -> str:
    names = [t for t, (m, _) in sorted(types.items()) if m in kinds]
    return ", ".join(names) if names else "none"


def _check_topic(
    root: Path, types: dict, topic: str, kinds: tuple[str, ...], option: str
) -> str:
    if topic not in types:
        raise InputError(
            f"{root}: no topic {topic}; {option} must name one of:"
            f" {_listing(types, kinds)}"
        )
    if types[topic][0] not in kinds:
        raise InputError(
            f"{root}: topic {topic} holds {types[topic][0]}, not"
            f" {' or '.join(kinds)}; {option} must name one of:"
            f" {_listing(types, kinds)}"
        )
    return topic


def _imu_topic(root: Path, types: dict, wanted: str | None, from_yaml: str) -> str:
    if wanted:
        return _check_topic(root, types, wanted, (IMU,), "--imu-topic")
    if from_yaml and types.get(from_yaml, ("",))[0] == IMU:
        return from_yaml
    found = [t for t, (m, _) in sorted(types.items()) if m == IMU]
    if len(found) != 1:
        raise InputError(
            f"{root}: {len(found)} sensor_msgs/Imu topics ({_listing(types, (IMU,))});"
            " choose one with --imu-topic"
        )
    return found[0]


def _camera_topics(
    root: Path, types: dict, conf: BagImportConfig, chain: Camchain | None
) -> tuple[str, ...]:
    kinds = (IMAGE, COMPRESSED)
    images = [t for t, (m, _) in sorted(types.items()) if m in kinds]
    if conf.imu_only:
        return ()
    if chain is None:  # the bag's own CameraInfo, if it has it
        wanted = conf.cam_topics or tuple(images)
        for t in conf.cam_topics:
            _check_topic(root, types, t, kinds, "--cam-topic")
        calibrated = tuple(t for t in wanted if _has_info(types, t))
        if conf.cam_topics and len(calibrated) < len(wanted):
            t = next(t for t in wanted if t not in calibrated)
            raise InputError(
                f"{root}: no {info_topic_for(t)} (sensor_msgs/CameraInfo) for {t};"
                " pass --calib CAMCHAIN_YAML (Kalibr camchain-imucam.yaml)"
            )
        if images and not calibrated:
            raise InputError(
                f"{root}: the bag has image topics ({', '.join(images)}) but no"
                " camera calibration was given and none has a CameraInfo topic; pass"
                " --calib CAMCHAIN_YAML (Kalibr camchain-imucam.yaml), or --imu-only"
            )
        return calibrated
    n = len(chain.cameras)
    if conf.cam_topics:
        if len(conf.cam_topics) != n:
            raise InputError(
                f"{chain.path}: {n} camera(s) but {len(conf.cam_topics)} --cam-topic"
                " given; give one per camera, cam0 first"
            )
        named: tuple[str | None, ...] = conf.cam_topics
    elif all(t is not None and t in types for t in chain.topics):
        named = chain.topics
    else:
        named = ()
    if named:
        option = "--cam-topic"
        return tuple(_check_topic(root, types, str(t), kinds, option) for t in named)
    if n == 1 and len(images) == 1:
        return (images[0],)
    raise InputError(
        f"{root}: cannot tell which image topics are the {n} camera(s) of"
        f" {chain.path} (their rostopic is missing or not in the bag; image topics:"
        f" {', '.join(images) or 'none'}); pass --cam-topic T for each camera"
    )


def _has_info(types: dict, image_topic: str) -> bool:
    return types.get(info_topic_for(image_topic), ("",))[0] == CAMERA_INFO


def _gt_topic(root: Path, types: dict, wanted: str | None) -> str | None:
    if wanted:
        return _check_topic(root, types, wanted, POSES, "--gt-topic")
    found = [t for t, (m, _) in sorted(types.items()) if m in POSES]
    if len(found) > 1:  # which one is the truth is the user's to say
        raise InputError(
            f"{root}: {len(found)} ground-truth pose topics ({', '.join(found)});"
            " choose one with --gt-topic"
        )
    return found[0] if found else None


def import_bag(
    source: Path | Seq[Path], dest_root: Path, conf: BagImportConfig
) -> BagImport:
    """Write the bag at `source` (or several bags of one recording, merged in time)
    as an ASL folder into `dest_root` (an empty folder: the caller makes it
    atomic)."""
    sources = [source] if isinstance(source, (str, Path)) else list(source)
    roots = [bag_root(s) or Path(s) for s in sources]
    root = bags_label(roots)  # names the bag(s) in errors
    chain = read_camchain(conf.calib_path) if conf.calib_path else None
    noise, yaml_topic = (None, "")
    if conf.imu_calib_path:
        noise, yaml_topic = read_kalibr_imu(conf.imu_calib_path)
    unstamped = 0
    with open_bag(roots) as reader:
        types = topic_types(reader)
        topics = BagTopics(
            _imu_topic(root, types, conf.imu_topic, yaml_topic),
            _camera_topics(root, types, conf, chain),
            _gt_topic(root, types, conf.gt_topic),
        )
        cameras: tuple[CameraCalibration, ...] = ()
        if chain and topics.cameras:
            cameras = chain.cameras
        elif topics.cameras:  # the bag's CameraInfo, read and checked before writing
            cameras = bag_cameras(reader, topics.cameras, topics.imu, root)
        cam_of = {t: i for i, t in enumerate(topics.cameras)}
        wanted = [topics.imu, *topics.cameras, *filter(None, [topics.ground_truth])]
        total = sum(types[t][1] for t in wanted)
        with AslStreamWriter(dest_root, len(topics.cameras)) as writer:
            stream = messages(reader, wanted, root)
            for m in tqdm(stream, total=total, desc="import", unit="msg", disable=None):
                where = f"{root}: topic {m.topic} message {m.index}"
                unstamped += not m.stamped
                if m.topic == topics.imu:
                    writer.imu(m.stamp_ns, *imu_values(m.msg), where)
                elif m.topic in cam_of:
                    image = image_array(m.msg, m.msgtype, where)
                    writer.image(cam_of[m.topic], m.stamp_ns, image, where)
                else:
                    writer.pose(m.stamp_ns, *pose_values(m.msg, m.msgtype), where)
            td_s = chain.td_s if chain and topics.cameras else None
            where = str(chain.path) if chain else str(root)
            stats = writer.finish(cameras, noise, td_s, where)
    _check_counts(root, topics, stats)
    if unstamped:
        logger.warning(
            "%s: %d messages have a zero header stamp; their receive time is used",
            root,
            unstamped,
        )
    return BagImport(root, topics, stats, unstamped)


def _check_counts(root: Path, topics: BagTopics, stats: AslStats) -> None:
    if stats.imu.count < 2:
        raise InputError(
            f"{root}: topic {topics.imu} has {stats.imu.count} IMU message(s); an"
            " import needs the IMU"
        )
    for topic, cam in zip(topics.cameras, stats.cameras, strict=True):
        if cam.count == 0:
            raise InputError(f"{root}: camera topic {topic} has no messages")


def read_bag_imu(path: Path, topic: str | None = None) -> tuple[ImuSamples, str, int]:
    """The IMU of a bag (a static log, held in memory), sorted by header stamp, repeats
    dropped: (samples with t from the first stamp, the topic, repeats dropped)."""
    root = bag_root(path) or Path(path)
    with open_bag(root) as reader:
        types = topic_types(reader)
        chosen = _imu_topic(root, types, topic, "")
        ns, values = [], []
        for m in messages(reader, [chosen], root):
            ns.append(m.stamp_ns)
            values.append(np.concatenate(imu_values(m.msg)))
    if len(ns) < 2:
        raise InputError(f"{root}: topic {chosen} has {len(ns)} IMU message(s)")
    order = np.argsort(np.array(ns, dtype=np.int64), kind="stable")
    stamps = np.array(ns, dtype=np.int64)[order]
    data = np.array(values, dtype=float)[order]
    keep = np.r_[True, np.diff(stamps) > 0]
    t = (stamps[keep] - stamps[0]) * 1e-9
    try:
        samples = ImuSamples(t, data[keep, 0:3], data[keep, 3:6])
    except InputError as exc:
        raise InputError(f"{root}: topic {chosen}: {exc}") from None
    return samples, chosen, int((~keep).sum())
