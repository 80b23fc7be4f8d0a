"""td as a smoother state (`backend/vio/time_offset.py`): the pose shift over the
offset against an analytic motion, the wrapped IMU factors' Jacobians against
numerical differentiation, and td recovered by a small graph."""

from __future__ import annotations

from types import SimpleNamespace

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import B, V, X

from backend.vio.preintegration import preintegrate
from backend.vio.time_offset import (
    BodyMotion,
    Placement,
    body_motion,
    imu_state,
    offset_imu_factor,
    shifted_pose,
    td_between,
    td_key,
    td_of,
    td_prior,
    td_value,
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


def _params() -> gtsam.PreintegrationCombinedParams:
    p = gtsam.PreintegrationCombinedParams.MakeSharedU(9.81)
    p.setAccelerometerCovariance(np.eye(3) * 1e-4)
    p.setGyroscopeCovariance(np.eye(3) * 1e-6)
    p.setIntegrationCovariance(np.eye(3) * 1e-10)
    p.setBiasAccCovariance(np.eye(3) * 1e-6)
    p.setBiasOmegaCovariance(np.eye(3) * 1e-8)
    return p


def _bias_keys(inner) -> list[int]:
    return [k for k in inner.keys() if chr(gtsam.Symbol(k).chr()) == "b"]  # noqa: SIM118


def _random_placements(rng) -> dict[int, Placement]:
    """Keyframes 2 and 3 placed at 6 and 9 ms, with random body motion."""
    return {
        k: Placement(
            0.003 * k,
            BodyMotion(
                rng.normal(size=3), 5 * rng.normal(size=3), 3 * rng.normal(size=3)
            ),
        )
        for k in (2, 3)
    }


def test_offset_imu_factor_jacobians_match_numerical_differentiation():
    """Both IMU factor types, wrapped, against central differences of their own
    error (GTSAM's factors inside, so this checks the chain rule of the shift)."""
    rng = np.random.default_rng(0)
    sc = _scenario()
    imu = _imu(sc, np.arange(0.0, 2.0, 0.002))
    bias = gtsam.imuBias.ConstantBias()
    pim_c = preintegrate(_params(), imu, 0.5, 0.8, bias, combined=True)
    pim_i = preintegrate(_params(), imu, 0.5, 0.8, bias, combined=False)
    for inner in (
        gtsam.CombinedImuFactor(X(2), V(2), X(3), V(3), B(2), B(3), pim_c),
        gtsam.ImuFactor(X(2), V(2), X(3), V(3), B(2), pim_i),
    ):
        placements = _random_placements(rng)
        f = offset_imu_factor(inner, placements)
        values = gtsam.Values()
        for k in (2, 3):
            values.insert(X(k), gtsam.Pose3.Expmap(0.3 * rng.normal(size=6)))
            values.insert(V(k), rng.normal(size=3))
        for key in _bias_keys(inner):
            values.insert(
                key,
                gtsam.imuBias.ConstantBias(
                    0.1 * rng.normal(size=3), 0.01 * rng.normal(size=3)
                ),
            )
        values.insert(td_key(2), np.array([-11.0]))  # ms
        values.insert(td_key(3), np.array([-9.0]))
        A, _ = f.linearize(values).jacobian()
        dims = {"x": 6, "v": 3, "b": 6, "d": 1}
        keys = [(key, dims[chr(gtsam.Symbol(key).chr())]) for key in f.keys()]  # noqa: SIM118
        e0 = f.whitenedError(values)  # linearize whitens too
        columns = []
        for key, dim in keys:
            for d in range(dim):
                step = gtsam.VectorValues()
                for other, size in keys:
                    z = np.zeros(size)
                    if other == key:
                        z[d] = 1e-6
                    step.insert(other, z)
                columns.append((f.whitenedError(values.retract(step)) - e0) / 1e-6)
        numerical = np.array(columns).T
        scale = np.abs(numerical).max()
        assert scale > 1.0  # not all zero
        # measured 9e-9 (combined) and 9.6e-8 (imu) of the largest entry: the
        # forward differences' own error; a wrong block is off by O(1)
        assert np.abs(A - numerical).max() < 3e-7 * scale


def test_td_recovered_from_vision_poses_and_the_imu():
    """Six keyframes placed with td = 0 and joined by exact IMU factors over the
    placement times, whose vision poses (priors on X(k), 1 mrad / 1 mm, as a
    well-observed window gives) are the true poses 15 ms later: the graph recovers
    td = +15 ms within 0.1 ms (measured 0.04) from a 20 ms prior on 0 (the poses
    15 ms apart differ by up to 36 mm or mrad), and the states at the placement
    times."""
    sc = _scenario()
    imu = _imu(sc, np.arange(0.0, 3.0, 0.001))
    params = _params()
    bias = gtsam.imuBias.ConstantBias()
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    graph.add(td_prior(0, 0.0, 0.02))
    graph.add(
        gtsam.PriorFactorConstantBias(
            B(0), bias, gtsam.noiseModel.Isotropic.Sigma(6, 1e-3)
        )
    )
    values.insert(B(0), bias)
    times = [0.5, 0.8, 1.1, 1.4, 1.7, 2.0]
    placements = {}
    for k, t in enumerate(times):
        T = sc.pose(t).matrix()
        placements[k] = Placement(0.0, body_motion(imu, t, bias, T, GRAVITY))
        image_pose = sc.pose(t + 0.015)
        graph.add(
            gtsam.PriorFactorPose3(
                X(k),
                image_pose,
                gtsam.noiseModel.Diagonal.Sigmas([1e-3] * 3 + [1e-3] * 3),
            )
        )
        values.insert(X(k), sc.pose(t))
        values.insert(V(k), sc.velocity_n(t))
        values.insert(td_key(k), td_value(0.0))
        if k:
            graph.add(td_between(k - 1, k, 1e-5))
            values.insert(B(k), bias)
            pim = preintegrate(params, imu, times[k - 1], t, bias, combined=True)
            inner = gtsam.CombinedImuFactor(
                X(k - 1), V(k - 1), X(k), V(k), B(k - 1), B(k), pim
            )
            graph.add(offset_imu_factor(inner, placements))
    result = gtsam.LevenbergMarquardtOptimizer(graph, values).optimize()
    tds = [td_of(result, k) for k in range(len(times))]
    assert np.abs(np.array(tds) - 0.015).max() < 1e-4, tds
    # the states at the placement times are the true ones there
    for k, t in enumerate(times):
        T, _ = imu_state(
            result.atPose3(X(k)).matrix(),
            result.atVector(V(k)),
            placements[k],
            tds[k],
        )
        err = gtsam.Pose3.Logmap(sc.pose(t).between(gtsam.Pose3(T)))
        assert np.abs(err).max() < 5e-4, (k, err)  # measured 1.7e-4


def test_offset_imu_factor_answers_each_point_afresh():
    """The factor keeps its last linearization (iSAM2 relinearizes it at the same
    point at most updates). Moving any one input (a pose, a velocity, a bias, a
    td) and moving back must give what a new factor gives there: a signature that
    missed one input would return the stale Jacobian (off by O(1) here)."""
    rng = np.random.default_rng(1)
    imu = _imu(_scenario(), np.arange(0.0, 2.0, 0.002))
    bias = gtsam.imuBias.ConstantBias()
    pim = preintegrate(_params(), imu, 0.5, 0.8, bias, combined=True)
    inner = gtsam.CombinedImuFactor(X(2), V(2), X(3), V(3), B(2), B(3), pim)
    placements = _random_placements(rng)
    base = gtsam.Values()
    for k in (2, 3):
        base.insert(X(k), gtsam.Pose3.Expmap(0.3 * rng.normal(size=6)))
        base.insert(V(k), rng.normal(size=3))
        base.insert(td_key(k), np.array([-10.0 + k]))
    for key in _bias_keys(inner):
        base.insert(
            key,
            gtsam.imuBias.ConstantBias(
                0.1 * rng.normal(size=3), 0.01 * rng.normal(size=3)
            ),
        )

    def moved(key, delta) -> gtsam.Values:
        step = gtsam.VectorValues()
        for k in base.keys():  # noqa: SIM118
            dim = {"x": 6, "v": 3, "b": 6, "d": 1}[chr(gtsam.Symbol(k).chr())]
            step.insert(k, delta if k == key else np.zeros(dim))
        return base.retract(step)

    points = [base]
    points += [moved(X(3), 0.2 * rng.normal(size=6)), base]
    points += [moved(V(2), rng.normal(size=3)), base]
    points += [moved(B(3), 0.05 * rng.normal(size=6)), base]
    points += [moved(td_key(2), np.array([4.0])), base]
    kept = offset_imu_factor(inner, placements)
    previous = None
    for values in points:
        A, b = kept.linearize(values).jacobian()
        A_new, b_new = offset_imu_factor(inner, placements).linearize(values).jacobian()
        np.testing.assert_array_equal(A, A_new)
        np.testing.assert_array_equal(b, b_new)
        assert kept.error(values) == offset_imu_factor(inner, placements).error(values)
        Ab = np.column_stack([A, b])
        if previous is not None:
            assert np.abs(Ab - previous).max() > 1e-3  # every move changes it
        previous = Ab


def _frame(index: int, t: float):
    from frontend.contracts import FrameResult

    e2 = np.empty((0, 2))
    return FrameResult(index, t, 0, False, np.empty(0, np.int64), e2, e2)


def test_frames_stay_in_camera_order_when_the_td_estimate_jumps():
    """While a hand-held start settles the smoother's td can jump (by 42 ms at one
    keyframe on a phone sequence with TUM-VI room4's motion, which then failed:
    "trajectory timestamps not increasing"). Frames at ~30 Hz with jittered stamps
    (one 1 ms after the frame before, right after a keyframe), a keyframe every
    third, the estimate jumping by 42-80 ms every 21 frames: the placed times keep
    the cameras' order with at least half an interval between frames, td moves by
    under half the interval to the next frame at each keyframe, is the same for
    every frame up to the next keyframe, and reaches each estimate; a steady
    estimate is followed exactly."""
    from backend.vio.timing import CameraTiming, TimingConfig

    rng = np.random.default_rng(3)
    steps = rng.uniform(0.025, 0.04, 83)
    steps[17] = 0.001  # frame 18 is stamped 1 ms after keyframe 17
    stamps = 100.0 + np.concatenate([[0.0], np.cumsum(steps)])
    cal = SimpleNamespace(model=None, body_from_cam=np.eye(4), shutter=None)
    timing = CameraTiming(TimingConfig(), (cal,), stamps)  # type: ignore[arg-type]
    offset = timing.offset
    estimates = [-0.042, 0.02, -0.03, 0.05]  # each held for 7 keyframes
    placed, tds, used = [], [], []
    for i, t in enumerate(stamps):
        frame = timing.apply(_frame(i, t))
        placed.append(frame.timestamp)
        used.append(offset.placed_with(frame.index))
        if i % 3 == 2:
            before = offset.td
            offset.follow(estimates[i // 21])
            tds.append(offset.td)
            j = min(i + 1, 83)  # after the last frame: the interval before it
            assert abs(offset.td - before) < 0.5 * (stamps[j] - stamps[j - 1])
    assert np.all(np.diff(placed) > 0.5 * steps)
    np.testing.assert_allclose(np.array(placed) - stamps, used, atol=1e-9)
    assert all(used[i] == used[i - 1] for i in range(1, len(used)) if i % 3 != 0)
    for j, target in enumerate(estimates):  # each reached within its 7 keyframes
        assert tds[7 * j + 6] == pytest.approx(target, abs=1e-12)
    steady = CameraTiming(TimingConfig(), (cal,), stamps).offset  # type: ignore[arg-type]
    steady.place(0)
    for td in (0.001, -0.004, 0.003):
        steady.follow(td)
        assert steady.td == td


def test_a_set_zero_td_overrides_the_sequences():
    """`timing.td_s` unset takes the sequence's offset; set to 0 it stays 0 (before,
    0 meant "not set", so a stated offset could not be overridden with 0)."""
    from frontend.clock import prior_td

    assert prior_td(None, -0.012) == -0.012
    assert prior_td(0.0, -0.012) == 0.0
    assert prior_td(None, None) == 0.0
    assert prior_td(0.003, -0.012) == 0.003


def test_a_run_survives_td_jumps_of_the_smoother(tiny_seq, monkeypatch):
    """The whole pipeline with the smoother's td estimate replaced by one that
    jumps by 100 ms between keyframes: the run completes and its trajectory is in
    time order (before the fix: "trajectory timestamps not increasing")."""
    from backend.config import load_pipeline_config
    from backend.vio import td_state as td_module
    from backend.vio.pipeline import run
    from frontend.datasets import load_sequence
    from frontend.datasets.device import load_device

    def jumping(values, k):
        return 0.05 if k % 2 else -0.05

    monkeypatch.setattr(td_module.time_offset, "td_of", jumping)
    seq = load_sequence(tiny_seq)
    conf = load_pipeline_config(
        [], ["timing.estimate_td=on", "parallel_frontend=false"]
    )
    res = run(conf, seq, load_device(tiny_seq / "device.yaml"))
    assert len(res.trajectory.timestamps) > 30
    assert np.all(np.diff(res.trajectory.timestamps) > 0)
    steps = np.abs(np.diff(res.keyframe_td))
    assert steps.max() <= 0.5 / 30 + 1e-9 and steps.max() > 0.01


def test_poses_go_back_to_their_image_stamps_after_a_waiting_start(
    tiny_seq, monkeypatch
):
    """A start that waits for its visual-inertial alignment buffers frames, placed
    with the td of that moment, and replays them. Each keyframe's recorded td
    (states.csv; what the COLMAP export and the viewer take each pose back to its
    image stamp with, from the last keyframe before it) must be the td the frames
    after it were placed with, also while the smoother's estimate moves during the
    replay (here it jumps by 100 ms between keyframes): every pose then lands within
    1 ms of its image (before the fix a 1 s phone start-up lost 26 of 599 poses)."""
    from backend.baselines.colmap_export import matched_frames
    from backend.config import load_pipeline_config
    from backend.vio import td_state as td_module
    from backend.vio.pipeline import run
    from frontend.datasets import load_sequence
    from frontend.datasets.device import load_device

    monkeypatch.setattr(
        td_module.time_offset, "td_of", lambda values, k: 0.05 * (-1) ** k
    )
    seq = load_sequence(tiny_seq)
    conf = load_pipeline_config(
        [],
        [
            "timing.estimate_td=on",
            "parallel_frontend=false",
            "init.mode=visual_inertial",
        ],
    )
    res = run(conf, seq, load_device(tiny_seq / "device.yaml"))
    assert res.segments[0].ready_t > res.segments[0].start_t  # it waited
    t_kf, times = res.keyframes.timestamps, res.trajectory.timestamps
    k = np.clip(np.searchsorted(t_kf, times, side="left") - 1, 0, len(t_kf) - 1)
    rows, _ = matched_frames(
        res.trajectory, seq.images[0].timestamps, res.keyframe_td[k]
    )
    assert len(times) > 30 and len(rows) == len(times)
    assert np.ptp(res.keyframe_td) > 0.01  # td did move
