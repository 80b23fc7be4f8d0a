"""Rolling-shutter correction against an analytic moving camera: points are observed
where they project at their own row's exposure time (solved by fixed-point
iteration), the correction moves them to the stamp's instant, and the reference is
the global-shutter projection at that instant (not the code under test)."""

from __future__ import annotations

import numpy as np
import pytest

from backend.vio.rolling_shutter import ShutterCorrection, rotational_flow
from frontend.camera import project, undistort_points
from frontend.clock import RollingShutter, ShutterStamp
from frontend.geometry import exp_so3, make_pose
from frontend.types import CameraCalibration, CameraModel, DistortionModel, ImuSamples

OMEGA = np.array([0.4, -0.9, 0.6])  # camera frame, rad/s (fast hand-held)
VELOCITY = np.array([0.8, -0.3, 0.5])  # camera frame, m/s
RATE = 30.0


def _camera(distorted: bool) -> CameraCalibration:
    model = CameraModel.from_intrinsics(
        640,
        480,
        [400.0, 400.0, 320.0, 240.0],
        DistortionModel.RADTAN if distorted else DistortionModel.NONE,
        [-0.25, 0.06, 0.0, 0.0] if distorted else [0.0] * 4,
    )
    # a camera turned on the body: the gyro's rate must be taken to its frame
    body_from_cam = make_pose(exp_so3(np.array([0.0, 0.3, 1.2])), np.zeros(3))
    return CameraCalibration("cam0", model, body_from_cam, RATE)


def _world_from_cam(t: float, translate: bool = True) -> np.ndarray:
    """Constant angular and linear velocity (camera frame) from the origin."""
    return make_pose(exp_so3(OMEGA * t), exp_so3(OMEGA * t) @ VELOCITY * t * translate)


def _points(rng: np.random.Generator) -> np.ndarray:
    return rng.uniform([-2.0, -1.5, 3.0], [2.0, 1.5, 7.0], (150, 3))


def _pixel(cam: CameraCalibration, world_from_cam: np.ndarray, p: np.ndarray):
    pc = np.linalg.inv(world_from_cam)[:3] @ np.append(p, 1.0)
    return project(cam.model, pc[None])[0]


def _observe(cam, shutter, stamp, points, translate=True):
    """Normalized coordinates of each point as a rolling shutter sees it (ids, xy),
    only those on the sensor."""
    H = cam.model.height
    xy, ids = [], []
    for i, p in enumerate(points):
        t = stamp
        for _ in range(30):  # the row's time depends on where the point lands
            uv = _pixel(cam, _world_from_cam(t, translate), p)
            t = stamp + float(shutter.row_offset_s(np.array([uv[1]]), H)[0])
        if 0 <= uv[0] < cam.model.width and 0 <= uv[1] < H:
            ids.append(i)
            xy.append(undistort_points(cam.model, uv[None])[0])
    return np.array(ids), np.array(xy)


def _global(cam, stamp, points, ids, translate=True):
    T = _world_from_cam(stamp, translate)
    uv = np.array([_pixel(cam, T, points[i]) for i in ids])
    return undistort_points(cam.model, uv)


def _imu(cam: CameraCalibration) -> ImuSamples:
    """A gyro reading the camera's constant rate in the body frame."""
    t = np.linspace(0.0, 1.0, 201)
    gyro = np.tile(cam.body_from_cam[:3, :3] @ OMEGA, (len(t), 1))
    return ImuSamples(t, gyro, np.tile([0.0, 0.0, 9.81], (len(t), 1)))


@pytest.mark.parametrize("distorted", [False, True])
@pytest.mark.parametrize("stamp_kind", list(ShutterStamp))
def test_correction_moves_observations_to_the_stamp(rng, distorted, stamp_kind):
    """With both stamp conventions, with and without a distorted lens (k1 = -0.25),
    a 30 ms readout and 8 ms exposure, fast hand-held motion: uncorrected, points
    are 1.7 (middle row) to 10 px (first row) off their position at the stamp
    (median, measured); corrected from the previous frame's velocity, median
    0.021-0.080 px, p95 0.075-0.24 px. Assuming the other stamp convention leaves
    8.3-8.4 px."""
    cam = _camera(distorted)
    shutter = RollingShutter(0.030, stamp_kind, 0.008)
    points = _points(rng)
    fx = cam.model.K[0, 0]
    stamps = [0.3, 0.3 + 1 / RATE]
    correction = ShutterCorrection(cam, shutter, None)
    for s in stamps:
        ids, xy = _observe(cam, shutter, s, points)
        out = correction.apply(s, s, ids, xy)
    truth = _global(cam, stamps[-1], points, ids)
    raw_px = np.median(np.linalg.norm(xy - truth, axis=1)) * fx
    err_px = np.linalg.norm(out - truth, axis=1) * fx
    assert raw_px > 1.0, raw_px
    assert np.median(err_px) < 0.25, np.median(err_px)
    assert np.percentile(err_px, 95) < 0.75, np.percentile(err_px, 95)
    other = (
        ShutterStamp.MIDDLE_ROW
        if stamp_kind is ShutterStamp.FIRST_ROW
        else (ShutterStamp.FIRST_ROW)
    )
    wrong = ShutterCorrection(cam, RollingShutter(0.030, other, 0.008), None)
    for s in stamps:
        ids, xy = _observe(cam, shutter, s, points)
        bad = wrong.apply(s, s, ids, xy)
    assert np.median(np.linalg.norm(bad - truth, axis=1)) * fx > 2.5


def test_undistorted_rows_leave_an_error_the_sensor_rows_do_not(rng, monkeypatch):
    """The first-row case with the undistorted pinhole row (the old code) instead
    of the sensor row: with k1 = -0.25 the p95 error is 0.93 px against 0.19 px
    (measured)."""
    from backend.vio import rolling_shutter as rs

    cam = _camera(distorted=True)
    shutter = RollingShutter(0.030, ShutterStamp.FIRST_ROW, 0.0)
    points = _points(rng)
    fx, stamps = cam.model.K[0, 0], [0.3, 0.3 + 1 / RATE]

    def run() -> float:
        correction = ShutterCorrection(cam, shutter, None)
        for s in stamps:
            ids, xy = _observe(cam, shutter, s, points)
            out = correction.apply(s, s, ids, xy)
        truth = _global(cam, stamps[-1], points, ids)
        return float(np.percentile(np.linalg.norm(out - truth, axis=1), 95) * fx)

    sensor = run()
    K = cam.model.K
    monkeypatch.setattr(rs, "sensor_rows", lambda c, xy: xy[:, 1] * K[1, 1] + K[1, 2])
    pinhole = run()
    assert pinhole > 3 * sensor, (pinhole, sensor)


def test_newborn_tracks_take_the_gyro_flow(rng):
    """A frame without a previous one (every track newborn) of a turning camera:
    the gyro's rotational flow corrects it (median 0.0036 px measured, pure
    rotation) where no correction leaves 1.8 px; without the IMU nothing is
    corrected."""
    cam = _camera(distorted=False)
    shutter = RollingShutter(0.030, ShutterStamp.MIDDLE_ROW)
    points = _points(rng)
    fx, s = cam.model.K[0, 0], 0.4
    ids, xy = _observe(cam, shutter, s, points, translate=False)
    truth = _global(cam, s, points, ids, translate=False)
    out = ShutterCorrection(cam, shutter, _imu(cam)).apply(s, s, ids, xy)
    assert np.median(np.linalg.norm(xy - truth, axis=1)) * fx > 1.0
    assert np.median(np.linalg.norm(out - truth, axis=1)) * fx < 0.012
    same = ShutterCorrection(cam, shutter, None).apply(s, s, ids, xy)
    np.testing.assert_array_equal(same, xy)


def test_rotational_flow_is_the_derivative_of_the_projection():
    """Against a finite difference of projecting a fixed point from a turning
    camera."""
    xy = np.array([[0.3, -0.2], [-0.5, 0.4], [0.0, 0.0]])
    w, h = np.array([0.3, -0.7, 1.1]), 1e-6
    rays = np.column_stack([xy, np.ones(3)])
    moved = rays @ exp_so3(w * h)  # the points in the camera frame after h
    numeric = (moved[:, :2] / moved[:, 2:] - xy) / h
    np.testing.assert_allclose(rotational_flow(xy, w), numeric, atol=1e-5)


def test_a_global_shutter_leaves_observations_alone(rng):
    cam = _camera(distorted=True)
    xy = rng.normal(0, 0.3, (20, 2))
    for shutter in (
        RollingShutter(0.0),
        RollingShutter(0.0, ShutterStamp.MIDDLE_ROW, 0.01),
    ):
        out = ShutterCorrection(cam, shutter, _imu(cam)).apply(
            0.1, 0.1, np.arange(20), xy
        )
        assert out is xy
