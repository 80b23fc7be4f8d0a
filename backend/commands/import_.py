"""`mobivio import SOURCE OUT_DIR`: a ROS bag or a phone recording -> ASL folder."""

from __future__ import annotations

import argparse
from pathlib import Path

from .common import check_output_dir


def add_import(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "import",
        help="ROS bag or phone recording (+ Kalibr calibration) -> ASL folder",
        description="Write an ASL sequence folder (which every command reads) from a"
        " ROS 1 .bag, a ROS 2 bag folder (sqlite3 or mcap), an OpenCamera Sensors"
        " export or the generic phone layout (imu.csv + frames.csv + images/ or"
        " video). Bags are streamed: memory stays flat however large the bag. Times"
        " are the messages' header stamps; Kalibr's timeshift_cam_imu is kept as the"
        " time-offset prior (t_imu = t_cam + td).",
    )
    p.add_argument(
        "source",
        type=Path,
        nargs="+",
        metavar="SOURCE",
        help="bag or recording; several bags (or a folder of bags) of one recording"
        " are merged in time order",
    )
    p.add_argument("out_dir", type=Path, metavar="OUT_DIR", help="folder to write")
    p.add_argument(
        "--calib",
        type=Path,
        metavar="CAMCHAIN_YAML",
        help="Kalibr camchain-imucam.yaml (pinhole-radtan or pinhole-equi)",
    )
    p.add_argument(
        "--imu-calib",
        type=Path,
        metavar="IMU_YAML",
        help="Kalibr imu.yaml (noise densities, random walks) -> device.yaml",
    )
    p.add_argument("--imu-topic", metavar="T", help="sensor_msgs/Imu topic")
    p.add_argument(
        "--cam-topic",
        action="extend",
        nargs="+",
        default=[],
        metavar="T",
        help="image topic of cam0, cam1, ... [the camchain's rostopic]",
    )
    p.add_argument("--gt-topic", metavar="T", help="ground-truth pose topic")
    p.add_argument("--imu-only", action="store_true", help="bags: import the IMU only")
    p.add_argument("--overwrite", action="store_true", help="replace OUT_DIR")
    p.set_defaults(func=run_import)


def run_import(args: argparse.Namespace) -> int:
    from frontend.datasets.atomic import atomic_dir
    from frontend.datasets.bag_import import BagImportConfig, import_bag
    from frontend.datasets.phone import import_phone, phone_layout
    from frontend.datasets.rosbag import bags_in_folder, is_bag
    from frontend.errors import InputError, MissingInputError

    for path in args.source:
        if not path.exists():
            raise MissingInputError(f"{path}: not found")
    src = args.source[0]
    bags = [p for p in args.source if is_bag(p)]
    if len(args.source) > 1:
        if len(bags) < len(args.source):
            other = next(p for p in args.source if not is_bag(p))
            raise InputError(
                f"{other}: not a ROS bag; several sources are the bags of one"
                " recording (a phone recording is imported alone)"
            )
    elif not bags and phone_layout(src) is None:
        bags = bags_in_folder(src)  # a recording split over several bags
        if not bags:
            raise MissingInputError(
                f"{src}: not a ROS bag (.bag, or a folder with metadata.yaml), a"
                " folder of bags, nor a phone recording (OpenCamera Sensors"
                " *_gyro.csv + *_accel.csv, or imu.csv + frames.csv)"
            )
    bag = bool(bags)
    if not bag and (args.imu_topic or args.cam_topic or args.gt_topic):
        raise InputError(f"{src}: --imu-topic, --cam-topic, --gt-topic: bags only")
    check_output_dir(
        args.out_dir, args.overwrite, [*args.source, args.calib, args.imu_calib]
    )
    with atomic_dir(args.out_dir) as tmp:
        if bag:
            conf = BagImportConfig(
                calib_path=args.calib,
                imu_calib_path=args.imu_calib,
                imu_topic=args.imu_topic,
                cam_topics=tuple(args.cam_topic),
                gt_topic=args.gt_topic,
                imu_only=args.imu_only,
            )
            bag_result = import_bag(bags, tmp, conf)
            stats = bag_result.stats
            topics = [bag_result.topics.imu, *bag_result.topics.cameras]
        else:
            stats = import_phone(src, tmp, args.calib, args.imu_calib).stats
            topics = []
    s = stats
    parts = [f"IMU {s.imu.count} samples at {s.imu.rate_hz:.2f} Hz"]
    for i, c in enumerate(s.cameras):
        parts.append(f"cam{i} {c.count} frames at {c.rate_hz:.2f} Hz")
    if s.ground_truth.count:
        parts.append(f"ground truth {s.ground_truth.count} poses")
    dropped = s.imu.duplicates + sum(c.duplicates for c in s.cameras)
    if dropped:
        parts.append(f"{dropped} repeated stamps dropped")
    where = f" ({', '.join(topics)})" if topics else ""
    print(f"wrote {args.out_dir}: {', '.join(parts)}{where}")
    return 0
