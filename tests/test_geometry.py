import numpy as np

from frontend.geometry import (
    exp_so3,
    inverse,
    log_so3,
    make_pose,
    matrix_from_quat_wxyz,
    quat_wxyz_from_matrix,
)


def random_poses(rng, n=50):
    return make_pose(
        exp_so3(rng.normal(size=(n, 3)) * 1.5), rng.normal(size=(n, 3)) * 3
    )


def test_inverse_times_pose_is_identity(rng):
    T = random_poses(rng)
    np.testing.assert_allclose(
        inverse(T) @ T, np.broadcast_to(np.eye(4), T.shape), atol=1e-12
    )
    np.testing.assert_allclose(
        T @ inverse(T), np.broadcast_to(np.eye(4), T.shape), atol=1e-12
    )


def test_quaternion_matrix_round_trip(rng):
    R = random_poses(rng)[:, :3, :3]
    q = quat_wxyz_from_matrix(R)
    assert np.all(q[:, 0] >= 0)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(matrix_from_quat_wxyz(q), R, atol=1e-12)


def test_quaternion_order_is_wxyz():
    # 90 degrees about z
    q = np.array([[np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]])
    R = matrix_from_quat_wxyz(q)[0]
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 1, 0], atol=1e-12)


def test_so3_exp_log_round_trip(rng):
    w = rng.normal(size=(20, 3))
    w *= (rng.uniform(0, 3, 20) / np.linalg.norm(w, axis=1))[:, None]
    np.testing.assert_allclose(log_so3(exp_so3(w)), w, atol=1e-10)
