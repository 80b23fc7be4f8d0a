import numpy as np
import pytest

from frontend.camera import pixel_grid, project, undistort_points, unproject
from frontend.types import CameraModel

EUROC = CameraModel.from_intrinsics(
    752,
    480,
    [458.654, 457.296, 367.215, 248.375],
    "radial-tangential",
    [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05],
)
TUMVI = CameraModel.from_intrinsics(
    512,
    512,
    [190.978, 190.973, 254.932, 256.897],
    "equidistant",
    [0.0034823, 0.000715, -0.0020532, 0.00020293],
)


@pytest.mark.parametrize("model", [EUROC, TUMVI], ids=["radtan", "equidistant"])
def test_unproject_project_round_trip(model):
    uv = pixel_grid(model)[::37]
    # a fisheye images rays beyond 90 degrees, which z = 1 coordinates cannot hold
    radius = np.linalg.norm(uv - model.K[:2, 2], axis=1) / model.K[0, 0]
    uv = uv[radius < 1.3]
    bearings = unproject(model, uv)
    np.testing.assert_allclose(np.linalg.norm(bearings, axis=1), 1.0)
    np.testing.assert_allclose(project(model, bearings * 3.0), uv, atol=1e-6)


def test_undistort_known_point():
    model = CameraModel.from_intrinsics(640, 480, [500, 500, 320, 240])
    np.testing.assert_allclose(
        undistort_points(model, np.array([[820.0, 240.0]])), [[1.0, 0.0]]
    )
