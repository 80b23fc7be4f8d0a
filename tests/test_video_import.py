"""Videos with an embedded IMU (issue 40, item 1): `mobivio import VIDEO OUT` on the
real GoPro HERO5 Black clip (../shared/data/real/gopro_karma, about 5 s of import
on 2 cores) and the GPMF reading on synthetic telemetry-parser payloads."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from frontend.datasets import load_sequence
from frontend.datasets.video_imu import (
    BODY_FROM_CAM,
    STAB_MIN_RATIO,
    ImageRotation,
    gopro_telemetry,
    guessed_camera,
    lens_profile_camera,
    stabilisation_check,
)
from frontend.errors import InputError
from frontend.types import DistortionModel

from .conftest import cli, shared

KARMA = "real/gopro_karma/karma.mp4"
LENS = "real/gopro_karma/gyroflow_lens_profile_HERO5_Medium_2.7k.json"


@pytest.fixture(scope="module")
def karma_seq(tmp_path_factory) -> tuple[Path, str]:
    """karma.mp4 imported from a folder of videos (a symlink to it): OUT/karma/."""
    video, lens = shared(KARMA), shared(LENS)
    root = tmp_path_factory.mktemp("gopro")
    (root / "videos").mkdir()
    (root / "videos" / "karma.mp4").symlink_to(video)
    code, out, err = cli(
        ["import", str(root / "videos"), str(root / "out"), "--lens", str(lens)], root
    )
    assert code == 0, err
    return root / "out" / "karma", out


def test_karma_imports_from_the_mp4_alone(karma_seq):
    """IMU and frames from the MP4: 4795 gyro samples (one dropped at the end, past
    the last accelerometer sample) at ~397.5 Hz evenly spread, 362 frames at the
    container's 29.97 Hz stamps, gravity on the up axis, the yaw turn of the last
    1.5 s in the gyro and in the images (same sign: the axis mapping), the lens
    profile scaled to 854x480, exposure per frame."""
    seq_dir, out = karma_seq
    assert "GoPro HERO5 Black" in out and "WARNING: no --lens" not in out
    seq = load_sequence(seq_dir)
    t = seq.imu.timestamps
    assert 4790 <= len(t) <= 4795
    dt = np.diff(t)
    assert dt.min() > 2.4e-3 and dt.max() < 2.7e-3  # no gap at payload boundaries
    assert 370 < seq.imu.rate_hz < 400
    frames = seq.images[0].timestamps
    assert len(frames) == 362 and np.all(np.diff(frames) > 0)
    np.testing.assert_allclose(np.diff(frames), 1001 / 30000, atol=1e-4)
    assert frames[0] == 0.0 and t[0] == 0.0  # IMU time 0 = first frame
    acc = seq.imu.accel
    assert abs(np.linalg.norm(acc, axis=1).mean() - 9.8) < 0.2
    assert acc[:, 2].mean() > 9.5  # GoPro Z is up: the level camera reads +g
    w = np.linalg.norm(seq.imu.gyro, axis=1)
    assert t[np.argmax(w)] > t[-1] - 1.5 and w.max() > 0.6
    report = json.loads((seq_dir / "import.json").read_text())
    assert report["eis"] == "EISA=N" and report["lens_mode"] == "M"
    assert report["image_vs_gyro_ratio"] > STAB_MIN_RATIO
    assert report["image_vs_gyro_corr_xyz_cam"][1] > 0.9  # yaw, camera y
    cam = seq.cameras[0]
    assert cam.model.distortion_model is DistortionModel.EQUIDISTANT
    np.testing.assert_allclose(cam.model.K[0, 0], 1748.2979 * 854 / 2704, rtol=1e-6)
    np.testing.assert_allclose(cam.body_from_cam[:3, :3], BODY_FROM_CAM)
    text = (seq_dir / "mav0" / "cam0" / "sensor.yaml").read_text()
    assert "calibration: lens_profile" in text
    rows = (seq_dir / "mav0" / "cam0" / "exposure.csv").read_text().splitlines()
    assert len(rows) == 1 + 361 and rows[1].startswith("0,0.00487")
    code, info, err = cli(["info", str(seq_dir)], seq_dir.parent)
    assert code == 0 and "4794 samples" in info and "362 frames" in info, err


def test_video_import_refuses_what_it_cannot_read(tmp_path):
    """A file that is no video and a folder whose first video fails: one line,
    exit 2, nothing written."""
    karma = shared(KARMA)
    bad = tmp_path / "videos"
    bad.mkdir()
    (bad / "a_broken.mp4").write_text("not a video")
    (bad / "karma.mp4").symlink_to(karma)
    code, _, err = cli(["import", str(bad), str(tmp_path / "out")], tmp_path)
    assert code == 2 and "no camera metadata track" in err, err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()
    code, _, err = cli(
        ["import", str(karma), str(tmp_path / "o2"), "--imu-calib", "x.yaml"], tmp_path
    )
    assert code == 2 and "--lens" in err


def _payload(tick_ms: int, n: int, model_order_zxy: np.ndarray, **extra) -> dict:
    data = [{"x": int(v[0]), "y": int(v[1]), "z": int(v[2])} for v in model_order_zxy]
    acc = [{"x": 4180, "y": 0, "z": 0}] * (n // 2)  # Z (up) = 4180 / 418 = 10 m/s^2
    p = {
        "Default": {"0x5449434b": tick_ms},
        "Gyroscope": {
            "Data": data[:n],
            "Scale": 1000,
            "Unit": "rad/s",
            "Temperature": 40.0,
            "0x5449434b": tick_ms,
        },
        "Accelerometer": {"Data": acc, "Scale": 418, "0x5449434b": tick_ms},
    }
    p.update(extra)
    return p


def test_gpmf_scale_axes_timing_and_gps():
    """HERO5's stored Z,X,Y becomes X,Y,Z, SCAL divides, each payload's samples are
    spread between its TICK and the next (the last at the mean interval), GPS5 is
    scaled per column; a stabilised clip, an unknown model and a clip without gyro
    are refused naming why."""
    stored = np.array([[3000, 1000, 2000]] * 400)  # Z=3, X=1, Y=2 rad/s
    gps = {
        "Data": [[330000000, -1170000000, 12000, 500, 510]] * 18,
        "Scale": [10000000, 10000000, 1000, 1000, 100],
        "0x5449434b": 2000,
    }
    payloads = [
        _payload(1000, 400, stored),
        _payload(2000, 390, stored, GPS=gps),
        _payload(2975, 40, stored),
    ]
    tel = gopro_telemetry(payloads, "HERO5 Black", "clip")
    np.testing.assert_allclose(tel.gyro[0], [1.0, 2.0, 3.0])
    np.testing.assert_allclose(tel.accel[0], [0.0, 0.0, 10.0])
    t = tel.gyro_ns * 1e-9
    assert len(t) == 830 and t[0] == 0.0
    np.testing.assert_allclose(t[400], 1.0)
    np.testing.assert_allclose(t[1] - t[0], 1 / 400)
    np.testing.assert_allclose(t[401] - t[400], 0.975 / 390)
    np.testing.assert_allclose(t[-1] - t[-2], 1.975 / 790)  # the mean interval
    assert tel.gps is not None
    np.testing.assert_allclose(tel.gps[1][0], [33.0, -117.0, 12.0, 0.5, 5.1])
    np.testing.assert_allclose(tel.gps[0][:2] * 1e-9, [1.0, 1.0 + 0.9875 / 18])
    assert tel.temperature is not None and len(tel.temperature[0]) == 3
    with pytest.raises(InputError, match="axis order"):
        gopro_telemetry(payloads, "HERO9 Black", "clip")
    no_gyro = [{k: v for k, v in p.items() if k != "Gyroscope"} for p in payloads]
    with pytest.raises(InputError, match="no gyroscope"):
        gopro_telemetry(no_gyro, "HERO5 Black", "clip")
    from frontend.datasets.video_imu import _refuse_eis

    payloads[0]["Default"]["0x45495341"] = "HS EIS"
    with pytest.raises(InputError, match="stabilised"):
        _refuse_eis(gopro_telemetry(payloads, "HERO5 Black", "clip"), "clip")


def test_stabilisation_check_sees_an_image_that_turns_less_than_the_gyro():
    """Image rotation = 0.3 x the gyro's (what EIS leaves) -> ratio 0.3 (refused);
    = the gyro's -> 1; a gyro that barely turns -> not decided."""
    cam = guessed_camera(640, 480)
    g_ns = np.arange(0, 2_000_000_000, 2_500_000)
    w = np.zeros((len(g_ns), 3))
    w[:, 2] = 0.5  # GoPro Z (up): yaw
    for keep, want in ((0.3, 0.3), (1.0, 1.0)):
        rot = ImageRotation(cam)
        for k in range(50):
            a, b = k * 33_366_667, (k + 1) * 33_366_667
            theta_cam = BODY_FROM_CAM.T @ (w[0] * (b - a) * 1e-9)
            rot.intervals.append((a, b, -keep * theta_cam))
        check = stabilisation_check(rot, g_ns, w)
        assert check.decided and abs(check.ratio - want) < 1e-6
    check = stabilisation_check(rot, g_ns, w * 0.01)
    assert not check.decided and "not decided" in check.text()


def test_lens_profile_scaled_to_the_video(tmp_path):
    """gyroflow's fisheye profile at 2704x1520 -> equidistant at 854x480 (pixel
    centres kept); another aspect ratio is refused."""
    lens = shared(LENS)
    cam, name = lens_profile_camera(lens, 854, 480)
    assert "HERO5" in name
    s = 854 / 2704
    np.testing.assert_allclose(cam.K[0, 2], (1369.0105775 + 0.5) * s - 0.5)
    np.testing.assert_allclose(cam.distortion_coeffs[0], 0.0778348018562)
    with pytest.raises(InputError, match="aspect ratio"):
        lens_profile_camera(lens, 640, 480)
