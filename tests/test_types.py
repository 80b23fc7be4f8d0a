import numpy as np
import pytest

from frontend.errors import InputError
from frontend.types import CameraCalibration, CameraModel, ImuSamples, Trajectory


def test_imu_samples_shape_checked():
    t = np.arange(5.0)
    with pytest.raises(InputError, match=r"gyro has shape \(5, 2\)"):
        ImuSamples(t, np.zeros((5, 2)), np.zeros((5, 3)))
    with pytest.raises(InputError, match="accel"):
        ImuSamples(t, np.zeros((5, 3)), np.zeros((4, 3)))


def test_timestamps_must_increase():
    with pytest.raises(InputError, match="not increasing at index 2"):
        ImuSamples(np.array([0.0, 1.0, 1.0]), np.zeros((3, 3)), np.zeros((3, 3)))


def test_imu_rate_and_slice():
    t = np.arange(101) / 50.0
    imu = ImuSamples(t, np.zeros((101, 3)), np.zeros((101, 3)))
    assert imu.rate_hz == pytest.approx(50.0)
    assert len(imu.slice(0.5, 1.0)) == 26


def test_trajectory_optional_fields_checked():
    T = np.broadcast_to(np.eye(4), (3, 4, 4)).copy()
    Trajectory(np.arange(3.0), T, velocity=np.zeros((3, 3)))
    with pytest.raises(InputError, match="velocity"):
        Trajectory(np.arange(3.0), T, velocity=np.zeros((2, 3)))
    with pytest.raises(InputError, match="world_from_body"):
        Trajectory(np.arange(3.0), T[:, :3])


def test_camera_checks():
    model = CameraModel.from_intrinsics(640, 480, [500, 500, 320, 240])
    assert model.intrinsics.tolist() == [500, 500, 320, 240]
    with pytest.raises(InputError, match="focal"):
        CameraModel.from_intrinsics(640, 480, [-1, 500, 320, 240])
    bad = np.eye(4)
    bad[0, 0] = 2
    with pytest.raises(InputError, match="not a rotation"):
        CameraCalibration("cam0", model, bad, 20.0)
