"""Moving start: the alignment's lever arm, a rotation-first bootstrap, and the health
monitor that ends a segment when tracking fails."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from backend.vio.alignment import AlignmentConfig, align
from backend.vio.health import HealthMonitor, KeyframeSignals, RecoveryConfig
from backend.vio.noise_model import NoiseConfig, preintegration_params
from backend.vio.observations import KeyframeObservations
from backend.vio.structure import VisualStructure, visual_structure
from frontend.geometry import exp_so3, inverse, make_pose
from frontend.sim.imu import simulate_imu
from frontend.sim.motion import motion_from_poses
from frontend.sim.simulate import TABLET_BODY_FROM_CAM
from frontend.types import CameraCalibration, CameraModel

TABLET_CAM = np.array(TABLET_BODY_FROM_CAM).reshape(4, 4)


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10 - 15 * x + 6 * x**2)


def _motion(rotate_first: bool):
    """6 s: optionally 1.6 rad of yaw in the first second (no translation), then a
    sideways sweep with some pitch; smooth (quintic ramps)."""
    t = np.arange(-1.0, 7.0, 0.005)
    yaw = 1.6 * _smoothstep(t) if rotate_first else 0.3 * np.sin(0.7 * t)
    s = _smoothstep((t - 1.0) / 2.5)
    pos = np.column_stack(
        [0.5 * s + 0.05 * np.sin(2.1 * t), 0.3 * s, 1.4 + 0.1 * np.sin(1.3 * t)]
    )
    pitch = 0.15 * np.sin(1.7 * t)
    R = np.stack(
        [
            exp_so3(np.array([0.0, 0.0, a])) @ exp_so3(np.array([b, 0.0, 0.0]))
            for a, b in zip(yaw, pitch, strict=True)
        ]
    )
    # body: x forward-ish; the tablet camera looks along body -z: tilt it to look
    # horizontally (world +x at yaw 0)
    R_look = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    motion = motion_from_poses(t, make_pose(R @ R_look, pos), smoothing_s=0.0)
    return motion, 1.0  # the motion's t = 0 is this script's t = -1


def _noise_free_imu(motion, rate_hz: float, tablet_noise):
    t = np.arange(0.0, motion.t_end, 1.0 / rate_hz)
    return simulate_imu(motion, t, tablet_noise, np.random.default_rng(0), False)


def test_alignment_lever_arm_0_3_m(tablet_noise):
    """A 0.3 m camera lever arm (helmet, pole rig): exact camera structure at scale
    0.37 with a noise-free 200 Hz IMU gives scale within 0.07 % and tilt within
    0.017 deg (3x the measured 0.024 % and 0.0055 deg; the input is noise-free, so
    these are the discretisation's error and do not vary between runs). With the
    lever-arm term's sign flipped (the shipped bug) the same input gives ~16 % scale
    error and ~0.5 deg tilt: this test fails on it."""
    motion, _ = _motion(rotate_first=False)
    lever = np.array([0.20, -0.15, 0.16])  # |lever| = 0.30 m
    body_from_cam = TABLET_CAM.copy()
    body_from_cam[:3, 3] = lever
    imu = _noise_free_imu(motion, 200.0, tablet_noise).samples
    times = np.arange(1.5, 3.6, 0.15)
    world_from_cam = motion.trajectory(times).world_from_body @ body_from_cam
    c0_from_world = inverse(world_from_cam[0])
    poses = c0_from_world @ world_from_cam
    true_scale = 0.37
    poses[:, :3, 3] /= true_scale
    structure = VisualStructure(times, poses, False, 0, 0.0)
    params = preintegration_params(NoiseConfig(), tablet_noise)
    res = align(AlignmentConfig(), structure, body_from_cam, imu, params, substeps=4)
    assert res is not None
    assert abs(res.scale / true_scale - 1) < 7e-4  # measured 2.4e-4
    T0 = motion.trajectory(times[:1]).world_from_body[0]
    up_est = res.world_from_body[:3, :3].T @ [0, 0, 1]
    up_true = T0[:3, :3].T @ [0, 0, 1]
    tilt = np.degrees(np.arccos(np.clip(up_est @ up_true, -1, 1)))
    assert tilt < 0.017  # measured 0.0055 deg


def _observations(world_from_cam: np.ndarray, rng) -> list[KeyframeObservations]:
    """Points on a shell 2-4 m around the device, seen by a 90 deg camera; a track
    ends when its point leaves the view (a re-entering point is a new track)."""
    n = 3000
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    points = np.array([0.25, 0.15, 1.4]) + d * rng.uniform(2.0, 4.0, (n, 1))
    run = np.zeros(n, int)
    was_visible = np.zeros(n, bool)
    out = []
    for T in world_from_cam:
        pc = points @ inverse(T)[:3, :3].T + inverse(T)[:3, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = pc[:, :2] / pc[:, 2:3]
        visible = (pc[:, 2] > 0.3) & (np.abs(xy) < 0.8).all(1)
        run += visible & ~was_visible
        was_visible = visible
        ids = np.flatnonzero(visible)
        xy = xy[ids] + rng.normal(scale=0.3 / 460.0, size=(len(ids), 2))  # 0.3 px
        out.append(
            KeyframeObservations(
                ids * 1000 + run[ids], xy, np.full((len(ids), 2), np.nan)
            )
        )
    return out


def test_rotation_first_bootstrap(tablet_noise):
    """The device turns 1.6 rad before it translates: every track of the first
    keyframe has left the view when parallax appears, so a bootstrap tied to the
    first keyframe fails (it returned None on this input); the best pair anywhere
    in the window gives the structure, which matches the truth up to scale."""
    motion, _ = _motion(rotate_first=True)
    imu = _noise_free_imu(motion, 48.53, tablet_noise).samples
    times = np.arange(0.8, 4.0, 0.1)
    world_from_cam = motion.trajectory(times).world_from_body @ TABLET_CAM
    obs = _observations(world_from_cam, np.random.default_rng(1))
    first = set(obs[0].ids.tolist())
    late = [k for k, o in enumerate(obs) if not first & set(o.ids.tolist())]
    assert late and times[late[0]] < 2.2  # the first keyframe's tracks are all gone
    K = np.array([[460.0, 0, 320], [0, 460.0, 240], [0, 0, 1]])
    cam = CameraCalibration("cam0", CameraModel(640, 480, K), TABLET_CAM, 10.0)
    structure = visual_structure(
        AlignmentConfig(), list(zip(times, obs, strict=True)), (cam,), False, imu
    )
    assert structure is not None
    k0 = int(np.searchsorted(times, structure.times[0]))
    assert len(structure.times) >= 6
    truth = inverse(world_from_cam[k0]) @ world_from_cam[k0 : k0 + len(structure.times)]
    est = structure.c0_from_cam
    # rotations exact, positions up to one scale
    for Rt, Re in zip(truth[:, :3, :3], est[:, :3, :3], strict=True):
        angle = np.degrees(np.linalg.norm(_rotvec(Rt.T @ Re)))
        assert angle < 0.2
    p_true, p_est = truth[:, :3, 3], est[:, :3, 3]
    s = float(p_true.ravel() @ p_est.ravel() / (p_est.ravel() @ p_est.ravel()))
    err = np.linalg.norm(s * p_est - p_true, axis=1).max()
    assert err < 0.02 * np.linalg.norm(p_true, axis=1).max()


def _rotvec(R: np.ndarray) -> np.ndarray:
    from frontend.geometry import log_so3

    return log_so3(R)


def _signals(t, v=0.0, ba=0.0, bg=0.0, known=50, rejected=0, factors=50, reset=False):
    return KeyframeSignals(
        t,
        np.array([v, 0, 0]),
        np.array([ba, 0, 0]),
        np.array([bg, 0, 0]),
        known,
        rejected,
        factors,
        reset,
    )


@pytest.mark.parametrize(
    "signals, reason",
    [
        (dict(v=25.0), "speed_out_of_bounds"),
        (dict(v=np.nan), "speed_out_of_bounds"),
        (dict(ba=2.0), "accel_bias_out_of_bounds"),
        (dict(bg=0.3), "gyro_bias_out_of_bounds"),
        (dict(rejected=40), "imu_vision_disagreement"),
        (dict(reset=True), "repeated_resets"),
        (dict(factors=0, known=0), "vision_lost"),
    ],
)
def test_health_monitor_names_the_failure(signals, reason):
    """Each failure signal, held for a few keyframes, ends the segment with its own
    name; healthy signals never do (a monitor that always or never fires fails)."""
    mon = HealthMonitor(RecoveryConfig(), t_start=0.0, window_s=1.0)
    for i in range(10):
        assert mon.check(_signals(0.1 * i)) is None
    found = [mon.check(_signals(1.0 + 0.2 * i, **signals)) for i in range(10)]
    assert reason in found
    assert (
        HealthMonitor(RecoveryConfig(enabled=False), 0.0, 1.0).check(
            _signals(1.0, **signals)
        )
        is None
    )


def test_a_still_camera_without_landmarks_is_not_lost():
    """A mono camera at rest places no landmarks (no parallax) but still tracks its
    features: that is not a lost track. The same keyframes moving, or resting with
    nothing tracked (lens covered), still end the segment as vision_lost."""
    cases = [
        (dict(still=True, num_tracks=150), None),
        (dict(still=False, num_tracks=150), "vision_lost"),
        (dict(still=True, num_tracks=0), "vision_lost"),
    ]
    for extra, expected in cases:
        mon = HealthMonitor(RecoveryConfig(), t_start=0.0, window_s=1.0)
        found = set()
        for i in range(20):  # 4 s of keyframes without landmark observations
            s = dataclasses.replace(_signals(0.2 * i, factors=0, known=0), **extra)
            found.add(mon.check(s))
        assert (expected in found) and (expected is not None or found == {None}), (
            extra,
            found,
        )


def test_short_window_at_rest_keeps_one_segment(tmp_path):
    """The tablet's 1 s rest at 15 Hz with a 1 s window: before, the segment ended
    as vision_lost at 0.94 s (no parallax at rest, no landmarks) and the run
    re-initialized; now one segment, static start (measured ATE 0.17 cm on seed 0,
    0.14 % of the 1.2 m path; a constant pose scores > 30 %)."""
    import json

    from .conftest import run_cli

    seq, out = tmp_path / "tab", tmp_path / "run"
    res = run_cli(
        "simulate", str(seq), "--preset", "tablet", "--seed", "0",
        "--set", "duration_s=4", "--set", "camera.rate_hz=15",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    res = run_cli("run", str(seq), "--out", str(out), "--set", "smoother.lag_s=1")
    assert res.returncode == 0, res.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["num_segments"] == 1, m["segments"]
    assert m["segments"][0]["init_method"] == "static"
    assert m["ate"]["rmse_m"] < 0.005
