"""Field formats in (issue 15, items 1-4): ROS bags, Kalibr files, TUM-VI as
distributed, phone recordings. Bags are written here with `rosbags` from the tiny
simulated sequence; nothing is downloaded.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from frontend.datasets import load_sequence
from frontend.datasets.bag_write import write_sequence_bag
from frontend.datasets.kalibr import (
    camchain_text,
    kalibr_imu_text,
    read_camchain,
    read_kalibr_imu,
)
from frontend.errors import InputError
from frontend.geometry import inverse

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
    np.testing.assert_array_equal(got.imu.timestamps, seq.imu.timestamps)
    np.testing.assert_array_equal(got.imu.accel, seq.imu.accel)
    np.testing.assert_array_equal(got.images[0].timestamps, seq.images[0].timestamps)
    np.testing.assert_array_equal(got.images[0].load(5), seq.images[0].load(5))
    np.testing.assert_allclose(
        got.cameras[0].body_from_cam, seq.cameras[0].body_from_cam, atol=1e-12
    )
    assert got.ground_truth is not None and seq.ground_truth is not None
    np.testing.assert_allclose(
        got.ground_truth.world_from_body, seq.ground_truth.world_from_body, atol=1e-9
    )
    assert got.noise is not None and got.noise.rate_hz == pytest.approx(48.53)
    base = run_ate(tiny_seq, tmp_path / "run_asl")["ate"]["rmse_m"]
    for source, name in ((asl, "run_ros1"), (mcap, "run_mcap")):
        ate = run_ate(source, tmp_path / name)["ate"]["rmse_m"]
        assert abs(ate - base) <= 0.01 * base, (name, ate, base)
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
