"""Field formats in (issue 15, items 1-4): ROS bags, Kalibr files, TUM-VI as
distributed, phone recordings. Bags are written here with `rosbags` from the tiny
simulated sequence; nothing is downloaded.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from frontend.datasets import load_sequence
from frontend.datasets.bag_write import BagWriter, write_sequence_bag
from frontend.datasets.kalibr import (
    camchain_text,
    kalibr_imu_text,
    read_camchain,
    read_kalibr_imu,
)
from frontend.errors import InputError
from frontend.geometry import inverse
from frontend.types import CameraCalibration, CameraModel

from .conftest import cli


def kalibr_files(seq_dir: Path, out: Path, td_s: float = 0.0) -> tuple[Path, Path]:
    """The sequence's calibration as Kalibr files (camchain-imucam.yaml, imu.yaml)."""
    seq = load_sequence(seq_dir)
    topics = [f"/cam{i}/image_raw" for i in range(len(seq.cameras))]
    camchain, imu = out / "camchain-imucam.yaml", out / "imu.yaml"
    camchain.write_text(camchain_text(seq.cameras, td_s, topics))
    assert seq.noise is not None
    imu.write_text(kalibr_imu_text(seq.noise, "/imu0"))
    return camchain, imu


def run_ate(seq: Path, out: Path, *sets: str) -> dict:
    argv = ["run", str(seq), "--out", str(out)]
    for s in sets:
        argv += ["--set", s]
    code, _, err = cli(argv, out.parent)
    assert code == 0, err
    return json.loads((out / "metrics.json").read_text())


def test_bags_import_and_run_to_the_asl_trajectory(tiny_seq, tmp_path, monkeypatch):
    """A ROS 1 bag imported with Kalibr files, and a ROS 2 mcap bag run directly
    (Kalibr files beside it, imported into the cache), give the ASL folder's ATE
    within 1 %; the imported IMU, images and ground truth equal the source's.

    Fails if a stamp is rounded, an image is re-encoded lossily, T_cam_imu is not
    inverted (the cameras move to the other side of the IMU) or the header stamps
    are replaced by receive times.
    """
    monkeypatch.setenv("MOBIVIO_CACHE_DIR", str(tmp_path / "cache"))
    seq = load_sequence(tiny_seq)
    ros1 = tmp_path / "tiny.bag"
    write_sequence_bag(seq, ros1, "ros1")
    mcap_dir = tmp_path / "mcap"
    mcap_dir.mkdir()
    mcap = mcap_dir / "tiny"
    write_sequence_bag(seq, mcap, "mcap", compressed=True)
    camchain, imu_yaml = kalibr_files(tiny_seq, tmp_path)
    for name in ("tiny-camchain-imucam.yaml", "tiny-imu.yaml"):
        src = camchain if "camchain" in name else imu_yaml
        (mcap_dir / name).write_text(src.read_text())
    asl = tmp_path / "imported"
    code, out, err = cli(
        [
            "import",
            str(ros1),
            str(asl),
            "--calib",
            str(camchain),
            "--imu-calib",
            str(imu_yaml),
        ],
        tmp_path,
    )
    assert code == 0, err
    assert "ground truth" in out and "/cam0/image_raw" in out
    got = load_sequence(asl)
    # the bag writer stamps from float seconds: exact to a few 100 ns at epoch times
    np.testing.assert_allclose(
        got.imu.timestamps, seq.imu.timestamps, rtol=0, atol=1e-6
    )
    np.testing.assert_array_equal(got.imu.accel, seq.imu.accel)
    t_images = got.images[0].timestamps
    np.testing.assert_allclose(t_images, seq.images[0].timestamps, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(got.images[0].load(5), seq.images[0].load(5))
    np.testing.assert_allclose(
        got.cameras[0].body_from_cam, seq.cameras[0].body_from_cam, atol=1e-12
    )
    assert got.ground_truth is not None and seq.ground_truth is not None
    np.testing.assert_allclose(
        got.ground_truth.world_from_body, seq.ground_truth.world_from_body, atol=1e-9
    )
    assert got.noise is not None and got.noise.rate_hz == pytest.approx(48.53)
    imu_noise, _ = read_kalibr_imu(imu_yaml)
    np.testing.assert_allclose(got.noise.accel_sigma, imu_noise.accel_sigma)
    # one noise model for all three: imu.yaml holds Kalibr's scalar densities (the
    # largest of the tablet's per-axis ones; the RMS before) and no turn-on bias,
    # which alone moved the ATE by 1.2 % here (RMS); what is compared is the import
    device = f"noise.device={tiny_seq / 'device.yaml'}"
    device_sets = (device, "parallel_frontend=false")
    base = run_ate(tiny_seq, tmp_path / "run_asl", *device_sets)["ate"]["rmse_m"]
    for source, name in ((asl, "run_ros1"), (mcap, "run_mcap")):
        ate = run_ate(source, tmp_path / name, *device_sets)["ate"]["rmse_m"]
        assert abs(ate - base) <= 0.01 * base, (name, ate, base)
    assert len(list((tmp_path / "cache" / "bags").iterdir())) == 1
    code, out, err = cli(["info", str(mcap)], tmp_path)  # any command, same cache
    assert code == 0 and "Traceback" not in err, err
    assert len(list((tmp_path / "cache" / "bags").iterdir())) == 1


KALIBR_T_CAM_IMU = [  # cam0 of Kalibr's own example camchain-imucam-camera_imu.yaml
    [
        -0.9995184472361309,
        0.021876089843145007,
        -0.022007051775495362,
        0.04246317973602691,
    ],
    [
        0.025341655517008066,
        0.9847584328334349,
        -0.1720715823693607,
        0.0005184030993907625,
    ],
    [
        0.017907376422356798,
        -0.17254641594832693,
        -0.984838596021224,
        -0.015973750407470507,
    ],
    [0.0, 0.0, 0.0, 1.0],
]


def test_kalibr_camchain_conventions(tmp_path):
    """T_cam_imu is cam_from_imu (inverted to body_from_cam), T_cn_cnm1 is
    cam1_from_cam0 and chains when cam1 has no T_cam_imu, timeshift_cam_imu keeps
    Kalibr's sign; Kalibr's example layout reads as written."""
    import yaml

    example = {
        "cam0": {
            "T_cam_imu": KALIBR_T_CAM_IMU,
            "cam_overlaps": [],
            "camera_model": "pinhole",
            "distortion_coeffs": [-0.0274, 0.0951, -0.1128, 0.0512],
            "distortion_model": "equidistant",
            "intrinsics": [274.516, 275.335, 313.614, 251.556],
            "resolution": [640, 480],
            "rostopic": "/cam0/image_raw",
            "timeshift_cam_imu": -0.005869528576852833,
        }
    }
    path = tmp_path / "camchain-imucam.yaml"
    path.write_text(yaml.safe_dump(example))
    chain = read_camchain(path)
    cam = chain.cameras[0]
    np.testing.assert_allclose(
        cam.body_from_cam @ np.array(KALIBR_T_CAM_IMU), np.eye(4), atol=1e-12
    )
    assert cam.model.distortion_model.value == "equidistant"
    assert chain.td_s == pytest.approx(-0.005869528576852833)
    assert chain.topics == ("/cam0/image_raw",)
    # a second camera 11 cm to the right of cam0 (camera x), given by T_cn_cnm1 only
    cam1_from_cam0 = np.eye(4)
    cam1_from_cam0[0, 3] = -0.11
    example["cam1"] = dict(example["cam0"], T_cn_cnm1=cam1_from_cam0.tolist())
    del example["cam1"]["T_cam_imu"]
    path.write_text(yaml.safe_dump(example))
    cam1 = read_camchain(path).cameras[1]
    np.testing.assert_allclose(
        inverse(cam1.body_from_cam) @ cam.body_from_cam, cam1_from_cam0, atol=1e-12
    )
    # both given and inconsistent: refused, naming the field
    example["cam1"]["T_cam_imu"] = KALIBR_T_CAM_IMU
    path.write_text(yaml.safe_dump(example))
    with pytest.raises(InputError, match="cam1.T_cn_cnm1 disagrees"):
        read_camchain(path)
    # the writer's text reads back to the same cameras
    cams = [cam, cam1]
    path.write_text(camchain_text(cams, 0.002, ["/a", "/b"]))
    back = read_camchain(path)
    for a, b in zip(back.cameras, cams, strict=True):
        np.testing.assert_allclose(a.body_from_cam, b.body_from_cam, atol=1e-12)
        np.testing.assert_allclose(a.model.K, b.model.K)
    assert back.td_s == 0.002


def test_kalibr_imu_yaml_flat_and_nested(tmp_path):
    """Kalibr's input imu.yaml (flat) and its output (under imu0:) give the same
    device: sigma per sample = density * sqrt(update_rate)."""
    flat = (
        "accelerometer_noise_density: 1.86e-03\naccelerometer_random_walk: 4.33e-04\n"
        "gyroscope_noise_density: 1.87e-04\ngyroscope_random_walk: 2.66e-05\n"
        "rostopic: /imu0\nupdate_rate: 500.0\n"
    )
    (tmp_path / "imu.yaml").write_text(flat)
    nested = "imu0:\n  T_i_b: [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\n" + "".join(
        f"  {line}\n" for line in flat.splitlines()
    )
    (tmp_path / "imu-out.yaml").write_text(nested)
    a, topic = read_kalibr_imu(tmp_path / "imu.yaml")
    b, _ = read_kalibr_imu(tmp_path / "imu-out.yaml")
    assert topic == "/imu0"
    np.testing.assert_allclose(a.accel_sigma, 1.86e-3 * np.sqrt(500.0))
    np.testing.assert_allclose(a.gyro_random_walk, 2.66e-5)
    np.testing.assert_allclose(b.gyro_sigma, a.gyro_sigma)
    assert a.rate_hz == b.rate_hz == 500.0


def test_sequence_td_becomes_the_timing_prior(tiny_seq):
    """A sequence stating timeshift_cam_imu sets `timing.td_s` unless the config
    sets one; the sign is Kalibr's (t_imu = t_cam + td)."""
    import dataclasses

    from backend.stages import pipeline_config, resolve_timing

    seq = dataclasses.replace(load_sequence(tiny_seq), td_s=-0.012)
    assert resolve_timing(pipeline_config(), seq).timing.td_s == -0.012
    conf = pipeline_config(overrides=["timing.td_s=0.003"])
    assert resolve_timing(conf, seq).timing.td_s == 0.003


def test_sensor_yaml_readout_becomes_the_timing_readout(tiny_seq, tmp_path):
    """cam0's `rolling_shutter_readout_s` (written by the simulator for a rolling
    shutter) sets `timing.readout_s` unless the config sets one (0 included); a
    value that is not a readout time is refused naming the file."""
    import shutil

    from backend.stages import pipeline_config, resolve_timing
    from frontend.errors import InputError

    seq_dir = tmp_path / "seq"
    shutil.copytree(tiny_seq, seq_dir)
    sensor = seq_dir / "mav0" / "cam0" / "sensor.yaml"
    text = sensor.read_text()
    sensor.write_text(text + "rolling_shutter_readout_s: 0.025\n")
    seq = load_sequence(seq_dir)
    assert seq.readout_s == 0.025
    assert resolve_timing(pipeline_config(), seq).timing.readout_s == 0.025
    conf = pipeline_config(overrides=["timing.readout_s=0.03"])
    assert resolve_timing(conf, seq).timing.readout_s == 0.03
    conf = pipeline_config(overrides=["timing.readout_s=0"])  # global shutter
    assert resolve_timing(conf, seq).timing.readout_s == 0.0
    sensor.write_text(text + "rolling_shutter_readout_s: 25\n")  # ms, not s
    with pytest.raises(InputError, match="sensor.yaml: rolling_shutter_readout_s"):
        load_sequence(seq_dir)


# TUM-VI's dso/camchain.yaml as its 512_16 sequences ship it (resolution as is)
TUMVI_CAMCHAIN = """cam0:
  T_cam_imu:
  - [-0.9995250378696743, 0.029615343885863205, -0.008522328211654736, 0.04727988224914392]
  - [0.0075019185074052044, -0.03439736061393144, -0.9993800792498829, -0.047443232143367084]
  - [-0.02989013031643309, -0.998969345370175, 0.03415885127385616, -0.0681999605066297]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [1]
  camera_model: pinhole
  distortion_coeffs: [0.0034823894022493434, 0.0007150348452162257, -0.0020532361418706202,
    0.00020293673591811182]
  distortion_model: equidistant
  intrinsics: [190.97847715128717, 190.9733070521226, 254.93170605935475, 256.8974428996504]
  resolution: [512, 512]
  rostopic: /cam0/image_raw
cam1:
  T_cam_imu:
  - [-0.9995110484978581, 0.030299116376600627, -0.0077218830287333565, -0.053697434688869734]
  - [0.008104079263822521, 0.012511643720192351, -0.9998888851620987, -0.046131737923635924]
  - [-0.030199136245891378, -0.9994625667418545, -0.012751072573940885, -0.07149261284195751]
  - [0.0, 0.0, 0.0, 1.0]
  T_cn_cnm1:
  - [0.9999994457734953, -0.0008233639921576076, -0.0006561436136444361, -0.10106110275180535]
  - [0.0007916877528168117, 0.9988994619156757, -0.04689603624058988, -0.0019764575873431013]
  - [0.0006940340102242531, 0.04689549078870055, 0.9988995601463054, -0.0011756424802046581]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [0]
  camera_model: pinhole
  distortion_coeffs: [0.0034003170790442797, 0.001766278153469831, -0.00266312569781606,
    0.0003299517423931039]
  distortion_model: equidistant
  intrinsics: [190.44236969414825, 190.4344384721956, 252.59949716835982, 254.91723064636983]
  resolution: [512, 512]
  rostopic: /cam1/image_raw
"""  # noqa: E501
TUMVI_IMU = """rostopic: /imu0
update_rate: 200.0  # Hz

#accelerometer_noise_density: 0.0014     # m/s^1.5
accelerometer_noise_density: 0.0028     # m/s^1.5
accelerometer_random_walk:   0.00086    # m/s^2.5
gyroscope_noise_density:     0.00016    # rad/s^0.5
gyroscope_random_walk:       0.000022   # rad/s^1.5
"""


def tumvi_sequence(root: Path, bits: int = 16) -> Path:
    """A TUM-VI sequence as its tarball extracts: no sensor.yaml, dso/ beside mav0,
    512x512 PNGs, mocap0 with a 2 s gap (the rig left the room)."""
    seq = root / "dataset-room1_512_16"
    (seq / "dso").mkdir(parents=True)
    (seq / "dso/camchain.yaml").write_text(TUMVI_CAMCHAIN)
    (seq / "dso/imu_config.yaml").write_text(TUMVI_IMU)
    t0 = 1520530308199447626
    stamps = [t0 + i * 50_000_000 for i in range(4)]
    rng = np.random.default_rng(0)
    for cam in ("cam0", "cam1"):
        (seq / f"mav0/{cam}/data").mkdir(parents=True)
        for t in stamps:
            top = 65535 if bits == 16 else 255
            frame = (rng.random((512, 512)) * top).astype(
                np.uint16 if bits == 16 else np.uint8
            )
            cv2.imwrite(str(seq / f"mav0/{cam}/data/{t}.png"), frame)
        (seq / f"mav0/{cam}/data.csv").write_text(
            "#timestamp [ns],filename\n" + "".join(f"{t},{t}.png\n" for t in stamps)
        )
    (seq / "mav0/imu0").mkdir()
    (seq / "mav0/imu0/data.csv").write_text(
        "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
        "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]\n"
        + "".join(
            f"{t0 - 20_000_000 + 5_000_000 * k},0.1,-0.08,0.02,-0.35,0.0,9.92\n"
            for k in range(60)
        )
    )
    (seq / "mav0/mocap0").mkdir()
    mocap = [t0 + k * 8_333_333 for k in range(6)] + [
        t0 + 2_100_000_000 + k * 8_333_333 for k in range(3)
    ]
    (seq / "mav0/mocap0/data.csv").write_text(
        "#timestamp [ns], p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m],"
        " q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z []\n"
        + "".join(
            f"{t},{0.84 + 0.01 * k},-0.22,1.25,0.9996,0.0037,0.0097,-0.0243\n"
            for k, t in enumerate(mocap)
        )
    )
    return seq


@pytest.mark.parametrize("bits", [16, 8])
def test_tumvi_as_distributed(tmp_path, bits):
    """TUM-VI's folder reads as is: cameras from dso/camchain.yaml (equidistant,
    T_cam_imu inverted, its T_cn_cnm1 consistent), noise from dso/imu_config.yaml,
    16-bit images as their high byte, mocap0 as ground truth; evaluation does not
    interpolate across the mocap gap."""
    from backend.evaluation.metrics import interpolate

    seq = load_sequence(tumvi_sequence(tmp_path, bits))
    assert [c.model.distortion_model.value for c in seq.cameras] == ["equidistant"] * 2
    cam_from_imu = np.array(yaml_matrix(TUMVI_CAMCHAIN, "cam1"))
    np.testing.assert_allclose(
        seq.cameras[1].body_from_cam @ cam_from_imu, np.eye(4), atol=1e-12
    )
    assert seq.cameras[0].rate_hz == pytest.approx(20.0)
    assert seq.noise is not None
    np.testing.assert_allclose(seq.noise.accel_sigma, 0.0028 * np.sqrt(200.0))
    np.testing.assert_allclose(seq.noise.gyro_random_walk, 0.000022)
    raw = cv2.imread(str(seq.images[0].paths[1]), cv2.IMREAD_UNCHANGED)
    expected = (raw >> 8).astype(np.uint8) if bits == 16 else raw
    np.testing.assert_array_equal(seq.images[0].load(1), expected)
    gt = seq.ground_truth
    assert gt is not None and len(gt) == 9
    t = np.array([gt.timestamps[2] + 0.001, gt.timestamps[5] + 1.0, gt.timestamps[7]])
    kept = interpolate(gt, t).timestamps
    np.testing.assert_array_equal(kept, t[[0, 2]])


def yaml_matrix(text: str, cam: str) -> list:
    import yaml

    return yaml.safe_load(text)[cam]["T_cam_imu"]


def one_camera_camchain(path: Path, width: int = 64, height: int = 48) -> Path:
    model = CameraModel.from_intrinsics(width, height, [50, 50, 31.5, 23.5])
    cam = CameraCalibration("cam0", model, np.eye(4), 0.0)
    path.write_text(camchain_text([cam], -0.015))
    return path


def write_video(path: Path, frames: list[np.ndarray]) -> None:
    h, w = frames[0].shape
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30, (w, h))
    assert writer.isOpened()
    for f in frames:
        writer.write(cv2.cvtColor(f, cv2.COLOR_GRAY2BGR))
    writer.release()


JAVA_FLOATS = ["-1.2207031E-4", "0.0012207031", "1.0E-5", "-0.03540039", "3.0517578E-5"]
"""Gyro values as Java's `Float.toString` prints them (the app appends the float
`event.values[j]` to a StringBuilder): scientific notation with a capital E below
1e-3, at most 9 significant digits."""


@pytest.mark.parametrize("sep", ["", "_"], ids=["as_the_app_writes", "as_readme"])
def test_opencamera_sensors_export(tmp_path, sep):
    """OpenCamera Sensors' files as the app writes them (prime-slam/OpenCamera-Sensors
    at 1e28b2b: `RawSensorInfo.java` passes "gyro"/"accel" as the suffix of
    `StorageUtils.createMediaFilename`, which returns prefix + date + suffix, so the
    gyro file is `VID_20240101_120000gyro.csv`; `VideoFrameInfo.java` writes
    `VID_<date>_imu_timestamps.csv`; `StorageUtilsWrapper.getRawSensorInfoFolder`
    puts them in a folder named for the date, the video one level up; rows
    `x,y,z,timestamp` with Java's float text, no header) and as the app's README
    spells them (`_gyro.csv`). The IMU is put on the gyro's irregular 48.53 Hz stamps
    with the accelerometer interpolated, frames i <-> stamp i, the camchain's
    timeshift kept."""
    rng = np.random.default_rng(1)
    rec = tmp_path / "20240101_120000"
    rec.mkdir()
    video = "VID_20240101_120000"
    t0 = 7_000_000_000
    n = 12
    frames = [
        np.full((48, 64), 20 * i, np.uint8)
        + (rng.random((48, 64)) * 20).astype(np.uint8)
        for i in range(n)
    ]
    write_video(tmp_path / f"{video}.mp4", frames)  # in the parent, as the app does
    frame_ns = [t0 + i * 33_333_333 for i in range(n)]
    (rec / f"{video}_imu_timestamps.csv").write_text(
        "".join(f"{t}\n" for t in frame_ns)
    )
    (rec / f"{video}{sep}magnetic.csv").write_text("12.5,-3.25,40.0,7000000000\n")
    gyro_ns = t0 - 40_000_000 + np.cumsum(rng.uniform(0.7, 1.3, 25) * 1e9 / 48.53)
    gyro_ns = gyro_ns.astype(np.int64)
    gx = [JAVA_FLOATS[k % len(JAVA_FLOATS)] for k in range(len(gyro_ns))]
    accel_ns = np.arange(t0 - 80_000_000, t0 + 700_000_000, 19_000_000)
    (rec / f"{video}{sep}gyro.csv").write_text(
        "".join(
            f"{x},0.2,{k * 0.01},{t}\n"
            for k, (x, t) in enumerate(zip(gx, gyro_ns, strict=True))
        )
    )
    ramp = (accel_ns - t0) * 1e-9  # accel z = 9.8 + t: interpolation is exact
    (rec / f"{video}{sep}accel.csv").write_text(
        "".join(f"0.0,0.0,{9.8 + r},{t}\n" for r, t in zip(ramp, accel_ns, strict=True))
    )
    calib = one_camera_camchain(tmp_path / "camchain.yaml")
    code, out, err = cli(
        ["import", str(rec), str(tmp_path / "asl"), "--calib", str(calib)], tmp_path
    )
    assert code == 0, err
    seq = load_sequence(tmp_path / "asl")
    inside = (gyro_ns >= accel_ns[0]) & (gyro_ns <= accel_ns[-1])
    np.testing.assert_array_equal(seq.imu.timestamps, gyro_ns[inside] * 1e-9)
    # the decimal text read as written (the ASL writer keeps float64)
    expected_gx = np.array([float(x) for x in gx])[inside]
    np.testing.assert_allclose(seq.imu.gyro[:, 0], expected_gx, rtol=1e-12)
    assert seq.imu.gyro[0, 0] == pytest.approx(-1.2207031e-4, rel=1e-12)
    np.testing.assert_allclose(
        seq.imu.accel[:, 2], 9.8 + (gyro_ns[inside] - t0) * 1e-9, atol=1e-12
    )
    assert 40 < seq.imu.rate_hz < 60
    np.testing.assert_array_equal(seq.images[0].timestamps, np.array(frame_ns) * 1e-9)
    brightness = [seq.images[0].load(i).mean() for i in range(n)]
    np.testing.assert_allclose(brightness, [f.mean() for f in frames], atol=3)
    assert seq.td_s == -0.015


def test_opencamera_two_recordings_in_one_folder_are_refused(tmp_path):
    """Two gyro files (two recordings, or both spellings) are ambiguous: one line,
    not a guess."""
    rec = tmp_path / "rec"
    rec.mkdir()
    for name in ("VID_1gyro.csv", "VID_1accel.csv", "VID_2gyro.csv", "VID_2accel.csv"):
        (rec / name).write_text("0.0,0.0,0.0,1\n0.0,0.0,0.0,2\n")
    calib = one_camera_camchain(tmp_path / "camchain.yaml")
    code, _, err = cli(
        ["import", str(rec), str(tmp_path / "asl"), "--calib", str(calib)], tmp_path
    )
    assert code == 2 and "OpenCamera Sensors" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("form", ["images", "video"])
def test_generic_phone_layout(tmp_path, form):
    """imu.csv or gyro.csv + accel.csv, frames.csv with t_s or t_ns, images/ or one
    video.*: the README's generic layout."""
    rec = tmp_path / "rec"
    rec.mkdir()
    frames = [np.full((48, 64), 10 * i + 40, np.uint8) for i in range(6)]
    frame_t = [10.0 + i / 15 for i in range(6)]
    if form == "images":
        (rec / "images").mkdir()
        for i, f in enumerate(frames):
            cv2.imwrite(str(rec / "images" / f"f{i}.png"), f)
        (rec / "frames.csv").write_text(
            "t_s,filename\n" + "".join(f"{t},f{i}.png\n" for i, t in enumerate(frame_t))
        )
        imu = "".join(f"{9.9 + k * 0.02},0,0,0.5,0,0,9.81\n" for k in range(40))
        (rec / "imu.csv").write_text("t_s,gx,gy,gz,ax,ay,az\n" + imu)
    else:
        write_video(rec / "video.mp4", frames)
        (rec / "frames.csv").write_text(
            "t_ns\n" + "".join(f"{round(t * 1e9)}\n" for t in frame_t)
        )
        gyro = "".join(f"{round((9.9 + k * 0.02) * 1e9)},0,0,0.5\n" for k in range(40))
        (rec / "gyro.csv").write_text("t_ns,x,y,z\n" + gyro)
        accel = "".join(
            f"{round((9.85 + k * 0.03) * 1e9)},0,0,9.81\n" for k in range(30)
        )
        (rec / "accel.csv").write_text("t_ns,x,y,z\n" + accel)
    calib = one_camera_camchain(tmp_path / "camchain.yaml")
    code, out, err = cli(
        ["import", str(rec), str(tmp_path / "asl"), "--calib", str(calib)], tmp_path
    )
    assert code == 0, err
    seq = load_sequence(tmp_path / "asl")
    np.testing.assert_allclose(seq.images[0].timestamps, frame_t, atol=1e-9)
    np.testing.assert_allclose(seq.imu.gyro[:, 2], 0.5)
    np.testing.assert_allclose(seq.imu.accel[:, 2], 9.81)
    assert abs(seq.images[0].load(3).mean() - 70) < 3


def test_imu_log_reads_a_bag(tmp_path):
    """`mobivio imu characterize BAG` reads the bag's IMU topic like a CSV log:
    header stamps (not receive times) from 0, repeated stamps dropped and counted.
    (The CLI path on a bag is exercised by tests/test_formats_in_bad.py.)"""
    from frontend.datasets.imu_log import LogConfig, read_imu_log

    rng = np.random.default_rng(3)
    path = tmp_path / "static"
    gyro = rng.normal(0, 0.001, (300, 3))
    with BagWriter(path, "sqlite3") as bag:
        for k in range(300):
            stamp = 10**9 + k * 10**7
            late = stamp + 3_000_000  # recorded 3 ms after the stamp
            bag.imu("/imu/data", stamp, gyro[k], np.array([0, 0, 9.81]), late)
            if k == 10:
                bag.imu("/imu/data", stamp, gyro[k], np.array([0, 0, 9.81]), late + 1)
        bag.imu("/other", 10**9, np.zeros(3), np.zeros(3))
    log = read_imu_log(path, LogConfig(imu_topic="/imu/data"))
    np.testing.assert_allclose(
        log.samples.timestamps, np.arange(300) * 0.01, atol=1e-12
    )
    np.testing.assert_array_equal(log.samples.gyro, gyro)
    assert log.num_duplicates_dropped == 1 and log.format.value == "bag"


def test_image_messages_decode(tmp_path):
    """mono16 (either byte order), rgb8/bgr8 with row padding, and a compressed PNG
    decode to the grayscale the ASL folder stores (16-bit kept as 16-bit)."""
    from types import SimpleNamespace

    from frontend.datasets.rosbag import COMPRESSED, IMAGE, image_array

    rng = np.random.default_rng(4)
    mono16 = (rng.random((6, 5)) * 65535).astype(np.uint16)
    for big in (0, 1):
        raw = mono16.astype(">u2" if big else "<u2").tobytes()
        padded = b"".join(raw[r * 10 : r * 10 + 10] + b"\0\0" for r in range(6))
        msg = SimpleNamespace(
            height=6, width=5, step=12, encoding="mono16", is_bigendian=big,
            data=np.frombuffer(padded, np.uint8),
        )  # fmt: skip
        got = image_array(msg, IMAGE, "t")
        assert got.dtype == np.uint16
        np.testing.assert_array_equal(got, mono16)
    bgr = (rng.random((6, 5, 3)) * 255).astype(np.uint8)
    gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    for encoding, pixels in (("bgr8", bgr), ("rgb8", bgr[:, :, ::-1])):
        msg = SimpleNamespace(
            height=6, width=5, step=15, encoding=encoding, is_bigendian=0,
            data=np.ascontiguousarray(pixels).ravel(),
        )  # fmt: skip
        np.testing.assert_array_equal(image_array(msg, IMAGE, "t"), gray)
    ok, png = cv2.imencode(".png", bgr)
    msg = SimpleNamespace(format="png", data=png.ravel())
    np.testing.assert_array_equal(image_array(msg, COMPRESSED, "t"), gray)


def test_import_help(tmp_path):
    code, out, _ = cli(["import", "--help"], tmp_path)
    assert code == 0 and "--cam-topic" in out and "timeshift_cam_imu" in out


def test_characterize_writes_the_bags_imu_topic_into_imu_yaml(tmp_path):
    """`imu characterize BAG --imu-topic /imu/data_raw` writes `rostopic:
    /imu/data_raw` into the Kalibr `imu.yaml`; a CSV log gets Kalibr's default /imu0.

    Kalibr opens the IMU in the calibration bag by that field (ethz-asl/kalibr,
    commit 1f60227, aslam_offline_calibration/kalibr/python/
    kalibr_imu_camera_calibration/IccSensors.py: `initImuBagDataset(
    parsed.bagfile[0], imuConfig.getRosTopic(), ...)`; kalibr_common/ConfigReader.py
    `ImuParameters.getRosTopic`). Fails if the file always says /imu0.
    """
    import yaml

    rng = np.random.default_rng(5)
    n = 6000  # 60 s at 100 Hz
    gyro = rng.normal(0, 0.002, (n, 3))
    accel = np.array([0.0, 0.0, 9.81]) + rng.normal(0, 0.02, (n, 3))
    bag = tmp_path / "static"
    with BagWriter(bag, "sqlite3") as w:
        for k in range(n):
            stamp = 10**9 + k * 10**7
            w.imu("/imu/data_raw", stamp, gyro[k], accel[k])
            w.imu("/imu/other", stamp, gyro[k], accel[k])
    out = tmp_path / "noise_bag"
    argv = ["imu", "characterize", str(bag), "--imu-topic", "/imu/data_raw"]
    code, _, err = cli([*argv, "--out", str(out)], tmp_path)
    assert code == 0, err
    assert yaml.safe_load((out / "imu.yaml").read_text())["rostopic"] == "/imu/data_raw"
    csv = tmp_path / "static.csv"
    rows = np.column_stack([np.arange(n) * 0.01, gyro, accel])
    np.savetxt(csv, rows, delimiter=",", header="t,gx,gy,gz,ax,ay,az", comments="")
    code, _, err = cli(
        ["imu", "characterize", str(csv), "--out", str(tmp_path / "noise_csv")],
        tmp_path,
    )
    assert code == 0, err
    csv_yaml = yaml.safe_load((tmp_path / "noise_csv" / "imu.yaml").read_text())
    assert csv_yaml["rostopic"] == "/imu0"


def _split_ros1(full: Path, parts: list[Path], split_ns: int) -> None:
    """Copy the messages of `full` into two bags, those logged before `split_ns` in
    the first (what `rosbag record --split` leaves: one recording, several files)."""
    from rosbags.rosbag1 import Reader, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    with Reader(full) as r, Writer(parts[0]) as w0, Writer(parts[1]) as w1:
        conns: dict[tuple[int, str], object] = {}
        for conn, t, raw in r.messages():
            w = w0 if t < split_ns else w1
            key = (id(w), conn.topic)
            if key not in conns:
                conns[key] = w.add_connection(conn.topic, conn.msgtype, typestore=ts)
            w.write(conns[key], t, raw)


@pytest.mark.parametrize("form", ["files", "folder"])
def test_recording_split_over_bags_imports_as_one(form, tiny_seq, tmp_path):
    """A recording split over two ROS 1 bags (`rosbag record --split`: NAME_0.bag,
    NAME_1.bag), given as `mobivio import a.bag b.bag OUT` or as their folder,
    imports to the same ASL folder as the unsplit bag: rosbags' `AnyReader` takes
    several ROS 1 bags and merges their messages by time (rosbags 0.11
    `rosbags/highlevel/anyreader.py`, `heapq.merge` over the readers).

    Fails before: `import` takes one SOURCE ("unrecognized arguments"; a folder of
    bags is "not a ROS bag").
    """
    seq = load_sequence(tiny_seq)
    full = tmp_path / "full.bag"
    write_sequence_bag(seq, full, "ros1")
    split = tmp_path / "split"
    split.mkdir()
    parts = [split / "rec_0.bag", split / "rec_1.bag"]
    mid_ns = int(round(float(np.median(seq.imu.timestamps)) * 1e9))
    _split_ros1(full, parts, mid_ns)
    camchain, imu_yaml = kalibr_files(tiny_seq, tmp_path)
    calib = ["--calib", str(camchain), "--imu-calib", str(imu_yaml)]
    one, two = tmp_path / "one", tmp_path / "two"
    code, _, err = cli(["import", str(full), str(one), *calib], tmp_path)
    assert code == 0, err
    sources = [str(p) for p in parts] if form == "files" else [str(split)]
    code, out, err = cli(["import", *sources, str(two), *calib], tmp_path)
    assert code == 0, err
    files = sorted(p.relative_to(one) for p in one.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(two) for p in two.rglob("*") if p.is_file())
    for name in files:
        assert (one / name).read_bytes() == (two / name).read_bytes(), name
    n_imu = len((two / "mav0" / "imu0" / "data.csv").read_text().splitlines()) - 1
    assert n_imu == len(seq.imu.timestamps)


@pytest.mark.parametrize("storage", ["ros1", "sqlite3"])
def test_a_bag_with_camera_info_imports_without_a_camchain(storage, tiny_seq, tmp_path):
    """A bag as ROS camera drivers write it: `/cam0/camera_info` beside the images
    (sensor_msgs/msg/CameraInfo.msg: row-major K, plumb_bob D = k1 k2 t1 t2 k3; ROS 1
    spells them K/D, ROS 2 k/d) and the camera's pose on the IMU in `/tf_static`
    (REP 105: the transform is the child's pose in the parent). `mobivio import BAG
    OUT` with no --calib takes the calibration from them: the simulator's own
    sensor.yaml is the reference (intrinsics, distortion, T_BS with its lever arm).

    Fails before (the bag's images refused: "no camera calibration was given"), and
    if T_BS were inverted or K transposed."""
    seq = load_sequence(tiny_seq)
    bag = tmp_path / ("tiny.bag" if storage == "ros1" else "tiny")
    write_sequence_bag(seq, bag, storage, camera_info=True)
    out = tmp_path / "imported"
    code, stdout, err = cli(["import", str(bag), str(out)], tmp_path)
    assert code == 0, err
    got = load_sequence(out)
    want = seq.cameras[0]
    assert np.linalg.norm(want.body_from_cam[:3, 3]) > 0.01  # a lever arm to get right
    cam = got.cameras[0]
    np.testing.assert_allclose(cam.model.K, want.model.K, rtol=1e-12)
    assert cam.model.distortion_model == want.model.distortion_model
    np.testing.assert_allclose(
        cam.model.distortion_coeffs, want.model.distortion_coeffs, rtol=1e-12
    )
    np.testing.assert_allclose(cam.body_from_cam, want.body_from_cam, atol=1e-9)
    assert len(got.images[0].timestamps) == len(seq.images[0].timestamps)


def test_camera_info_extrinsics_follow_the_tf_tree(tmp_path):
    """The camera and the IMU hang off a common `base_link` in `/tf_static` (as a
    robot's URDF publishes them): T_BS = inv(base_from_imu) @ base_from_cam, checked
    against that product computed here. An image topic whose camera frame no static
    transform reaches gets one line naming the frames (exit 2)."""
    from frontend.datasets.bag_write import BagWriter
    from frontend.geometry import exp_so3, make_pose
    from frontend.types import CameraCalibration, CameraModel

    base_from_imu = make_pose(exp_so3(np.array([0.1, -0.2, 0.3])), [0.05, 0.0, 0.2])
    base_from_cam = make_pose(exp_so3(np.array([-1.2, 0.1, -1.5])), [0.3, -0.1, 0.1])
    model = CameraModel.from_intrinsics(64, 48, [50.0, 51.0, 31.5, 23.5])
    cam = CameraCalibration("cam0_optical", model, np.eye(4), 0.0)
    image = np.full((48, 64), 100, np.uint8)

    def write(path: Path, tf: list) -> None:
        with BagWriter(path, "sqlite3") as bag:
            bag.tf_static(10**9, tf)
            for k in range(20):
                ns = 10**9 + k * 10**7
                bag.imu("/imu", ns, np.zeros(3), np.array([0, 0, 9.81]))
                if k % 5 == 0:
                    bag.image("/cam/image_raw", ns, image, frame="cam0_optical")
                    bag.camera_info("/cam/camera_info", ns, cam)

    tree = [
        ("base_link", "imu", base_from_imu),
        ("base_link", "cam0_optical", base_from_cam),
    ]
    write(tmp_path / "tree", tree)
    code, _, err = cli(
        ["import", str(tmp_path / "tree"), str(tmp_path / "a")], tmp_path
    )
    assert code == 0, err
    got = load_sequence(tmp_path / "a").cameras[0]
    want = np.linalg.inv(base_from_imu) @ base_from_cam
    np.testing.assert_allclose(got.body_from_cam, want, atol=1e-9)
    np.testing.assert_allclose(got.model.K, model.K)

    write(tmp_path / "cut", tree[:1])  # the camera's transform is missing
    code, _, err = cli(["import", str(tmp_path / "cut"), str(tmp_path / "b")], tmp_path)
    assert code == 2, err
    assert "cam0_optical" in err and "imu" in err and "--calib" in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert not (tmp_path / "b").exists()
