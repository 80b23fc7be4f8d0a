"""Bad bags, Kalibr files, TUM-VI folders and phone recordings: each ends with one
line naming the file, the field and the fix, exit code 2, no traceback, no output
folder (the style of tests/test_bad_input.py; inputs are built here, tiny)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import yaml

from frontend.datasets.bag_write import BagWriter
from frontend.datasets.kalibr import camchain_text
from frontend.types import CameraCalibration, CameraModel

from .conftest import cli

T0 = 1_000_000_000


def camera(width: int = 64, height: int = 48) -> CameraCalibration:
    model = CameraModel.from_intrinsics(width, height, [50, 50, 31.5, 23.5])
    return CameraCalibration("cam0", model, np.eye(4), 0.0)


def camchain(d: Path, edit: Callable[[dict], None] | None = None, **kw) -> Path:
    data = yaml.safe_load(camchain_text([camera(**kw)], 0.0, ["/cam0/image_raw"]))
    if edit is not None:
        edit(data)
    path = d / "camchain-imucam.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def bag(
    d: Path,
    storage: str = "ros1",
    imu_topics: tuple[str, ...] = ("/imu0",),
    encoding: str | None = None,
    backwards: bool = False,
    pose_topics: tuple[str, ...] = (),
) -> Path:
    """1 s of IMU at 200 Hz and 64x48 images at 20 Hz (and poses at 100 Hz on
    `pose_topics`, geometry_msgs/PoseStamped)."""
    path = d / ("rec.bag" if storage == "ros1" else "rec")
    rng = np.random.default_rng(0)
    with BagWriter(path, storage) as w:
        for i in range(200):
            ns = T0 + i * 5_000_000
            late = 800_000_000 if backwards and i == 180 else 0  # stamped 0.8 s early
            for topic in imu_topics:
                w.imu(topic, ns - late, np.zeros(3), np.array([0, 0, 9.81]), ns)
            if i % 10 == 0:
                image = (rng.random((48, 64)) * 255).astype(np.uint8)
                w.image("/cam0/image_raw", ns, image)
            if i % 2 == 0:
                for topic in pose_topics:
                    w.pose(topic, ns, np.array([0.01 * i, 0, 0]), np.r_[1.0, 0, 0, 0])
    if encoding is not None:  # rewrite with another encoding name
        path.unlink()
        with BagWriter(path, storage) as w:
            msgtype = "sensor_msgs/msg/Image"
            img = w._type(msgtype)(
                header=w._header(T0, "cam"),
                height=48,
                width=64,
                encoding=encoding,
                is_bigendian=0,
                step=64,
                data=np.zeros(64 * 48, np.uint8),
            )
            w.imu("/imu0", T0, np.zeros(3), np.array([0.0, 0.0, 9.81]))
            w._write("/cam0/image_raw", msgtype, T0, img)
            w.imu("/imu0", T0 + 10**7, np.zeros(3), np.array([0.0, 0.0, 9.81]))
    return path


def imports(**kw) -> Callable[[Path], list[str]]:
    """`mobivio import BAG OUT --calib CAMCHAIN` with the bag and camchain built."""
    calib_kw = kw.pop("calib_kw", {})
    edit = kw.pop("edit", None)
    extra = kw.pop("extra", [])

    def build(d: Path) -> list[str]:
        src = bag(d, **kw)
        calib = camchain(d, edit, **calib_kw)
        return ["import", str(src), str(d / "out"), "--calib", str(calib), *extra]

    return build


def model(name: str, distortion: str = "none") -> Callable[[dict], None]:
    def edit(data: dict) -> None:
        data["cam0"]["camera_model"] = name
        data["cam0"]["distortion_model"] = distortion

    return edit


def truncated(d: Path) -> list[str]:
    src = bag(d)
    src.write_bytes(src.read_bytes()[:3000])
    return ["import", str(src), str(d / "out"), "--calib", str(camchain(d))]


def damaged(d: Path) -> list[str]:
    """64 bytes flipped inside a chunk: the index reads, a message header does not."""
    src = bag(d)
    data = bytearray(src.read_bytes())
    off = len(data) * 12 // 20
    data[off : off + 64] = bytes(b ^ 0x5A for b in data[off : off + 64])
    src.write_bytes(bytes(data))
    return ["import", str(src), str(d / "out"), "--calib", str(camchain(d))]


def metadata_bomb(d: Path) -> list[str]:
    folder = bag(d, storage="mcap")
    lines = ["a0: &a0 [x, y]"] + [
        f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 10)
    ]
    (folder / "metadata.yaml").write_text("\n".join(lines) + "\n")
    return ["import", str(folder), str(d / "out"), "--calib", str(camchain(d))]


def no_suffix(d: Path) -> list[str]:
    src = bag(d)
    return ["imu", "characterize", str(src.rename(d / "rec")), "--out", str(d / "out")]


def mcap_alone(d: Path) -> list[str]:
    folder = bag(d, storage="mcap")
    (folder / "metadata.yaml").unlink()
    return ["import", str(next(folder.glob("*.mcap"))), str(d / "out")]


def phone(d: Path, gyro: str, frames: str | None = None, calib: bool = True):
    rec = d / "rec"
    rec.mkdir()
    (rec / "imu.csv").write_text(gyro)
    (rec / "frames.csv").write_text(frames or "t_ns,filename\n1,a.png\n2,b.png\n")
    argv = ["import", str(rec), str(d / "out")]
    return argv + (["--calib", str(camchain(d))] if calib else [])


IMU_OK = "t_ns,gx,gy,gz,ax,ay,az\n" + "".join(
    f"{T0 + i * 10**7},0,0,0,0,0,9.81\n" for i in range(50)
)

CASES: dict[str, tuple[Callable[[Path], list[str]], str]] = {
    "bag-truncated": (truncated, "not a readable ROS bag"),
    "bag-damaged-chunk": (damaged, "damaged after 133 messages"),
    "bag-without-suffix": (no_suffix, "rename it to rec.bag"),
    "characterize-binary-log": (
        lambda d: [
            "imu",
            "characterize",
            str(_write_bytes(d / "log.csv", b"\x00\xbf\xff" * 50)),
            "--out",
            str(d / "out"),
        ],
        "not a text file",
    ),
    "mcap-without-metadata": (mcap_alone, "metadata.yaml"),
    "mcap-metadata-bomb": (metadata_bomb, "YAML aliases expand to more than"),
    "bag-two-imu-topics": (
        imports(imu_topics=("/imu0", "/imu1")),
        "2 sensor_msgs/Imu topics (/imu0, /imu1); choose one with --imu-topic",
    ),
    # README: "when that is ambiguous the error lists the candidates for ...
    # --gt-topic" (it was a warning, exit 0 and no ground truth)
    "bag-two-pose-topics": (
        imports(pose_topics=("/vicon/pose", "/groundtruth/pose")),
        "2 ground-truth pose topics (/groundtruth/pose, /vicon/pose); choose one"
        " with --gt-topic",
    ),
    "bags-ros1-and-ros2": (
        lambda d: [
            "import",
            str(bag(d)),
            str(bag(d, storage="mcap")),
            str(d / "out"),
            "--calib",
            str(camchain(d)),
        ],
        "ROS 1 and ROS 2 bags mixed",
    ),
    "bags-and-a-csv": (
        lambda d: [
            "import",
            str(bag(d)),
            str(_write(d / "x.csv", "1,2\n")),
            str(d / "out"),
        ],
        "x.csv: not a ROS bag; several sources are the bags of one recording",
    ),
    "bag-imu-topic-unknown": (
        imports(extra=["--imu-topic", "/nope"]),
        "no topic /nope; --imu-topic must name one of: /imu0",
    ),
    "bag-imu-topic-is-image": (
        imports(extra=["--imu-topic", "/cam0/image_raw"]),
        "holds sensor_msgs/msg/Image",
    ),
    "bag-images-without-calib": (
        lambda d: ["import", str(bag(d)), str(d / "out")],
        "pass --calib CAMCHAIN_YAML",
    ),
    "bag-resolution-mismatch": (
        imports(calib_kw={"width": 640, "height": 480}),
        "cam0.resolution is 640x480 but its images are 64x48",
    ),
    "bag-bayer": (imports(encoding="bayer_rggb8"), "encoding 'bayer_rggb8'"),
    "bag-stamp-backwards": (imports(backwards=True), "before the previous"),
    "camchain-ds": (imports(edit=model("ds")), "'ds' (double sphere)"),
    "camchain-eucm": (imports(edit=model("eucm")), "'eucm' (extended unified)"),
    "camchain-omni": (imports(edit=model("omni", "radtan")), "'omni'"),
    "camchain-fov": (
        imports(edit=model("pinhole", "fov")),
        "cam0.distortion_model 'fov' is not supported",
    ),
    "camchain-no-extrinsics": (
        imports(edit=lambda c: c["cam0"].pop("T_cam_imu")),
        "cam0.T_cam_imu is missing",
    ),
    "camchain-not-rigid": (
        imports(edit=lambda c: c["cam0"]["T_cam_imu"][0].__setitem__(0, 2.0)),
        "cam0.T_cam_imu",
    ),
    "camchain-timeshift-ms": (
        imports(edit=lambda c: c["cam0"].__setitem__("timeshift_cam_imu", 5.8)),
        "check the unit (seconds)",
    ),
    "imu-yaml-missing": (
        lambda d: (
            imports()(d)
            + ["--imu-calib", str(_write(d / "imu.yaml", "update_rate: 200\n"))]
        ),
        "accelerometer_noise_density is missing",
    ),
    "phone-no-calib": (lambda d: phone(d, IMU_OK, calib=False), "pass --calib"),
    "phone-time-unit": (
        lambda d: phone(d, IMU_OK.replace("t_ns", "time")),
        "does not name the time unit; call it t_ns",
    ),
    "phone-bad-row": (
        lambda d: phone(d, IMU_OK + "5,abc,0,0,0,0,9.8\n"),
        "imu.csv: line 52",
    ),
    "phone-seconds-header-ns-values": (  # 1.6e18 "s": beyond int64 nanoseconds
        lambda d: phone(d, IMU_OK.replace("t_ns", "t_s").replace("\n1", "\n16")),
        "is out of range; is the time column really in s?",
    ),
    "phone-stray-stamp": (
        lambda d: phone(d, IMU_OK + f"{T0 * 10**9},0,0,0,0,0,9.81\n"),
        "imu.csv: the stamps jump from",
    ),
    "phone-missing-image": (
        lambda d: phone(
            d, IMU_OK, f"t_ns,filename\n{T0 + 10**8},a.png\n{T0 + 2 * 10**8},b.png\n"
        ),
        "a.png: image not found (named in",
    ),
    "phone-frame-name": (
        lambda d: phone(d, IMU_OK, "t_ns,filename\n1,../x.png\n2,b.png\n"),
        "is not a plain folder or file name",
    ),
    "run-bag-no-calibration": (
        lambda d: ["run", str(bag(d)), "--out", str(d / "out")],
        "no Kalibr calibration beside the bag",
    ),
    "characterize-bag-two-imus": (
        lambda d: [
            "imu",
            "characterize",
            str(bag(d, imu_topics=("/a", "/b"))),
            "--out",
            str(d / "out"),
        ],
        "choose one with --imu-topic",
    ),
}


def _write_bytes(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_field_input(name: str, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("MOBIVIO_CACHE_DIR", str(tmp_path / "cache"))
    build, expect = CASES[name]
    argv = build(tmp_path)
    code, _, err = cli(argv, tmp_path)
    assert "Traceback" not in err, err
    errors = [ln for ln in err.splitlines() if ": error: " in ln]
    assert code == 2, (code, err)
    assert len(errors) == 1 and err.strip().splitlines()[-1] == errors[0], err
    assert expect in errors[0], errors[0]
    assert not (tmp_path / "out").exists()


def test_two_pose_topics_import_with_gt_topic(tmp_path: Path) -> None:
    """The fix the error names works: `--gt-topic` picks one of the two pose topics
    (bag written by rosbags through `BagWriter`, geometry_msgs/PoseStamped)."""
    src = bag(tmp_path, pose_topics=("/vicon/pose", "/groundtruth/pose"))
    argv = [
        "import",
        str(src),
        str(tmp_path / "out"),
        "--calib",
        str(camchain(tmp_path)),
    ]
    code, _, err = cli([*argv, "--gt-topic", "/vicon/pose"], tmp_path)
    assert code == 0, err
    gt = tmp_path / "out" / "mav0" / "state_groundtruth_estimate0" / "data.csv"
    assert len(gt.read_text().splitlines()) == 1 + 100
