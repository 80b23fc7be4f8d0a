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


def test_so3_log_matches_scipy_one_matrix_and_stacked_near_zero_and_pi(rng):
    from scipy.spatial.transform import Rotation

    angles = np.concatenate(
        [[0.0, 1e-9, 1e-5], rng.uniform(0, 3.1, 51), np.pi - np.array([1e-3, 1e-6, 0])]
    )
    u = rng.normal(size=(len(angles), 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    w = u * angles[:, None]
    R = Rotation.from_rotvec(w).as_matrix()
    ref = Rotation.from_matrix(R).as_rotvec()
    one = np.array([log_so3(r) for r in R])  # the scalar path
    many = log_so3(R)
    for got in (one, many):
        # at pi, w and -w are the same rotation
        err = np.minimum(np.abs(got - ref).max(1), np.abs(got + ref).max(1))
        assert err.max() < 1e-12
    assert log_so3(R[:4].reshape(2, 2, 3, 3)).shape == (2, 2, 3)


def test_exp_of_one_vector_matches_scipy_near_zero_and_beyond_pi(rng):
    """Rodrigues in scalar arithmetic against scipy's quaternion path, angles 0 to 4
    rad (also on both sides of its Taylor branch at 1e-4 rad): within 2e-15
    (measured up to 6.7e-16 over 20 draws; the identity is ~1 off at the large
    angles)."""
    from scipy.spatial.transform import Rotation

    from frontend.geometry import exp_one

    angles = np.concatenate([[0.0, 1e-9, 9.9e-5, 1.01e-4], rng.uniform(0, 4, 50)])
    u = rng.normal(size=(len(angles), 3))
    w = u / np.linalg.norm(u, axis=1)[:, None] * angles[:, None]
    ref = Rotation.from_rotvec(w).as_matrix()
    got = np.array([exp_one(v) for v in w])
    assert np.abs(got - ref).max() < 2e-15
    assert np.abs(got[-50:] - np.eye(3)).max() > 0.5
