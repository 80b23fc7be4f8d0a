"""IMU noise exports for other VIOs, checked against each tool's example settings and
its own discretization.

The example structures below are the tools' EuRoC files (key names and, where the
file holds EuRoC's datasheet values, those values), cited by repository, path and
commit; only the facts needed for the check are written here.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from frontend.datasets.device import load_device
from frontend.errors import InputError
from frontend.imu_noise.export_vio import (
    NoiseFormat,
    continuous_noise,
    export_noise,
    vins_fusion_keys,
)

from .conftest import DEVICES, cli, shared

EUROC = DEVICES / "euroc_adis16448.yaml"  # EuRoC's published Kalibr values
TABLET = DEVICES / "asus_tf201.yaml"  # per-sample sigmas at 48.53 Hz

# rpng/open_vins config/euroc_mav/kalibr_imu_chain.yaml (commit 1d10d12): imu0 keys
# and its values, EuRoC's ADIS16448 figures
OPENVINS_EUROC = {
    "T_i_b": np.eye(4),
    "accelerometer_noise_density": 2.0e-3,
    "accelerometer_random_walk": 3.0e-3,
    "gyroscope_noise_density": 1.6968e-04,
    "gyroscope_random_walk": 1.9393e-05,
    "rostopic": "/imu0",
    "time_offset": 0.0,
    "update_rate": 200.0,
    "model": "kalibr",
    "Tw": np.eye(3),
    "R_IMUtoGYRO": np.eye(3),
    "Ta": np.eye(3),
    "R_IMUtoACC": np.eye(3),
    "Tg": np.zeros((3, 3)),
}
# UZ-SLAMLab/ORB_SLAM3 Examples/Monocular-Inertial/EuRoC.yaml (commit d6573f1): the
# IMU keys (NoiseGyro is rounded to 1.7e-4 there; its comment gives 1.6968e-04)
ORBSLAM3_EUROC = {
    "IMU.NoiseGyro": 1.6968e-04,
    "IMU.NoiseAcc": 2.0e-3,
    "IMU.GyroWalk": 1.9393e-05,
    "IMU.AccWalk": 3.0e-03,
    "IMU.Frequency": 200.0,
}
# HKUST-Aerial-Robotics/VINS-Fusion config/euroc/euroc_mono_imu_config.yaml (commit
# 1c29490): the IMU keys (its values are hand-tuned, not the datasheet's)
VINS_KEYS = ("acc_n", "gyr_n", "acc_w", "gyr_w")
# VladyslavUsenko/basalt data/euroc_ds_calib.json: value0 keys; the noise fields are
# 3-vectors in the current basalt-headers serialization (Eigen::Vector3)
BASALT_KEYS = {
    "T_imu_cam",
    "intrinsics",
    "resolution",
    "vignette",
    "calib_accel_bias",
    "calib_gyro_bias",
    "imu_update_rate",
    "accel_noise_std",
    "gyro_noise_std",
    "accel_bias_std",
    "gyro_bias_std",
    "cam_time_offset_ns",
}
# ethz-asl/kalibr wiki (YAML formats, imu.yaml)
KALIBR_KEYS = {
    "accelerometer_noise_density",
    "accelerometer_random_walk",
    "gyroscope_noise_density",
    "gyroscope_random_walk",
    "rostopic",
    "update_rate",
}


def opencv_read(text: str, tmp_path: Path) -> cv2.FileStorage:
    """Parse as ORB-SLAM3, VINS-Fusion and OpenVINS do: cv::FileStorage."""
    path = tmp_path / "settings.yaml"
    path.write_text(text)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert fs.isOpened()
    return fs


def node_value(node: cv2.FileNode):
    if node.isString():
        return node.string()
    if node.isSeq():
        return np.array(
            [
                [node.at(i).at(j).real() for j in range(node.at(i).size())]
                for i in range(node.size())
            ]
        )
    return node.real()


def test_openvins_matches_its_euroc_example(tmp_path):
    fs = opencv_read(export_noise(load_device(EUROC), NoiseFormat.OPENVINS), tmp_path)
    imu0 = fs.getNode("imu0")
    assert set(imu0.keys()) == set(OPENVINS_EUROC)
    for key, expected in OPENVINS_EUROC.items():
        got = node_value(imu0.getNode(key))
        if isinstance(expected, str):
            assert got == expected, key
        else:
            np.testing.assert_allclose(got, expected, rtol=1e-9, err_msg=key)


def test_orbslam3_matches_its_euroc_example(tmp_path):
    fs = opencv_read(export_noise(load_device(EUROC), NoiseFormat.ORBSLAM3), tmp_path)
    assert list(fs.root().keys()) == list(ORBSLAM3_EUROC)
    for key, expected in ORBSLAM3_EUROC.items():
        node = fs.getNode(key)
        assert node.isReal(), key  # ORB-SLAM3's Settings refuse anything else
        assert node.real() == pytest.approx(expected, rel=1e-8), key


@pytest.mark.parametrize("fmt", [NoiseFormat.ORBSLAM3, NoiseFormat.VINS])
@pytest.mark.parametrize("device", sorted(DEVICES.glob("*.yaml")), ids=lambda p: p.stem)
def test_every_value_is_an_opencv_real(fmt, device, tmp_path):
    """ORB-SLAM3's settings reader takes only nodes that are real (`200` is an int,
    `5e-05` must stay a float)."""
    fs = opencv_read(export_noise(load_device(device), fmt), tmp_path)
    names = fs.root().keys()  # a cv2.FileNode, not a dict
    assert names
    for key in names:
        assert fs.getNode(key).isReal(), (key, device.name)


def test_orbslam3_and_basalt_discretize_back_to_the_per_sample_sigmas():
    """Both multiply the density by sqrt(rate) themselves (ORB-SLAM3 Tracking.cc
    `Ng*sf`, Basalt `dicrete_time_*_noise_std`): that must give the device's
    per-sample sigma (the largest axis for ORB-SLAM3, per axis for Basalt)."""
    noise = load_device(TABLET)
    orb = yaml.safe_load(export_noise(noise, NoiseFormat.ORBSLAM3).split("\n", 1)[1])
    root_f = np.sqrt(orb["IMU.Frequency"])
    largest = noise.accel_sigma.max()  # 0.0311 m/s^2, the tablet's y axis
    assert orb["IMU.NoiseAcc"] * root_f == pytest.approx(largest, rel=1e-8)
    assert orb["IMU.AccWalk"] == pytest.approx(1.0e-3)  # continuous, unchanged
    basalt = json.loads(export_noise(noise, NoiseFormat.BASALT))["value0"]
    assert set(basalt) == BASALT_KEYS
    rate = basalt["imu_update_rate"]
    np.testing.assert_allclose(
        np.array(basalt["gyro_noise_std"]) * np.sqrt(rate), noise.gyro_sigma, rtol=1e-9
    )
    assert all(len(basalt[k]) == 3 for k in BASALT_KEYS if k.endswith("_std"))


def test_vins_fusion_keys_reproduce_the_continuous_covariance():
    """VINS-Fusion's midpoint propagation (integration_base.h: noise blocks V with
    dt/2 on both samples' noise, dt on the bias walk) over 1 s, with the exported
    values, must give the continuous model's covariance: velocity sigma_c^2 T, bias
    sigma_w^2 T."""
    noise = load_device(TABLET)
    c = continuous_noise(noise)
    keys = {k: v for k, (v, _) in vins_fusion_keys(c).items()}
    dt, steps = 1.0 / noise.rate_hz, int(round(noise.rate_hz))
    var_v = var_ba = var_theta = 0.0
    for _ in range(steps):  # at rest, R = I: the noise terms only
        var_v += 2 * (0.5 * dt) ** 2 * keys["acc_n"] ** 2
        var_theta += 2 * (0.5 * dt) ** 2 * keys["gyr_n"] ** 2
        var_ba += dt**2 * keys["acc_w"] ** 2
    T = steps * dt
    assert var_v == pytest.approx(c.scalar("accel_density") ** 2 * T, rel=1e-9)
    assert var_theta == pytest.approx(c.scalar("gyro_density") ** 2 * T, rel=1e-9)
    assert var_ba == pytest.approx(c.scalar("accel_random_walk") ** 2 * T, rel=1e-9)


def test_vins_and_kalibr_structure(tmp_path):
    noise = load_device(EUROC)
    fs = opencv_read(export_noise(noise, NoiseFormat.VINS), tmp_path)
    assert tuple(fs.root().keys()) == VINS_KEYS
    assert all(fs.getNode(k).isReal() for k in VINS_KEYS)
    kalibr = yaml.safe_load(export_noise(noise, NoiseFormat.KALIBR))
    assert set(kalibr) == KALIBR_KEYS
    assert kalibr["gyroscope_noise_density"] == pytest.approx(1.6968e-4)


def test_inflate_scales_every_value():
    noise = load_device(TABLET)
    one = json.loads(export_noise(noise, NoiseFormat.BASALT))["value0"]
    ten = json.loads(export_noise(noise, NoiseFormat.BASALT, inflate=10))["value0"]
    for key in ("accel_noise_std", "gyro_noise_std", "accel_bias_std"):
        np.testing.assert_allclose(np.array(ten[key]), 10 * np.array(one[key]))


def test_missing_random_walk_is_refused(tmp_path):
    device = tmp_path / "no_walk.yaml"
    device.write_text(
        "rate_hz: 100\naccelerometer: {noise_density: 0.002}\n"
        "gyroscope: {noise_density: 0.0002, random_walk: 1.0e-5}\n"
    )
    with pytest.raises(InputError, match="accelerometer.random_walk"):
        export_noise(load_device(device), NoiseFormat.KALIBR, where=str(device))
    code, _, err = cli(
        ["export-noise", str(device), str(tmp_path / "o.yaml"), "--format", "vins"],
        tmp_path,
    )
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and str(device) in err
    assert "random_walk" in err and "add it" in err


def test_cli_writes_and_refuses_to_overwrite(tmp_path):
    out = tmp_path / "orb.yaml"
    argv = ["export-noise", "euroc_adis16448", str(out), "--format", "orbslam3"]
    code, stdout, err = cli(argv, tmp_path)
    assert code == 0, err
    assert out.read_text().startswith("%YAML:1.0\n") and "wrote" in stdout
    code, _, err = cli(argv, tmp_path)
    assert code == 2 and "--overwrite" in err
    code, _, err = cli([*argv, "--overwrite", "--inflate", "0"], tmp_path)
    assert code == 2 and "--inflate" in err


# ethz-asl/kalibr (commit 1f60227)
# aslam_offline_calibration/kalibr/python/kalibr_calibrate_imu_camera, its usage
# text: "example imu.yaml: (ADIS16448)" -- Kalibr's own example, key for key
KALIBR_EXAMPLE_IMU_YAML = (
    "accelerometer_noise_density: 0.006\n"
    "accelerometer_random_walk: 0.0002\n"
    "gyroscope_noise_density: 0.0004\n"
    "gyroscope_random_walk: 4.0e-06\n"
    "update_rate: 200.0\n"
)


def test_export_noise_takes_a_kalibr_imu_yaml(tmp_path):
    """`export-noise imu.yaml` with Kalibr's own example imu.yaml (usage text of
    ethz-asl/kalibr kalibr_calibrate_imu_camera; the keys are read by
    kalibr_common/ConfigReader.py `ImuParameters`) gives ORB-SLAM3 and Basalt its
    continuous values unchanged, and the same from Kalibr's nested `imu0:` output
    form. Fails while export-noise reads only mobivio's device files ("unknown key
    accelerometer_noise_density")."""
    flat = tmp_path / "imu.yaml"
    flat.write_text(KALIBR_EXAMPLE_IMU_YAML)
    nested = tmp_path / "imu-camchain-imucam.yaml"
    nested.write_text(
        "imu0:\n"
        + "".join(f"  {line}\n" for line in KALIBR_EXAMPLE_IMU_YAML.splitlines())
        + "  rostopic: /imu0\n"
    )
    expected = {
        "IMU.NoiseAcc": 0.006,
        "IMU.AccWalk": 0.0002,
        "IMU.NoiseGyro": 0.0004,
        "IMU.GyroWalk": 4.0e-06,
        "IMU.Frequency": 200.0,
    }
    for source in (flat, nested):
        out = tmp_path / f"orb_{source.stem}.yaml"
        argv = ["export-noise", str(source), str(out), "--format", "orbslam3"]
        code, _, err = cli(argv, tmp_path)
        assert code == 0, err
        fs = opencv_read(out.read_text(), tmp_path)
        for key, value in expected.items():
            assert fs.getNode(key).real() == pytest.approx(value, rel=1e-9), key
    out = tmp_path / "basalt.json"
    code, _, err = cli(
        ["export-noise", str(flat), str(out), "--format", "basalt"], tmp_path
    )
    assert code == 0, err
    basalt = json.loads(out.read_text())["value0"]
    np.testing.assert_allclose(basalt["accel_noise_std"], [0.006] * 3, rtol=1e-12)
    np.testing.assert_allclose(basalt["gyro_bias_std"], [4.0e-06] * 3, rtol=1e-12)
    # a Kalibr file without its rate, and a file that is neither: one line, exit 2
    broken = tmp_path / "broken.yaml"
    broken.write_text(KALIBR_EXAMPLE_IMU_YAML.replace("update_rate: 200.0\n", ""))
    other = tmp_path / "other.yaml"
    other.write_text("cam0: {}\n")
    for path, words in ((broken, "update_rate"), (other, "Kalibr imu.yaml")):
        argv = ["export-noise", str(path), str(tmp_path / "x.yaml"), "--format", "vins"]
        code, _, err = cli(argv, tmp_path)
        assert code == 2
        assert len(err.strip().splitlines()) == 1, err
        assert str(path) in err and words in err, err


def test_characterize_keeps_per_axis_noise_and_kalibr_gets_the_largest(tmp_path):
    """A log whose accelerometer axes differ (0.01, 0.02, 0.04 m/s^2): device.yaml
    keeps the three values and `run` reads them from it (`noise.device`); the Kalibr
    imu.yaml, which holds one value per sensor (ethz-asl/kalibr
    kalibr_common/ConfigReader.py `ImuParameters.getAccelerometerStatistics`: one
    scalar density for all axes), gets the largest axis and a comment saying so.
    Fails while imu.yaml gets the RMS over the axes without saying it."""
    from backend.stages import pipeline_config, resolve_noise

    rng = np.random.default_rng(8)
    n, rate = 30000, 100.0
    accel_sigma = np.array([0.01, 0.02, 0.04])
    gyro = rng.normal(0, 0.002, (n, 3))
    accel = np.array([0.0, 0.0, 9.81]) + rng.normal(0, 1, (n, 3)) * accel_sigma
    csv = tmp_path / "static.csv"
    rows = np.column_stack([np.arange(n) / rate, gyro, accel])
    np.savetxt(csv, rows, delimiter=",", header="t,gx,gy,gz,ax,ay,az", comments="")
    out = tmp_path / "noise"
    code, _, err = cli(["imu", "characterize", str(csv), "--out", str(out)], tmp_path)
    assert code == 0, err
    device = load_device(out / "device.yaml")
    np.testing.assert_allclose(device.accel_sigma, accel_sigma, rtol=0.03)
    conf = pipeline_config(overrides=[f"noise.device={out / 'device.yaml'}"])
    used = resolve_noise(conf, None)  # type: ignore[arg-type]  # seq not needed
    np.testing.assert_array_equal(used.accel_sigma, device.accel_sigma)
    text = (out / "imu.yaml").read_text()
    kalibr = yaml.safe_load(text)
    assert kalibr["accelerometer_noise_density"] == pytest.approx(
        device.accel_sigma.max() / np.sqrt(device.rate_hz), rel=1e-9
    )
    assert kalibr["gyroscope_noise_density"] == pytest.approx(
        device.gyro_sigma.max() / np.sqrt(device.rate_hz), rel=1e-9
    )
    comments = "\n".join(line for line in text.splitlines() if line.startswith("#"))
    assert "largest of the three axes" in comments and "device.yaml" in comments
    # and export-noise of the device file says the same in its one-value formats
    for fmt in (NoiseFormat.KALIBR, NoiseFormat.ORBSLAM3, NoiseFormat.VINS):
        assert "largest of the three axes" in export_noise(device, fmt)


# HKUST-Aerial-Robotics/VINS-Fusion config/euroc/euroc_mono_imu_config.yaml (commit
# be55a93, unchanged since 1c29490): its IMU values for EuRoC's ADIS16448. The same
# four numbers are in its a3_ptgrey, kitti_odom, kitti_raw, mynteye (mono),
# realsense_d435i and vi_car configs: a generic preset, not derived from one IMU.
VINS_EUROC_VALUES = {"acc_n": 0.1, "gyr_n": 0.01, "acc_w": 0.001, "gyr_w": 0.0001}
EUROC_SENSOR_YAML = "euroc/V1_01_micro/mav0/imu0/sensor.yaml"


def test_vins_conventions_against_vins_own_euroc_file(tmp_path):
    """EuRoC's own imu0/sensor.yaml (ADIS16448) exported with `--convention
    continuous` gives Kalibr's values unchanged (rel 1e-9); VINS-Fusion's EuRoC file
    (config/euroc/euroc_mono_imu_config.yaml) is NOT reproduced by it nor by the
    integration convention: no conversion reproduces it. Its values are EuRoC's
    continuous ones x 50 (acc_n), 58.9 (gyr_n), 1/3 (acc_w), 5.16 (gyr_w) -- the
    white-noise pair shares one factor to 15 %, the walk pair differs 15x, so no
    single inflation either -- and x 2.50, 2.95, 1/42.4, 1/2.74 of the integration
    convention's. Asserted to 0.1 %: what differs is VINS's own tuning. Fails while
    export-noise has no --convention (and refuses sensor.yaml)."""
    sensor = shared(EUROC_SENSOR_YAML)
    got = {}
    for conv in ("continuous", "integration"):
        out = tmp_path / f"vins_{conv}.yaml"
        argv = ["export-noise", str(sensor), str(out), "--format", "vins"]
        code, _, err = cli([*argv, "--convention", conv], tmp_path)
        assert code == 0, err
        text = out.read_text()
        assert f"Convention '{conv}'" in text
        fs = opencv_read(text, tmp_path)
        got[conv] = {k: fs.getNode(k).real() for k in VINS_KEYS}
    euroc = {"acc_n": 2.0e-3, "gyr_n": 1.6968e-04, "acc_w": 3.0e-3, "gyr_w": 1.9393e-05}
    for key, value in euroc.items():  # sensor.yaml's numbers, as Kalibr states them
        assert got["continuous"][key] == pytest.approx(value, rel=1e-9), key
    tuned_over_continuous = {
        "acc_n": 50.0,
        "gyr_n": 58.93,
        "acc_w": 1 / 3,
        "gyr_w": 5.156,
    }
    tuned_over_integration = {
        "acc_n": 2.500,
        "gyr_n": 2.946,
        "acc_w": 1 / 42.43,
        "gyr_w": 1 / 2.742,
    }
    for key, vins in VINS_EUROC_VALUES.items():
        ratio = vins / got["continuous"][key]
        assert ratio == pytest.approx(tuned_over_continuous[key], rel=1e-3), key
        ratio = vins / got["integration"][key]
        assert ratio == pytest.approx(tuned_over_integration[key], rel=1e-3), key


def test_every_export_states_its_convention(tmp_path):
    """Each file written says which convention its numbers follow (a comment; the
    Basalt JSON, which has none, a `mobivio_note` beside `value0`, the member
    Basalt's cereal loader reads). Fails while only the VINS file said
    "discrete"."""
    noise = load_device(EUROC)
    for fmt in NoiseFormat:
        text = export_noise(noise, fmt)
        if fmt is NoiseFormat.BASALT:
            data = json.loads(text)
            assert list(data)[0] == "value0"
            text = "\n".join(data["mobivio_note"])
            assert "hand-tuned EuRoC preset" in text
        assert "Convention" in text, fmt
    with pytest.raises(InputError, match="only --format vins"):
        from frontend.imu_noise.export_vio import VinsConvention

        export_noise(noise, NoiseFormat.KALIBR, convention=VinsConvention.CONTINUOUS)
