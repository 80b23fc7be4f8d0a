import logging
import shutil

import numpy as np
import pytest

from frontend.datasets import euroc
from frontend.errors import InputError, MissingInputError
from frontend.geometry import exp_so3, make_pose
from frontend.types import CameraCalibration, CameraModel, ImuSamples, Trajectory

from .conftest import run_cli, shared


@pytest.fixture
def small_asl(tmp_path, rng):
    """A tiny ASL folder written by our writers, with its in-memory source."""
    n = 200
    ns = 1_600_000_000_000_000_000 + np.arange(n, dtype=np.int64) * 5_000_000
    imu = ImuSamples(
        ns * 1e-9, rng.normal(size=(n, 3)), rng.normal(size=(n, 3)) + [0, 0, 9.81]
    )
    gt = Trajectory(
        ns * 1e-9,
        make_pose(exp_so3(rng.normal(size=(n, 3))), rng.normal(size=(n, 3))),
        rng.normal(size=(n, 3)),
        rng.normal(size=(n, 3)) * 0.01,
        rng.normal(size=(n, 3)) * 0.1,
    )
    model = CameraModel.from_intrinsics(
        64, 48, [50.0, 51.0, 31.5, 23.5], "radial-tangential", [-0.2, 0.05, 1e-4, -2e-4]
    )
    body_from_cam = make_pose(exp_so3(np.array([0.1, -2.0, 0.3])), [0.01, -0.06, 0.02])
    cam = CameraCalibration("cam0", model, body_from_cam, 20.0)
    mav0 = tmp_path / "seq" / "mav0"
    euroc.write_imu(mav0 / "imu0" / "data.csv", imu, ns)
    euroc.write_ground_truth(mav0 / "state_groundtruth_estimate0" / "data.csv", gt, ns)
    euroc.write_camera_yaml(mav0 / "cam0" / "sensor.yaml", cam)
    frame_ns = ns[::10]
    for path in euroc.write_image_list(mav0 / "cam0", frame_ns):
        import cv2

        cv2.imwrite(str(path), rng.integers(0, 255, (48, 64), dtype=np.uint8))
    return tmp_path / "seq", imu, gt, cam, frame_ns


def test_euroc_round_trip_is_identical(small_asl):
    root, imu, gt, cam, frame_ns = small_asl
    seq = euroc.load_sequence(root)
    np.testing.assert_array_equal(seq.imu.timestamps, imu.timestamps)
    np.testing.assert_array_equal(seq.imu.gyro, imu.gyro)
    np.testing.assert_array_equal(seq.imu.accel, imu.accel)
    assert seq.ground_truth is not None
    np.testing.assert_allclose(
        seq.ground_truth.world_from_body, gt.world_from_body, atol=1e-15
    )
    for name in ("velocity", "gyro_bias", "accel_bias"):
        np.testing.assert_array_equal(
            getattr(seq.ground_truth, name), getattr(gt, name)
        )
    (read_cam,) = seq.cameras
    np.testing.assert_array_equal(read_cam.model.K, cam.model.K)
    np.testing.assert_array_equal(
        read_cam.model.distortion_coeffs, cam.model.distortion_coeffs
    )
    np.testing.assert_allclose(read_cam.body_from_cam, cam.body_from_cam, atol=1e-12)
    np.testing.assert_array_equal(seq.images[0].timestamps, frame_ns * 1e-9)
    assert seq.images[0].load(3).shape == (48, 64)


def _png_rows(path):
    """(height, 1 + width) rows of an 8-bit grey PNG, read with zlib alone: the
    first byte of each row is its filter type (0: none)."""
    import struct
    import zlib

    data, pos, idat = path.read_bytes(), 8, b""
    while pos < len(data):
        (n,), kind = struct.unpack(">I", data[pos : pos + 4]), data[pos + 4 : pos + 8]
        if kind == b"IHDR":
            w, h, depth, colour = struct.unpack(">IIBB", data[pos + 8 : pos + 18])
            assert (depth, colour) == (8, 0)
        if kind == b"IDAT":
            idat += data[pos + 8 : pos + 8 + n]
        pos += 12 + n
    return np.frombuffer(zlib.decompress(idat), np.uint8).reshape(h, w + 1)


def test_images_are_written_stored_and_unfiltered(tmp_path, rng):
    """Our writers' PNGs decode without work (the decision in NOTES.md, "Frontend"):
    deflate's stored blocks and no row filters, so the raw rows are the pixels."""
    image = rng.integers(0, 256, (48, 64), dtype=np.uint8)
    image[:, :32] = np.arange(32, dtype=np.uint8)  # a ramp: what filters would take
    path = tmp_path / "a.png"
    euroc.write_png(path, image)
    rows = _png_rows(path)
    assert (rows[:, 0] == 0).all()
    np.testing.assert_array_equal(rows[:, 1:], image)
    assert path.stat().st_size > image.size  # stored: no deflate either
    import cv2

    np.testing.assert_array_equal(cv2.imread(str(path), cv2.IMREAD_UNCHANGED), image)


def test_short_ground_truth_form(tmp_path):
    path = tmp_path / "gt.csv"
    path.write_text(
        "#t,px,py,pz,qw,qx,qy,qz,vx,vy,vz\n1,0,0,0,1,0,0,0,1,2,3\n2,1,0,0,1,0,0,0,1,2,3\n"
    )
    traj = euroc.read_ground_truth(path)
    assert traj.velocity is not None and traj.gyro_bias is None
    path.write_text("1,0,0,0,1,0,0,0,1,2\n")
    with pytest.raises(InputError, match="10 columns"):
        euroc.read_ground_truth(path)


def test_real_v1_01_micro(caplog):
    root = shared("euroc/V1_01_micro")
    with caplog.at_level(logging.WARNING):
        seq = euroc.load_sequence(root)
    assert [len(s) for s in seq.images] == [95, 95]
    warnings = [r for r in caplog.records if "missing" in r.getMessage()]
    assert len(warnings) == 1 and "4 listed images" in warnings[0].getMessage()
    assert seq.imu.duration_s == pytest.approx(145.6, abs=0.05)
    assert seq.imu.rate_hz == pytest.approx(200.0, rel=1e-3)
    cam0 = seq.cameras[0]
    assert (
        cam0.model.width == 752
        and cam0.model.distortion_model.value == "radial-tangential"
    )
    np.testing.assert_allclose(cam0.body_from_cam[0, 3], -0.0216401454975)
    assert seq.ground_truth is not None and seq.ground_truth.accel_bias is not None
    assert seq.images[1].load(0).shape == (480, 752)


def test_missing_folder():
    with pytest.raises(MissingInputError, match="sequence folder not found"):
        euroc.load_sequence("/nonexistent/seq")


@pytest.mark.parametrize(
    "mutate, message",
    [
        (
            lambda lines: lines.__setitem__(5, lines[5].replace(",", ",abc,", 1)),
            "line 6",
        ),
        (
            lambda lines: lines.__setitem__(7, lines[7].rsplit(",", 1)[0]),
            "line 8 has 6 columns",
        ),
        (
            lambda lines: lines.__setitem__(9, lines[3]),
            "line 10: timestamps not increasing",
        ),
    ],
    ids=["bad-value", "wrong-column-count", "non-increasing"],
)
def test_malformed_imu_csv_cli_one_line_exit_2(small_asl, mutate, message):
    root = small_asl[0]
    path = root / "mav0" / "imu0" / "data.csv"
    lines = path.read_text().splitlines()
    mutate(lines)
    path.write_text("\n".join(lines) + "\n")
    result = run_cli("info", str(root))
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    err = result.stderr.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and message in err[0], err


def test_unreadable_image_cli_exit_2(small_asl):
    root = small_asl[0]
    victim = sorted((root / "mav0" / "cam0" / "data").glob("*.png"))[2]
    victim.write_bytes(b"not a png")
    result = run_cli("info", str(root), "--check-images")
    assert result.returncode == 2
    assert victim.name in result.stderr and "cannot read image" in result.stderr
    assert "Traceback" not in result.stderr


def test_missing_folder_cli_exit_2(tmp_path):
    result = run_cli("info", str(tmp_path / "nope"))
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "nope" in result.stderr


def test_missing_imu_folder(small_asl):
    root = small_asl[0]
    shutil.rmtree(root / "mav0" / "imu0")
    with pytest.raises(MissingInputError, match="no mav0/imu0"):
        euroc.load_sequence(root)


def test_opencv_yaml_matrix_tag(tmp_path):
    path = tmp_path / "sensor.yaml"
    path.write_text(
        "%YAML:1.0\nT_BS: !!opencv-matrix\n  cols: 4\n  rows: 4\n  dt: d\n"
        "  data: [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]\nresolution: [10, 8]\n"
        "intrinsics: [5, 5, 4.5, 3.5]\n"
    )
    cam = euroc.read_camera_calibration(path, "cam0")
    np.testing.assert_array_equal(cam.body_from_cam, np.eye(4))


def _move_ground_truth(root, name):
    mav0 = root / "mav0"
    shutil.move(mav0 / "state_groundtruth_estimate0", mav0 / name)
    return mav0 / name


def _write_sensor_yaml(path, body_from_sensor):
    data = ", ".join(f"{x:.17g}" for x in body_from_sensor.ravel())
    path.write_text(f"%YAML:1.0\nT_BS:\n  cols: 4\n  rows: 4\n  data: [{data}]\n")


def test_vicon0_ground_truth_is_brought_to_the_body(small_asl):
    """vicon0 holds marker poses; its T_BS (body_from_marker) gives body poses back.
    Fails if T_BS is ignored (the marker is 20 cm and 0.5 rad away)."""
    root, _, gt, _, _ = small_asl
    body_from_marker = make_pose(exp_so3(np.array([0.3, -0.4, 0.2])), [0.1, 0.2, -0.1])
    folder = _move_ground_truth(root, "vicon0")
    marker = Trajectory(
        gt.timestamps, gt.world_from_body @ body_from_marker
    )  # 8 columns, as EuRoC's vicon0
    ns = np.round(gt.timestamps * 1e9).astype(np.int64)
    euroc.write_ground_truth(folder / "data.csv", marker, ns)
    _write_sensor_yaml(folder / "sensor.yaml", body_from_marker)
    seq = euroc.load_sequence(root)
    np.testing.assert_allclose(
        seq.ground_truth.world_from_body, gt.world_from_body, atol=1e-9
    )


def test_leica0_positions_evaluate_translation_only(small_asl):
    """leica0: prism positions only. The exact body trajectory scores 0 against it
    (its prism is compared, by T_BS's lever arm); rotation errors are not defined.
    Fails if the lever arm is ignored (error 0.15 m) or leica0 aborts the load."""
    from backend.evaluation.metrics import Alignment, ate

    root, _, gt, _, _ = small_asl
    folder = _move_ground_truth(root, "leica0")
    lever = np.array([0.07, -0.02, -0.12])
    prism = gt.positions + gt.world_from_body[:, :3, :3] @ lever
    ns = np.round(gt.timestamps * 1e9).astype(np.int64)
    with open(folder / "data.csv", "w") as f:
        f.write("#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m]\n")
        for stamp, p in zip(ns, prism, strict=True):
            f.write(f"{stamp},{p[0]:.17g},{p[1]:.17g},{p[2]:.17g}\n")
    _write_sensor_yaml(folder / "sensor.yaml", make_pose(np.eye(3), lever))
    seq = euroc.load_sequence(root)
    assert seq.ground_truth.position_only
    est = Trajectory(gt.timestamps, gt.world_from_body)
    a = ate(seq.ground_truth, est, Alignment.NONE)
    assert a.trans_stats["max"] < 1e-9 and np.isnan(a.rot_stats["rmse"])
    body_only = ate(
        Trajectory(
            gt.timestamps,
            make_pose(np.broadcast_to(np.eye(3), (len(gt), 3, 3)), prism),
        ),
        est,
        Alignment.NONE,
    )
    assert body_only.trans_stats["mean"] > 0.1  # what ignoring the lever arm costs


def test_mocap0_is_found(small_asl):
    """TUM-VI keeps its ground truth in mav0/mocap0."""
    root, _, gt, _, _ = small_asl
    _move_ground_truth(root, "mocap0")
    seq = euroc.load_sequence(root)
    np.testing.assert_allclose(seq.ground_truth.positions, gt.positions, atol=1e-12)


def test_imu_not_at_body_is_refused(small_asl):
    """imu0/sensor.yaml with a non-identity T_BS: one line naming the file, exit 2
    (the body frame is the IMU's; silently assuming it mis-frames everything)."""
    root = small_asl[0]
    _write_sensor_yaml(
        root / "mav0" / "imu0" / "sensor.yaml",
        make_pose(exp_so3(np.array([0.0, 0.0, 0.5])), [0.0, 0.0, 0.0]),
    )
    result = run_cli("info", str(root))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "imu0/sensor.yaml" in result.stderr and "T_BS" in result.stderr
