"""td as a smoother state (`backend/vio/time_offset.py`): the pose shift over the
offset against an analytic motion, the factor's Jacobians against numerical
differentiation, and td recovered by a small graph."""

from __future__ import annotations

import gtsam
import numpy as np
from gtsam.symbol_shorthand import C, V, X

from backend.vio.time_offset import (
    TD_KEY,
    BodyMotion,
    body_motion,
    shifted_pose,
    td_of,
    td_prior,
    td_value,
    time_shift_factor,
)
from frontend.types import ImuSamples

GRAVITY = np.array([0.0, 0.0, -9.81])


def _scenario() -> gtsam.AcceleratingScenario:
    """Constant body rate 1.2 rad/s and world acceleration 2 m/s^2: the pose at
    t + delta is known in closed form (GTSAM's scenario)."""
    return gtsam.AcceleratingScenario(
        gtsam.Rot3.Ypr(0.3, -0.2, 0.1),
        np.array([1.0, 2.0, 0.5]),
        np.array([0.8, -0.4, 0.3]),
        np.array([1.5, -1.0, 0.8]),
        np.array([0.6, -0.9, 0.5]),
    )


def _imu(scenario, t: np.ndarray) -> ImuSamples:
    """Exact gyro and accelerometer of the scenario (specific force, body frame)."""
    gyro = np.stack([scenario.omega_b(s) for s in t])
    accel = np.stack(
        [
            scenario.rotation(s).matrix().T @ (scenario.acceleration_n(s) - GRAVITY)
            for s in t
        ]
    )
    return ImuSamples(t, gyro, accel)


def test_shifted_pose_is_the_body_pose_at_the_shifted_time():
    """20 ms after a pose, from the IMU at the pose's time: within 3e-7 of GTSAM's
    closed form (the model is exact to second order, and this motion has no
    third-order term); the first-order shift (velocity only) is ~0.3 mm off, and no
    shift 2.4 cm / 24 mrad."""
    sc = _scenario()
    imu = _imu(sc, np.arange(0.0, 2.0, 1 / 48.53))
    t, delta = 1.003, 0.02
    T = sc.pose(t).matrix()
    v = sc.velocity_n(t)
    motion = body_motion(imu, t, gtsam.imuBias.ConstantBias(), T, GRAVITY)
    truth = sc.pose(t + delta)
    got = gtsam.Pose3(shifted_pose(T, v, motion, delta))
    assert np.abs(gtsam.Pose3.Logmap(truth.between(got))).max() < 3e-7  # 9.5e-8
    first = BodyMotion(motion.omega, motion.omega_rate, np.zeros(3))
    off = gtsam.Pose3(shifted_pose(T, v, first, delta))
    assert np.abs(gtsam.Pose3.Logmap(truth.between(off))).max() > 2e-4
    assert np.abs(gtsam.Pose3.Logmap(truth.between(gtsam.Pose3(T)))).max() > 0.02


def test_time_shift_jacobians_match_numerical_differentiation():
    rng = np.random.default_rng(0)
    motion = BodyMotion(
        rng.normal(size=3), 5 * rng.normal(size=3), 3 * rng.normal(size=3)
    )
    f = time_shift_factor(3, motion, 0.004, 1.0)
    values = gtsam.Values()
    pose = gtsam.Pose3.Expmap(rng.normal(size=6))
    values.insert(X(3), pose)
    values.insert(V(3), rng.normal(size=3))
    values.insert(TD_KEY, np.array([-11.0]))  # ms
    values.insert(C(3), pose * gtsam.Pose3.Expmap(0.05 * rng.normal(size=6)))
    A, _ = f.linearize(values).jacobian()
    keys = [(C(3), 6), (X(3), 6), (V(3), 3), (TD_KEY, 1)]
    e0 = f.unwhitenedError(values)
    columns = []
    for key, dim in keys:
        for d in range(dim):
            step = gtsam.VectorValues()
            for other, size in keys:
                z = np.zeros(size)
                if other == key:
                    z[d] = 1e-6
                step.insert(other, z)
            columns.append((f.unwhitenedError(values.retract(step)) - e0) / 1e-6)
    numerical = np.array(columns).T
    assert np.abs(numerical).max() > 0.5  # not all zero
    np.testing.assert_allclose(A, numerical, atol=1e-5)  # measured 4.5e-9


def test_td_recovered_from_vision_poses_and_the_imu():
    """Five keyframes placed with td = 0 whose vision poses (tight priors on C(k),
    as a well-observed window gives) are the true poses 15 ms later: the graph
    recovers td = +15 ms within 5 us (measured 1 us) from a 20 ms prior on 0."""
    sc = _scenario()
    imu = _imu(sc, np.arange(0.0, 3.0, 1 / 48.53))
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    graph.add(td_prior(0.0, 0.02))
    values.insert(TD_KEY, td_value(0.0))
    bias = gtsam.imuBias.ConstantBias()
    for k, t in enumerate([0.5, 0.9, 1.3, 1.7, 2.1]):
        T = sc.pose(t).matrix()
        v = sc.velocity_n(t)
        motion = body_motion(imu, t, bias, T, GRAVITY)
        graph.add(time_shift_factor(k, motion, 0.0, 1e-4))
        for key, value, prior in (
            (X(k), sc.pose(t), gtsam.PriorFactorPose3),
            (C(k), sc.pose(t + 0.015), gtsam.PriorFactorPose3),
        ):
            graph.add(prior(key, value, gtsam.noiseModel.Isotropic.Sigma(6, 1e-3)))
            values.insert(key, sc.pose(t))
        graph.add(
            gtsam.PriorFactorVector(V(k), v, gtsam.noiseModel.Isotropic.Sigma(3, 0.01))
        )
        values.insert(V(k), v)
    result = gtsam.LevenbergMarquardtOptimizer(graph, values).optimize()
    assert abs(td_of(result) - 0.015) < 5e-6, td_of(result)
