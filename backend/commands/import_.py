"""`mobivio import SOURCE OUT_DIR`: a ROS bag, a phone recording or a video with an
embedded IMU (GoPro GPMF; a folder of them) -> ASL folder."""

from __future__ import annotations

import argparse
from pathlib import Path

from .common import check_output_dir


def add_import(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "import",
        help="ROS bag, phone recording or GoPro video -> ASL folder",
        description="Write an ASL sequence folder (which every command reads) from a"
        " ROS 1 .bag, a ROS 2 bag folder (sqlite3 or mcap), an OpenCamera Sensors"
        " export, the generic phone layout (imu.csv + frames.csv + images/ or"
        " video), or a video with its IMU in the file (GoPro HERO5-HERO7 Black GPMF;"
        " a folder of such videos gives OUT_DIR/<video stem>/ each). Bags are"
        " streamed: memory stays flat however large the bag. Times are the"
        " messages' header stamps; Kalibr's timeshift_cam_imu is kept as the"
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
        help="Kalibr camchain-imucam.yaml (pinhole-radtan or pinhole-equi; for a"
        " video, e.g. from `mobivio calibrate`: replaces --lens and the documented"
        " axes)",
    )
    p.add_argument(
        "--imu-calib",
        type=Path,
        metavar="IMU_YAML",
        help="Kalibr imu.yaml (noise densities, random walks) -> device.yaml",
    )
    p.add_argument(
        "--lens",
        type=Path,
        metavar="PROFILE_JSON",
        help="videos: gyroflow lens profile (else the intrinsics are a guess)",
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
    from frontend.datasets.video_imu import is_video, videos_in
    from frontend.errors import InputError, MissingInputError

    for path in args.source:
        if not path.exists():
            raise MissingInputError(f"{path}: not found")
    src = args.source[0]
    bags = [p for p in args.source if is_bag(p)]
    videos: list[Path] = []
    if len(args.source) > 1:
        if len(bags) < len(args.source):
            other = next(p for p in args.source if not is_bag(p))
            raise InputError(
                f"{other}: not a ROS bag; several sources are the bags of one"
                " recording (a phone recording or a video is imported alone)"
            )
    elif not bags and phone_layout(src) is None:
        videos = [src] if is_video(src) else videos_in(src)
        if not videos:
            bags = bags_in_folder(src)  # a recording split over several bags
        if not (bags or videos):
            raise MissingInputError(
                f"{src}: not a ROS bag (.bag, or a folder with metadata.yaml), a"
                " folder of bags, a phone recording (OpenCamera Sensors *gyro.csv +"
                " *accel.csv, or imu.csv + frames.csv), a video (.mp4, .mov, ...)"
                " nor a folder of videos"
            )
    bag = bool(bags)
    if not bag and (args.imu_topic or args.cam_topic or args.gt_topic):
        raise InputError(f"{src}: --imu-topic, --cam-topic, --gt-topic: bags only")
    if videos and (args.imu_calib or args.imu_only):
        raise InputError(
            f"{src}: a video's calibration comes from --lens (and the camera's"
            " documented axes) or --calib; --imu-calib and --imu-only are not for"
            " videos"
        )
    if videos and args.calib and args.lens:
        raise InputError(
            f"{src}: --calib (a camchain with its intrinsics) and --lens both give"
            " the intrinsics; pass one"
        )
    if args.lens and not videos:
        raise InputError(f"{src}: --lens is for videos with an embedded IMU")
    check_output_dir(
        args.out_dir,
        args.overwrite,
        [*args.source, args.calib, args.imu_calib, args.lens],
    )
    if videos:
        return _import_videos(src, videos, args)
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


def _import_videos(src: Path, videos: list[Path], args: argparse.Namespace) -> int:
    """One video -> OUT_DIR; a folder of videos -> OUT_DIR/<stem>/ each (all or
    nothing: the first video that fails stops the import and nothing is written)."""
    from frontend.datasets.atomic import atomic_dir
    from frontend.datasets.video_imu import import_video
    from frontend.errors import InputError

    stems = [v.stem for v in videos]
    if len(set(stems)) != len(stems):
        raise InputError(f"{src}: two videos share a name stem; rename one")
    lines = []
    with atomic_dir(args.out_dir) as tmp:
        for video in videos:
            dest = tmp if video == src else tmp / video.stem
            dest.mkdir(parents=True, exist_ok=True)
            try:
                r = import_video(video, dest, args.lens, args.calib)
            except InputError as exc:
                if video == src:
                    raise
                raise InputError(f"{exc} (nothing written for {src})") from None
            s = r.stats
            where = args.out_dir if video == src else args.out_dir / video.stem
            lines.append(
                f"wrote {where}: {r.camera}, IMU {s.imu.count} samples at"
                f" {s.imu.rate_hz:.2f} Hz, cam0 {s.cameras[0].count} frames at"
                f" {s.cameras[0].rate_hz:.2f} Hz, calibration: {r.calibration},"
                f" stabilisation check: {r.stabilisation.text()}"
            )
            lines += [f"  WARNING: {w}" for w in r.warnings]
    print("\n".join(lines))
    return 0
